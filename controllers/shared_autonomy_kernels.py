"""Compiled (numba) steps of :class:`.shared_autonomy.SharedAutonomyController`, with the
Python path's floating-point operations in its order (numba's default ``fastmath=False``),
so the same bits.

:func:`goal_terms` is the per-goal arithmetic: the joystick command's log-likelihood under
each goal, shifted by its largest, and each goal's clipped assistance row. :func:`update`
is a whole belief step around it: the two matrix products are the very BLAS call numpy
makes for them (``cblas_dgemv`` of the OpenBLAS numpy has loaded, called at its address
with numpy's arguments: ``matmul`` of a transposed (n, n) view times an (n,) vector and of
an (n,) vector times a C-ordered (n, 2) matrix both end in ``cblas_dgemv(RowMajor, Trans,
rows, columns, 1, a, lda, x, 1, 0, y, 1)``), the exponential is libm's ``exp``, as the
Python path's ``math.exp`` is (not numpy's float64 ``exp``: on a CPU with AVX-512 that is
numpy's own SIMD code, which differs from libm's in the last bit for about 5 % of inputs,
and an episode's bits would depend on the CPU), and the filter's sums and the
cap are numpy's and the Python floats' operations in their order. :func:`step` adds the
style read from the observation, the joystick's clean-up and the blended, clipped action.

:func:`compiled_step` checks :func:`update` against the Python path on seeded inputs once
per goal count and process (another CPU, numpy build or BLAS may give other bits: then
None, and the Python path runs), as :mod:`~acord_bench.policies.actor_kernels` does for
torch's. ``tests/controllers/test_shared_autonomy.py`` holds the two equal.

The code holds no address (the function's comes in the ``int64`` plan), so numba's cache
keeps it across processes. Importing this module imports numba; :mod:`.shared_autonomy`
does so on the first step and keeps its Python path where numba is missing or
``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, cast

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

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
#: The plan's entries: goal count, where obs holds the tip height and the pitch, the
#: address of ``cblas_dgemv``.
_N, _Z_AT, _PITCH_AT, _DGEMV = 0, 1, 2, 3
#: What :func:`update` and :func:`step` return.
DONE, DEGENERATE = 0, 1
#: CBLAS's enum values (``CblasRowMajor``, ``CblasTrans``).
_ROW_MAJOR, _TRANS = 101, 112
#: The goal counts :func:`update` serves: numpy sums fewer than 8 numbers left to right
#: (its pairwise sum unrolls from 8 on); one goal is no matrix product for numpy.
MIN_GOALS, MAX_GOALS = 2, 7

#: How numba's intrinsics emit their code: (target context, IR builder, signature, args).
Codegen = Callable[[Any, ir.IRBuilder, object, Any], Any]


@cache
def numpy_dgemv() -> int | None:
    """The address of ``cblas_dgemv`` in the OpenBLAS numpy's wheel ships and loads
    (``numpy.libs/libscipy_openblas64_*.so``, ``scipy_cblas_dgemv64_``), or None where numpy
    has another BLAS or the library is not found by that name."""
    import numpy

    folder = Path(numpy.__file__).resolve().parent.parent / "numpy.libs"
    for path in sorted(folder.glob("libscipy_openblas64_*.so")):
        try:
            function = ctypes.CDLL(str(path)).scipy_cblas_dgemv64_  # loaded: the same handle
        except (OSError, AttributeError):
            continue
        return int(ctypes.cast(function, ctypes.c_void_p).value or 0) or None
    return None


def _dgemv_typed(
    typingctx: object,
    function: object,
    rows: object,
    columns: object,
    lda: object,
    a: object,
    x: object,
    y: object,
) -> tuple[object, Codegen]:
    """Call ``cblas_dgemv(RowMajor, Trans, rows, columns, 1.0, a, lda, x, 1, 0.0, y, 1)``
    (64-bit integers) at ``function``; ``a``, ``x``, ``y`` are addresses."""
    sig = types.void(*([types.int64] * 7))

    def codegen(context: Any, builder: ir.IRBuilder, signature: object, args: Any) -> Any:
        fn_address, m, n, ld, pa, px, py = args
        i32, i64, f64 = ir.IntType(32), ir.IntType(64), ir.DoubleType()
        byte_ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(
            ir.VoidType(),
            [i32, i32, i64, i64, f64, byte_ptr, i64, byte_ptr, i64, f64] + [byte_ptr, i64],
        )
        fn = builder.inttoptr(fn_address, fnty.as_pointer())
        one = ir.Constant(i64, 1)
        builder.call(
            fn,
            [ir.Constant(i32, _ROW_MAJOR), ir.Constant(i32, _TRANS), m, n, ir.Constant(f64, 1.0)]
            + [builder.inttoptr(pa, byte_ptr), ld, builder.inttoptr(px, byte_ptr), one]
            + [ir.Constant(f64, 0.0), builder.inttoptr(py, byte_ptr), one],
        )
        return context.get_dummy_value()

    return sig, codegen


_dgemv = cast("Callable[[int, int, int, int, int, int, int], None]", intrinsic(_dgemv_typed))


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
    n, dgemv = plan[_N], plan[_DGEMV]
    dt, r0, r1, cap = state[8], state[10], state[11], state[12]
    goals_at = _P
    transition_at = goals_at + 2 * n
    belief_at = transition_at + n * n
    prior_at, likelihood_at = belief_at + n, belief_at + 2 * n
    shifted_at, rows_at = belief_at + 3 * n, belief_at + 4 * n
    assist_at = rows_at + 2 * n
    base = state.ctypes.data
    prior = state[prior_at : prior_at + n]
    prior[:] = 0.0
    # self._transition_t @ self._belief: numpy's gemv on the transposed view's memory
    _dgemv(dgemv, n, n, n, base + 8 * transition_at, base + 8 * belief_at, base + 8 * prior_at)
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
    belief = state[belief_at : belief_at + n]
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
    state[assist_at] = state[assist_at + 1] = 0.0
    # self._belief @ rows: numpy's gemv on the (n, 2) rows
    _dgemv(dgemv, n, 2, 2, base + 8 * rows_at, base + 8 * belief_at, base + 8 * assist_at)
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
    numpy's OpenBLAS is found, ``MIN_GOALS <= n <= MAX_GOALS``, and :func:`update` gives
    ``python``'s bits on probe inputs (once per goal count and process); else None."""
    function = numpy_dgemv()
    n = len(goals)
    if function is None or not MIN_GOALS <= n <= MAX_GOALS or len(params) != _P:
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
    plan = np.array([n, z_at, pitch_at, function], np.int64)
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
