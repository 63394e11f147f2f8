"""Compiled (numba) cross-section reading for :func:`.stroke_measure.measure_stroke`.

A glance samples a few hundred pixels along the cross-sections behind the brush and finds,
in each, the painted run nearest the path, then counts the red line's samples beside the
stroke laid in full. The numpy code does that in about twenty array calls, each costing more
than its arithmetic on a few hundred numbers; this loop does the same per sample. Each
sample's position is the same IEEE operations in the same order as the numpy code's
(``(x_max - x) / res - step * normal``, no fused multiply-add: numba's default
``fastmath=False``), truncated to a pixel as ``astype(np.intp)`` truncates, so every count
and every run is the numpy code's; ``tests/scenarios/test_perception.py`` holds the two
equal on random windows and sections, and ``tests/benchmark/test_episode_equivalence.py``
on whole episodes. Of the bare samples' mean offset the loop makes each sample's term, as the
numpy code's arrays do (``(j - mid) * bare``); their sum and the small matrix product stay in
numpy, in :mod:`.stroke_measure`, so their rounding is the numpy code's.

Importing this module imports numba; :mod:`.stroke_measure` does so on the first glance and
falls back to its numpy code when numba is missing or ``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def read_sections(
    paint: np.ndarray,
    template: np.ndarray,
    with_template: bool,
    x_max: float,
    y_max: float,
    res: float,
    centres: np.ndarray,
    normals: np.ndarray,
    half: int,
    limit: int,
    margin: float,
) -> tuple[int, np.ndarray, int, np.ndarray, int, int, int]:
    """Read the sections (``centres``, ``normals`` ``(k, 2)``) of a boolean ``paint`` raster,
    ``2 * half + 1`` samples each, one pixel apart, the middle one at the centre.

    In each of the first ``limit`` sections that hold paint it takes the painted run nearest
    the middle sample (of two as near, the one before it); those laid in full are the runs
    at least 3/4 of the second longest. Returns how many sections found paint, the rows of
    those laid in full and the sum of their run lengths (samples), and with
    ``with_template`` (``template`` on ``paint``'s grid), of the red samples within
    ``margin`` pixels of each laid run, each bare one's offset from the run's middle
    (``(laid, samples)``, 0 where none), and the red, bare and red-seeing section counts.
    """
    k = centres.shape[0]
    n = 2 * half + 1
    h, w = paint.shape
    flat_paint = paint.ravel()
    flat = np.zeros((k, n), np.intp)
    inside = np.zeros((k, n), np.bool_)
    painted = np.zeros((k, n), np.bool_)
    runs = np.zeros((limit, 3), np.int64)
    found = 0
    mid = n // 2
    for s in range(k):
        if found == limit:
            break
        r0 = (x_max - centres[s, 0]) / res
        c0 = (y_max - centres[s, 1]) / res
        nr = normals[s, 0]
        nc = normals[s, 1]
        for j in range(n):
            step = float(j - half)
            r = r0 - step * nr
            c = c0 - step * nc
            if r >= 0.0 and r < h and c >= 0.0 and c < w:
                f = int(r) * w + int(c)  # truncation is floor inside
                flat[s, j] = f
                inside[s, j] = True
                painted[s, j] = flat_paint[f]
        before = -1  # the nearest painted sample at or before the middle
        for j in range(mid, -1, -1):
            if painted[s, j]:
                before = j
                break
        after = -1  # and at or after it
        for j in range(mid, n):
            if painted[s, j]:
                after = j
                break
        if before < 0 and after < 0:
            continue
        hit = before if before >= 0 and (after < 0 or mid - before <= after - mid) else after
        start = hit
        while start > 0 and painted[s, start - 1]:
            start -= 1
        stop = hit + 1
        while stop < n and painted[s, stop]:
            stop += 1
        runs[found, 0] = s
        runs[found, 1] = start
        runs[found, 2] = stop
        found += 1
    laid = np.zeros(limit, np.bool_)
    offsets = np.zeros((0, n), np.float64)
    if found == 0:
        return 0, np.zeros(0, np.int64), 0, offsets, 0, 0, 0
    lengths = np.empty(found, np.int64)
    for i in range(found):
        lengths[i] = runs[i, 2] - runs[i, 1]
    ordered = np.sort(lengths)
    ref = ordered[found - 2] if found > 1 else ordered[0]
    n_laid = 0
    laid_sum = 0
    for i in range(found):
        if lengths[i] >= 0.75 * ref:
            laid[i] = True
            n_laid += 1
            laid_sum += lengths[i]
    rows = np.empty(n_laid, np.int64)
    k = 0
    for i in range(found):
        if laid[i]:
            rows[k] = runs[i, 0]
            k += 1
    if not with_template:
        return found, rows, laid_sum, offsets, 0, 0, 0
    flat_template = template.ravel()
    offsets = np.empty((n_laid, n), np.float64)
    total = n_bare = line_seen = 0
    row = 0
    for i in range(found):
        if not laid[i]:
            continue
        s = runs[i, 0]
        lo = runs[i, 1] - margin
        hi = runs[i, 2] + margin
        mid = 0.5 * (lo + hi - 1.0)
        seen_here = False
        for j in range(n):
            bare = 0.0
            if inside[s, j] and flat_template[flat[s, j]] and j >= lo and j < hi:
                total += 1
                seen_here = True
                if not painted[s, j]:
                    bare = 1.0
                    n_bare += 1
            offsets[row, j] = (j - mid) * bare
        line_seen += int(seen_here)
        row += 1
    return found, rows, laid_sum, offsets, total, n_bare, line_seen


__all__ = ["read_sections"]
