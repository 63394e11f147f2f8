"""What a simulated user remembers and learns as they paint: timed histories of what they saw
and did (:class:`History`), and each input's slope, learnt from their own moves
(:class:`SlopeLearner`). The model they serve is :mod:`acord_bench.scenarios.simulated_user`'s.

Sliders: the user does not know what the sliders do. They assume slider 1 acts on press and
slider 2 on pitch (the labels say so) but learn each slider's direction and sensitivity online
from their own moves and what they then see (starting from sliders at 0.5 and the guess "up
means more, full travel spans the axis"). A user who holds a slider at its end, still wants
more, and sees the style worse than it was at its best during that push, concludes the slider
works the other way (:class:`SliderDoubt`). Joystick: the direction is known (the
stick is labelled and responds at once); only the rate is learnt.

Plain Python floats throughout, a pair per 2-vector: a call into numpy costs more than the
arithmetic on two numbers, and each line does the IEEE operations of the numpy code before it,
in its order (``tests/benchmark/test_episode_equivalence.py``).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from typing import Generic, TypeVar

from acord_bench.scenarios.personas import Persona

#: Where sliders start, and the user's first guess of each slope (normalised style per unit of
#: ``x``): "up means more", spanning the axis over the slider's travel (or over a second of
#: full joystick deflection).
SLIDER_START = 0.5
SLOPE_GUESS = 1.0

#: A 2-vector: (press, pitch) or the two inputs.
Pair = tuple[float, float]
T = TypeVar("T")


class History(Generic[T]):
    """Timed samples (added in time order), looked up as they were at an earlier time."""

    def __init__(self, horizon: float) -> None:
        self.horizon = horizon
        self.times: list[float] = []
        self.values: list[T] = []

    def __len__(self) -> int:
        return len(self.times)

    def add(self, t: float, value: T) -> None:
        times = self.times
        times.append(t)
        self.values.append(value)
        # keep one sample older than the horizon, so a lookup at t - horizon still finds one
        cut, drop = t - self.horizon, 0
        while len(times) - drop > 2 and times[drop + 1] <= cut:
            drop += 1
        if drop:
            del times[:drop], self.values[:drop]

    def at(self, t: float) -> T:
        """The latest sample taken at or before ``t`` (the earliest one if none was)."""
        i = bisect_right(self.times, t + 1e-9)
        return self.values[i - 1 if i else 0]


class SlopeLearner:
    """Each input's slope (normalised style per unit of ``x``), learnt from the user's own moves.

    The user compares how far ``x`` moved over a window of ``window`` seconds with how far the
    style they see moved over the matching window ``lag`` seconds later (the time the brush and
    their eyes take to respond). The slope is an exponentially forgetting least-squares fit of
    one on the other, started from the prior "up means more" (:data:`SLOPE_GUESS`) with the
    weight of a small move. Its size is kept above ``min_slope`` so the user always dares to
    move; the sign may flip only when ``signed`` (sliders: the direction is unknown).
    """

    def __init__(
        self,
        lag: float,
        signed: bool = True,
        window: float = 0.5,
        memory: float = 10.0,
        prior_weight: float = 2e-3,
        min_slope: float = 0.25,
    ) -> None:
        self.lag, self.signed, self.window, self.memory = lag, signed, window, memory
        self.min_slope, self.prior_weight = min_slope, prior_weight
        self.sxx = [prior_weight, prior_weight]
        self.sxy = [prior_weight * SLOPE_GUESS] * 2
        self._floor = prior_weight * 1e-3
        self._dt, self._forget = math.nan, 1.0  # the forgetting of the last step length

    def update(self, t: float, dt: float, xs: History[Pair], seen: History[Pair]) -> None:
        x_now, x_then = xs.at(t - self.lag), xs.at(t - self.lag - self.window)
        y_now, y_then = seen.at(t), seen.at(t - self.window)
        if dt != self._dt:
            self._dt, self._forget = dt, math.exp(-dt / self.memory)
        forget = self._forget
        for i in (0, 1):
            x = x_now[i] - x_then[i]
            y = y_now[i] - y_then[i]
            sxx = forget * self.sxx[i] + x * x * dt
            sxy = forget * self.sxy[i] + x * y * dt
            # renormalise (keeping the ratio) so a long still spell cannot underflow to 0/0
            if sxx < self._floor:
                scale = self._floor / sxx
                sxx, sxy = sxx * scale, sxy * scale
            self.sxx[i], self.sxy[i] = sxx, sxy

    def flip(self, i: int) -> None:
        """Believe input ``i`` works the other way, with only a prior's weight behind it."""
        b = self.slope()[i]
        self.sxx[i] = self.prior_weight
        self.sxy[i] = -b * self.prior_weight

    def slope(self) -> Pair:
        m = self.min_slope
        b0, b1 = self.sxy[0] / self.sxx[0], self.sxy[1] / self.sxx[1]
        if not self.signed:
            return max(m, b0), max(m, b1)
        return (-1.0 if b0 < 0.0 else 1.0) * max(m, abs(b0)), (-1.0 if b1 < 0.0 else 1.0) * max(
            m, abs(b1)
        )


