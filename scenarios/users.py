"""Simulated users: a persona (how a person perceives, reacts and moves) with an intent (the
style they want over time), expressed through whichever input a controller asks for.

Styles are (press, pitch): press depth into the paper in metres (negative: the brush is lifted
above it) and pitch in radians, as in :mod:`acord_bench.scenarios.styles`. The user thinks in
*normalised* style units (each axis's range from ``styles.toml`` mapped onto 0..1), so that a
millimetre of press and a few degrees of pitch weigh alike; every persona noise is in those
units unless it says otherwise.

How one intent is expressed per input kind (see :class:`SimulatedUser`):

- ``MENU``: :meth:`SimulatedUser.choose` picks the option closest to the intent at t = 0. A
  noisy eye perceives each option's example with perception noise, so it may pick a neighbour.
- ``JOYSTICK``: every step, deflection = ``gain`` x (target - perceived style), plus motor
  noise, clipped to [-1, 1]; deflections inside the stick's ``dead_zone`` read as zero.
- ``SLIDERS``: the user does not know what the sliders do. They assume slider 1 acts on press
  and slider 2 on pitch (the labels say so) but learn each slider's direction and sensitivity
  online, from their own moves and what they then see the brush do (see :class:`_SlopeLearner`),
  starting from sliders at 0.5 and the guess "up means more, full travel spans the axis". Each
  step they aim the slider at ``k_seen + error / slope``, where ``k_seen`` is the position whose
  effect they are seeing now (their perception delay plus a guessed 0.3 s for the brush to
  respond), and move toward the aim at ``gain`` x the remaining distance per second, at most
  ``slider_speed``; aiming from ``k_seen`` rather than the current position is what keeps a
  person from winding up while the brush catches up. An axis whose ``gain`` x error is within
  ``dead_zone`` is left alone. A user who holds a slider at its end, still wants more, and sees
  the style worse than it was at its best during that push, concludes the slider works the
  other way (a slider at its end teaches nothing, so learning alone could stay stuck there).
- ``NONE``: nothing.

Persona effects, in the order they apply each step:

1. Perception: the user sees the achieved style ``perception_delay`` seconds late, plus
   Gaussian perception noise (std ``perception_noise``).
2. Reaction: the user acts on the intent as it was ``reaction_time`` seconds ago, so a change of
   mind shows in the input only after that time (they know their first intent from the start).
3. Motor: the command gets Gaussian motor noise (std ``motor_noise``: joystick axis units; for
   sliders, a fraction of the full slider speed, and only while the hand moves a slider).
4. Attention lapses start as a Poisson process (``lapse_rate`` per second) and last
   ``lapse_duration`` seconds. During a lapse the joystick is *released* (it springs back to
   zero) and sliders *stay* where they are (they have no spring): in both cases the hand lets
   go, which is what each device then does. The user neither acts nor learns while lapsed.
5. Corruption after the simulated pilots of Reddy et al. (2018): with ``p_repeat`` the laggy
   user repeats the previous step's action exactly; otherwise, with ``p_noise``, the noisy user
   replaces it with a uniformly random one (joystick: uniform on [-1, 1]^2; sliders: a slider
   move uniform within one step's full slider speed). For sliders the action is the move, not
   the position, so a repeated action keeps the slider moving as it did.

Effort: joystick steps cost ``(|u_0| + |u_1|) * dt`` (deflection held over time); slider steps
cost ``|dk_0| + |dk_1|`` (distance the sliders actually travel); a menu choice costs nothing
during the run. :attr:`SimulatedUser.last_effort` is this step's, :attr:`SimulatedUser.effort`
the total since :meth:`SimulatedUser.reset`.

All randomness comes from generators seeded in :meth:`SimulatedUser.reset`, and every step
draws the same numbers whatever happens, so the same seed gives the same input sequence.

Data files (TOML), shipped in ``users/`` and ``intents/`` beside this module:

- ``users/<name>.toml``: ``[user]`` with ``name``, ``description``, ``persona`` (a name from
  ``users/personas.toml``) and ``intent`` (a name from ``intents/``, or a path to an intent
  file, relative to the user file). Instead of ``user.persona`` a ``[persona]`` table may give
  the fields inline (``base = "careful"`` to start from a named persona); instead of
  ``user.intent`` an ``[intent]`` table may give the intent inline.
- ``users/personas.toml``: one table per persona, fields as in :data:`PERSONA_FIELDS`.
- ``intents/<name>.toml``: an ``[intent]`` table with ``name``, ``description``, ``kind`` and the
  kind's fields (styles are preset names from ``styles.toml``; lengths in mm, angles in deg):

  - ``steady``: ``style``.
  - ``between``: ``height_mm``, ``pitch_deg`` (a style between the presets).
  - ``steps``: ``steps = [{ at_s = 0.0, style = "..." }, ...]``, the first at 0 s.
  - ``wide-narrow``: ``narrow``, ``wide`` (two presets of the same pitch), ``period_s``,
    ``waveform`` (``"sine"``, the default, or ``"square"``); starts narrow.
  - ``dots``: ``style``, ``period_s``, ``lift_fraction`` (share of each period lifted, default
    0.5), ``lift_mm`` (how far above the paper, default 3); each period starts pressed.
"""

