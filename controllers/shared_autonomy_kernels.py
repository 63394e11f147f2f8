"""Compiled (numba) per-goal arithmetic of :class:`.shared_autonomy.SharedAutonomyController`:
the joystick command's log-likelihood under each goal, shifted by its largest, and each
goal's clipped assistance row, with the Python methods' floating-point operations in their
order (numba's default ``fastmath=False``), so the same bits; the matrix products and the
exponential stay numpy's, as in the Python path. ``tests/controllers/test_shared_autonomy.py``
holds the two equal.

Importing this module imports numba; :mod:`.shared_autonomy` does so on the first step and
keeps its Python loops where numba is missing or ``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)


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
