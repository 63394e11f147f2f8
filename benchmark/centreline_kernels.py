"""Compiled (numba) cross-sections and centre raster for :mod:`acord_bench.centreline`.

Each kernel does what the numpy code of :mod:`acord_bench.centreline` does, with the same
floating-point operations in the same order, so both give the same bits
(``tests/benchmark/test_centreline_kernels.py`` holds them equal on drawn paintings):

* :func:`section_offsets`: along every sample's probes, the painted probe nearest the line
  within the search distance (ties: the lower index), the run of painted probes holding it,
  and that run's middle ``(s[lo] + s[hi]) / 2``;
* :func:`stroke_centres`: the centre ``point + offset * normal`` of every stroked sample;
* :func:`line_distances`: each point's distance to the nearest point of a polyline,
  :func:`indexed_line_distances` the same through a grid of the line's segments
  (:func:`line_index`), and :func:`moved_line_distances` that of points first moved by an
  alignment;
* :func:`centre_pixels`: the pixels within ``radius`` of a centre point (the distance as
  ``sqrt(dr * dr + dc * dc)``, which is how ``scipy.spatial.cKDTree`` computes it), among
  the candidates the numpy code dilates from the centres' own pixels.

Importing this module imports numba; :mod:`acord_bench.centreline` does so on the first score
and keeps its numpy code where numba is missing or ``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)


@njit(cache=True, nogil=True)
def _outward(s: np.ndarray, near: np.ndarray) -> bool:
    """Whether the probes ``s`` lie in pairs about the middle, ``s[h - 1 - d] == -s[h + d]``
    (``h = len(s) // 2``), farther from the line with every pair ``d``, and the near ones are
    the first pairs: then the painted near probe nearest the line is the first painted one of
    the pairs taken outward, the lower of a pair first (:func:`section_offsets`)."""
    m = len(s)
    if m == 0 or m % 2:
        return False
    half = m // 2
    was_near = True
    for d in range(half):
        a, b = half - 1 - d, half + d
        if s[a] != -s[b] or near[a] != near[b]:
            return False
        if d > 0 and not abs(s[a]) > abs(s[a + 1]):
            return False
        if near[a] and not was_near:
            return False
        was_near = near[a]
    return True


@njit(cache=True, nogil=True)
def section_offsets(
    flat_paint: np.ndarray, pixels: np.ndarray, s: np.ndarray, near: np.ndarray
) -> np.ndarray:
    """The stroke's offset along every sample's normal, NaN where no probe within the search
    distance is painted. ``flat_paint`` is the painting raveled (uint8 0/1), ``pixels[n, j]``
    the flat pixel probe ``j`` of sample ``n`` reads (-1: never painted, outside the raster
    or owned by another sample), ``s`` the probes' positions and ``near`` the probes within
    the search distance.

    The probes of :func:`acord_bench.centreline.probe_layout` lie in pairs about the line
    (:func:`_outward`): there the pairs are read outward until a near one is painted, and
    the run from it only as far as it goes, not every probe of the sample; the probe found
    is the one the full scan finds (the least ``abs(s)``, ties to the lower index), the run
    the same probes."""
    n, m = pixels.shape
    out = np.full(n, np.nan)
    if _outward(s, near):
        half = m // 2
        for q in range(n):
            k0 = -1
            for d in range(half):
                a = half - 1 - d
                if not near[a]:
                    break
                px = pixels[q, a]
                if px >= 0 and flat_paint[px] != 0:
                    k0 = a
                    break
                px = pixels[q, half + d]
                if px >= 0 and flat_paint[px] != 0:
                    k0 = half + d
                    break
            if k0 < 0:
                continue
            lo = k0
            while lo > 0 and pixels[q, lo - 1] >= 0 and flat_paint[pixels[q, lo - 1]] != 0:
                lo -= 1
            hi = k0
            while hi < m - 1 and pixels[q, hi + 1] >= 0 and flat_paint[pixels[q, hi + 1]] != 0:
                hi += 1
            out[q] = (s[lo] + s[hi]) / 2
        return out
    painted = np.zeros(m, dtype=np.bool_)
    for q in range(n):
        k0 = -1
        best = np.inf
        for j in range(m):
            px = pixels[q, j]
            on = px >= 0 and flat_paint[px] != 0
            painted[j] = on
            # strict: among equally near probes the first (the lower side) wins, as argmin
            if on and near[j] and abs(s[j]) < best:
                best = abs(s[j])
                k0 = j
        if k0 < 0:
            continue
        lo = k0
        while lo > 0 and painted[lo - 1]:
            lo -= 1
        hi = k0
        while hi < m - 1 and painted[hi + 1]:
            hi += 1
        out[q] = (s[lo] + s[hi]) / 2
    return out


@njit(cache=True, nogil=True)
def stroke_centres(offsets: np.ndarray, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """``points[ok] + offsets[ok, None] * normals[ok]``, ``ok`` the samples whose offset is
    not NaN (``CrossSections.centres``): (K, 2), in the samples' order."""
    n = len(offsets)
    k = 0
    for q in range(n):
        if offsets[q] == offsets[q]:
            k += 1
    out = np.empty((k, 2))
    j = 0
    for q in range(n):
        o = offsets[q]
        if o == o:
            out[j, 0] = points[q, 0] + o * normals[q, 0]
            out[j, 1] = points[q, 1] + o * normals[q, 1]
            j += 1
    return out


@njit(cache=True, nogil=True)
def centre_pixels(
    centres: np.ndarray, height: int, width: int, radius: float, reach: int
) -> np.ndarray:
    """The (height, width) raster of the pixels whose centre (index + 0.5) is within
    ``radius`` (+1e-9) of a centre point and within ``reach`` (a disc of whole pixels) of the
    own pixel of a centre inside the raster: the numpy code's candidates.

    A pixel within ``radius`` of a centre inside the raster is within ``reach`` of that
    centre's own pixel (``reach = ceil(radius) + 1`` is more than ``radius`` plus the half
    diagonal between a pixel's centre and any point of it), so it is a candidate: the
    candidates are marked, and asked, only where some centre lies outside the raster."""
    out = np.zeros((height, width), dtype=np.bool_)
    k = len(centres)
    outside = False
    for q in range(k):
        r0 = math.floor(centres[q, 0])
        c0 = math.floor(centres[q, 1])
        if not (0 <= r0 < height and 0 <= c0 < width):
            outside = True
            break
    candidate = np.zeros((height, width) if outside else (0, 0), dtype=np.bool_)
    if outside:
        for q in range(k):
            r0 = math.floor(centres[q, 0])
            c0 = math.floor(centres[q, 1])
            if not (0 <= r0 < height and 0 <= c0 < width):
                continue
            for dr in range(-reach, reach + 1):
                for dc in range(-reach, reach + 1):
                    r, c = r0 + dr, c0 + dc
                    if dr * dr + dc * dc <= reach * reach and 0 <= r < height and 0 <= c < width:
                        candidate[r, c] = True
    limit = radius + 1e-9
    near = limit * (1 + 1e-9) + 1e-9  # a row this far off holds no pixel within the limit
    for q in range(k):
        cr, cc = centres[q, 0], centres[q, 1]
        r0 = math.floor(cr)
        c0 = math.floor(cc)
        asked = outside and not (0 <= r0 < height and 0 <= c0 < width)
        for r in range(max(r0 - reach, 0), min(r0 + reach + 1, height)):
            dr = (r + 0.5) - cr
            if abs(dr) > near:  # then sqrt(dr * dr + dc * dc) > limit for every dc
                continue
            for c in range(max(c0 - reach, 0), min(c0 + reach + 1, width)):
                dc = (c + 0.5) - cc
                if abs(dc) > near or out[r, c] or (asked and not candidate[r, c]):
                    continue  # too far across (as a row too far off), or already asked
                if math.sqrt(dr * dr + dc * dc) <= limit:
                    out[r, c] = True
    return out


#: Coordinates up to this size (pixels) let :func:`line_distances` skip the segments that
#: cannot be nearest; a canvas's are far smaller.
PRUNE_LIMIT = 1e6


@njit(cache=True, nogil=True)
def _segment_d2(
    q0: float, q1: float, a0: float, a1: float, ab0: float, ab1: float, div: float
) -> float:
    t = ((q0 - a0) * ab0 + (q1 - a1) * ab1) / div
    t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)  # np.clip: NaN stays NaN
    e0 = q0 - (a0 + t * ab0)
    e1 = q1 - (a1 + t * ab1)
    return e0 * e0 + e1 * e1