from __future__ import annotations

import math
import sys
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from acord_bench.errors import ConfigFileError, UnknownNameError
from acord_bench.scenarios.styles import Style, StyleSpace, load_styles

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

if TYPE_CHECKING:
    # Only for hints: importing the controller interface at run time would pull in the env.
    from importlib.resources.abc import Traversable

    from acord_bench.scenarios.inputs import InputKind

_PACKAGE = "acord_bench.scenarios"
_PERSONA_FILE = "personas.toml"
_INPUT_KINDS = ("none", "menu", "joystick", "sliders")

#: Where sliders start, and the user's first guess of each slider's slope (normalised style per
#: slider unit): "up means more", spanning the axis over the slider's travel.
SLIDER_START = 0.5
SLOPE_GUESS = 1.0


# --------------------------------------------------------------------------------------------
# Persona


@dataclass(frozen=True)
class Persona:
    """How a simulated person perceives, reacts and moves (noises in normalised style units)."""

    name: str = "ideal"
    description: str = ""
    perception_noise: float = 0.0  # std of the perceived style, normalised units
    perception_delay: float = 0.15  # s between the brush doing something and the user seeing it
    reaction_time: float = 0.4  # s between a change of intent and the first response to it
    motor_noise: float = 0.0  # std: joystick axis units; sliders: fraction of slider_speed
    gain: float = 2.0  # joystick deflection per unit of error; sliders: 1/s toward the aim
    dead_zone: float = 0.05  # joystick deflections (sliders: gain x error) below this: zero
    lapse_rate: float = 0.0  # attention lapses started per second
    lapse_duration: float = 0.5  # s each lapse lasts
    p_repeat: float = 0.0  # laggy: repeats the previous action with this probability
    p_noise: float = 0.0  # noisy: replaces the action with a uniformly random one
    slider_speed: float = 0.8  # fastest slider move, slider travel per second

    def __post_init__(self) -> None:
        for key, attr, lo, hi in PERSONA_FIELDS:
            value = getattr(self, attr)
            problem = _range_problem(value, lo, hi)
            if problem:
                raise ValueError(f"persona {self.name!r}: {key} {problem}")


#: (file key, attribute, lowest, highest allowed) for every numeric persona field.
PERSONA_FIELDS: tuple[tuple[str, str, float, float], ...] = (
    ("perception_noise", "perception_noise", 0.0, 1.0),
    ("perception_delay_s", "perception_delay", 0.0, 5.0),
    ("reaction_time_s", "reaction_time", 0.0, 5.0),
    ("motor_noise", "motor_noise", 0.0, 1.0),
    ("gain", "gain", 1e-6, 100.0),
    ("dead_zone", "dead_zone", 0.0, 0.99),
    ("lapse_rate_per_s", "lapse_rate", 0.0, 10.0),
    ("lapse_duration_s", "lapse_duration", 0.0, 10.0),
    ("p_repeat", "p_repeat", 0.0, 1.0),
    ("p_noise", "p_noise", 0.0, 1.0),
    ("slider_speed_per_s", "slider_speed", 1e-6, 100.0),
)


def _range_problem(value: Any, lo: float, hi: float) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return f"must be a finite number, got {value!r}"
    if not lo <= value <= hi:
        return f"must be between {lo:g} and {hi:g}, got {value!r}"
    return ""


# --------------------------------------------------------------------------------------------
# Intents


@dataclass(frozen=True)
class Intent(ABC):
    """The style a user wants over time, in physical (press m, pitch rad)."""

    name: str
    description: str

    kind: str = ""

    @abstractmethod
    def at(self, t: float) -> np.ndarray:
        """The wanted (press, pitch) at ``t`` seconds into the episode."""

    def change_times(self) -> tuple[float, ...]:
        """Times at which the wanted style jumps (empty for smooth or constant intents)."""
        return ()


@dataclass(frozen=True)
class SteadyIntent(Intent):
    """One style throughout (``steady``: a preset; ``between``: a style between presets)."""

    press: float = 0.0
    pitch: float = 0.0
    preset: str | None = None
    kind: str = "steady"

    def at(self, t: float) -> np.ndarray:
        return np.array([self.press, self.pitch])


@dataclass(frozen=True)
class StepsIntent(Intent):
    """Jumps from preset to preset at given times (the first at 0 s)."""

    times: tuple[float, ...] = (0.0,)
    styles: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    presets: tuple[str, ...] = ()
    kind: str = "steps"

    def at(self, t: float) -> np.ndarray:
        i = max(0, int(np.searchsorted(self.times, t, side="right")) - 1)
        return np.array(self.styles[i])

    def change_times(self) -> tuple[float, ...]:
        return self.times[1:]


