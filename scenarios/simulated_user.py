"""The simulated user: a persona (how a person perceives, reacts and moves) with an intent (the
style they want along the path), expressed through whichever input a controller asks for.

Styles are (press, pitch): press depth into the paper in metres (negative: the brush is lifted
above it) and pitch in radians, as in :mod:`acord_bench.scenarios.styles`. The user thinks in
*normalised* style units (each axis's range from ``styles.toml`` mapped onto 0..1), so that a
millimetre of press and a few degrees of pitch weigh alike; every persona noise is in those
units unless it says otherwise.

**What the user sees** (:class:`~acord_bench.scenarios.perception.Seen`, nothing else comes
in): the painted canvas near the brush, the red line on it, where the brush is, its visible
tilt, and the gap under a lifted brush, read every ``glance_interval`` seconds through JNDs
by the user's eye (:class:`~acord_bench.scenarios.user_eye.Eye`, the values and sources in
:mod:`acord_bench.scenarios.perception`). The user acts on that view ``perception_delay``
seconds late, plus Gaussian noise (std ``perception_noise``).

**What the user wants**: the request of the intent at the user's place on the path
(:meth:`SimulatedUser.intended`). A ``compensating`` intent
(:class:`~acord_bench.scenarios.intents.CompensatingIntent`) adds what the user allows
themselves on top of its base style to keep the red line covered: at each glance that shows
more than ``uncovered_share`` of the red line beside the stroke just behind the brush bare,
they press harder and tilt more (a tilted brush lays its belly down, a broader mark; less
tilt when the bare line lies on the handle's side), within the intent's limits and the style
axes; a glance that shows it covered lets the extra decay with the time constant
``return_s``. They act on the request ``reaction_time`` seconds late: on the request
at the progress the brush had ``reaction_time`` ago (a short history of progress is kept).

**How the hand moves: McRuer's crossover model, made intermittent.** McRuer & Jex (1967) found
that a human operator adapts so that operator x controlled element ~ omega_c e^(-tau_e s)/s
near the crossover frequency omega_c, with an effective delay tau_e of 0.2-0.4 s. For a
rate-controlled element (the joystick sets the style's rate: Y_c = K/s) the operator acts as a
gain, u = (omega_c / K) e; for a position-controlled one (the sliders set the style through a
lagging map: Y_c ~ K) as an integrator, dk/dt = (omega_c / K) e. The operator does not know K;
it is learnt online from what they see
(:class:`~acord_bench.scenarios.user_learning.SlopeLearner`): K-hat, style units per unit of
``x``, where ``x`` is the slider position, or for the joystick the deflection integrated over
time.

The control is intermittent (Craik 1947; Navas & Stark 1968; Gawthrop, Loram, Lakie & Gollee
2011). Each step the user predicts the style now from what they see (the brush as it was
``tau_e`` ago) plus the effect of what their hand did since then and has not shown yet,

    s_pred = s_seen(t - tau_e) + K-hat * (x(t) - x(t - tau_e - response_guess)),
    e_pred = request - s_pred.

A **submovement** starts when ``max |e_pred| > error_threshold`` and at least ``refractory``
seconds have passed since the last one began. It plans to move the style by
``D = correction_gain * e_pred * (1 + motor_noise * n)`` (``correction_gain`` slightly above 1:
corrections overshoot a little; n standard normal: signal-dependent noise, Harris & Wolpert
1998) and then runs open loop, the crossover law on the remaining planned displacement:

    dx/dt = (omega_c / K-hat) * D_rem,     D_rem -= K-hat * dx   (per step),

i.e. a joystick deflection (clipped to [-1, 1]) or a slider velocity (at most
``slider_speed``) that decays as the plan completes. An axis ends when its remaining plan is
below a quarter of the threshold, or (joystick) when its deflection falls inside the dead
zone, and the hand lets go: the joystick springs back to zero, a slider stays. Between
submovements the hand is still: the input moves in bursts with pauses (move and wait). A new
submovement may start before the last one ends; it replaces the rest of the old plan.

Sliders: the user does not know what the sliders do and learns each one's direction and
sensitivity online; the joystick's direction is known and only its rate is learnt
(:mod:`acord_bench.scenarios.user_learning`).

Persona effects besides, in the order they apply each step:

1. Attention lapses start as a Poisson process (``lapse_rate`` per second) and last
   ``lapse_duration`` seconds: the hand lets go (joystick back to zero, sliders stay), the plan
   is dropped, and the user neither acts nor learns.
2. Corruption after the simulated pilots of Reddy et al. (2018): with ``p_repeat`` the laggy
   user repeats the previous step's action exactly; otherwise, with ``p_noise``, the noisy user
   replaces it with a uniformly random one (joystick: uniform on [-1, 1]^2; sliders: a slider
   move uniform within one step's full slider speed).

**Effort.** ``effort`` is the raw device measure: joystick ``sum (|u_0| + |u_1|) dt``
(deflection held over time), sliders ``sum |dk_0| + |dk_1|`` (distance travelled), 0 for a menu.
Two measures comparable across devices: ``moving_steps``, the steps during which the hand moved
an input (the joystick deflected beyond its dead zone, or a slider moved), and
``corrections``, the number of distinct input movements (movement onsets and submovements
begun while moving; a menu pick counts as one). :meth:`SimulatedUser.diagnostics` gives them
per step (``user_moving``, ``user_correction``).

All randomness comes from generators seeded in :meth:`SimulatedUser.reset`, and every step
draws the same numbers whatever happens, so the same seed gives the same input sequence.

Personas are in :mod:`acord_bench.scenarios.personas` (values and sources in
``data/personas.toml``), intents in :mod:`acord_bench.scenarios.intents`, and the user files
that pair them in :mod:`acord_bench.scenarios.users`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np

from acord_bench.errors import UnknownNameError
from acord_bench.scenarios.inputs import InputKind
from acord_bench.scenarios.intents import PATH, CompensatingIntent, Intent
from acord_bench.scenarios.perception import Seen, StrokeMeasure
from acord_bench.scenarios.personas import Persona
from acord_bench.scenarios.styles import Style, StyleSpace
from acord_bench.scenarios.user_draws import StepDraws, act_generator
from acord_bench.scenarios.user_eye import Eye
from acord_bench.scenarios.user_learning import (
    SLIDER_START,
    SLOPE_GUESS,
    History,
    Pair,
    SliderDoubt,
    SlopeLearner,
    corrupt,
)
from acord_bench.scenarios.user_state import StepState, compiled_step
from acord_bench.scenarios.width_belief import example_widths

#: The version of the simulated user's behaviour: results stored under another were made by
#: another model and are not reused (the sweep's user digest includes it). 2: the stroke is
#: measured on the canvas and read through a learnt width belief, with JNDs; compensating.
#: 3: a glance that finds the stroke in fewer than MIN_READ_SECTIONS sections reads no width
#: while one is held (e6f8c8a, b7e7165 changed what users do without saying so here: a store
#: of version 2's sweeps resumed after them mixed the two models).
USER_MODEL_VERSION = "3"
# The per-step work runs on plain Python floats, a pair per 2-vector (a call into numpy costs
# more than the arithmetic on two numbers), and what follows the look compiled where numba is
# (user_kernels, the same operations). Each line does the IEEE operations the numpy code
# before it did, in its order, so an episode's every number is the same to the bit
# (tests/benchmark/test_episode_equivalence.py). Python's min(max(x, lo), hi) is np.clip.


class SimulatedUser:
    """A persona pursuing an intent through the input a controller asks for.

    Call :meth:`reset` before each episode; then :meth:`choose` once for a ``MENU`` controller,
    and :meth:`intended` and :meth:`act` every control step, or :attr:`see_and_act`.
    """

    #: ``see_and_act(t, info)``: ``(intended(t, info["progress"]), act(Seen.from_info(t,
    #: info)))`` in one call, the same bits (the painting env's ``info``; set at each reset).
    see_and_act: Callable[[float, Mapping[str, Any]], tuple[np.ndarray, np.ndarray | None]]

    #: What the user assumes the brush takes to respond to their input, on top of their own
    #: delay (s): a guess a person makes, not the plant's true lag.
    RESPONSE_GUESS = {InputKind.SLIDERS: 0.3, InputKind.JOYSTICK: 0.05}
    #: How long (s) a user holds a slider against its end before doubting its direction.
    PATIENCE = SliderDoubt.PATIENCE
    #: A submovement's axis ends when its remaining plan is below this share of the threshold.
    DONE_SHARE = 0.25
    #: A compensating user tilts less (not more) when the bare red line lies at least this
    #: much (the cosine of its direction from the paint) towards the handle, -x.
    TILT_SIDE = Eye.TILT_SIDE

    def __init__(
        self, persona: Persona, intent: Intent, styles: StyleSpace, name: str = ""
    ) -> None:
        self.persona, self.intent, self.styles = persona, intent, styles
        self.name = name or f"{persona.name}/{intent.name}"
        self.belief = example_widths(styles)  # what the presets' example strokes taught
        self.reset(0, InputKind.NONE, 0.05)

    # ---- episode life cycle -----------------------------------------------------------------

    def forgo_percepts(self) -> None:
        """Nothing reads this user's percepts from now on (a sweep's scored episodes): a
        hand-free user keeps no step to catch up on (the same episode); a read is an error."""
        self._percepts_forgone = True

    def reset(self, seed: int, input_kind: InputKind | str, control_dt: float) -> None:
        """Start an episode: seed the randomness, set the input kind and the control period."""
        try:
            kind = InputKind(input_kind)
        except ValueError:
            known = [k.value for k in InputKind]
            raise UnknownNameError("input kind", str(input_kind), known) from None
        if not (control_dt > 0 and math.isfinite(control_dt)):
            raise ValueError(f"control_dt must be a positive number of seconds, got {control_dt}")
        self.input_kind, self.control_dt, self.seed = kind, float(control_dt), int(seed)
        # separate streams: whether or not a menu was shown must not shift the step noise
        # (SeedSequence(seed).spawn(2)'s children, the menu's made when a menu is shown)
        self._menu_rng: np.random.Generator | None = None
        self._rng = partial(act_generator, self.seed)  # made on the first step's draws
        p, dt = self.persona, self.control_dt
        styles = self.styles
        intent = self.intent
        self._compensating = intent if isinstance(intent, CompensatingIntent) else None
        path_pair = type(intent).pair_at is Intent.pair_at and intent.basis == PATH
        self._want = intent.pair if path_pair else None
        # the last intended(t, progress) a path intent was asked (act takes its want again)
        self._asked_t = self._asked_progress = math.nan
        self._asked: Pair = (math.nan, math.nan)
        # the style axes, for normalising (as StyleSpace.normalise does) and clipping
        self._low = (float(styles.press_range[0]), float(styles.pitch_range[0]))
        self._high = (float(styles.press_range[1]), float(styles.pitch_range[1]))
        self._span = (self._high[0] - self._low[0], self._high[1] - self._low[1])
        guess = self.RESPONSE_GUESS.get(kind, 0.05)
        self._learner = SlopeLearner(p.perception_delay + guess, signed=kind is InputKind.SLIDERS)
        self._lookback = p.effective_delay + guess  # the hand's movement not yet seen
        horizon = max(self._lookback, self._learner.lag + self._learner.window) + 2 * dt
        self._view: History[Pair] = History(p.perception_delay + 2 * dt)  # on view (true)
        self._perceived_hist: History[Pair] = History(
            max(p.effective_delay, self._learner.window) + 2 * dt
        )
        self._progress: History[float] = History(p.reaction_time + 2 * dt)
        self._x_hist: History[Pair] = History(horizon)
        # per-step constants: a lapse's chance a step, where a submovement's axis ends, a
        # still joystick
        self._lapse_chance = -math.expm1(-p.lapse_rate * dt)
        self._done_below = self.DONE_SHARE * p.error_threshold
        self._still = max(p.dead_zone, 1e-12)
        start = SLIDER_START if kind is InputKind.SLIDERS else 0.0
        self._x = [start, start]
        self._plan = [0.0, 0.0]  # remaining planned style displacement, per axis
        self._last_event = -math.inf
        self._doubt = SliderDoubt(p, self.control_dt, self._learner)
        self._last_action: Pair | None = None
        self._lapse_until = -math.inf
        self._perceived: Pair = (math.nan, math.nan)
        self._request: Pair = (math.nan, math.nan)
        self._moving = False
        # what the eye holds between glances (percepts move only by more than a JND), and a
        # compensating user's extra (press m, pitch rad)
        last = getattr(self, "_eye", None)  # the last episode's, made new in place
        self._eye = Eye.anew(last, p, self.belief, self._compensating, self._low, self._high)
        self._extra = self._eye.extra
        self.choice: int | None = None
        self.effort = 0.0
        self.last_effort = 0.0
        self.moving_steps = 0
        self.corrections = 0
        self.last_moving = False
        self.last_correction = False
        self._last_out: Pair | None = None  # this step's input (last_input)
        self._hands_free = kind in (InputKind.NONE, InputKind.MENU)
        self.last_corruption = ""  # "", "lapse", "repeat" or "noise"
        self.steps = 0
        # the step after the look compiled (user_kernels, the same bits)
        self._step = compiled_step()
        self._state: StepState | None = None
        if self._step is not None:  # the draws land in the compiled step's own array
            kept = getattr(self, "_kept_state", None)  # the arrays made once, refilled
            self._state = self._kept_state = StepState.anew(kept, self, horizon, start)
        # each step's draws, a block of steps ahead (the numbers of drawing them a step each)
        self._draws = StepDraws(self._rng) if self._state is None else self._state.draws
        self.see_and_act = self._see_and_act  # in one call where the step is compiled
        if self._state is not None and self._want is not None:
            self.see_and_act = partial(self._state.see_and_act, self)

    # ---- what the user wants ----------------------------------------------------------------

    def intended(self, t: float, progress: float = 0.0) -> np.ndarray:
        """The request at ``t``, ``progress`` of the path painted: physical (press m, pitch rad);
        a compensating user's includes the extra they allow themselves now, within the axes."""
        if self._want is None:
            return np.array(self._intended(t, progress))
        self._asked_t, self._asked_progress = t, progress
        self._asked = want = self._want(progress)  # act's, when it comes at t and progress
        return np.array(want if self._compensating is None else self._within(*want))

    def _see_and_act(
        self, t: float, info: Mapping[str, Any]
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """:attr:`see_and_act` step by step."""
        return self.intended(t, float(info["progress"])), self.act(Seen.from_info(t, info))

    def intended_normalised(self, t: float, progress: float = 0.0) -> np.ndarray:
        return np.array(self._normalised(self._intended(t, progress)))

    def _intended(self, t: float, progress: float) -> Pair:
        want = self._want  # a built-in path intent's pair, bound once an episode
        return self._within(*(self.intent.pair_at(t, progress) if want is None else want(progress)))

    def _within(self, w0: float, w1: float) -> Pair:
        """A request with the extra a compensating user allows themselves, within the axes."""
        e0, e1 = self._extra
        if not (e0 or e1):
            return w0, w1
        lo, hi = self._low, self._high
        return min(max(w0 + e0, lo[0]), hi[0]), min(max(w1 + e1, lo[1]), hi[1])

    def _normalised(self, style: Pair) -> Pair:
        """``style`` (physical) in normalised units, as :meth:`StyleSpace.normalise`."""
        lo, span = self._low, self._span
        return (style[0] - lo[0]) / span[0], (style[1] - lo[1]) / span[1]

    def _acted_request(self, t: float) -> Pair:
        """The request as it was ``reaction_time`` ago (at the progress of that moment)."""
        w0, w1 = self._acted_physical(t)
        lo, span = self._low, self._span  # normalised, as _normalised does
        return (w0 - lo[0]) / span[0], (w1 - lo[1]) / span[1]

    def _acted_physical(self, t: float) -> Pair:
        """:meth:`_acted_request` before normalising (physical)."""
        then = t - self.persona.reaction_time
        return self._intended(*((0.0, 0.0) if then < 0.0 else (then, self._progress.at(then))))

    # ---- menu -------------------------------------------------------------------------------

    def choose(self, options: Sequence[Style]) -> int:
        """The index of the option closest to the request at the start, as this user sees them."""
        if not options:
            raise ValueError("choose() needs at least one option")
        want = self.intended_normalised(0.0, 0.0)
        seen = np.array([self.styles.normalise(s.as_array()) for s in options])
        if self._menu_rng is None:  # the menu's stream (SeedSequence(seed).spawn(2)[0])
            seq = np.random.SeedSequence(self.seed, spawn_key=(0,))
            self._menu_rng = np.random.default_rng(seq)
        seen = seen + self.persona.perception_noise * self._menu_rng.standard_normal(seen.shape)
        self.choice = int(np.argmin(np.linalg.norm(seen - want, axis=1)))
        self.corrections += 1
        return self.choice

    # ---- perception -------------------------------------------------------------------------

    def perceive(self, seen: Seen) -> np.ndarray:
        """The (press, pitch) the user reads off the view (physical units; press nan while
        nothing is painted yet): :meth:`.Eye.look`, once a step (a new look every
        ``glance_interval`` seconds, the last percept between looks)."""
        if self._state is not None:
            self._state.catch_up(self)
        return np.array(self._eye.look(seen))

    @property
    def last_input(self) -> np.ndarray | None:
        """This step's input, as :meth:`act` returned it (None for no input or a menu)."""
        return None if self._last_out is None else np.array(self._last_out)

    @property
    def last_measure(self) -> StrokeMeasure:
        """What the last look measured (nothing, between looks, the look before)."""
        if self._state is not None:
            self._state.catch_up(self)
        return self._eye.last_measure

    # ---- closed-loop input ------------------------------------------------------------------

    def act(self, seen: Seen) -> np.ndarray | None:
        """This step's input, given only what the user sees (:class:`Seen`).

        ``None`` for ``NONE`` and ``MENU``; a joystick deflection in [-1, 1]^2 (axis 0: press
        in, axis 1: tilt more) for ``JOYSTICK``; slider positions in [0, 1]^2 for ``SLIDERS``.
        """
        # the same draws every step, whatever they are used for, so sequences stay aligned
        # (the perception and motor noise, then the lapse, repeat and noise draws and the
        # random action: user_draws.StepDraws, a block of steps ahead)
        if self._state is not None:
            return self._state.act(self, seen, float(seen.t))
        p, dt, t = self.persona, self.control_dt, float(seen.t)
        draws = self._draws.rows[self._draws.take()].tolist()
        see0, see1, size0, size1, u_lapse, u_repeat, u_noise, rand0, rand1 = draws
        view, request = self._look(seen, t)
        if math.isfinite(view[0]) and math.isfinite(view[1]):
            self._view.add(t, view)
        elif not self._view:
            self._view.add(t, request)
        shown = self._view.at(t - p.perception_delay)
        noise = p.perception_noise
        perceived = (shown[0] + noise * see0, shown[1] + noise * see1)
        self._perceived = perceived
        self._perceived_hist.add(t, perceived)

        if self._hands_free:
            self.last_effort, self._last_out, self.last_moving = 0.0, None, False
            return None

        if t >= self._lapse_until and u_lapse < self._lapse_chance:
            self._lapse_until = t + p.lapse_duration
        lapsed = t < self._lapse_until
        x = self._x
        if not self._x_hist:
            self._x_hist.add(t - dt, (x[0], x[1]))
        learner = self._learner
        if not lapsed:
            learner.update(t, dt, self._x_hist, self._perceived_hist)
        slope = learner.slope()

        # what the user believes the style is now, and the error they would correct
        seen_then = self._perceived_hist.at(t - (p.effective_delay - p.perception_delay))
        x_then = self._x_hist.at(t - self._lookback)
        error = (
            request[0] - (seen_then[0] + slope[0] * (x[0] - x_then[0])),
            request[1] - (seen_then[1] + slope[1] * (x[1] - x_then[1])),
        )
        if self.input_kind is InputKind.SLIDERS and not lapsed:
            self._doubt.judge(t, error, (x[0] + error[0] / slope[0], x[1] + error[1] / slope[1]), x)
            slope = learner.slope()

        started = False
        plan = self._plan
        if lapsed:
            plan[0] = plan[1] = 0.0
        elif (
            t - self._last_event >= p.refractory - 1e-9
            and max(abs(error[0]), abs(error[1])) > p.error_threshold
        ):
            gain, motor = p.correction_gain, p.motor_noise
            plan[0] = gain * error[0] * (1.0 + motor * size0)
            plan[1] = gain * error[1] * (1.0 + motor * size1)
            self._last_event, started = t, True

        joystick = self.input_kind is InputKind.JOYSTICK
        done_below = self._done_below
        fresh = [0.0, 0.0]
        for i in (0, 1):
            rate = p.crossover * plan[i] / slope[i]  # dx/dt, the crossover law on the plan
            if joystick:
                f = min(max(rate, -1.0), 1.0)
                if abs(f) < p.dead_zone:
                    f = 0.0
                moved_x = f * dt
            else:
                f = min(max(rate, -p.slider_speed), p.slider_speed) * dt
                moved_x = f
            left = plan[i] - slope[i] * moved_x
            fresh[i] = f
            plan[i] = 0.0 if abs(left) < done_below or (joystick and f == 0.0) else left

        if joystick:
            random_action = [2.0 * rand0 - 1.0, 2.0 * rand1 - 1.0]
            out, self.last_corruption = corrupt(
                p, self._last_action, fresh, random_action, lapsed, u_repeat, u_noise
            )
            self._last_action = (out[0], out[1])
            self._x = [x[0] + out[0] * dt, x[1] + out[1] * dt]
            still = self._still
            moving = abs(out[0]) >= still or abs(out[1]) >= still
            self.last_effort = (abs(out[0]) + abs(out[1])) * dt
        else:
            max_step = p.slider_speed * dt
            random_action = [max_step * (2.0 * rand0 - 1.0), max_step * (2.0 * rand1 - 1.0)]
            step, self.last_corruption = corrupt(
                p, self._last_action, fresh, random_action, lapsed, u_repeat, u_noise
            )
            out = [min(max(x[0] + step[0], 0.0), 1.0), min(max(x[1] + step[1], 0.0), 1.0)]
            moved = (out[0] - x[0], out[1] - x[1])
            self._last_action = moved
            self._x = list(out)
            moving = abs(moved[0]) > 1e-12 or abs(moved[1]) > 1e-12
            self.last_effort = abs(moved[0]) + abs(moved[1])
        self._x_hist.add(t, (self._x[0], self._x[1]))

        self.last_correction = moving and (not self._moving or started)
        self._moving = self.last_moving = moving
        self.moving_steps += int(moving)
        self.corrections += int(self.last_correction)
        self.effort += self.last_effort
        self._last_out = (out[0], out[1])
        self.steps += 1
        return np.array(out)

    def _look(self, seen: Seen, t: float) -> tuple[Pair, Pair]:
        """The step's look (normalised) and the request acted on, after the progress seen."""
        self._progress.add(t, float(seen.progress))
        view = self._normalised(self._eye.look(seen))
        self._request = request = self._acted_request(t)
        self.last_correction = False
        return view, request

    # ---- introspection ----------------------------------------------------------------------

    def slopes(self) -> np.ndarray:
        """The user's current belief of each input's slope (normalised style per unit of x)."""
        state = self._state
        if state is not None:
            state.catch_up(self)
        return np.array(self._learner.slope() if state is None else state.readout()[2:4])

    slider_slopes = slopes

    def diagnostics(self) -> dict[str, float | list[float]]:
        """Per-step internals worth a trace: what the user saw and acted on, whether the hand
        moved or began a correction, lapses, corruptions, effort, the learnt slopes (and a
        compensating user's extra press and pitch, ``user_extra``)."""
        corruption, state = self.last_corruption, self._state
        if state is None:
            perceived, slopes = list(self._perceived), list(self._learner.slope())
            request = list(self._request)
        else:
            state.catch_up(self)
            p0, p1, b0, b1, r0, r1 = state.readout()
            perceived, slopes, request = [p0, p1], [b0, b1], [r0, r1]
        out: dict[str, float | list[float]] = {
            "user_perceived": perceived,
            "user_request": request,
            "user_moving": float(self.last_moving),
            "user_correction": float(self.last_correction),
            "user_lapsed": float(corruption == "lapse"),
            "user_repeat": float(corruption == "repeat"),
            "user_noise": float(corruption == "noise"),
            "user_effort": self.last_effort,
            "user_slopes": slopes,
        }
        if self._compensating is not None:
            out["user_extra"] = list(self._extra)
        return out


__all__ = ["SLIDER_START", "SLOPE_GUESS", "USER_MODEL_VERSION", "SimulatedUser"]
