"""A simulated user's per-step state as flat arrays, for the compiled step
(:func:`.user_kernels.step`): the constants of an episode, the state that changes each step,
and the timed histories (what the user saw, what they perceived, where their hand was, what
they wanted), and the step itself around the compiled call (:meth:`StepState.act`: the eye's
look, the want, the counts). A hand-free user who does not compensate shows nothing of a step
but what they perceive, so their steps wait, kept as they came, until something reads it
(:meth:`StepState.catch_up`); a sweep's scored episode never does, and says so
(:meth:`~SimulatedUser.forgo_percepts`): its steps are then not kept at all.

:class:`~acord_bench.scenarios.simulated_user.SimulatedUser` makes one at its first
:meth:`~SimulatedUser.reset` where numba is (:func:`compiled_step`) and refills it in place
at each later one (:meth:`StepState.restart`); the plain-Python path keeps the same numbers
in :mod:`.user_learning`'s objects, and the two give the same bits.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from acord_bench.kernel_loader import load_kernels
from acord_bench.scenarios.inputs import InputKind
from acord_bench.scenarios.intents import Intent, StepsIntent
from acord_bench.scenarios.perception import Seen, kept, tip_of
from acord_bench.scenarios.personas import Persona
from acord_bench.scenarios.user_draws import BLOCK, PER_STEP, StepDraws
from acord_bench.scenarios.user_learning import History, Pair, SliderDoubt, SlopeLearner

if TYPE_CHECKING:
    from acord_bench.scenarios.intents import CompensatingIntent
    from acord_bench.scenarios.user_eye import Eye

#: What ``last_corruption`` reads for each of the compiled step's corruption codes.
CORRUPTIONS = ("", "lapse", "repeat", "noise")
#: Samples each history holds at first (they grow when a step fills one).
START_CAPACITY = 32
#: What a step's kept request array is before a steps intent's first want.
_NO_WANT = np.full(2, np.nan)
_NO_WANT.setflags(write=False)


def compiled_step() -> Callable[..., tuple[float, float, float, int]] | None:
    """:func:`.user_kernels.step` (importing numba on the first call), or None where numba is
    not installed or ``ACORD_BENCH_NUMPY_KERNELS`` asks for the plain-Python path
    (:func:`~acord_bench.kernel_loader.load_kernels`)."""
    kernels = load_kernels("acord_bench.scenarios.user_kernels")
    return None if kernels is None else kernels.step


class ResetUser(Protocol):
    """What :class:`StepState` reads of a simulated user its reset has just set up."""

    persona: Persona
    intent: Intent
    control_dt: float
    input_kind: InputKind
    _learner: SlopeLearner
    _doubt: SliderDoubt
    _view: History[Pair]
    _perceived_hist: History[Pair]
    _progress: History[float]
    _rng: Callable[[], np.random.Generator]  # the step stream's maker (user_draws)
    _want: Callable[[float], Pair] | None
    _low: Pair
    _high: Pair
    _span: Pair
    _hands_free: bool
    _compensating: CompensatingIntent | None
    _lapse_chance: float
    _lookback: float
    _done_below: float
    _still: float


class StepUser(ResetUser, Protocol):
    """What :meth:`StepState.act` reads and sets of a simulated user each step."""

    _eye: Eye
    _extra: list[float]
    _asked_t: float
    _asked_progress: float
    _asked: Pair
    _last_out: Pair | None
    last_effort: float
    last_moving: bool
    last_correction: bool
    last_corruption: str
    moving_steps: int
    corrections: int
    effort: float
    steps: int

    def _acted_physical(self, t: float) -> Pair: ...
    def _within(self, w0: float, w1: float) -> Pair: ...


class StepState:
    """The arrays :func:`.user_kernels.step` reads and updates, for one episode."""

    def __init__(self, user: ResetUser, x_horizon: float, start: float) -> None:
        """The arrays for ``user`` (a joystick's or the sliders') after its
        :meth:`~SimulatedUser.reset` made its plain-Python state (``x_horizon``: the hand's
        history's horizon; ``start``: where the hand is)."""
        from acord_bench.scenarios import user_kernels as k

        assert k.DRAW_SIZE == PER_STEP  # the rows StepDraws fills are the ones step reads
        self.flat = np.zeros(k.D_DRAWS + BLOCK * PER_STEP)
        # views: the constants, the state, and what readout reads
        self.constants = self.flat[: k.N_CONSTANTS]
        self.state = s = self.flat[k.N_CONSTANTS : k.D_DRAWS]
        self._readout = s[k.S_PERCEIVED : k.S_REQUEST + 2]
        self._extra = s[k.S_EXTRA : k.S_EXTRA + 2]
        self.hist = np.zeros((k.N_HISTORIES, START_CAPACITY, 3))  # time, two values a sample
        self.counts = np.zeros(k.N_HISTORIES, dtype=np.int64)
        self.args: tuple[np.ndarray, np.ndarray, np.ndarray] = (self.flat, self.hist, self.counts)
        self.step = k.step
        # the steps' draws, a block at a time, into the flat array's rows
        self.draws = StepDraws(
            user._rng, self.flat[k.D_DRAWS :].reshape(BLOCK, PER_STEP), k.fill_draws
        )
        self._set_up(user, x_horizon, start)

    @classmethod
    def anew(
        cls, kept: StepState | None, user: ResetUser, x_horizon: float, start: float
    ) -> StepState:
        """``kept`` refilled for ``user`` (:meth:`restart`), or where there is none a new
        state (the arguments as :meth:`__init__`'s)."""
        if kept is None:
            return cls(user, x_horizon, start)
        kept.restart(user, x_horizon, start)
        return kept

    def restart(self, user: ResetUser, x_horizon: float, start: float) -> None:
        """The state :class:`StepState` makes for ``user`` after its reset, in place (the
        arrays refilled, none made): for the user's next episode."""
        self.hist.fill(0.0)  # (a grown one kept: a history's room changes none of its values)
        self.counts.fill(0)
        self.draws.restart(user._rng)
        self._set_up(user, x_horizon, start)

    def _set_up(self, user: ResetUser, x_horizon: float, start: float) -> None:
        """Fill the constants and the state for ``user`` (:meth:`__init__`'s arguments), each
        slot written (the draws' rows are drawn before they are read)."""
        from acord_bench.scenarios import user_kernels as k

        p, dt, learner, doubt = user.persona, user.control_dt, user._learner, user._doubt
        kind = {InputKind.JOYSTICK: k.K_JOYSTICK, InputKind.SLIDERS: k.K_SLIDERS}.get(
            user.input_kind, k.K_NONE
        )
        c = [0.0] * k.N_CONSTANTS  # the slots as floats, then written in one go
        c[k.C_DT] = dt
        c[k.C_PERCEPTION_DELAY] = p.perception_delay
        c[k.C_PERCEPTION_NOISE] = p.perception_noise
        c[k.C_LAPSE_CHANCE] = user._lapse_chance
        c[k.C_LAPSE_DURATION] = p.lapse_duration
        c[k.C_EFFECTIVE_DELAY] = p.effective_delay
        c[k.C_LOOKBACK] = user._lookback
        c[k.C_REFRACTORY] = p.refractory
        c[k.C_THRESHOLD] = p.error_threshold
        c[k.C_GAIN] = p.correction_gain
        c[k.C_MOTOR] = p.motor_noise
        c[k.C_CROSSOVER] = p.crossover
        c[k.C_DEAD_ZONE] = p.dead_zone
        c[k.C_SLIDER_SPEED] = p.slider_speed
        c[k.C_DONE_BELOW] = user._done_below
        c[k.C_STILL] = user._still
        c[k.C_KIND] = kind
        c[k.C_LAG] = learner.lag
        c[k.C_WINDOW] = learner.window
        c[k.C_FORGET] = math.exp(-dt / learner.memory)  # as SlopeLearner.update makes it
        c[k.C_FLOOR] = learner.prior_weight * 1e-3
        c[k.C_MIN_SLOPE] = learner.min_slope
        c[k.C_SIGNED] = 1.0 if learner.signed else 0.0
        c[k.C_PRIOR] = learner.prior_weight
        c[k.C_BLEND] = doubt.blend
        c[k.C_TOLERANCE] = doubt.tolerance
        c[k.C_NEAR_END] = doubt.near_end
        c[k.C_PATIENCE] = SliderDoubt.PATIENCE
        c[k.C_P_REPEAT] = p.p_repeat
        c[k.C_P_NOISE] = p.p_noise
        c[k.C_HORIZON : k.C_HORIZON + k.N_HISTORIES] = (
            user._view.horizon,
            user._perceived_hist.horizon,
            x_horizon,
            user._progress.horizon,  # the wants', as the progress's
        )
        c[k.C_REACTION] = p.reaction_time
        c[k.C_LOW : k.C_LOW + 2] = user._low
        c[k.C_HIGH : k.C_HIGH + 2] = user._high
        c[k.C_SPAN : k.C_SPAN + 2] = user._span
        want = user._want  # a path intent's: the step keeps the wants (else they come made)
        if want is not None:
            c[k.C_WANTS] = 1.0
            c[k.C_WANT_START : k.C_WANT_START + 2] = want(0.0)  # before reaction_time is up
        s = [0.0] * k.N_STATE
        s[k.S_X : k.S_X + 2] = start, start
        s[k.S_LAST_EVENT] = s[k.S_LAPSE_UNTIL] = -math.inf
        s[k.S_SXX : k.S_SXX + 2] = learner.sxx
        s[k.S_SXY : k.S_SXY + 2] = learner.sxy
        s[k.S_PINNED : k.S_PINNED + 2] = math.nan, math.nan
        s[k.S_PERCEIVED : k.S_PERCEIVED + 2] = math.nan, math.nan
        s[k.S_SLOPE : k.S_SLOPE + 2] = learner.slope()
        s[k.S_REQUEST : k.S_REQUEST + 2] = math.nan, math.nan
        self.constants[:] = c
        self.state[:] = s
        # A hand-free user who does not compensate: nothing of their step shows until their
        # percepts are read (the input is none, the request unchanged by what they see), so
        # the steps wait, kept as they came, and run in order when they are
        # (:meth:`catch_up`; a sweep's scored episodes never read them)
        self.lazy = user._hands_free and user._compensating is None
        self.waiting: list[
            tuple[float, int, Pair | None, tuple[float, float] | None, float, Seen | None]
        ] = []
        # nothing will read the percepts (SimulatedUser.forgo_percepts): no step is kept, nor
        # a look's view (the env would cut its window, about 20 us a glance, for no reader)
        self.forgone = self.lazy and getattr(user, "_percepts_forgone", False)
        self.dropped = 0  # the steps not kept
        self._next_glance = -math.inf  # when a waiting step's look glances (Eye.next_glance)
        # A steps intent's want is one of its pairs (the same tuple while it holds): the
        # request's array is made once a pair (read-only: the steps that want it share it)
        self._stable_wants = type(user.intent) is StepsIntent
        self._wanted: Pair | None = None
        self._wanted_array = _NO_WANT

    def act(self, user: StepUser, seen: Seen, t: float) -> np.ndarray | None:
        """:meth:`SimulatedUser.act` at ``t``: the step's draws (a row of this state's), the
        look, then the step compiled (:func:`.user_kernels.step`, the same bits), which keeps
        a path intent's wants. A hand-free user's step waits (:attr:`lazy`)."""
        progress, asked = seen.progress, None  # the want intended() was just asked, if this step's
        if t == user._asked_t and progress == user._asked_progress and user._want is not None:
            asked = user._asked
        if self.lazy:
            self._wait(user, t, asked, seen.tip_xy, progress, seen, None)
            return None
        return self._step(user, t, self._row(), asked, seen.tip_xy, progress, seen)

    def see_and_act(
        self, user: StepUser, t: float, info: Mapping[str, Any]
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """``user.intended(t, progress)`` then ``user.act(Seen.from_info(t, info))`` for a
        path intent's user, in one call and the same bits: the want asked once, and the view
        made only where the eye glances (:meth:`SimulatedUser.see_and_act`). The step is
        :meth:`_step`'s, inline (its row of draws, the look, the compiled step)."""
        t, progress = float(t), float(info["progress"])
        want = user._want
        assert want is not None  # SimulatedUser binds this for a path intent's user only
        w0, w1 = asked = want(progress)
        if user._compensating is not None:  # with the extra, within the axes (_within)
            intended = np.array(user._within(w0, w1))
        elif asked is self._wanted:  # a steps intent's pair again: its array, read-only
            intended = self._wanted_array
        else:
            intended = np.array(asked)
            if self._stable_wants:
                intended.setflags(write=False)
                self._wanted, self._wanted_array = asked, intended
        tip = tip_of(info)  # as Seen.from_info takes it
        if self.lazy:
            self._wait(user, t, asked, tip, progress, None, info)
            return intended, None
        draws = self.draws  # the row of this step's draws (StepDraws.take)
        row = draws.next
        if row == BLOCK:
            draws.fill()
            row = 0
        draws.next = row + 1
        eye = user._eye  # Eye.look, its glance when one is due
        if tip is not None:
            eye.trail.append(tip)
        if t < eye.next_glance - 1e-9:
            s0, s1 = eye.seen_style
        else:
            # the glance at the view Seen.from_info(t, info) would make (none made)
            pitch, lift = float(info["pitch"]), float(info["lift"])
            s0, s1 = eye.glance_at(t, pitch, lift, info.get("view"), 0.0)
            if user._compensating is not None:
                self._extra[:] = user._extra  # this look's extra, for the request acted on
        flat, hist, counts = self.args
        out0, out1, effort, flags = self.step(flat, hist, counts, row, t, s0, s1, w0, w1)
        if flags & 8:  # user_kernels.F_FULL: a history has room for one sample only
            self.grow()
        return intended, self._counted(user, out0, out1, effort, flags)

    def _row(self) -> int:
        """The row of this step's draws (StepDraws.take, inline)."""
        draws = self.draws
        row = draws.next
        if row == BLOCK:
            draws.fill()
            row = 0
        draws.next = row + 1
        return row

    def _wait(
        self,
        user: StepUser,
        t: float,
        asked: Pair | None,
        tip: tuple[float, float] | None,
        progress: float,
        seen: Seen | None,
        info: Mapping[str, Any] | None,
    ) -> None:
        """Keep a hand-free user's step as it came (:attr:`lazy`): its draws' row, the want,
        where the brush is, the progress and, where its look glances, its view (``seen``, or
        the view of ``info``) with copies of the window's rasters."""
        row = self._row()
        user.last_effort, user._last_out, user.last_moving = 0.0, None, False
        user.last_correction = False
        if self.forgone:  # its draws taken all the same: the stream as a kept step's
            self.dropped += 1
            return
        if not self.waiting:  # where the eye is (perceive() may have looked since)
            self._next_glance = user._eye.next_glance
        look = None
        if t >= self._next_glance - 1e-9:  # this step's look glances: its view, kept
            self._next_glance = t + user.persona.glance_interval
            if seen is None:
                assert info is not None  # see_and_act's step: its view made here, once
                seen = Seen.from_info(t, info)
            look = kept(seen)
        self.waiting.append((t, row, asked, tip, progress, look))

    def catch_up(self, user: StepUser) -> None:
        """Run the steps a hand-free user has waiting, in order (before anything reads their
        percepts: :meth:`SimulatedUser.diagnostics`, ``slopes``, ``last_measure``)."""
        if self.dropped:
            from acord_bench.errors import AcordBenchError

            raise AcordBenchError(
                f"this simulated user's percepts were forgone for the episode "
                f"(forgo_percepts(): {self.dropped} steps not kept), so none can be read; "
                "call it only where nothing reads them (a scored trace's episode)"
            )
        waiting = self.waiting
        if waiting:
            for t, row, asked, tip, progress, look in waiting:
                self._step(user, t, row, asked, tip, progress, look)
            waiting.clear()

    def _step(
        self,
        user: StepUser,
        t: float,
        row: int,
        asked: Pair | None,
        tip: tuple[float, float] | None,
        progress: float,
        seen: Seen | None,
        info: Mapping[str, Any] | None = None,
    ) -> np.ndarray | None:
        """The step at ``t`` after its draws (row ``row``): the look (``tip``, and ``seen``,
        or the view of ``info``, when a glance is due), the want (``asked``: a path intent's
        want at ``progress``, if known), the compiled step and the counts."""
        eye = user._eye  # Eye.look, its glance when one is due
        if tip is not None:
            eye.trail.append(tip)
        if t < eye.next_glance - 1e-9:
            s0, s1 = eye.seen_style
        else:
            if seen is None:
                assert info is not None  # a waiting step's look is kept where it glances
                seen = Seen.from_info(t, info)
            s0, s1 = eye.glance(seen, t)
            if user._compensating is not None:
                self._extra[:] = user._extra  # this look's extra, for the request acted on
        if asked is not None:
            w0, w1 = asked
        elif user._want is not None:
            w0, w1 = user._want(float(progress))
        else:  # the request itself, made here
            user._progress.add(t, float(progress))
            w0, w1 = user._acted_physical(t)
        flat, hist, counts = self.args
        out0, out1, effort, flags = self.step(flat, hist, counts, row, t, s0, s1, w0, w1)
        if flags & 8:  # user_kernels.F_FULL: a history has room for one sample only
            self.grow()
        return self._counted(user, out0, out1, effort, flags)

    @staticmethod
    def _counted(
        user: StepUser, out0: float, out1: float, effort: float, flags: int
    ) -> np.ndarray | None:
        """The user's counts after a compiled step (its input, effort and flags), and its
        input (None for a hand-free user)."""
        if user._hands_free:
            user.last_effort, user._last_out, user.last_moving = 0.0, None, False
            user.last_correction = False
            return None
        user.last_moving = moving = (flags & 1) != 0  # F_MOVING
        user.last_correction = correction = (flags & 2) != 0  # F_CORRECTION
        user.last_corruption = CORRUPTIONS[(flags >> 4) & 3]
        user.last_effort = effort
        if moving:
            user.moving_steps += 1
        if correction:
            user.corrections += 1
        user.effort += effort
        user._last_out = (out0, out1)
        user.steps += 1
        return np.array((out0, out1))

    def grow(self) -> None:
        """Double the histories' room (a step left one with room for one sample only)."""
        hist = np.zeros((self.hist.shape[0], 2 * self.hist.shape[1], 3))
        hist[:, : self.hist.shape[1]] = self.hist
        self.hist = hist
        self.args = (self.flat, self.hist, self.counts)

    def readout(self) -> list[float]:
        """The perceived style (normalised), the learnt slopes and the request acted on
        (normalised) after the last step, six floats (``S_PERCEIVED`` to ``S_REQUEST``)."""
        return self._readout.tolist()


__all__ = ["CORRUPTIONS", "START_CAPACITY", "ResetUser", "StepState", "StepUser", "compiled_step"]