@njit(cache=True, nogil=True)
def _segments(
    line: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """The polyline's segments as :func:`line_distances` reads them: starts ``a``, steps
    ``ab``, divisors ``|ab|^2`` (1 for a repeated point), boxes (rows low, high, columns low,
    high), and whether every coordinate is within :data:`PRUNE_LIMIT` (NaN is not)."""
    n = len(line) - 1
    a0 = np.empty(n)
    a1 = np.empty(n)
    ab0 = np.empty(n)
    ab1 = np.empty(n)
    div = np.empty(n)
    box = np.empty((n, 4))
    tame = True
    for i in range(n + 1):
        if not (abs(line[i, 0]) <= PRUNE_LIMIT and abs(line[i, 1]) <= PRUNE_LIMIT):
            tame = False  # NaN too
    for i in range(n):
        a0[i], a1[i] = line[i, 0], line[i, 1]
        ab0[i], ab1[i] = line[i + 1, 0] - a0[i], line[i + 1, 1] - a1[i]
        length2 = ab0[i] * ab0[i] + ab1[i] * ab1[i]
        div[i] = length2 if length2 > 0 else 1.0
        box[i, 0], box[i, 1] = min(a0[i], line[i + 1, 0]), max(a0[i], line[i + 1, 0])
        box[i, 2], box[i, 3] = min(a1[i], line[i + 1, 1]), max(a1[i], line[i + 1, 1])
    return a0, a1, ab0, ab1, div, box, tame


@njit(cache=True, nogil=True)
def _skipping(
    q0: float,
    q1: float,
    best: float,
    nearest: int,
    seg: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool],
) -> tuple[float, int]:
    """The least squared distance of ``best`` (segment ``nearest``'s) and every other
    segment's, skipping those whose box is further than the least so far with the margin
    (``1e-6`` of it, and ``1e-6``); and its segment."""
    a0, a1, ab0, ab1, div, box, _ = seg
    last = nearest
    for i in range(len(a0)):
        if i == nearest:
            continue
        g0 = box[i, 0] - q0 if q0 < box[i, 0] else (q0 - box[i, 1] if q0 > box[i, 1] else 0.0)
        g1 = box[i, 2] - q1 if q1 < box[i, 2] else (q1 - box[i, 3] if q1 > box[i, 3] else 0.0)
        if g0 * g0 + g1 * g1 > best + 1e-6 * (best + 1.0):
            continue
        d = _segment_d2(q0, q1, a0[i], a1[i], ab0[i], ab1[i], div[i])
        if d < best:
            best = d
            last = i
    return best, last


