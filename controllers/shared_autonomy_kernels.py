"""Compiled (numba) steps of :class:`.shared_autonomy.SharedAutonomyController`, with the
Python path's floating-point operations in its order (numba's default ``fastmath=False``),
so the same bits.

:func:`goal_terms` is the per-goal arithmetic: the joystick command's log-likelihood under
each goal, shifted by its largest, and each goal's clipped assistance row. :func:`update`
is a whole belief step around it: the two matrix products add each entry's products left
to right from 0.0, as the Python path's ``_times`` does (not numpy's ``@``, OpenBLAS's
``dgemv``, whose kernel and so whose order of additions OpenBLAS picks by the CPU), the
exponential is libm's ``exp``, as the Python path's ``math.exp`` is (not numpy's float64
``exp``: on a CPU with AVX-512 that is numpy's own SIMD code, which differs from libm's in
the last bit for about 5 % of inputs), and the filter's sums and the cap are numpy's and
the Python floats' operations in their order: so an episode's bits do not depend on the
machine. :func:`step` adds the style read from the observation, the joystick's clean-up and
the blended, clipped action.

:func:`compiled_step` checks :func:`update` against the Python path on seeded inputs once
per goal count and process (another CPU or numba build may give other bits: then None,
and the Python path runs), as :mod:`~acord_bench.policies.actor_kernels` does for
torch's. ``tests/controllers/test_shared_autonomy.py`` holds the two equal.

Importing this module imports numba; :mod:`.shared_autonomy`
does so on the first step and keeps its Python path where numba is missing or
``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)

#: The scalars at the head of a step's state, in this order (see :func:`compiled_step`).
PARAMS = (
    "low0",
    "low1",
    "span0",
    "span1",
    "metres",
    "constant",
    "slope",
    "delta",
    "dt",
    "gain",
    "rate0",
    "rate1",
    "cap",
    "alpha",
)
_P = len(PARAMS)
#: The plan's entries: goal count, where obs holds the tip height and the pitch.
_N, _Z_AT, _PITCH_AT = 0, 1, 2
#: What :func:`update` and :func:`step` return.
DONE, DEGENERATE = 0, 1
#: The goal counts :func:`update` serves: numpy sums fewer than 8 numbers left to right
#: (its pairwise sum unrolls from 8 on; the cap's sum is numpy's); one goal leaves the cap
#: no other goal to share the rest.
MIN_GOALS, MAX_GOALS = 2, 7


@njit(cache=True, nogil=True)
def goal_terms(
    goals: np.ndarray,
    s0: float,
    s1: float,
    u0: float,
    u1: float,
    metres: float,
    constant: float,
    slope: float,
    delta: float,
    dt: float,
    gain: float,
    r0: float,
    r1: float,
    shifted: np.ndarray,
    rows: np.ndarray,
) -> None:
    """For each goal (a row of ``goals``) at style (s0, s1) and the commanded style (u0, u1):
    the log-likelihood less the largest (``max`` as Python's builtin picks it: the first
    unless a later one is greater) into ``shifted``, and ``gain * (goal - style) / rate``
    clipped to [-1, 1] (NaN and -0.0 kept) into ``rows``."""
    twice, half = 2.0 * delta, delta / 2.0
    n = goals.shape[0]
    for i in range(n):
        gx, gy = goals[i, 0], goals[i, 1]
        hx, hy, dx, dy = gx - s0, gy - s1, gx - u0, gy - u1
        h = metres * math.sqrt(hx * hx + hy * hy)
        d = metres * math.sqrt(dx * dx + dy * dy)
        r = h / delta
        cost = constant + slope * (r if r < 1.0 else 1.0)
        value_here = constant * h + slope * (h * h / twice if h <= delta else h - half)
        value_moved = constant * d + slope * (d * d / twice if d <= delta else d - half)
        shifted[i] = -((dt * cost + value_moved) - value_here)
        x, y = gain * (gx - s0) / r0, gain * (gy - s1) / r1
        rows[i, 0] = -1.0 if x < -1.0 else 1.0 if x > 1.0 else x
        rows[i, 1] = -1.0 if y < -1.0 else 1.0 if y > 1.0 else y
    top = shifted[0]
    for i in range(1, n):
        if shifted[i] > top:
            top = shifted[i]
    for i in range(n):
        shifted[i] = shifted[i] - top


@njit(cache=True, nogil=True)
def update(state: np.ndarray, plan: np.ndarray, s0: float, s1: float, j0: float, j1: float) -> int:
    """One belief step at style (s0, s1) under the (clean) joystick (j0, j1), in ``state``
    (laid out as :func:`compiled_step` says): the prior, the shifted log-likelihoods and
    their exponentials, the new belief (capped) and the assistance. :data:`DEGENERATE`
    where the posterior's total is not positive and finite (the belief then left to the
    Python path, from the prior and the likelihoods here), else :data:`DONE`."""
    n = plan[_N]
    dt, r0, r1, cap = state[8], state[10], state[11], state[12]
    goals_at = _P
    transition_at = goals_at + 2 * n
    belief_at = transition_at + n * n
    prior_at, likelihood_at = belief_at + n, belief_at + 2 * n
    shifted_at, rows_at = belief_at + 3 * n, belief_at + 4 * n
    assist_at = rows_at + 2 * n
    transition = state[transition_at:belief_at].reshape((n, n))
    belief = state[belief_at : belief_at + n]
    prior = state[prior_at : prior_at + n]
    for i in range(n):  # transition.T @ belief, each entry's products left to right from 0.0
        total = 0.0
        for j in range(n):
            total += transition[j, i] * belief[j]
        prior[i] = total
    u0 = s0 + j0 * r0 * dt
    u1 = s1 + j1 * r1 * dt
    shifted = state[shifted_at : shifted_at + n]
    rows = state[rows_at : rows_at + 2 * n].reshape((n, 2))
    goals = state[goals_at:transition_at].reshape((n, 2))
    metres, constant, slope, delta, gain = state[4], state[5], state[6], state[7], state[9]
    goal_terms(
        goals, s0, s1, u0, u1, metres, constant, slope, delta, dt, gain, r0, r1, shifted, rows
    )
    likelihood = state[likelihood_at : likelihood_at + n]
    total = 0.0
    for i in range(n):
        likelihood[i] = math.exp(shifted[i])
        belief[i] = prior[i] * likelihood[i]  # the posterior, for now
        total += belief[i]
    if not (total > 0.0 and math.isfinite(total)):
        return DEGENERATE
    top = 0
    for i in range(n):
        belief[i] = belief[i] / total
        if belief[i] > belief[top]:
            top = i
    if belief[top] > cap:  # as _cap: np.argmax's first largest, numpy's sum left to right
        whole = 0.0
        for i in range(n):
            whole += belief[i]
        rest = whole - belief[top]
        if rest > 0.0:
            factor = (1.0 - cap) / rest
            for i in range(n):
                belief[i] = belief[i] * factor
        else:
            for i in range(n):
                belief[i] = (1.0 - cap) / (n - 1)
        belief[top] = cap
    for k in range(2):  # belief @ rows, each entry's products left to right from 0.0
        total = 0.0
        for j in range(n):
            total += rows[j, k] * belief[j]
        state[assist_at + k] = total
    return DONE


@njit(cache=True, nogil=True)
def step(
    obs: np.ndarray,
    joystick: np.ndarray,
    x: float,
    y: float,
    state: np.ndarray,
    plan: np.ndarray,
    action: np.ndarray,
) -> int:
    """The controller's step on ``obs`` and the raw ``joystick`` (two numbers), the x-y
    command (``x``, ``y``) given: the style read from ``obs`` as ``StyleSpace.normalise``
    does, the joystick's NaN made 0 and clipped, :func:`update` where the style is finite,
    and the action ``(x, y, -c0, c1)`` (``c`` the blend of the joystick and the
    assistance), each clipped to [-1, 1], into the float32 ``action``. :data:`DEGENERATE`
    (``action`` not written) where :func:`update` says so."""
    j0, j1 = joystick[0], joystick[1]
    j0, j1 = 0.0 if j0 != j0 else j0, 0.0 if j1 != j1 else j1
    j0 = -1.0 if j0 < -1.0 else 1.0 if j0 > 1.0 else j0
    j1 = -1.0 if j1 < -1.0 else 1.0 if j1 > 1.0 else j1
    press, pitch = -float(obs[plan[_Z_AT]]), float(obs[plan[_PITCH_AT]])
    s0, s1 = (press - state[0]) / state[2], (pitch - state[1]) / state[3]
    finite = math.isfinite(s0) and math.isfinite(s1)
    if finite and update(state, plan, s0, s1, j0, j1) != DONE:
        return DEGENERATE
    n = plan[_N]
    assist_at = _P + 8 * n + n * n
    a = state[13]
    c0 = a * j0 + (1.0 - a) * state[assist_at]
    c1 = a * j1 + (1.0 - a) * state[assist_at + 1]
    values = (x, y, -c0, c1)
    for i in range(4):
        v = values[i]
        action[i] = -1.0 if v < -1.0 else 1.0 if v > 1.0 else v
    return DONE


@dataclass(frozen=True)
class CompiledStep:
    """A controller's compiled step: its ``state`` (the :data:`PARAMS`, the goals, the
    transition matrix, then belief, prior, likelihoods, shifted log-likelihoods, assistance
    rows and the assistance, float64) and ``plan``, and views of the parts the Python path
    reads and writes."""

    state: np.ndarray
    plan: np.ndarray
    belief: np.ndarray
    prior: np.ndarray
    likelihood: np.ndarray
    rows: np.ndarray
    assist: np.ndarray

    def update(self, style: tuple[float, float], joystick: tuple[float, float]) -> int:
        """:func:`update` at ``style`` under the clean ``joystick``."""
        return update(self.state, self.plan, style[0], style[1], joystick[0], joystick[1])

    @classmethod
    def on(cls, state: np.ndarray, plan: np.ndarray) -> CompiledStep:
        """The step on ``state`` (laid out as :func:`compiled_step` lays it, for the goal
        count ``plan[0]``) with the views of its parts."""
        n = int(plan[0])
        at = _P + 2 * n + n * n
        return cls(
            state,
            plan,
            state[at : at + n],
            state[at + n : at + 2 * n],
            state[at + 2 * n : at + 3 * n],
            state[at + 4 * n : at + 6 * n].reshape(n, 2),
            state[at + 6 * n : at + 6 * n + 2],
        )

    def copy(self) -> CompiledStep:
        """A step of its own, as this one is now: its state copied (the plan, never
        written, shared)."""
        return CompiledStep.on(self.state.copy(), self.plan)


#: Python's belief step: (belief before, style, joystick) to (belief, assistance) after.
PythonUpdate = Callable[
    [np.ndarray, tuple[float, float], tuple[float, float]], tuple[np.ndarray, np.ndarray]
]

#: Goal counts whose compiled step gave the Python path's bits on the probe inputs in this
#: process, and those whose step did not.
_PROBED: dict[int, bool] = {}


def compiled_step(
    params: Sequence[float],
    goals: np.ndarray,
    transition: np.ndarray,
    z_at: int,
    pitch_at: int,
    python: PythonUpdate,
) -> CompiledStep | None:
    """The compiled step of a controller with these :data:`PARAMS`, ``goals`` ((n, 2)),
    ``transition`` ((n, n), C order), reading obs at ``z_at`` and ``pitch_at``, where
    ``MIN_GOALS <= n <= MAX_GOALS`` and :func:`update` gives
    ``python``'s bits on probe inputs (once per goal count and process); else None."""
    n = len(goals)
    if not MIN_GOALS <= n <= MAX_GOALS or len(params) != _P:
        return None
    goals = np.ascontiguousarray(goals, dtype=np.float64)
    transition = np.ascontiguousarray(transition, dtype=np.float64)
    if goals.shape != (n, 2) or transition.shape != (n, n):
        return None
    # a step made before of the same constants (their bits: -0.0 is not 0.0 here) and
    # passed its probe: a copy of it as made
    key = (np.array(params, np.float64).tobytes(), goals.tobytes(), transition.tobytes())
    key += (z_at, pitch_at)
    made = _MADE.get(key)
    if made is not None and _PROBED.get(n):
        return made.copy()
    state = np.zeros(_P + 8 * n + n * n + 2)
    state[:_P] = params
    state[_P : _P + 2 * n] = goals.reshape(-1)
    at = _P + 2 * n + n * n
    state[_P + 2 * n : at] = transition.reshape(-1)
    state[at : at + n] = 1.0 / n
    plan = np.array([n, z_at, pitch_at], np.int64)
    compiled = CompiledStep.on(state, plan)
    if n not in _PROBED:
        _PROBED[n] = _agrees(compiled, python)
    if not _PROBED[n]:
        return None
    if len(_MADE) >= 32:
        _MADE.pop(next(iter(_MADE)))
    _MADE[key] = compiled.copy()  # as made, never stepped
    return compiled


#: Steps :func:`compiled_step` made, as made, by their constants (a shared-autonomy
#: controller is made afresh every episode of a sweep, with the same constants).
_MADE: dict[tuple[bytes | int, ...], CompiledStep] = {}


def _agrees(compiled: CompiledStep, python: PythonUpdate) -> bool:
    """Whether ``compiled.update`` gives ``python``'s belief and assistance bits on seeded
    beliefs (spread, and near one goal, where the cap acts), styles and joysticks (its
    state restored after)."""
    saved = compiled.state.copy()
    rng = np.random.default_rng(20240611)
    n = len(compiled.belief)
    try:
        for case in range(48):
            belief = rng.random(n) ** (1 + case % 4 * 6)  # ever more on one goal
            belief /= belief.sum()
            style = (float(rng.uniform(-0.5, 1.5)), float(rng.uniform(-0.5, 1.5)))
            joystick = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)))
            compiled.belief[:] = belief
            if compiled.update(style, joystick) != DONE:
                continue
            expected, assist = python(belief, style, joystick)
            if expected.tobytes() != compiled.belief.tobytes():
                return False
            if assist.tobytes() != compiled.assist.tobytes():
                return False
    finally:
        compiled.state[:] = saved
    return True
