"""Compiled (numba) per-step bookkeeping of :class:`.waypoints.WaypointTracker`: the next
waypoint moved on past those the tip reaches or passes, and every waypoint within the
tolerance marked reached, with the same floating-point operations as the Python methods
(numba's default ``fastmath=False``), so the same answers; ``tests/scenarios/test_world.py``
holds the two equal. Where the Python code looks only at the waypoints in the grid cells near
the tip, this looks at every waypoint not reached yet (a few hundred comparisons): the same
set, since a waypoint within the tolerance always lies in one of those cells.

Importing this module imports numba; :mod:`.waypoints` does so only on the first update, and
falls back to Python where numba is missing or ``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)


@njit(cache=True, nogil=True)
def update(
    table: np.ndarray,
    reached: np.ndarray,
    index: int,
    tx: float,
    ty: float,
    tolerance: float,
    near: float,
    tolerance_sq: float,
) -> tuple[int, int]:
    """:meth:`.waypoints.WaypointTracker.advance` then ``mark_reached`` for a tip at (tx,
    ty): the new next index and how many waypoints were newly reached (``reached`` marked
    in place). ``table``'s rows: the waypoints' x and y, the pass normals' x and y."""
    xs, ys, nxs, nys = table[0], table[1], table[2], table[3]
    n = len(xs)
    i = index
    while i < n:
        ox, oy = tx - xs[i], ty - ys[i]
        dist = math.sqrt(ox * ox + oy * oy)
        if dist <= tolerance:
            i += 1
            continue
        if i + 1 < n and dist <= near and ox * nxs[i] + oy * nys[i] > 0.0:
            i += 1  # passed it
            continue
        break
    count = 0
    if math.isfinite(tx) and math.isfinite(ty):
        for k in range(n):
            if not reached[k]:
                dx, dy = xs[k] - tx, ys[k] - ty
                if dx * dx + dy * dy <= tolerance_sq:
                    reached[k] = True
                    count += 1
    return i, count
