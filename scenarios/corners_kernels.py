"""The compiled (numba) twin of :func:`.corners.aim_on`, the corner rule's step: the same
floating-point operations in the same order (numba's default ``fastmath=False``: no
contraction, no reassociation), on the same state array, so the same answers to the bit;
``tests/scenarios/test_corners_kernels.py`` holds the two equal on any input, and
:class:`.corners.CornerMemory` checks it against the reference on seeded paths once per
process before it uses it.

Importing this module imports numba; :mod:`.corners` does so only on the first aim, and keeps
the Python step where numba is missing or ``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)
from acord_bench.scenarios.corners import (
    AIM_AT,
    CAME_AT,
    CORNER_AT,
    COS_AT,
    HEADING_AT,
    PATH_AT,
    PRECISION_AT,
    PREVIOUS_AT,
    RELEASE_AT,
)

__all__ = ["aim"]


@njit(cache=True, nogil=True)
def _close(a0: float, a1: float, b0: float, b1: float) -> bool:
    return (((abs(a0 - b0) <= 1e-8 + 1e-5 * abs(b0)) and math.isfinite(b0)) or a0 == b0) and (
        ((abs(a1 - b1) <= 1e-8 + 1e-5 * abs(b1)) and math.isfinite(b1)) or a1 == b1
    )


@njit(cache=True, nogil=True)
def _norm(x: float, y: float) -> float:
    return math.sqrt(x * x + y * y)


@njit(cache=True, nogil=True)
def _cos(a0: float, a1: float, b0: float, b1: float) -> float:
    na, nb = _norm(a0, a1), _norm(b0, b1)
    return 1.0 if na < 1e-12 or nb < 1e-12 else (a0 * b0 + a1 * b1) / (na * nb)


@njit(cache=True, nogil=True)
def aim(state: np.ndarray, tx: float, ty: float, gx: float, gy: float) -> bool:
    """:func:`.corners.aim_on`: the point to head for from the tip (``tx``, ``ty``) toward
    the waypoint shown (``gx``, ``gy``), written at ``AIM_AT``; whether it is a remembered
    corner. ``state`` as :mod:`.corners` lays it out (float64)."""
    h = HEADING_AT
    if (
        state[h] != 0.0
        and state[CORNER_AT] == 0.0
        and not _close(gx, gy, state[h + 1], state[h + 2])
    ):
        hx, hy = state[h + 1], state[h + 2]
        ox, oy = hx - tx, hy - ty  # the way the tip was heading
        c0, c1 = ox, oy
        p = PREVIOUS_AT
        if state[PATH_AT] != 0.0 and state[p] != 0.0:
            c0, c1 = hx - state[p + 1], hy - state[p + 2]
        if _norm(ox, oy) > state[PRECISION_AT] and _cos(c0, c1, gx - hx, gy - hy) < state[COS_AT]:
            state[CORNER_AT], state[CORNER_AT + 1], state[CORNER_AT + 2] = 1.0, hx, hy
            state[CAME_AT], state[CAME_AT + 1], state[CAME_AT + 2] = 1.0, c0, c1
        state[p], state[p + 1], state[p + 2] = 1.0, hx, hy
    if state[CORNER_AT] != 0.0:
        cx, cy = state[CORNER_AT + 1], state[CORNER_AT + 2]
        passed = (
            state[RELEASE_AT] != 0.0
            and state[CAME_AT] != 0.0
            and (tx - cx) * state[CAME_AT + 1] + (ty - cy) * state[CAME_AT + 2] >= 0.0
        )
        if _norm(cx - tx, cy - ty) > state[PRECISION_AT] and not passed:
            state[AIM_AT], state[AIM_AT + 1] = cx, cy
            return True
        state[CORNER_AT] = state[CAME_AT] = 0.0
    state[h], state[h + 1], state[h + 2] = 1.0, gx, gy
    state[AIM_AT], state[AIM_AT + 1] = gx, gy
    return False
