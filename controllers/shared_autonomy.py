"""Multi-goal shared autonomy over the style axes, after Javdani et al. (RSS 2015, IJRR 2018).

The x-y motion is the autonomous tracer's; the user drives press and pitch with a joystick.
The goals are the six preset styles. Each step the controller

1. predicts the goal belief through a transition model that lets the user change goals,
2. weighs the user's joystick command by its MaxEnt likelihood under each goal
   (``exp(-(Q_g(s, u) - V_g(s)))``, which telescopes to Javdani's
   ``p(g | xi) ~ exp(-C_g(xi) - V_g(s_t) + V_g(s_0))``), in a discrete Bayes filter,
3. commands ``alpha * u_user + (1 - alpha) * a_assist`` on the two style axes, where
   ``a_assist`` is the belief-weighted style velocity toward every goal.

Costs live in normalised style units (each axis of :class:`StyleSpace` mapped onto 0..1).
``docs/shared_autonomy.md`` derives the costs and explains each constant.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from acord_bench.controllers.base import Controller, InputKind, TaskInfo, UserInput
from acord_bench.controllers.shared_autonomy_task import task_constants, transition_matrix
from acord_bench.controllers.tracer import ScriptedTracer
from acord_bench.kernel_loader import load_kernels

if TYPE_CHECKING:
    from acord_bench.controllers.shared_autonomy_kernels import CompiledStep

# Javdani's translation constants were per metre of end-effector travel; one normalised style
# unit counts as this many metres when they are carried over (see the docs for why 0.5).
JAVDANI_METRES_PER_UNIT = 0.5
# ada_assistance_policy's HuberAssistancePolicy (translation, "assistance always on").
JAVDANI_SLOPE, JAVDANI_SWITCH_M, JAVDANI_CONSTANT = 2.25, 0.07, 0.2

# The per-goal costs run on plain Python floats (six goals: a call into numpy costs more than
# the arithmetic), each line the IEEE operations of the numpy expressions before it, in their
# order (tests/benchmark/test_episode_equivalence.py holds episodes to the bit); the matrix
# products add left to right (_times) and the exponentials are libm's, so that no step's bits
# depend on the CPU (numpy's @ and exp do). With numba, a step is one compiled call
# (shared_autonomy_kernels.step) with the same operations, checked against this path once
# per process.

#: The joystick a step without user input reads.
_STILL = np.zeros(2)
_F64 = np.dtype(np.float64)


def _kernels() -> ModuleType | None:
    """The compiled step (:mod:`.shared_autonomy_kernels`, imported on the first
    step), or None where numba is not installed or ``ACORD_BENCH_NUMPY_KERNELS`` asks for
    the Python loops. Both give the same bits."""
    return load_kernels("acord_bench.controllers.shared_autonomy_kernels")


def huber(d: np.ndarray, delta: float) -> np.ndarray:
    """Unit-slope Huber penalty of a distance: quadratic within ``delta``, linear beyond."""
    d = np.asarray(d, dtype=float)
    return np.where(d <= delta, d * d / (2.0 * delta), d - delta / 2.0)


def huber_integral(d: np.ndarray, delta: float) -> np.ndarray:
    """``integral_0^d huber(x) dx``: the error cost accrued along a straight run to the goal."""
    d = np.asarray(d, dtype=float)
    near = d**3 / (6.0 * delta)
    far = delta**2 / 6.0 + (d * d - delta**2) / 2.0 - delta * (d - delta) / 2.0
    return np.where(d <= delta, near, far)


def _times(matrix: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """``matrix @ vector`` with each entry's products added left to right from 0.0, the order
    :func:`.shared_autonomy_kernels.update` adds them in. Not numpy's ``@``: that is
    OpenBLAS's ``dgemv``, whose kernel OpenBLAS picks by the CPU (Haswell's, SkylakeX's,
    ...), and the kernels add in different orders (with or without fused multiply-adds), so
    the belief's last bits would depend on the machine (``OPENBLAS_CORETYPE=SkylakeX``
    changed every shared-autonomy episode's)."""
    x = vector.tolist()
    out = []
    for row in matrix.tolist():
        total = 0.0
        for a, b in zip(row, x, strict=True):
            total += a * b
        out.append(total)
    return np.array(out)


