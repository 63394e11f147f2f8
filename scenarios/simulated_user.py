"""The simulated user: a persona (how a person perceives, reacts and moves) with an intent (the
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

Personas are in :mod:`acord_bench.scenarios.personas`, intents in
:mod:`acord_bench.scenarios.intents`, and the user files that pair them in
:mod:`acord_bench.scenarios.users`.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from acord_bench.errors import UnknownNameError
from acord_bench.scenarios.inputs import InputKind
from acord_bench.scenarios.intents import Intent
from acord_bench.scenarios.paint import BrushParams
from acord_bench.scenarios.perception import Seen
from acord_bench.scenarios.personas import Persona
from acord_bench.scenarios.styles import Style, StyleSpace

#: Where sliders start, and the user's first guess of each slider's slope (normalised style per
#: slider unit): "up means more", spanning the axis over the slider's travel.
SLIDER_START = 0.5
SLOPE_GUESS = 1.0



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
        self.brush = BrushParams()
        self.reset(0, InputKind.NONE, 0.05)

    # ---- episode life cycle -----------------------------------------------------------------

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

    def intended(self, t: float, progress: float = 0.0) -> np.ndarray:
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

    def act(self, seen: Seen) -> np.ndarray | None:
        """This step's input, given what the user sees of the brush (:class:`Seen`)."""
        press = (self.brush.press_from_width(seen.stroke_width) if seen.stroke_width > 0
                 else -seen.lift)
        return self.act_on(seen.t, np.array([press, seen.pitch]))

    def act_on(self, t: float, achieved: np.ndarray) -> np.ndarray | None:
        """This step's input, given the brush's (press m, pitch rad) as seen at time ``t``.

        ``None`` for ``NONE`` and ``MENU``; a joystick deflection in [-1, 1]^2 (axis 0: press
        in, axis 1: tilt more) for ``JOYSTICK``; slider positions in [0, 1]^2 for ``SLIDERS``.
        """
        if self.input_kind in (InputKind.NONE, InputKind.MENU):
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

        if self.input_kind is InputKind.JOYSTICK:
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
        if self.input_kind is InputKind.SLIDERS:
            out["user_slider_slopes"] = [float(v) for v in self._learner.slope()]
        return out


__all__ = ["SLIDER_START", "SLOPE_GUESS", "SimulatedUser"]
