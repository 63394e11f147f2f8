"""A simulated user's per-step state as flat arrays, for the compiled step
(:func:`.user_kernels.step`): the constants of an episode, the state that changes each step,
and the timed histories (what the user saw, what they perceived, where their hand was).

:class:`~acord_bench.scenarios.simulated_user.SimulatedUser` makes one at each
:meth:`~SimulatedUser.reset` where numba is (:func:`compiled_step`); the plain-Python path
keeps the same numbers in :mod:`.user_learning`'s objects, and the two give the same bits.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from functools import cache
from typing import Protocol

import numpy as np

from acord_bench.scenarios.inputs import InputKind
from acord_bench.scenarios.personas import Persona
from acord_bench.scenarios.stroke_measure import NUMPY_KERNELS_ENV
from acord_bench.scenarios.user_learning import History, Pair, SliderDoubt, SlopeLearner

#: What ``last_corruption`` reads for each of the compiled step's corruption codes.
CORRUPTIONS = ("", "lapse", "repeat", "noise")
#: Samples each history holds at first (they grow when a step fills one).
START_CAPACITY = 32


@cache
def compiled_step() -> Callable[..., tuple[float, float, float, int]] | None:
    """:func:`.user_kernels.step` (importing numba on the first call), or None where numba is
    not installed or ``ACORD_BENCH_NUMPY_KERNELS`` asks for the plain-Python path."""
    if os.environ.get(NUMPY_KERNELS_ENV, "") not in ("", "0"):
        return None
    try:
        from acord_bench.scenarios import user_kernels
    except ImportError:
        return None
    return user_kernels.step


class ResetUser(Protocol):
    """What :class:`StepState` reads of a simulated user its reset has just set up."""

    persona: Persona
    control_dt: float
    input_kind: InputKind
    _learner: SlopeLearner
    _doubt: SliderDoubt
    _view: History[Pair]
    _perceived_hist: History[Pair]
    _lapse_chance: float
    _lookback: float
    _done_below: float
    _still: float


class StepState:
    """The arrays :func:`.user_kernels.step` reads and updates, for one episode."""

    def __init__(self, user: ResetUser, x_horizon: float, start: float) -> None:
        """The arrays for ``user`` (a joystick's or the sliders') after its
        :meth:`~SimulatedUser.reset` made its plain-Python state (``x_horizon``: the hand's
        history's horizon; ``start``: where the hand is)."""
        from acord_bench.scenarios import user_kernels as k

        p, dt, learner, doubt = user.persona, user.control_dt, user._learner, user._doubt
        kind = k.K_JOYSTICK if user.input_kind is InputKind.JOYSTICK else k.K_SLIDERS
        self.flat = np.zeros(k.N_FLAT)
        c = self.flat[: k.N_CONSTANTS]  # views: the constants, the state, the draws
        s = self.flat[k.N_CONSTANTS : k.D_NORMAL]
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
        c[k.C_HORIZON : k.C_HORIZON + 3] = (
            user._view.horizon,
            user._perceived_hist.horizon,
            x_horizon,
        )
        s[k.S_X : k.S_X + 2] = start
        s[k.S_LAST_EVENT] = s[k.S_LAPSE_UNTIL] = -math.inf
        s[k.S_SXX : k.S_SXX + 2] = learner.sxx
        s[k.S_SXY : k.S_SXY + 2] = learner.sxy
        s[k.S_PINNED : k.S_PINNED + 2] = math.nan
        s[k.S_PERCEIVED : k.S_PERCEIVED + 2] = math.nan
        s[k.S_SLOPE : k.S_SLOPE + 2] = learner.slope()
        self.constants, self.state = c, s
        self.normal = self.flat[k.D_NORMAL : k.D_UNIFORM]  # the step's draws land here
        self.uniform = self.flat[k.D_UNIFORM : k.N_FLAT]
        self.hist = np.zeros((3, START_CAPACITY, 3))  # time and two values a sample
        self.counts = np.zeros(3, dtype=np.int64)
        self.args: tuple[np.ndarray, np.ndarray, np.ndarray] = (self.flat, self.hist, self.counts)

    def grow(self) -> None:
        """Double the histories' room (a step left one with room for one sample only)."""
        hist = np.zeros((3, 2 * self.hist.shape[1], 3))
        hist[:, : self.hist.shape[1]] = self.hist
        self.hist = hist
        self.args = (self.flat, self.hist, self.counts)

    def readout(self) -> tuple[float, float, float, float]:
        """The perceived style (normalised) and the learnt slopes after the last step."""
        from acord_bench.scenarios import user_kernels as k

        p0, p1, b0, b1 = self.state[k.S_PERCEIVED : k.S_SLOPE + 2].tolist()
        return p0, p1, b0, b1


__all__ = ["CORRUPTIONS", "START_CAPACITY", "ResetUser", "StepState", "compiled_step"]
