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

import math

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)

#: Veltkamp's splitting constant for doubles, 2**27 + 1.
_SPLIT = 134217729.0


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
    The rasters are read by row and column: a window that is a view into a larger raster
    (:func:`.eye_kernels.glance_read_around`) reads as a copy of it would.
    """
    k = centres.shape[0]
    n = 2 * half + 1
    h, w = paint.shape
    at_row = np.zeros((k, n), np.intp)
    at_col = np.zeros((k, n), np.intp)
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
                ri, ci = int(r), int(c)  # truncation is floor inside
                at_row[s, j], at_col[s, j] = ri, ci
                inside[s, j] = True
                painted[s, j] = paint[ri, ci]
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
            if inside[s, j] and template[at_row[s, j], at_col[s, j]] and j >= lo and j < hi:
                total += 1
                seen_here = True
                if not painted[s, j]:
                    bare = 1.0
                    n_bare += 1
            offsets[row, j] = (j - mid) * bare
        line_seen += int(seen_here)
        row += 1
    return found, rows, laid_sum, offsets, total, n_bare, line_seen


@njit(cache=True, nogil=True)
def trail_grid(
    ring: np.ndarray,
    head: int,
    count: int,
    sections: int,
    spacing: float,
    skip: float,
    reach: float,
    still_path: float,
) -> tuple[bool, int, np.ndarray, np.ndarray]:
    """The grid of :func:`.stroke_measure.sections_behind` along a ring of brush positions
    (``ring`` rows x, y and the segment's length: Python's ``math.hypot`` from that position
    to the one before it, measured as they came; the newest at row ``head``, ``count``
    positions seen in all): the walk from the brush back summing them in the same order, the
    clamped grid points and each section's heading before its norm (which the caller takes
    with Python's ``math.hypot``, the walk's). Returns whether the brush is still (less than
    ``still_path`` behind it), the number of sections, the ``(n + 2, 2)`` grid and the
    ``(n, 2)`` headings; for a still brush, its sections' centres and normals instead (all
    ``sections`` of them at the brush, normal to y)."""
    cap = ring.shape[0]
    m = min(count, cap)
    arc = np.empty(m, np.float64)
    arc[0] = 0.0
    walked = 1
    total = 0.0
    for k in range(1, m):
        total = total + ring[(head - k + 1) % cap, 2]
        arc[k] = total
        walked = k + 1
        if total >= reach:
            break
    if total < still_path:  # the sections all at the brush, normal to y
        centres = np.empty((sections, 2), np.float64)
        normals = np.empty((sections, 2), np.float64)
        for j in range(sections):
            centres[j, 0], centres[j, 1] = ring[head, 0], ring[head, 1]
            normals[j, 0], normals[j, 1] = 0.0, 1.0
        return True, sections, centres, normals
    n = 0
    for j in range(sections):
        if skip + spacing * j <= total:
            n += 1
        elif spacing >= 0.0:
            break
    n = n or 1
    grid = np.empty((n + 2, 2), np.float64)
    i, last = 1, walked - 1
    for j in range(n + 2):
        d = skip + (j - 1) * spacing
        if d < 0.0:
            d = 0.0
        if total < d:
            d = total
        while i < last and arc[i] < d:
            i += 1
        a0 = arc[i - 1]
        length = arc[i] - a0
        f = (d - a0) / length if length > 0.0 else 0.0
        p, q = (head - i + 1) % cap, (head - i) % cap
        x0, y0, x1, y1 = ring[p, 0], ring[p, 1], ring[q, 0], ring[q, 1]
        grid[j, 0] = x0 + f * (x1 - x0)
        grid[j, 1] = y0 + f * (y1 - y0)
    heads = np.empty((n, 2), np.float64)
    for j in range(n):
        heads[j, 0] = grid[j, 0] - grid[j + 2, 0]
        heads[j, 1] = grid[j, 1] - grid[j + 2, 1]
    return False, n, grid, heads


@njit(cache=True, nogil=True)
def trail_sections(
    grid: np.ndarray, heads: np.ndarray, norms: np.ndarray, cos_turn: float
) -> tuple[np.ndarray, np.ndarray]:
    """The sections' centres and unit normals from :func:`trail_grid`'s grid and headings and
    the headings' norms, up to the first turn past ``cos_turn`` (as
    :func:`.stroke_measure.sections_behind` makes them)."""
    n = heads.shape[0]
    centres = np.empty((n, 2), np.float64)
    normals = np.empty((n, 2), np.float64)
    k = 0
    fx = fy = 0.0
    for j in range(n):
        hx, hy = heads[j, 0], heads[j, 1]
        norm = norms[j]
        if norm > 1e-12:
            hx, hy = hx / norm, hy / norm
        else:
            hx, hy = 1.0, 0.0
        if j == 0:
            fx, fy = hx, hy
        elif hx * fx + hy * fy < cos_turn:
            break
        centres[k, 0] = grid[j + 1, 0]
        centres[k, 1] = grid[j + 1, 1]
        normals[k, 0] = -hy
        normals[k, 1] = hx
        k += 1
    return centres[:k], normals[:k]


@njit(cache=True, nogil=True)
def read_trail(
    grid: np.ndarray,
    heads: np.ndarray,
    norms: np.ndarray,
    cos_turn: float,
    paint: np.ndarray,
    template: np.ndarray,
    with_template: bool,
    x_max: float,
    y_max: float,
    res: float,
    half: int,
    limit: int,
    margin: float,
) -> tuple[np.ndarray, int, np.ndarray, int, np.ndarray, int, int, int]:
    """:func:`trail_sections` then :func:`read_sections` on them, in one call: the sections'
    normals, then what :func:`read_sections` returns."""
    centres, normals = trail_sections(grid, heads, norms, cos_turn)
    found, rows, laid_sum, offsets, total, n_bare, line_seen = read_sections(
        paint, template, with_template, x_max, y_max, res, centres, normals, half, limit, margin
    )
    return normals, found, rows, laid_sum, offsets, total, n_bare, line_seen


@njit(cache=True, nogil=True)
def py_hypot(x: float, y: float) -> float:
    """Python's ``math.hypot(x, y)`` as CPython 3.10 and 3.11 compute it, to the bit: the
    larger magnitude's power of two scales both (or, below 2**-1023, a division by it),
    each scaled value is split in halves (Veltkamp) so its square is a sum of exact
    products, the squares are summed with three compensations (Neumaier) from 1.0, and the
    square root gets one differential correction. Another CPython computes it otherwise
    (3.12 on: fused products); :func:`.brush_trail.hypot_twin_holds` checks this one
    against the running Python's before a glance uses it."""
    a, b = abs(x), abs(y)
    m = 0.0
    if a > m:
        m = a
    if b > m:
        m = b
    if math.isinf(m):
        return m
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if m == 0.0:
        return m
    e = math.frexp(m)[1]
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    if e < -1023:  # the scale would overflow: divide by the larger instead
        for k in range(2):
            v = (a if k == 0 else b) / m
            v = v * v
            old = csum
            csum += v
            frac1 += (old - csum) + v
        return m * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -e)
    for k in range(2):
        v = (a if k == 0 else b) * scale
        t = v * _SPLIT
        hi = t - (t - v)
        lo = v - hi
        v = hi * hi
        old = csum
        csum += v
        frac1 += (old - csum) + v
        v = 2.0 * hi * lo
        old = csum
        csum += v
        frac2 += (old - csum) + v
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * _SPLIT
    hi = t - (t - h)
    lo = h - hi
    v = -hi * hi
    old = csum
    csum += v
    frac1 += (old - csum) + v
    v = -2.0 * hi * lo
    old = csum
    csum += v
    frac2 += (old - csum) + v
    v = -lo * lo
    old = csum
    csum += v
    frac3 += (old - csum) + v
    v = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + v / (2.0 * h)) / scale