@dataclass(frozen=True)
class WideNarrowIntent(Intent):
    """Press oscillates between a narrow and a wide depth, pitch held; starts narrow."""

    narrow_press: float = 0.0
    wide_press: float = 0.0
    pitch: float = 0.0
    period: float = 4.0
    waveform: str = "sine"
    kind: str = "wide-narrow"

    def at(self, t: float) -> np.ndarray:
        phase = (t / self.period) % 1.0
        if self.waveform == "square":
            w = 0.0 if phase < 0.5 else 1.0
        else:
            w = 0.5 - 0.5 * math.cos(2.0 * math.pi * phase)
        return np.array([self.narrow_press + w * (self.wide_press - self.narrow_press), self.pitch])

    def change_times(self) -> tuple[float, ...]:
        return () if self.waveform != "square" else (self.period / 2.0,)


@dataclass(frozen=True)
class DotsIntent(Intent):
    """Presses for part of each period, then lifts the brush off the paper, then presses again."""

    press: float = 0.0
    pitch: float = 0.0
    period: float = 2.0
    lift_fraction: float = 0.5
    lift: float = 0.003  # m above the paper while lifted
    kind: str = "dots"

    def at(self, t: float) -> np.ndarray:
        phase = (t / self.period) % 1.0
        pressed = phase < 1.0 - self.lift_fraction
        return np.array([self.press if pressed else -self.lift, self.pitch])

    def change_times(self) -> tuple[float, ...]:
        return ((1.0 - self.lift_fraction) * self.period, self.period)


# --------------------------------------------------------------------------------------------
# The simulated user


class _History:
    """Timed samples, looked up as they were at an earlier time (for delays)."""

    def __init__(self, horizon: float) -> None:
        self.horizon = horizon
        self.items: deque[tuple[float, np.ndarray]] = deque()

    def add(self, t: float, value: np.ndarray) -> None:
        self.items.append((t, value))
        # keep one sample older than the horizon, so a lookup at t - horizon still finds one
        while len(self.items) > 2 and self.items[1][0] <= t - self.horizon:
            self.items.popleft()

    def at(self, t: float) -> np.ndarray:
        """The latest sample taken at or before ``t`` (the earliest one if none was)."""
        for ts, value in reversed(self.items):
            if ts <= t + 1e-9:
                return value
        return self.items[0][1]


class _SlopeLearner:
    """Each slider's slope (normalised style per slider unit), learnt from the user's own moves.

    The user compares how far a slider moved over a window of ``window`` seconds with how far
    the style they see moved over the matching window ``lag`` seconds later (the time the brush
    and their eyes take to respond). The slope is an exponentially forgetting least-squares fit
    of one on the other, started from the prior "up means more" (:data:`SLOPE_GUESS`) with the
    weight of a small move, so a few seconds of moving reveal a decreasing map too. Its size is
    kept above ``min_slope`` so the user always dares to move, and the sign can flip.
    """

    def __init__(
        self,
        lag: float,
        window: float = 0.5,
        memory: float = 10.0,
        prior_weight: float = 2e-3,
        min_slope: float = 0.25,
    ) -> None:
        self.lag, self.window, self.memory = lag, window, memory
        self.min_slope, self.prior_weight = min_slope, prior_weight
        self.sxx = np.full(2, prior_weight)
        self.sxy = np.full(2, prior_weight * SLOPE_GUESS)
        self._floor = prior_weight * 1e-3

    def update(self, t: float, dt: float, sliders: _History, seen: _History) -> None:
        x = sliders.at(t - self.lag) - sliders.at(t - self.lag - self.window)
        y = seen.at(t) - seen.at(t - self.window)
        forget = math.exp(-dt / self.memory)
        self.sxx = forget * self.sxx + x * x * dt
        self.sxy = forget * self.sxy + x * y * dt
        # renormalise (keeping the ratio) so a long still spell cannot underflow to 0/0
        low = self.sxx < self._floor
        if low.any():
            scale = self._floor / self.sxx[low]
            self.sxx[low] *= scale
            self.sxy[low] *= scale

    def flip(self, i: int) -> None:
        """Believe slider ``i`` works the other way, with only a prior's weight behind it."""
        b = self.slope()[i]
        self.sxx[i] = self.prior_weight
        self.sxy[i] = -b * self.prior_weight

    def slope(self) -> np.ndarray:
        b = self.sxy / self.sxx
        sign = np.where(b < 0.0, -1.0, 1.0)
        return sign * np.maximum(np.abs(b), self.min_slope)