@njit(cache=True, nogil=True)
def _every(
    q0: float,
    q1: float,
    seg: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool],
) -> float:
    """The least squared distance over every segment in turn, a NaN the least."""
    a0, a1, ab0, ab1, div, _, _ = seg
    best = np.inf
    for i in range(len(a0)):
        d = _segment_d2(q0, q1, a0[i], a1[i], ab0[i], ab1[i], div[i])
        if d < best:
            best = d
        elif d != d:
            best = d
            break
    return best


@njit(cache=True, nogil=True)
def line_distances(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Each point's distance to the nearest point of the polyline ``line``, as
    ``centreline.line_distances`` computes it: the foot ``a + clip(t, 0, 1) * ab`` with
    ``t = ((q - a) . ab) / |ab|^2`` (``|ab|^2`` 1 for a repeated point), then
    ``sqrt(dr * dr + dc * dc)``, the least over the segments (a NaN the least, as np.min has
    it).

    The square root is taken of the least ``dr * dr + dc * dc`` alone: it is monotonic
    (correctly rounded), so that is the least of the segments' square roots, to the bit.
    Where every coordinate is finite and within :data:`PRUNE_LIMIT`, a point first tries the
    segment nearest the point before it (the points follow a line) and then skips every
    segment whose bounding box is further than the least so far, with a margin (``1e-6`` of
    it, and ``1e-6``) far above the rounding of either distance at such coordinates (below
    ``1e-8`` of a pixel): a skipped segment's distance is never the least, so the least is
    the same number."""
    seg = _segments(line)
    a0, a1, ab0, ab1, div, _, tame = seg
    out = np.full(len(points), np.inf)
    last = 0
    for q in range(len(points)):
        q0, q1 = points[q, 0], points[q, 1]
        if len(a0) > 0 and tame and abs(q0) <= PRUNE_LIMIT and abs(q1) <= PRUNE_LIMIT:
            best = _segment_d2(q0, q1, a0[last], a1[last], ab0[last], ab1[last], div[last])
            best, last = _skipping(q0, q1, best, last, seg)
        else:
            best = _every(q0, q1, seg)
        out[q] = math.sqrt(best)
    return out


@njit(cache=True, nogil=True)
def moved_line_distances(
    points: np.ndarray,
    line: np.ndarray,
    index: tuple[np.ndarray, np.ndarray, float, float, float, int, int],
    motion: tuple[float, float, float, float, float, float],
) -> np.ndarray:
    """:func:`indexed_line_distances` of the points moved as ``centreline.moved_points``
    moves them, operation for operation: with ``motion`` = (cos, sin, shift row, shift
    column, centre row, centre column), ``d = (point + shift) - centre``, then ``(cos * d0 -
    sin * d1) + centre row`` and ``(sin * d0 + cos * d1) + centre column`` (the centre is the
    template's centroid + 0.5)."""
    cos, sin, shift_row, shift_col, center_row, center_col = motion
    k = len(points)
    moved = np.empty((k, 2))
    for q in range(k):
        d0 = (points[q, 0] + shift_row) - center_row
        d1 = (points[q, 1] + shift_col) - center_col
        moved[q, 0] = (cos * d0 - sin * d1) + center_row
        moved[q, 1] = (sin * d0 + cos * d1) + center_col
    return indexed_line_distances(moved, line, index)


#: A line's index (:func:`line_index`) has cells of at least this many pixels a side, and at
#: most this many cells along its longer extent.
INDEX_CELL_PX = 8.0
INDEX_CELLS = 64

#: ``(starts, segments, top, left, cell, rows, cols)``: the segments in cell ``(r, c)`` are
#: ``segments[starts[r * cols + c] : starts[r * cols + c + 1]]``; ``rows == 0`` for none.
LineIndex = tuple[np.ndarray, np.ndarray, float, float, float, int, int]


@njit(cache=True, nogil=True)
def line_index(line: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float, float, int, int]:
    """A grid over the polyline ``line``: each square cell lists the segments that pass
    through it or a cell next to it (each segment sampled every half cell, the cells round
    every sample marked), so a segment with any point in a cell is listed there. No index
    (``rows == 0``) where :func:`line_distances` would not skip segments (a coordinate
    beyond :data:`PRUNE_LIMIT`, or NaN)."""
    n = len(line) - 1
    none = (np.zeros(1, dtype=np.int64), np.empty(0, dtype=np.int64), 0.0, 0.0, 1.0, 0, 0)
    if n < 1:
        return none
    for i in range(n + 1):
        if not (abs(line[i, 0]) <= PRUNE_LIMIT and abs(line[i, 1]) <= PRUNE_LIMIT):
            return none
    lo0, hi0 = line[:, 0].min(), line[:, 0].max()
    lo1, hi1 = line[:, 1].min(), line[:, 1].max()
    cell = max(INDEX_CELL_PX, max(hi0 - lo0, hi1 - lo1) / INDEX_CELLS)
    top, left = lo0 - cell, lo1 - cell
    rows = int((hi0 - top) / cell) + 2
    cols = int((hi1 - left) / cell) + 2
    starts = np.zeros(rows * cols + 1, dtype=np.int64)
    mark = np.full(rows * cols, -1, dtype=np.int64)
    segments = np.empty(0, dtype=np.int64)
    at = np.empty(0, dtype=np.int64)  # where each cell's next segment goes
    for fill in range(2):  # count, then fill
        if fill:
            for c in range(rows * cols):
                starts[c + 1] += starts[c]
            segments = np.empty(starts[-1], dtype=np.int64)
            at = starts[:-1].copy()
            mark[:] = -1
        for i in range(n):
            r0, c0 = line[i, 0], line[i, 1]
            d0, d1 = line[i + 1, 0] - r0, line[i + 1, 1] - c0
            steps = max(1, math.ceil(math.sqrt(d0 * d0 + d1 * d1) / (cell / 2)))
            for j in range(steps + 1):
                f = j / steps
                r = int(math.floor((r0 + f * d0 - top) / cell))
                c = int(math.floor((c0 + f * d1 - left) / cell))
                for rr in range(max(r - 1, 0), min(r + 2, rows)):
                    for cc in range(max(c - 1, 0), min(c + 2, cols)):
                        k = rr * cols + cc
                        if mark[k] == i:
                            continue
                        mark[k] = i
                        if fill:
                            segments[at[k]] = i
                            at[k] += 1
                        else:
                            starts[k + 1] += 1
    return starts, segments, top, left, cell, rows, cols


@njit(cache=True, nogil=True)
def indexed_line_distances(
    points: np.ndarray,
    line: np.ndarray,
    index: tuple[np.ndarray, np.ndarray, float, float, float, int, int],
) -> np.ndarray:
    """:func:`line_distances` to the bit, the segments of each point read from the line's
    index (:func:`line_index`): after the segment nearest the point before, at squared
    distance ``best``, only those listed in the cells within ``reach - 0.7`` cells of the
    point, ``reach = sqrt(best + 1e-6 * (best + 1)) + 1e-6`` (the point's own cell alone
    where that is none). A segment with a point ``x`` within ``reach`` is listed there: it
    is listed in every cell within three quarters of a cell of ``x``. Every other segment
    lies wholly further off, beyond the margin :func:`line_distances` skips by, so the least
    is the same number. Where the cells would be more than the segments, the point reads
    every segment's box, as there."""
    starts, segments, top, left, cell, rows, cols = index
    seg = _segments(line)
    a0, a1, ab0, ab1, div, _, tame = seg
    n = len(a0)
    out = np.full(len(points), np.inf)
    seen = np.full(n, -1, dtype=np.int64)
    last = 0
    for q in range(len(points)):
        q0, q1 = points[q, 0], points[q, 1]
        if not (n > 0 and tame and abs(q0) <= PRUNE_LIMIT and abs(q1) <= PRUNE_LIMIT):
            out[q] = math.sqrt(_every(q0, q1, seg))
            continue
        best = _segment_d2(q0, q1, a0[last], a1[last], ab0[last], ab1[last], div[last])
        nearest = last
        near = max(math.sqrt(best + 1e-6 * (best + 1.0)) + 1e-6 - 0.7 * cell, 0.0)
        r_lo = max(int(math.floor((q0 - near - top) / cell)), 0)
        r_hi = min(int(math.floor((q0 + near - top) / cell)), rows - 1)
        c_lo = max(int(math.floor((q1 - near - left) / cell)), 0)
        c_hi = min(int(math.floor((q1 + near - left) / cell)), cols - 1)
        if rows == 0 or (r_hi - r_lo + 1) * (c_hi - c_lo + 1) > n:
            best, last = _skipping(q0, q1, best, nearest, seg)
            out[q] = math.sqrt(best)
            continue
        for r in range(r_lo, r_hi + 1):
            for c in range(c_lo, c_hi + 1):
                for e in range(starts[r * cols + c], starts[r * cols + c + 1]):
                    i = int(segments[e])
                    if i == nearest or seen[i] == q:
                        continue
                    seen[i] = q
                    d = _segment_d2(q0, q1, a0[i], a1[i], ab0[i], ab1[i], div[i])
                    if d < best:
                        best = d
                        last = i
        out[q] = math.sqrt(best)
    return out
