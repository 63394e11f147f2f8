"""Compiled (numba) counting for :func:`acord_bench.scoring.best_alignment`.

For one rotation of the template it counts, for every shift of a window, the template pixels
whose backward-mapped source is painted, as the numpy search does, but from runs: the
rotated template pixels are sorted into runs of consecutive columns of one row, and a run
covers ``P[row, end] - P[row, start]`` painted pixels of a shifted row, ``P`` the painting's
row-wise prefix sums (:func:`runs_best`). Where the line runs steeply its row runs are short,
so :func:`mixed_runs` moves the pixels of short row runs into runs of consecutive rows of one
column, counted from the column-wise prefix sums ``Q`` the same way (half the runs of the
house's walls). The runs depend on the template and the angle only, so
:mod:`acord_bench.scoring_templates` keeps them for the next painting. Every template pixel
is in exactly one run, so the count is the same integer for every shift as the numpy
gather's sum (``tests/benchmark/test_consistency_equivalence.py`` holds the two searches
equal on random and real paintings), at a few per cent of its work for a 1.5 mm line. A
stage of the search, all its angles, is one call (:func:`grid_best`, the runs packed end to
end); the prefix tables are read from the painting itself (:func:`piece_prefixes`).

The rotation is computed as ``scoring._rotated_sources`` computes it (the same floating-point
operations in the same order, ``np.rint``), so the sources are the same pixels.
Importing this module imports numba; :mod:`acord_bench.scoring` does so on the first score
and keeps its numpy search where numba is missing or ``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)


@njit(cache=True, nogil=True)
def row_prefix_into(padded: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Fills ``out`` (shape (H, W + 1), any integer type that holds W) with
    ``P[r, c]`` = painted pixels of row ``r`` left of column ``c``, and returns it."""
    h, w = padded.shape
    for r in range(h):
        acc = 0
        out[r, 0] = 0
        for c in range(w):
            acc += padded[r, c]
            out[r, c + 1] = acc
    return out


@njit(cache=True, nogil=True)
def row_prefix(padded: np.ndarray) -> np.ndarray:
    """``P[r, c]`` = painted pixels of row ``r`` left of column ``c`` (shape (H, W + 1)),
    int32."""
    h, w = padded.shape
    return row_prefix_into(padded, np.empty((h, w + 1), dtype=np.int32))