class SimulatedUser:
    """A persona pursuing an intent through the input a controller asks for.

    Call :meth:`reset` before each episode; then :meth:`choose` once for a ``MENU`` controller,
    or :meth:`act` every control step for the others.
    """

    #: What the user assumes the brush takes to respond to a slider move, on top of their own
    #: perception delay (s): a guess a person makes, not the plant's true lag.
    SLIDER_RESPONSE_GUESS = 0.3
    #: How long (s) a user holds a slider against its end before doubting its direction.
    PATIENCE = 1.0

    def __init__(
        self, persona: Persona, intent: Intent, styles: StyleSpace, name: str = ""
    ) -> None:
        self.persona, self.intent, self.styles = persona, intent, styles
        self.name = name or f"{persona.name}/{intent.name}"
        self.reset(0, "none", 0.05)

    # ---- episode life cycle -----------------------------------------------------------------

    def reset(self, seed: int, input_kind: InputKind | str, control_dt: float) -> None:
        """Start an episode: seed the randomness, set the input kind and the control period."""
        kind = str(getattr(input_kind, "value", input_kind))
        if kind not in _INPUT_KINDS:
            raise UnknownNameError("input kind", kind, _INPUT_KINDS)
        if not (control_dt > 0 and math.isfinite(control_dt)):
            raise ValueError(f"control_dt must be a positive number of seconds, got {control_dt}")
        self.input_kind, self.control_dt, self.seed = kind, float(control_dt), int(seed)
        # separate streams: whether or not a menu was shown must not shift the step noise
        menu_seq, act_seq = np.random.SeedSequence(self.seed).spawn(2)
        self._menu_rng = np.random.default_rng(menu_seq)
        self._rng = np.random.default_rng(act_seq)
        p = self.persona
        lag = p.perception_delay + self.SLIDER_RESPONSE_GUESS
        self._learner = _SlopeLearner(lag)
        horizon = max(p.perception_delay, lag + self._learner.window) + 2 * self.control_dt
        self._achieved = _History(p.perception_delay + 2 * self.control_dt)
        self._seen = _History(self._learner.window + 2 * self.control_dt)
        self._slider_hist = _History(horizon)
        self._sliders = np.full(2, SLIDER_START)
        self._push_dir = np.zeros(2)  # direction each slider is being pushed (0: not)
        self._push_best = np.zeros(2)  # smallest |error| seen during that push
        self._pinned_since = np.full(2, math.nan)
        self._impression = np.zeros(2)  # smoothed |error| the user judges a push by
        self._last_action: np.ndarray | None = None
        self._lapse_until = -math.inf
        self._perceived = np.full(2, np.nan)
        self.choice: int | None = None
        self.effort = 0.0
        self.last_effort = 0.0
        self.last_input: np.ndarray | None = None
        self.last_corruption = ""  # "", "lapse", "repeat" or "noise"
        self.steps = 0

    # ---- what the user wants ----------------------------------------------------------------

    def intended(self, t: float) -> np.ndarray:
        """The style the user wants at ``t``: physical (press m, pitch rad)."""
        return self.intent.at(t)

    def intended_normalised(self, t: float) -> np.ndarray:
        return self.styles.normalise(self.intent.at(t))

    # ---- menu -------------------------------------------------------------------------------

    def choose(self, options: Sequence[Style]) -> int:
        """The index of the option closest to the intent at t = 0, as this user perceives them."""
        if not options:
            raise ValueError("choose() needs at least one option")
        want = self.styles.normalise(self.intent.at(0.0))
        seen = np.array([self.styles.normalise(s.as_array()) for s in options])
        seen = seen + self.persona.perception_noise * self._menu_rng.standard_normal(seen.shape)
        self.choice = int(np.argmin(np.linalg.norm(seen - want, axis=1)))
        return self.choice

    # ---- closed-loop input ------------------------------------------------------------------

    def act(self, t: float, achieved: np.ndarray) -> np.ndarray | None:
        """This step's input, given the brush's achieved (press m, pitch rad) at time ``t``.

        ``None`` for ``NONE`` and ``MENU``; a joystick deflection in [-1, 1]^2 (axis 0: press
        in, axis 1: tilt more) for ``JOYSTICK``; slider positions in [0, 1]^2 for ``SLIDERS``.
        """
        if self.input_kind in ("none", "menu"):
            self.last_effort, self.last_input = 0.0, None
            return None
        achieved = np.asarray(achieved, dtype=float).reshape(-1)
        if achieved.shape != (2,):
            raise ValueError(f"achieved must be (press, pitch), got shape {achieved.shape}")
        p, dt, rng = self.persona, self.control_dt, self._rng
        # the same draws every step, whatever they are used for, so sequences stay aligned
        see_noise = rng.standard_normal(2)
        hand_noise = rng.standard_normal(2)
        u_lapse, u_repeat, u_noise = rng.random(3)
        random_action = rng.random(2)

        if np.all(np.isfinite(achieved)):
            self._achieved.add(t, self.styles.normalise(achieved))
        elif not self._achieved.items:
            # nothing seen yet (the brush is not there to see): no error to act on
            self._achieved.add(t, self.styles.normalise(self.intent.at(0.0)))
        perceived = self._achieved.at(t - p.perception_delay) + p.perception_noise * see_noise
        self._perceived = perceived
        target = self.styles.normalise(self.intent.at(max(0.0, t - p.reaction_time)))
        error = target - perceived

        if t >= self._lapse_until and u_lapse < -math.expm1(-p.lapse_rate * dt):
            self._lapse_until = t + p.lapse_duration
        lapsed = t < self._lapse_until

        if self.input_kind == "joystick":
            out = self._joystick(error, hand_noise, random_action, lapsed, u_repeat, u_noise)
        else:
            out = self._slide(t, error, hand_noise, random_action, lapsed, u_repeat, u_noise)
        self.effort += self.last_effort
        self.last_input = out.copy()
        self.steps += 1
        return out

    def _corrupt(
        self,
        fresh: np.ndarray,
        random_action: np.ndarray,
        lapsed: bool,
        u_repeat: float,
        u_noise: float,
    ) -> np.ndarray:
        p = self.persona
        if lapsed:
            self.last_corruption = "lapse"
            return np.zeros(2)
        if self._last_action is not None and u_repeat < p.p_repeat:
            self.last_corruption = "repeat"
            return self._last_action.copy()
        if u_noise < p.p_noise:
            self.last_corruption = "noise"
            return random_action
        self.last_corruption = ""
        return fresh

    def _joystick(
        self,
        error: np.ndarray,
        hand_noise: np.ndarray,
        random_action: np.ndarray,
        lapsed: bool,
        u_repeat: float,
        u_noise: float,
    ) -> np.ndarray:
        p = self.persona
        u = np.clip(p.gain * error + p.motor_noise * hand_noise, -1.0, 1.0)
        u[np.abs(u) < p.dead_zone] = 0.0
        u = self._corrupt(u, 2.0 * random_action - 1.0, lapsed, u_repeat, u_noise)
        self._last_action = u.copy()
        self.last_effort = float(np.abs(u).sum() * self.control_dt)
        return u

    def _slide(
        self,
        t: float,
        error: np.ndarray,
        hand_noise: np.ndarray,
        random_action: np.ndarray,
        lapsed: bool,
        u_repeat: float,
        u_noise: float,
    ) -> np.ndarray:
        p, dt, learner = self.persona, self.control_dt, self._learner
        if not self._slider_hist.items:
            self._slider_hist.add(t - dt, self._sliders.copy())
        self._seen.add(t, self._perceived)
        if not lapsed:
            learner.update(t, dt, self._slider_hist, self._seen)
        # Aim where the slider should be given what is seen now: the position whose effect is
        # now visible, corrected by the error over the learnt slope. Aiming from that position,
        # not the current one, keeps the user from winding up while the brush catches up.
        k_seen = self._slider_hist.at(t - learner.lag)
        hands_off = np.abs(p.gain * error) < p.dead_zone  # satisfied with that axis
        if not lapsed:
            self._doubt_limits(t, error, k_seen + error / learner.slope(), hands_off)
        aim = np.clip(k_seen + error / learner.slope(), 0.0, 1.0)
        step = np.clip(p.gain * (aim - self._sliders), -p.slider_speed, p.slider_speed) * dt
        step = step + p.motor_noise * p.slider_speed * dt * hand_noise
        step[hands_off] = 0.0
        max_step = p.slider_speed * dt
        step = self._corrupt(
            step, max_step * (2.0 * random_action - 1.0), lapsed, u_repeat, u_noise
        )
        new = np.clip(self._sliders + step, 0.0, 1.0)
        moved = new - self._sliders
        self._last_action = moved.copy()
        self._sliders = new
        self._slider_hist.add(t, new.copy())
        self.last_effort = float(np.abs(moved).sum())
        return new.copy()

    def _doubt_limits(
        self, t: float, error: np.ndarray, raw_aim: np.ndarray, hands_off: np.ndarray
    ) -> None:
        """Flip a slider's believed direction when pushing it to its end made things worse.

        Learning needs movement: a slider pinned at its end teaches nothing, so a user misled
        early (say by the brush still settling at the start) could push the wrong way forever.
        A person who holds a slider at its end, still wants more, and sees the style worse than
        it was at its best during this push, tries the other way. One who sees it as good as it
        got accepts the end of the slider's range.
        """
        p = self.persona
        # an impression over a fraction of a second, and a margin beyond what noise alone
        # would show, so that a noisy eye does not talk itself out of the right direction
        blend = 1.0 - math.exp(-self.control_dt / 0.3)
        self._impression += blend * (np.abs(error) - self._impression)
        tolerance = p.dead_zone / p.gain + 3.0 * p.perception_noise
        near_end = 2.0 * p.slider_speed * self.control_dt  # motor noise jiggles it off the end
        want = np.where(hands_off, 0.0, np.sign(raw_aim - self._sliders))
        for i in range(2):
            worse = self._impression[i]
            if want[i] != self._push_dir[i]:
                self._push_dir[i], self._push_best[i] = want[i], worse
            self._push_best[i] = min(self._push_best[i], worse)
            k = self._sliders[i]
            pinned = (k >= 1.0 - near_end and raw_aim[i] > 1.0) or (
                k <= near_end and raw_aim[i] < 0.0
            )
            if not pinned or hands_off[i]:
                self._pinned_since[i] = math.nan
                continue
            if math.isnan(self._pinned_since[i]):
                self._pinned_since[i] = t
            stuck_for = t - self._pinned_since[i]
            if stuck_for >= self.PATIENCE and worse > self._push_best[i] + tolerance:
                self._learner.flip(i)
                self._pinned_since[i] = math.nan
                self._push_dir[i] = 0.0

    # ---- introspection ----------------------------------------------------------------------

    def slider_slopes(self) -> np.ndarray:
        """The user's current belief of each slider's slope (normalised style per slider unit)."""
        return self._learner.slope()

    def diagnostics(self) -> dict[str, float | list[float]]:
        """Per-step internals worth a trace: what the user saw, lapses, corruptions, slopes."""
        out: dict[str, float | list[float]] = {
            "user_perceived": [float(v) for v in self._perceived],
            "user_lapsed": float(self.last_corruption == "lapse"),
            "user_repeat": float(self.last_corruption == "repeat"),
            "user_noise": float(self.last_corruption == "noise"),
            "user_effort": self.last_effort,
        }
        if self.input_kind == "sliders":
            out["user_slider_slopes"] = [float(v) for v in self._learner.slope()]
        return out