@njit(cache=True, nogil=True)
def py_hypots(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """:func:`py_hypot` of each pair (the twin's check and its tests)."""
    out = np.empty(x.shape[0], np.float64)
    for i in range(x.shape[0]):
        out[i] = py_hypot(x[i], y[i])
    return out


@njit(cache=True, nogil=True)
def glance_ring(
    ring: np.ndarray,
    head: int,
    count: int,
    pending: np.ndarray,
    n_pending: int,
    sections: int,
    spacing: float,
    skip: float,
    reach: float,
    still_path: float,
    cos_turn: float,
    paint: np.ndarray,
    template: np.ndarray,
    with_template: bool,
    x_max: float,
    y_max: float,
    res: float,
    half: int,
    limit: int,
    margin: float,
) -> tuple[int, int, np.ndarray, int, np.ndarray, int, np.ndarray, int, int, int]:
    """A whole glance in one call: the ``n_pending`` positions of ``pending`` put into the
    ring after row ``head`` (each with its segment's length, :func:`py_hypot`, as
    ``BrushTrail.flush`` takes Python's), :func:`trail_grid`, the headings' norms
    (:func:`py_hypot`) and :func:`trail_sections`, or a still brush's sections, then
    :func:`read_sections`. Returns the ring's new head row and count, the sections'
    normals, then what :func:`read_sections` returns."""
    cap = ring.shape[0]
    last = head
    for i in range(n_pending):
        x, y = pending[i, 0], pending[i, 1]
        h = last + 1
        if h == cap:
            h = 0
        if count:
            ring[h, 2] = py_hypot(ring[last, 0] - x, ring[last, 1] - y)
        ring[h, 0], ring[h, 1] = x, y
        last = h
        count += 1
    still, _, grid, heads = trail_grid(
        ring, last, count, sections, spacing, skip, reach, still_path
    )
    if still:
        centres, normals = grid, heads
    else:
        n = heads.shape[0]
        norms = np.empty(n, np.float64)
        for j in range(n):
            norms[j] = py_hypot(heads[j, 0], heads[j, 1])
        centres, normals = trail_sections(grid, heads, norms, cos_turn)
    found, rows, laid_sum, offsets, total, n_bare, line_seen = read_sections(
        paint, template, with_template, x_max, y_max, res, centres, normals, half, limit, margin
    )
    return last, count, normals, found, rows, laid_sum, offsets, total, n_bare, line_seen


__all__ = [
    "glance_ring",
    "py_hypot",
    "py_hypots",
    "read_sections",
    "read_trail",
    "trail_grid",
    "trail_sections",
]