@njit(cache=True, nogil=True)
def col_prefix_into(padded: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Fills ``out`` (shape (H + 1, W), any integer type that holds H) with
    ``Q[r, c]`` = painted pixels of column ``c`` above row ``r``, and returns it."""
    h, w = padded.shape
    for c in range(w):
        out[0, c] = 0
    for r in range(h):
        for c in range(w):
            out[r + 1, c] = out[r, c] + padded[r, c]
    return out


@njit(cache=True, nogil=True)
def piece_prefixes(
    paint: np.ndarray, top: int, left: int, wide: int, rows: np.ndarray, cols: np.ndarray
) -> None:
    """Fills ``rows`` and ``cols`` with :func:`row_prefix_into` and :func:`col_prefix_into` of
    the piece of ``paint`` (0/1 bytes) whose pixel ``(0, 0)`` is the painting's ``(top,
    left)`` (``rows.shape[0]`` by ``cols.shape[1]``; zero outside the painting and from column
    ``wide`` on), in one pass and without the piece. Slices indexed from 0 (no negative
    index to wrap) let the column sums run in whole vectors."""
    h, w = paint.shape
    height = cols.shape[0] - 1
    lo, hi = min(max(-left, 0), wide), min(max(w - left, 0), wide)  # the painting's columns
    n = hi - lo
    cols[0, :] = 0
    for r in range(height):
        row, above, here = rows[r], cols[r], cols[r + 1]
        if 0 <= top + r < h and n > 0:
            line = paint[top + r, left + lo : left + hi]
            row[: lo + 1] = 0
            run = row[lo + 1 : hi + 1]
            acc = 0
            for j in range(n):
                acc += line[j]
                run[j] = acc
            row[hi + 1 :] = acc
            here[:lo] = above[:lo]
            into, past = here[lo:hi], above[lo:hi]
            for j in range(n):
                into[j] = past[j] + line[j]
            here[hi:] = above[hi:]
        else:
            row[:] = 0
            here[:] = above


@njit(cache=True, nogil=True)
def _sources(
    d_row: np.ndarray,
    d_col: np.ndarray,
    center_row: float,
    center_col: float,
    cos: float,
    sin: float,
) -> tuple[np.ndarray, np.ndarray]:
    n = len(d_row)
    rows = np.empty(n, dtype=np.int64)
    cols = np.empty(n, dtype=np.int64)
    msin = -sin
    for q in range(n):
        # scoring._rotated_sources, operation for operation.
        rows[q] = int(np.rint(cos * d_row[q] + sin * d_col[q] + center_row))
        cols[q] = int(np.rint(msin * d_row[q] + cos * d_col[q] + center_col))
    return rows, cols


@njit(cache=True, nogil=True)
def _runs(major: np.ndarray, minor: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pixels ``(major[q], minor[q])`` as runs of consecutive ``minor`` of one
    ``major``: ``(major, lo, hi)``, ``lo .. hi - 1``, majors ascending and runs ascending
    within one. A pixel given twice starts a new run, so every pixel is counted once."""
    n = len(major)
    if n == 0:
        empty = np.empty(0, dtype=np.int64)
        return empty, empty.copy(), empty.copy()
    # Sort by major (counting sort), then each major's minors (insertion sort: a row of a
    # thin line holds a few pixels).
    top = major.min()
    n_major = major.max() - top + 1
    start = np.zeros(n_major + 1, dtype=np.int64)
    for q in range(n):
        start[major[q] - top + 1] += 1
    for r in range(n_major):
        start[r + 1] += start[r]
    fill = start[:-1].copy()
    line = np.empty(n, dtype=np.int64)
    for q in range(n):
        r = major[q] - top
        line[fill[r]] = minor[q]
        fill[r] += 1
    for r in range(n_major):
        for a in range(start[r] + 1, start[r + 1]):
            value = line[a]
            b = a - 1
            while b >= start[r] and line[b] > value:
                line[b + 1] = line[b]
                b -= 1
            line[b + 1] = value
    run_major = np.empty(n, dtype=np.int64)
    run_lo = np.empty(n, dtype=np.int64)
    run_hi = np.empty(n, dtype=np.int64)
    count = 0
    for r in range(n_major):
        q = start[r]
        while q < start[r + 1]:
            stop = q + 1
            while stop < start[r + 1] and line[stop] == line[stop - 1] + 1:
                stop += 1
            run_major[count] = top + r
            run_lo[count] = line[q]
            run_hi[count] = line[stop - 1] + 1
            count += 1
            q = stop
    return run_major[:count].copy(), run_lo[:count].copy(), run_hi[:count].copy()


