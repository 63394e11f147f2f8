"""Compiled (numba) arithmetic of the dynamic arm's drive (:mod:`.arm_dynamics`): the plan's
part of every physics step's joint gains, the numpy expression it stands in for computed
element by element with the same operations in the same order (numba's default
``fastmath=False``: no fused multiply-add), so the same bits;
``tests/scenarios/test_arm_dynamics.py`` holds the two equal. The mass matrix's product stays
numpy's (its BLAS routine sums in its own order).

Importing this module imports numba; :mod:`.arm_dynamics` does so only on the first control
step, and falls back to numpy where numba is missing or ``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)


@njit(cache=True, nogil=True)
def plan_gains(
    start: np.ndarray, end: np.ndarray, fractions: np.ndarray, kp: float, kd: float, dt: float
) -> np.ndarray:
    """``kp * (start + fractions[:, None] * (end - start)) + kd * ((end - start) / dt)``:
    row i the plan's stiffness and damping terms at physics step i of a control step."""
    n, m = len(fractions), len(start)
    out = np.empty((n, m))
    for j in range(m):
        step = end[j] - start[j]
        rate = kd * (step / dt)
        for i in range(n):
            out[i, j] = kp * (start[j] + fractions[i] * step) + rate
    return out