def sign(v: float) -> float:
    """np.sign of one float."""
    return 1.0 if v > 0.0 else -1.0 if v < 0.0 else 0.0 if v == 0.0 else v


class SliderDoubt:
    """Flip a slider's believed direction when pushing it to its end made things worse.

    Learning needs movement: a slider pinned at its end teaches nothing, so a user misled
    early (say by the brush still settling at the start) could push the wrong way forever.
    A person who holds a slider at its end, still wants more, and sees the style worse than
    it was at its best during this push, tries the other way. One who sees it as good as it
    got accepts the end of the slider's range.
    """

    #: How long (s) a user holds a slider against its end before doubting its direction.
    PATIENCE = 1.0

    def __init__(self, persona: Persona, control_dt: float, learner: SlopeLearner) -> None:
        p = self.persona = persona
        self.learner = learner
        # an impression over a fraction of a second, and a margin beyond what noise alone
        # would show, so that a noisy eye does not talk itself out of the right direction
        self.blend = 1.0 - math.exp(-control_dt / 0.3)
        self.tolerance = p.error_threshold + 3.0 * p.perception_noise
        self.near_end = 2.0 * p.slider_speed * control_dt
        self.push_dir = [0.0, 0.0]  # direction each slider is being pushed (0: not)
        self.push_best = [0.0, 0.0]  # smallest |error| seen during that push
        self.pinned_since = [math.nan, math.nan]
        self.impression = [0.0, 0.0]  # smoothed |error| the user judges a push by

    def judge(self, t: float, error: Pair, raw_aim: Pair, x: list[float]) -> None:
        """This step's judgement of each slider (at ``x``), given the error the user would
        correct and where they would put the slider for it (``raw_aim``, unclipped)."""
        p = self.persona
        blend, tolerance, near_end = self.blend, self.tolerance, self.near_end
        for i in (0, 1):
            size = abs(error[i])
            hands_off = size <= p.error_threshold
            self.impression[i] += blend * (size - self.impression[i])
            worse = self.impression[i]
            k = x[i]
            want = 0.0 if hands_off else sign(raw_aim[i] - k)
            if want != self.push_dir[i]:
                self.push_dir[i], self.push_best[i] = want, worse
            self.push_best[i] = min(self.push_best[i], worse)
            pinned = (k >= 1.0 - near_end and raw_aim[i] > 1.0) or (
                k <= near_end and raw_aim[i] < 0.0
            )
            if not pinned or hands_off:
                self.pinned_since[i] = math.nan
                continue
            if math.isnan(self.pinned_since[i]):
                self.pinned_since[i] = t
            stuck_for = t - self.pinned_since[i]
            if stuck_for >= self.PATIENCE and worse > self.push_best[i] + tolerance:
                self.learner.flip(i)
                self.pinned_since[i] = math.nan
                self.push_dir[i] = 0.0


def corrupt(
    persona: Persona,
    last_action: Sequence[float] | None,
    fresh: Sequence[float],
    random_action: Sequence[float],
    lapsed: bool,
    u_repeat: float,
    u_noise: float,
) -> tuple[Sequence[float], str]:
    """The step's action after the persona's corruption (``fresh``: the action meant), and
    which corruption it was: ``"lapse"`` (no action), ``"repeat"`` (``last_action`` again),
    ``"noise"`` (``random_action``) or ``""`` (none)."""
    if lapsed:
        return (0.0, 0.0), "lapse"
    if last_action is not None and u_repeat < persona.p_repeat:
        return last_action, "repeat"
    if u_noise < persona.p_noise:
        return random_action, "noise"
    return fresh, ""


__all__ = [
    "SLIDER_START",
    "SLOPE_GUESS",
    "History",
    "Pair",
    "SliderDoubt",
    "SlopeLearner",
    "corrupt",
    "sign",
]