@njit(cache=True, nogil=True)
def rotated_runs(
    d_row: np.ndarray,
    d_col: np.ndarray,
    center_row: float,
    center_col: float,
    cos: float,
    sin: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The template pixels ``center + d`` rotated by the angle of ``cos``, ``sin`` (their
    nearest painting pixels, as ``scoring._rotated_sources`` finds them), as runs of
    consecutive columns of one row: ``(row, lo, hi)``, columns ``lo .. hi - 1``, in raster
    coordinates, rows ascending and columns ascending within a row. A source that two template
    pixels map to starts a new run, so every template pixel is counted once."""
    rows, cols = _sources(d_row, d_col, center_row, center_col, cos, sin)
    return _runs(rows, cols)


#: The shortest row run kept as a row run by :func:`mixed_runs` is the one of these that
#: gives the fewest runs in all (1: every pixel in row runs).
_MIN_ROW_RUNS = (1, 3, 4, 5, 6, 7, 8)


@njit(cache=True, nogil=True)
def mixed_runs(
    d_row: np.ndarray,
    d_col: np.ndarray,
    center_row: float,
    center_col: float,
    cos: float,
    sin: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rotated template pixels of :func:`rotated_runs` split between row runs and
    column runs, for fewer runs in all: the pixels of row runs shorter than some length go
    to column runs (``(col, lo, hi)``, rows ``lo .. hi - 1``), the length that gives the
    fewest runs. Every template pixel is in exactly one run, so the counts are those of the
    row runs alone (the runs only decide how much work a count is)."""
    row_major, row_lo, row_hi = rotated_runs(d_row, d_col, center_row, center_col, cos, sin)
    empty = np.empty(0, dtype=np.int64)
    best = (row_major, row_lo, row_hi, empty, empty.copy(), empty.copy())
    fewest = len(row_major)
    for shortest in _MIN_ROW_RUNS:
        if shortest <= 1:
            continue
        length = row_hi - row_lo
        short = length < shortest
        n_moved = 0
        for q in range(len(row_major)):
            if short[q]:
                n_moved += length[q]
        rows = np.empty(n_moved, dtype=np.int64)
        cols = np.empty(n_moved, dtype=np.int64)
        k = 0
        for q in range(len(row_major)):
            if short[q]:
                for c in range(row_lo[q], row_hi[q]):
                    rows[k] = row_major[q]
                    cols[k] = c
                    k += 1
        col_major, col_lo, col_hi = _runs(cols, rows)
        keep = ~short
        total = np.count_nonzero(keep) + len(col_major)
        if total < fewest:
            fewest = total
            best = (row_major[keep], row_lo[keep], row_hi[keep], col_major, col_lo, col_hi)
    return best


#: Shifts of one row are counted in whole vectors of this many bytes (AVX2's): a prefix
#: ``LANES`` columns wider than a window lets every run count in whole vectors.
VECTOR_BYTES = 32
LANES = VECTOR_BYTES // 2


@njit(cache=True, nogil=True)
def runs_best(
    prefix: np.ndarray,
    col_prefix: np.ndarray,
    origin_row: int,
    origin_col: int,
    run_row: np.ndarray,
    run_lo: np.ndarray,
    run_hi: np.ndarray,
    col_run: np.ndarray,
    col_lo: np.ndarray,
    col_hi: np.ndarray,
    base_row: int,
    base_col: int,
    reach: int,
    step: int,
    limit_sq: float,
) -> tuple[int, int, int]:
    """The best shift ``base + step * (i, j)``, ``|i|, |j| <= reach``, within the shift disc
    (``drow^2 + dcol^2 <= limit_sq``) for the template pixels of the row and column runs
    of :func:`mixed_runs`: ``(count, drow, dcol)``, ties to the shortest shift, then the
    smallest ``drow``, then ``dcol`` (``_window_best``'s rule); count -1 when no shift of
    the window is in the disc. ``prefix`` is :func:`row_prefix` of a zero-padded piece of
    the painting whose pixel ``(0, 0)`` is the painting's ``(-origin_row, -origin_col)``;
    it must hold every pixel a shifted source reads (and, to count in whole vectors,
    :data:`LANES` columns more on the right); ``col_prefix`` is :func:`col_prefix_into` of
    the same piece (a column run covers ``Q[end, col] - Q[start, col]`` painted pixels).

    The counts are kept in the prefix's integer type: a uint16 prefix (half the memory and
    twice the shifts a vector adds) is exact where the runs hold fewer than 65536 pixels, as
    every count and every partial sum of one is then below 2^16 (the per-run differences
    are taken modulo 2^16 and are never negative)."""
    runs = (run_row, run_lo, run_hi, col_run, col_lo, col_hi)
    acc = _counts(prefix, col_prefix, origin_row, origin_col, runs, base_row, base_col, reach, step)
    return _pick(acc, base_row, base_col, reach, step, limit_sq)


@njit(cache=True, nogil=True)
def _counts(
    prefix: np.ndarray,
    col_prefix: np.ndarray,
    origin_row: int,
    origin_col: int,
    runs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    base_row: int,
    base_col: int,
    reach: int,
    step: int,
) -> np.ndarray:
    """:func:`runs_best`'s counts, in the prefix's type: ``acc[i, k]`` covers shift row
    ``base_row + step * (i - reach)``, column ``base_col + step * (reach - k)`` (k runs
    against j, so the prefix is read forwards); lanes past ``2 * reach + 1`` are unread."""
    run_row, run_lo, run_hi, col_run, col_lo, col_hi = runs
    span = 2 * reach + 1
    unit = VECTOR_BYTES // prefix.itemsize
    lanes = (span + unit - 1) // unit * unit
    acc = np.zeros((span, lanes), dtype=prefix.dtype)
    height, width = prefix.shape
    for q in range(len(run_row)):
        row = run_row[q] + origin_row
        lo = run_lo[q] + origin_col - base_col - step * reach
        hi = run_hi[q] + origin_col - base_col - step * reach
        if (
            row - base_row - step * reach < 0
            or row - base_row + step * reach >= height
            or lo < 0
            or hi + step * (span - 1) >= width
        ):
            raise IndexError("window_best: a shifted source falls outside the prefix")
        if step == 1 and hi + lanes <= width:  # whole vectors; lanes past span are unread
            for i in range(span):
                line = prefix[row - (base_row + i - reach)]
                out = acc[i]
                ends = line[hi : hi + lanes]
                starts = line[lo : lo + lanes]
                for k in range(lanes):
                    out[k] += ends[k] - starts[k]
        else:
            for i in range(span):
                line = prefix[row - (base_row + step * (i - reach))]
                out = acc[i]
                for k in range(span):
                    out[k] += line[hi + step * k] - line[lo + step * k]
    height, width = col_prefix.shape
    for q in range(len(col_run)):
        col = col_run[q] + origin_col - base_col - step * reach
        lo = col_lo[q] + origin_row
        hi = col_hi[q] + origin_row
        if (
            lo - base_row - step * reach < 0
            or hi - base_row + step * reach >= height
            or col < 0
            or col + step * (span - 1) >= width
        ):
            raise IndexError("window_best: a shifted source falls outside the prefix")
        if step == 1 and col + lanes <= width:  # whole vectors; lanes past span are unread
            for i in range(span):
                shift = base_row + i - reach
                out = acc[i]
                ends = col_prefix[hi - shift, col : col + lanes]
                starts = col_prefix[lo - shift, col : col + lanes]
                for k in range(lanes):
                    out[k] += ends[k] - starts[k]
        else:
            for i in range(span):
                shift = base_row + step * (i - reach)
                ends = col_prefix[hi - shift]
                starts = col_prefix[lo - shift]
                out = acc[i]
                for k in range(span):
                    out[k] += ends[col + step * k] - starts[col + step * k]
    return acc


@njit(cache=True, nogil=True)
def _pick(
    acc: np.ndarray, base_row: int, base_col: int, reach: int, step: int, limit_sq: float
) -> tuple[int, int, int]:
    """The best ``(count, drow, dcol)`` of :func:`_counts`' window within the disc
    (:func:`runs_best`'s rule; count -1 where no shift is in it)."""
    span = 2 * reach + 1
    best, best_d2, best_row, best_col = -1, 0, 0, 0
    for i in range(span):
        drow = base_row + step * (i - reach)
        for j in range(span):
            dcol = base_col + step * (j - reach)
            d2 = drow * drow + dcol * dcol
            if not d2 <= limit_sq:
                continue
            count = int(acc[i, span - 1 - j])
            if count > best or (
                count == best
                and (
                    d2 < best_d2
                    or (
                        d2 == best_d2
                        and (drow < best_row or (drow == best_row and dcol < best_col))
                    )
                )
            ):
                best, best_d2, best_row, best_col = count, d2, drow, dcol
    return best, best_row, best_col


@njit(cache=True, nogil=True)
def _before(
    count: int, angle: float, d2: int, drow: int, dcol: int, other: tuple[int, float, int, int]
) -> bool:
    """Whether ``(count, angle, drow, dcol)`` comes before ``other`` by ``scoring._best``'s
    key: more pixels, then the smaller rotation, the shorter shift, the angle, drow, dcol."""
    o_count, o_angle, o_row, o_col = other
    if count != o_count:
        return count > o_count
    if abs(angle) != abs(o_angle):
        return abs(angle) < abs(o_angle)
    o_d2 = o_row * o_row + o_col * o_col
    if d2 != o_d2:
        return d2 < o_d2
    if angle != o_angle:
        return angle < o_angle
    return drow < o_row or (drow == o_row and dcol < o_col)


@njit(cache=True, nogil=True)
def _angle_runs(
    runs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    starts: tuple[np.ndarray, np.ndarray],
    a: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r0, r1 = starts[0][a], starts[0][a + 1]
    c0, c1 = starts[1][a], starts[1][a + 1]
    return (
        runs[0][r0:r1],
        runs[1][r0:r1],
        runs[2][r0:r1],
        runs[3][c0:c1],
        runs[4][c0:c1],
        runs[5][c0:c1],
    )


@njit(cache=True, nogil=True)
def grid_best(
    prefix: np.ndarray,
    col_prefix: np.ndarray,
    origin_row: int,
    origin_col: int,
    runs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    starts: tuple[np.ndarray, np.ndarray],
    angles: np.ndarray,
    base_row: int,
    base_col: int,
    reach: int,
    step: int,
    limit_sq: float,
    best: tuple[int, float, int, int],
    settle: int,
) -> tuple[int, float, int, int]:
    """The best ``(count, angle, drow, dcol)`` by ``scoring._best``'s key of ``best`` and of
    :func:`runs_best` of every angle ``angles[a]`` in turn, its row runs
    ``runs[0:3][starts[0][a]:starts[0][a + 1]]``, its column runs ``runs[3:6]`` from
    ``starts[1]``: the search's angles in one call. The search stops after angle 0 where it
    covers ``settle`` pixels (the whole template: nothing after it can win; -1: never)."""
    for a in range(len(angles)):
        these = _angle_runs(runs, starts, a)
        acc = _counts(
            prefix, col_prefix, origin_row, origin_col, these, base_row, base_col, reach, step
        )
        count, drow, dcol = _pick(acc, base_row, base_col, reach, step, limit_sq)
        if count >= 0 and _before(count, angles[a], drow * drow + dcol * dcol, drow, dcol, best):
            best = (count, angles[a], drow, dcol)
        if angles[a] == 0.0 and count == settle and count >= 0:
            break
    return best


@njit(cache=True, nogil=True)
def window_best(
    prefix: np.ndarray,
    origin_row: int,
    origin_col: int,
    d_row: np.ndarray,
    d_col: np.ndarray,
    center_row: float,
    center_col: float,
    cos: float,
    sin: float,
    base_row: int,
    base_col: int,
    reach: int,
    step: int,
    limit_sq: float,
) -> tuple[int, int, int]:
    """:func:`runs_best` of the template pixels ``center + d`` rotated by the angle of
    ``cos``, ``sin`` (:func:`rotated_runs`, row runs only, then :func:`runs_best`, in one
    call)."""
    run_row, run_lo, run_hi = rotated_runs(d_row, d_col, center_row, center_col, cos, sin)
    none = np.empty(0, dtype=np.int64)
    return runs_best(
        prefix,
        prefix,
        origin_row,
        origin_col,
        run_row,
        run_lo,
        run_hi,
        none,
        none,
        none,
        base_row,
        base_col,
        reach,
        step,
        limit_sq,
    )
