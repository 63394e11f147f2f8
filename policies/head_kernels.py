"""Compiled (numba) twins of the policy command's per-step work
(:class:`.head_command.PolicyCommand`): the frame, the cap and the filter in one call
(:func:`command`), and the two libm lengths it takes, ``np.hypot`` of two float64 numbers and
of two float32 numbers (:func:`hypot64`, :func:`hypot32`, for the Python path).

Why: a ``waypoint``-frame, capped, filtered policy's command is some forty float operations
and two lengths; in Python each rounding to float32 and each length is a call (numpy's ufunc
on two Python floats costs about 1 us, most of it making and reading 0-d arrays), in one
compiled call they cost a few hundred nanoseconds. The lengths are the same C functions
numpy calls (``hypot``, ``hypotf``: numba calls the platform's libm, as numpy's
``npy_hypot`` does); the arithmetic is the Python path's IEEE operations in its order (no
fast-math: no contraction, no reassociation). ``tests/policies/test_head_kernels.py`` holds
the lengths equal to ``np.hypot`` to the bit, infinities, NaN and signed zeros included, and
``tests/policies/test_head.py`` the command equal to the array steps and to the Python path.
Importing this module imports numba; :mod:`.head_command` does so on the first command it
makes, and keeps its Python path where numba is missing or ``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)

__all__ = ["command", "hypot32", "hypot64"]


@njit(cache=True, nogil=True)
def hypot64(x: float, y: float) -> float:
    """``float(np.hypot(x, y))`` of two float64 numbers."""
    return math.hypot(x, y)


@njit(cache=True, nogil=True)
def hypot32(x: float, y: float) -> float:
    """``float(np.hypot(np.float32(x), np.float32(y)))``: the float32 length (``hypotf``)
    of two float32 values, given and returned as floats."""
    return float(math.hypot(np.float32(x), np.float32(y)))


@njit(cache=True, nogil=True)
def command(
    a0: float,
    a1: float,
    a2: float,
    a3: float,
    r0: float,
    r1: float,
    p0: float,
    p1: float,
    p2: float,
    p3: float,
    waypoint: bool,
    capped: bool,
    cap: float,
    cap_sq: float,
    filtering: bool,
    beta: float,
    rest: float,
    axes: int,
    shorter: float,
) -> tuple[float, float, float, float]:
    """:meth:`.head_command.PolicyCommand.values` after the clip, in one call: the clipped
    action ``a``, the observation's first waypoint offset ``r`` and previous command ``p``
    (floats); the frame (``waypoint``), the cap (``capped``: ``cap``, ``cap_sq`` its test),
    the filter (``filtering``: its float32 factors ``beta`` and ``rest``, on the entries of
    the bits of ``axes``), and the frame's shortening test ``shorter``. Its float64 and
    float32 operations in its order (float32 values as float64, each float32 result rounded
    once)."""
    if waypoint:
        dist = math.hypot(r0, r1)
        al0, al1 = (1.0, 0.0) if dist < 1e-12 else (r0 / dist, r1 / dist)
        x = a0 * al0 + a1 * -al1
        y = a0 * al1 + a1 * al0
        if not x * x + y * y < shorter:
            speed = math.hypot(x, y)
            if speed > 1.0:
                x, y = x / speed, y / speed
        a0, a1 = float(np.float32(x)), float(np.float32(y))
    if capped and not a0 * a0 + a1 * a1 < cap_sq:
        speed32 = float(math.hypot(np.float32(a0), np.float32(a1)))
        if not speed32 <= cap:
            factor = float(np.float32(cap / speed32))
            a0, a1 = float(np.float32(a0 * factor)), float(np.float32(a1 * factor))
    if filtering:
        if axes & 1:
            a0 = _filtered(p0, a0, beta, rest)
        if axes & 2:
            a1 = _filtered(p1, a1, beta, rest)
        if axes & 4:
            a2 = _filtered(p2, a2, beta, rest)
        if axes & 8:
            a3 = _filtered(p3, a3, beta, rest)
    return a0, a1, a2, a3


@njit(cache=True, nogil=True)
def _filtered(previous: float, value: float, beta: float, rest: float) -> float:
    """``beta * previous + rest * value`` in float32 (``previous`` rounded to float32 first)."""
    p = float(np.float32(previous))
    return float(np.float32(float(np.float32(beta * p)) + float(np.float32(rest * value))))