# --------------------------------------------------------------------------------------------
# Data files


@dataclass(frozen=True)
class UserSpec:
    """A user as the harness sees it: a persona with an intent, from a user file."""

    name: str
    description: str
    persona: Persona
    intent: Intent
    source: str = "<memory>"


def make_user(spec: UserSpec, styles: StyleSpace | None = None) -> SimulatedUser:
    return SimulatedUser(spec.persona, spec.intent, styles or load_styles(), name=spec.name)


def _root(sub: str) -> Traversable:
    return resources.files(_PACKAGE).joinpath(sub)


def _names(sub: str, exclude: tuple[str, ...] = ()) -> list[str]:
    root = _root(sub)
    if not root.is_dir():
        return []
    return sorted(
        p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml") and p.name not in exclude
    )


def builtin_users() -> list[str]:
    """Names of the user files shipped with the package."""
    return _names("users", exclude=(_PERSONA_FILE,))


def builtin_intents() -> list[str]:
    return _names("intents")


def builtin_personas() -> list[str]:
    return sorted(_persona_tables())


def _is_path(text: str) -> bool:
    return text.endswith(".toml") or "/" in text or "\\" in text or Path(text).is_file()


def _parse_toml(text: str, source: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigFileError(source, None, f"not valid TOML ({exc})") from exc


def _read(
    kind: str, name_or_path: str | Path, sub: str, known: list[str], base: Path | None = None
) -> tuple[dict[str, Any], str, Path | None]:
    """Parsed TOML of a built-in file by name or a file by path, its source label and folder."""
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or _is_path(text):
        path = Path(text)
        if base is not None and not path.is_absolute():
            path = base / path
        if not path.is_file():
            raise ConfigFileError(path, None, f"no such {kind} file")
        return _parse_toml(path.read_text(encoding="utf-8"), str(path)), str(path), path.parent
    if text not in known:
        raise UnknownNameError(kind, text, known)
    data = _root(sub).joinpath(f"{text}.toml").read_text(encoding="utf-8")
    return _parse_toml(data, f"{sub}/{text}.toml (built-in)"), f"{sub}/{text}.toml (built-in)", None


def load_user(name_or_path: str | Path, styles: StyleSpace | None = None) -> UserSpec:
    """A built-in user by name (``steps``) or a user file by path."""
    raw, source, folder = _read("user", name_or_path, "users", builtin_users())
    return parse_user(raw, source=source, styles=styles, folder=folder)


def parse_user(
    raw: dict[str, Any] | str,
    *,
    source: str = "<string>",
    styles: StyleSpace | None = None,
    folder: Path | None = None,
) -> UserSpec:
    """A user from parsed TOML (or TOML text); relative intent paths resolve from ``folder``."""
    if isinstance(raw, str):
        raw = _parse_toml(raw, source)
    styles = styles or load_styles()
    r = _Reader(raw, source)
    r.only_tables({"user", "persona", "intent"})
    user = r.table("user", required=True)
    r.only_fields("user", user, {"name", "description", "persona", "intent"})
    stem = Path(source.split(" ")[0]).stem
    name = r.string("user.name", user.get("name", stem))
    description = r.string("user.description", user.get("description", ""), allow_empty=True)

    if "persona" in user and "persona" in raw:
        raise ConfigFileError(
            source, "persona", "give the persona either as user.persona or as a [persona] table"
        )
    if "persona" in raw:
        persona = _persona_from(r.table("persona", required=True), r, "persona", name)
    elif "persona" in user:
        persona = load_persona(r.string("user.persona", user["persona"]))
    else:
        raise ConfigFileError(
            source, "user.persona", "missing (a persona name or a [persona] table)"
        )

    if "intent" in user and "intent" in raw:
        raise ConfigFileError(
            source, "intent", "give the intent either as user.intent or as an [intent] table"
        )
    if "intent" in raw:
        intent = _intent_from(r.table("intent", required=True), r, "intent", styles, name)
    elif "intent" in user:
        ref = r.string("user.intent", user["intent"])
        intent = load_intent(ref, styles, base=folder)
    else:
        raise ConfigFileError(
            source, "user.intent", "missing (an intent name or an [intent] table)"
        )
    return UserSpec(name, description, persona, intent, source)


def _persona_tables() -> dict[str, Any]:
    source = f"users/{_PERSONA_FILE} (built-in)"
    raw = _parse_toml(_root("users").joinpath(_PERSONA_FILE).read_text(encoding="utf-8"), source)
    return raw


def load_persona(name: str) -> Persona:
    """A persona from ``users/personas.toml`` by name."""
    tables = _persona_tables()
    if name not in tables:
        raise UnknownNameError("persona", name, tables)
    r = _Reader(tables, f"users/{_PERSONA_FILE} (built-in)")
    return _persona_from(r.table(name, required=True), r, name, name, allow_base=False)


def _persona_from(
    table: dict[str, Any], r: _Reader, prefix: str, name: str, allow_base: bool = True
) -> Persona:
    keys = {key for key, *_ in PERSONA_FIELDS} | {"name", "description"}
    if allow_base:
        keys.add("base")
    r.only_fields(prefix, table, keys)
    base = Persona(name=name)
    if "base" in table:
        base = load_persona(r.string(f"{prefix}.base", table["base"]))
    values: dict[str, Any] = {}
    for key, attr, lo, hi in PERSONA_FIELDS:
        if key in table:
            problem = _range_problem(table[key], lo, hi)
            if problem:
                raise ConfigFileError(r.source, f"{prefix}.{key}", problem)
            values[attr] = float(table[key])
    values["name"] = r.string(f"{prefix}.name", table.get("name", name))
    if "description" in table:
        values["description"] = r.string(
            f"{prefix}.description", table["description"], allow_empty=True
        )
    return replace(base, **values)


def load_intent(
    name_or_path: str | Path, styles: StyleSpace | None = None, base: Path | None = None
) -> Intent:
    """A built-in intent by name (``steps``) or an intent file by path."""
    raw, source, _ = _read("intent", name_or_path, "intents", builtin_intents(), base=base)
    r = _Reader(raw, source)
    r.only_tables({"intent"})
    stem = Path(source.split(" ")[0]).stem
    return _intent_from(
        r.table("intent", required=True), r, "intent", styles or load_styles(), stem
    )


_INTENT_FIELDS: dict[str, set[str]] = {
    "steady": {"style"},
    "between": {"height_mm", "pitch_deg"},
    "steps": {"steps"},
    "wide-narrow": {"narrow", "wide", "period_s", "waveform"},
    "dots": {"style", "period_s", "lift_fraction", "lift_mm"},
}


def _intent_from(
    table: dict[str, Any], r: _Reader, prefix: str, styles: StyleSpace, default_name: str
) -> Intent:
    kind = r.string(f"{prefix}.kind", table.get("kind"))
    if kind not in _INTENT_FIELDS:
        raise ConfigFileError(
            r.source,
            f"{prefix}.kind",
            f"unknown intent kind {kind!r}; expected one of {sorted(_INTENT_FIELDS)}",
        )
    r.only_fields(prefix, table, _INTENT_FIELDS[kind] | {"name", "description", "kind"})
    name = r.string(f"{prefix}.name", table.get("name", default_name))
    desc = r.string(f"{prefix}.description", table.get("description", ""), allow_empty=True)

    def preset(field: str, value: Any) -> Style:
        value = r.string(f"{prefix}.{field}", value)
        try:
            return styles.get(value)
        except UnknownNameError as exc:
            raise ConfigFileError(r.source, f"{prefix}.{field}", str(exc)) from exc

    def number(field: str, lo: float, hi: float, default: float | None = None) -> float:
        value = table.get(field, default)
        if value is None:
            raise ConfigFileError(r.source, f"{prefix}.{field}", "missing (it is required)")
        problem = _range_problem(value, lo, hi)
        if problem:
            raise ConfigFileError(r.source, f"{prefix}.{field}", problem)
        return float(value)

    if kind == "steady":
        s = preset("style", table.get("style"))
        return SteadyIntent(name, desc, press=s.press, pitch=s.pitch, preset=s.name)
    if kind == "between":
        lo_p, hi_p = styles.press_range
        lo_a, hi_a = styles.pitch_range
        press = number("height_mm", lo_p * 1000, hi_p * 1000) / 1000.0
        pitch = math.radians(number("pitch_deg", math.degrees(lo_a), math.degrees(hi_a)))
        return SteadyIntent(name, desc, press=press, pitch=pitch, kind="between")
    if kind == "steps":
        steps = table.get("steps")
        if not isinstance(steps, list) or not steps:
            raise ConfigFileError(
                r.source,
                f"{prefix}.steps",
                'must be a list like [{ at_s = 0.0, style = "..." }, ...]',
            )
        times: list[float] = []
        chosen: list[Style] = []
        for i, step in enumerate(steps):
            where = f"{prefix}.steps[{i}]"
            if not isinstance(step, dict) or set(step) != {"at_s", "style"}:
                raise ConfigFileError(
                    r.source, where, f"must be {{ at_s = <s>, style = <preset> }}, got {step!r}"
                )
            problem = _range_problem(step["at_s"], 0.0, 1e6)
            if problem:
                raise ConfigFileError(r.source, f"{where}.at_s", problem)
            at = float(step["at_s"])
            if (i == 0 and at != 0.0) or (times and at <= times[-1]):
                raise ConfigFileError(
                    r.source, f"{where}.at_s", "steps must start at 0 s and increase strictly"
                )
            try:
                chosen.append(styles.get(r.string(f"{where}.style", step["style"])))
            except UnknownNameError as exc:
                raise ConfigFileError(r.source, f"{where}.style", str(exc)) from exc
            times.append(at)
        return StepsIntent(
            name,
            desc,
            times=tuple(times),
            styles=tuple((s.press, s.pitch) for s in chosen),
            presets=tuple(s.name for s in chosen),
        )
    if kind == "wide-narrow":
        narrow, wide = preset("narrow", table.get("narrow")), preset("wide", table.get("wide"))
        if not math.isclose(narrow.pitch, wide.pitch):
            raise ConfigFileError(
                r.source,
                f"{prefix}.wide",
                f"wide-narrow holds pitch: {narrow.name!r} and {wide.name!r} "
                "differ in pitch (use a steps intent)",
            )
        waveform = r.string(f"{prefix}.waveform", table.get("waveform", "sine"))
        if waveform not in ("sine", "square"):
            raise ConfigFileError(
                r.source, f"{prefix}.waveform", f"must be 'sine' or 'square', got {waveform!r}"
            )
        return WideNarrowIntent(
            name,
            desc,
            narrow_press=narrow.press,
            wide_press=wide.press,
            pitch=narrow.pitch,
            period=number("period_s", 0.1, 1e4),
            waveform=waveform,
        )
    s = preset("style", table.get("style"))
    return DotsIntent(
        name,
        desc,
        press=s.press,
        pitch=s.pitch,
        period=number("period_s", 0.1, 1e4),
        lift_fraction=number("lift_fraction", 0.01, 0.99, 0.5),
        lift=number("lift_mm", 0.1, 100.0, 3.0) / 1000.0,
    )


class _Reader:
    """Checks on a parsed TOML document, with errors that name the file and the field."""

    def __init__(self, raw: dict[str, Any], source: str) -> None:
        self.raw, self.source = raw, source

    def only_tables(self, allowed: set[str]) -> None:
        for key in self.raw:
            if key not in allowed:
                raise ConfigFileError(
                    self.source, key, f"unknown table; expected one of {sorted(allowed)}"
                )

    def table(self, key: str, required: bool) -> dict[str, Any]:
        value = self.raw.get(key)
        if value is None and required:
            raise ConfigFileError(self.source, key, f"missing (a [{key}] table is required)")
        if not isinstance(value, dict):
            raise ConfigFileError(self.source, key, "must be a table")
        return value

    def only_fields(self, prefix: str, table: dict[str, Any], allowed: set[str]) -> None:
        for key in table:
            if key not in allowed:
                raise ConfigFileError(
                    self.source,
                    f"{prefix}.{key}",
                    f"unknown field; expected one of {sorted(allowed)}",
                )

    def string(self, field: str, value: Any, allow_empty: bool = False) -> str:
        if value is None:
            raise ConfigFileError(self.source, field, "missing (it is required)")
        if not isinstance(value, str) or not (value or allow_empty):
            raise ConfigFileError(self.source, field, f"must be a non-empty string, got {value!r}")
        return value


__all__ = [
    "PERSONA_FIELDS",
    "DotsIntent",
    "Intent",
    "Persona",
    "SimulatedUser",
    "SteadyIntent",
    "StepsIntent",
    "UserSpec",
    "WideNarrowIntent",
    "builtin_intents",
    "builtin_personas",
    "builtin_users",
    "load_intent",
    "load_persona",
    "load_user",
    "make_user",
    "parse_user",
]