class SharedAutonomyController(Controller):
    """Goal-inferring assistance toward the six preset styles, blended with the user's joystick.

    Constructor arguments (cost rates per second, distances in metres-equivalent: one normalised
    style unit counts as ``JAVDANI_METRES_PER_UNIT`` m):

    - ``alpha``: the user's share of the style command (1: pure joystick, 0: pure assistance).
    - ``speed``: the tracer's x-y speed (m/s).
    - ``switch_rate``: the transition model's rate (1/s) at which a user changes goal.
    - ``cost_slope``, ``cost_switch`` (m), ``cost_constant``: Javdani's Huber constants, as
      published (2.25, 0.07, 0.2), on distances in metres-equivalent.
    - ``reference_dt``: Javdani's ACTION_APPLY_TIME (0.1 s); kept for the record: the costs
      are rates, applied over the actual control step.
    - ``belief_cap``: the most probability any goal may hold.
    - ``assist_gain``: the assistance's approach rate toward a goal (1/s in normalised units).
    - ``metres_per_unit``: how many metres of Javdani's end-effector travel one normalised
      style unit counts as when his constants are carried over (default
      ``JAVDANI_METRES_PER_UNIT``).

    The costs are Javdani's (``ada_assistance_policy``'s ``HuberAssistancePolicy``): the value
    ``V_g = kappa d + m huber_delta(d)`` and the step cost ``dt (kappa + m min(d / delta, 1))``
    (its derivative, so the cost-to-go counts one distance unit per second), distances in
    metres-equivalent (``JAVDANI_METRES_PER_UNIT``). There is no user-speed parameter: the
    user model is Javdani's, not the simulated users' (which this module does not import).
    """

    name = "shared_autonomy"
    input_kind = InputKind.JOYSTICK
    #: 2: ``assist_gain`` 1/s, fitted on the calibration persona (was 4/s, a guess)
    version = "2"

    def __init__(
        self,
        alpha: float = 0.5,
        speed: float = 0.04,
        switch_rate: float = 0.1,
        cost_slope: float = JAVDANI_SLOPE,
        cost_switch: float = JAVDANI_SWITCH_M,
        cost_constant: float = JAVDANI_CONSTANT,
        reference_dt: float = 0.1,
        belief_cap: float = 0.99,
        assist_gain: float = 1.0,
        metres_per_unit: float = JAVDANI_METRES_PER_UNIT,
    ) -> None:
        super().__init__()
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"alpha must lie in [0, 1], got {alpha}")
        if not 0.0 < belief_cap <= 1.0:
            raise ValueError(f"belief_cap must lie in (0, 1], got {belief_cap}")
        if min(switch_rate, cost_slope, cost_constant) < 0.0:
            raise ValueError("switch_rate, cost_slope and cost_constant must be >= 0")
        if min(cost_switch, reference_dt, assist_gain, speed, metres_per_unit) <= 0.0:
            raise ValueError(
                "cost_switch, reference_dt, assist_gain, speed and metres_per_unit must be > 0"
            )
        self.alpha = float(alpha)
        self.speed = float(speed)
        self.switch_rate = float(switch_rate)
        self.cost_slope = float(cost_slope)
        self.cost_switch = float(cost_switch)
        self.cost_constant = float(cost_constant)
        self.reference_dt = float(reference_dt)
        self.belief_cap = float(belief_cap)
        self.assist_gain = float(assist_gain)
        self.metres_per_unit = float(metres_per_unit)
        self._tracer: ScriptedTracer | None = None
        self._goals = np.zeros((0, 2))
        self._belief = np.zeros(0)
        self._transition = np.zeros((0, 0))
        self._transition_t = self._transition.T
        self._z_at = self._pitch_at = 0  # where obs holds the tip height and pitch (reset)
        self._goal_pairs: list[tuple[float, float]] = []
        self._assist = np.zeros(2)
        # the compiled step (made on an episode's first step; None: the Python path)
        self._step: CompiledStep | None = None
        self._step_made = False
        self._kernel: Callable[..., int] | None = None
        # Normalised style units per second that a full joystick deflection moves, per axis.
        self._unit_rate = np.ones(2)
        self._rate_pair = (1.0, 1.0)
        self._dt = 0.05
        self._low = self._span = (0.0, 1.0)  # the style axes' low ends and spans
        self._xy_scale = (1.0, 1.0)  # the action's x-y units (m/s)
        self._controls_xy = True  # the task's, read at reset

    # ------------------------------------------------------------------ episode set-up

    def reset(self, task: TaskInfo, seed: int, choice: int | None = None) -> None:
        super().reset(task, seed, choice)
        self._tracer = ScriptedTracer(
            speed=self.speed, action_scale=task.action_scale, lookahead=task.lookahead
        )
        # the task's constants, made once per task and switch rate (read-only arrays)
        known = task_constants(
            task.styles, task.action_scale, task.lookahead, float(task.control_dt), self.switch_rate
        )
        self._goals, self._goal_pairs = known.goals, list(known.goal_pairs)
        self._low, self._span, self._xy_scale = known.low, known.span, known.xy_scale
        self._dt, self._unit_rate, self._rate_pair = known.dt, known.unit_rate, known.rate_pair
        self._transition, self._transition_t = known.transition, known.transition_t
        self._z_at, self._pitch_at = known.z_at, known.pitch_at
        self._controls_xy = bool(task.controls_xy)
        n = len(self._goals)
        self._belief = np.full(n, 1.0 / n)
        self._assist = np.zeros(2)
        self._step, self._step_made = None, False

    @staticmethod
    def transition_matrix(n: int, leave: float) -> np.ndarray:
        """Row-stochastic goal transitions: stay with ``1 - leave``, spread the rest evenly."""
        return transition_matrix(n, leave)

    # ------------------------------------------------------------------ the model

    def style_of(self, obs: np.ndarray) -> np.ndarray:
        """Normalised (press, pitch) of the brush in ``obs``; press is depth, i.e. ``-z``."""
        return np.array(self._style_of(obs))

    def _style_of(self, obs: np.ndarray) -> tuple[float, float]:
        assert self.task is not None
        press = -float(obs[self._z_at])
        pitch = float(obs[self._pitch_at])
        # as StyleSpace.normalise
        return (press - self._low[0]) / self._span[0], (pitch - self._low[1]) / self._span[1]

    def _metres(self, s0: float, s1: float) -> list[float]:
        """Distance (metres-equivalent) from the style (``s0``, ``s1``) to each goal."""
        m = self.metres_per_unit
        return [
            m * math.sqrt((gx - s0) * (gx - s0) + (gy - s1) * (gy - s1))
            for gx, gy in self._goal_pairs
        ]

    def state_cost(self, style: np.ndarray) -> np.ndarray:
        """Javdani's cost rate (per second) at ``style`` per goal: kappa + m min(d/delta, 1)."""
        return np.array([self._cost_at(d) for d in self._metres(*_pair(style))])

    def value(self, style: np.ndarray) -> np.ndarray:
        """Javdani's cost-to-go: ``kappa d + m huber_delta(d)`` (the integral of the cost rate
        over the distance, i.e. at a pace of one metre-equivalent per second)."""
        return np.array([self._value_at(d) for d in self._metres(*_pair(style))])

    def _cost_at(self, d: float) -> float:
        return self.cost_constant + self.cost_slope * min(1.0, d / self.cost_switch)

    def _value_at(self, d: float) -> float:
        delta = self.cost_switch
        h = d * d / (2.0 * delta) if d <= delta else d - delta / 2.0  # huber(d, delta)
        return self.cost_constant * d + self.cost_slope * h

    def log_likelihood(self, style: np.ndarray, joystick: np.ndarray) -> np.ndarray:
        """``-(Q_g(s, u) - V_g(s))`` of the user's command for each goal (MaxEnt IOC), with
        Javdani's ``Q_g(s, u) = dt c_g(s) + V_g(s + u dt)``.

        The step's cost is charged at the current style, so a still joystick ("no change
        wanted") is evidence for the goals near it.
        """
        return np.array(self._log_likelihood(_pair(style), _pair(joystick)))

    def _log_likelihood(
        self, style: tuple[float, float], joystick: tuple[float, float]
    ) -> list[float]:
        # _metres, _cost_at and _value_at inlined, their operations in their order (a method
        # call per goal cost more than its arithmetic); test_shared_autonomy holds the two to
        # the bit.
        # Each difference is taken once and squared (x * x, the same product as before);
        # min(1.0, r) is r if r < 1.0 else 1.0 (NaN too), as the builtin decides it.
        dt, rate = self._dt, self._unit_rate
        s0, s1 = style
        u0 = s0 + joystick[0] * float(rate[0]) * dt
        u1 = s1 + joystick[1] * float(rate[1]) * dt
        m, c, slope = self.metres_per_unit, self.cost_constant, self.cost_slope
        delta = self.cost_switch
        twice, half = 2.0 * delta, delta / 2.0
        sqrt = math.sqrt
        out = []
        for gx, gy in self._goal_pairs:
            hx, hy, dx, dy = gx - s0, gy - s1, gx - u0, gy - u1
            h = m * sqrt(hx * hx + hy * hy)
            d = m * sqrt(dx * dx + dy * dy)
            r = h / delta
            cost = c + slope * (r if r < 1.0 else 1.0)
            value_here = c * h + slope * (h * h / twice if h <= delta else h - half)
            value_moved = c * d + slope * (d * d / twice if d <= delta else d - half)
            out.append(-((dt * cost + value_moved) - value_here))
        return out

    def _cap(self, belief: np.ndarray) -> np.ndarray:
        top = int(np.argmax(belief))
        if belief[top] <= self.belief_cap:
            return belief
        rest = belief.sum() - belief[top]
        out = np.empty_like(belief)
        if rest > 0.0:
            out[:] = belief * ((1.0 - self.belief_cap) / rest)
        else:
            out[:] = (1.0 - self.belief_cap) / max(len(belief) - 1, 1)
        out[top] = self.belief_cap
        return out

    def update_belief(self, style: np.ndarray, joystick: np.ndarray) -> np.ndarray:
        """One predict/update step of the discrete Bayes filter over the goals."""
        return self._update_belief(_pair(style), _pair(joystick))

    def _update_belief(
        self, style: tuple[float, float], joystick: tuple[float, float]
    ) -> np.ndarray:
        prior = _times(self._transition_t, self._belief)
        log_lik = self._log_likelihood(style, joystick)
        # Likelihoods only matter up to a common factor; shifting avoids underflow. Each
        # exponential is libm's (math.exp), not numpy's: numpy's float64 exp is its own SIMD
        # code on a CPU with AVX2 or AVX-512 (its dispatch targets X86_V3/X86_V4) and differs
        # from libm in the last bit for some inputs, so an episode's bits would depend on the
        # CPU it ran on. libm's are the same on every x86-64 machine with this glibc, and the
        # compiled step's (shared_autonomy_kernels.update) are libm's too.
        top = max(log_lik)
        likelihood = np.array([math.exp(v - top) for v in log_lik])
        return self._take_posterior(prior, likelihood)

    def _take_posterior(self, prior: np.ndarray, likelihood: np.ndarray) -> np.ndarray:
        """The belief from the predicted one and the likelihoods (both (n,) arrays)."""
        # filterpy's update (prior * likelihood, over its sum added left to right) on floats
        posterior = [p * q for p, q in zip(prior.tolist(), likelihood.tolist(), strict=True)]
        total = 0.0
        for p in posterior:
            total += p
        if not (total > 0.0 and math.isfinite(total)):  # degenerate: as filterpy does it
            # imported here, where it is used: filterpy's package import brings in most of
            # SciPy (0.7 s of CPU a worker), and a finite step never reaches this line
            from filterpy.discrete_bayes import update as bayes_update

            self._belief = self._cap(bayes_update(likelihood, prior))
            return self._belief
        belief = [p / total for p in posterior]
        if max(belief) <= self.belief_cap:  # _cap would return it as it is
            self._belief = np.array(belief)
        else:
            self._belief = self._cap(np.array(belief))
        return self._belief

    def assistance(self, style: np.ndarray) -> np.ndarray:
        """Belief-weighted joystick command that drives the style toward each goal."""
        per_goal = self.assist_gain * (self._goals - style) / self._unit_rate
        # np.clip(per_goal, -1, 1), the same min(max(x, -1), 1), at half the cost
        return _times(np.minimum(np.maximum(per_goal, -1.0), 1.0).T, self._belief)

    def _assistance(self, style: tuple[float, float]) -> np.ndarray:
        # assistance() with its elementwise steps on floats, each the IEEE operation of the
        # numpy expression in its order (gain * (goal - style), then / rate; the clip as
        # np.maximum then np.minimum decide it, NaN and -0.0 passed), the product _times's.
        gain, (r0, r1), (s0, s1) = self.assist_gain, self._rate_pair, style
        rows = []
        for gx, gy in self._goal_pairs:
            x, y = gain * (gx - s0) / r0, gain * (gy - s1) / r1
            rows.append(
                (
                    -1.0 if x < -1.0 else 1.0 if x > 1.0 else x,
                    -1.0 if y < -1.0 else 1.0 if y > 1.0 else y,
                )
            )
        return _times(np.array(rows).T, self._belief)

    def _make_step(self) -> None:
        """The compiled step (:func:`.shared_autonomy_kernels.compiled_step`), where numba is
        here and it gives the Python path's bits; the constants are read now (the first
        step of an episode) and the belief and the assistance move into its state."""
        self._step_made = True
        kernels = _kernels()
        if kernels is None:
            return
        params = (
            *self._low,
            *self._span,
            self.metres_per_unit,
            self.cost_constant,
            self.cost_slope,
            self.cost_switch,
            self._dt,
            self.assist_gain,
            *self._rate_pair,
            self.belief_cap,
            self.alpha,
        )
        step = kernels.compiled_step(
            params, self._goals, self._transition, self._z_at, self._pitch_at, self._python_update
        )
        if step is None:
            return
        step.belief[:] = self._belief
        step.assist[:] = self._assist
        self._step, self._kernel = step, kernels.step
        self._belief, self._assist = step.belief, step.assist

    def _python_update(
        self, belief: np.ndarray, style: tuple[float, float], joystick: tuple[float, float]
    ) -> tuple[np.ndarray, np.ndarray]:
        """The Python path's belief and assistance after one step from ``belief`` (on a
        copy: this controller's state is left as it is)."""
        scratch = copy.copy(self)
        scratch._belief = belief.copy()
        scratch._update_belief(style, joystick)
        return scratch._belief, scratch._assistance(style)

    # ------------------------------------------------------------------ the interface

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        assert self._tracer is not None and self.task is not None, "reset() before act()"
        # Read entry by entry (float() of a float32 entry is its float64 value, as a float64
        # copy of obs would hold it; the tracer converts what it reads itself).
        if type(obs) is not np.ndarray:
            obs = np.asarray(obs)
        if self._controls_xy:
            v0, v1 = self._tracer.xy_values(obs)
            x0, x1 = v0 / self._xy_scale[0], v1 / self._xy_scale[1]
        else:  # the env's painting policy moves x-y under this protocol
            x0 = x1 = 0.0
        if not self._step_made:
            self._make_step()
        step, kernel = self._step, self._kernel
        if step is not None and kernel is not None:
            if self._belief is not step.belief:  # set from outside since: taken in
                step.belief[:] = self._belief
                self._belief = step.belief
            raw = user_input
            if type(raw) is not np.ndarray or raw.dtype is not _F64 or raw.shape != (2,):
                raw = _STILL if raw is None else np.asarray(raw, dtype=float).reshape(2)
            action = np.empty(4, np.float32)
            if kernel(obs, raw, x0, x1, step.state, step.plan, action) == 0:
                return action
            # a degenerate posterior: filterpy's step, from the compiled prior and likelihoods
            self._take_posterior(step.prior.copy(), step.likelihood.copy())
            step.belief[:] = self._belief
            self._belief = step.belief
            step.assist[:] = _times(step.rows.T, self._belief)
            return self._action(self._joystick(user_input), (x0, x1))
        joystick = self._joystick(user_input)
        style = self._style_of(obs)
        if math.isfinite(style[0]) and math.isfinite(style[1]):
            self._update_belief(style, joystick)
            self._assist = self._assistance(style)
        return self._action(joystick, (x0, x1))

    @staticmethod
    def _joystick(user_input: UserInput) -> tuple[float, float]:
        """The user's two axes: a missing one (NaN) is no deflection; then clipped to [-1, 1]
        (as the command is)."""
        if user_input is None:
            return (0.0, 0.0)
        j0, j1 = np.asarray(user_input, dtype=float).reshape(2).tolist()
        j0, j1 = 0.0 if j0 != j0 else j0, 0.0 if j1 != j1 else j1
        return (
            -1.0 if j0 < -1.0 else 1.0 if j0 > 1.0 else j0,
            -1.0 if j1 < -1.0 else 1.0 if j1 > 1.0 else j1,
        )

    def _action(self, joystick: tuple[float, float], xy: tuple[float, float]) -> np.ndarray:
        """The blend of ``joystick`` and the assistance on the style axes after ``xy``."""
        a, (a0, a1) = self.alpha, self._assist.tolist()
        command = (a * joystick[0] + (1.0 - a) * a0, a * joystick[1] + (1.0 - a) * a1)
        # Joystick axis 0 presses in, which is a falling tip height. Each entry clipped as
        # min(max(v, -1.0), 1.0) clips it (NaN and -0.0 pass), without the two calls.
        return np.array(
            [
                -1.0 if v < -1.0 else 1.0 if v > 1.0 else v
                for v in (xy[0], xy[1], -command[0], command[1])
            ],
            dtype=np.float32,
        )

    @property
    def belief(self) -> np.ndarray:
        """The current goal belief, in the order of the presets."""
        return self._belief.copy()

    @property
    def goal_names(self) -> list[str]:
        assert self.task is not None, "reset() first"
        return self.task.styles.names()

    def diagnostics(self) -> dict[str, float | list[float]]:
        return {
            "belief": self._belief.tolist(),
            "alpha": self.alpha,
            "assist": self._assist.tolist(),
        }


def _pair(v: np.ndarray | tuple[float, float]) -> tuple[float, float]:
    return float(v[0]), float(v[1])
