"""Compiled (numba) counting for :func:`acord_bench.scoring.best_alignment`.

For one rotation of the template it counts, for every shift of a window, the template pixels
whose backward-mapped source is painted, as the numpy search does, but from runs: the
rotated template pixels are sorted into runs of consecutive columns of one row
(:func:`rotated_runs`, which depends on the template and the angle only, so
:mod:`acord_bench.scoring` keeps them for the next painting), and a run covers
``P[row, end] - P[row, start]`` painted pixels of a shifted row, ``P`` the painting's
row-wise prefix sums (:func:`runs_best`). That is the same integer for every shift as the
numpy gather's sum (``tests/benchmark/test_consistency_equivalence.py`` holds the two
searches equal on random and real paintings), at a few per cent of its work for a 1.5 mm
line.

The rotation is computed as ``scoring._rotated_sources`` computes it (the same floating-point
operations in the same order, ``np.rint``), so the sources are the same pixels.
Importing this module imports numba; :mod:`acord_bench.scoring` does so on the first score
and keeps its numpy search where numba is missing or ``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
    n = len(d_row)
    rows = np.empty(n, dtype=np.int64)
    cols = np.empty(n, dtype=np.int64)
    msin = -sin
    for q in range(n):
        # scoring._rotated_sources, operation for operation.
        rows[q] = int(np.rint(cos * d_row[q] + sin * d_col[q] + center_row))
        cols[q] = int(np.rint(msin * d_row[q] + cos * d_col[q] + center_col))
    # Sort the sources by row (counting sort), then each row's columns (insertion sort: a
    # row of a thin line holds a few pixels).
    top = rows.min()
    n_rows = rows.max() - top + 1
    start = np.zeros(n_rows + 1, dtype=np.int64)
    for q in range(n):
        start[rows[q] - top + 1] += 1
    for r in range(n_rows):
        start[r + 1] += start[r]
    fill = start[:-1].copy()
    line_cols = np.empty(n, dtype=np.int64)
    for q in range(n):
        r = rows[q] - top
        line_cols[fill[r]] = cols[q]
        fill[r] += 1
    for r in range(n_rows):
        for a in range(start[r] + 1, start[r + 1]):
            value = line_cols[a]
            b = a - 1
            while b >= start[r] and line_cols[b] > value:
                line_cols[b + 1] = line_cols[b]
                b -= 1
            line_cols[b + 1] = value
    run_row = np.empty(n, dtype=np.int64)
    run_lo = np.empty(n, dtype=np.int64)
    run_hi = np.empty(n, dtype=np.int64)
    count = 0
    for r in range(n_rows):
        q = start[r]
        while q < start[r + 1]:
            stop = q + 1
            while stop < start[r + 1] and line_cols[stop] == line_cols[stop - 1] + 1:
                stop += 1
            run_row[count] = top + r
            run_lo[count] = line_cols[q]
            run_hi[count] = line_cols[stop - 1] + 1
            count += 1
            q = stop
    return run_row[:count].copy(), run_lo[:count].copy(), run_hi[:count].copy()


#: Shifts of one row are counted in whole vectors of this many bytes (AVX2's): a prefix
#: ``LANES`` columns wider than a window lets every run count in whole vectors.
VECTOR_BYTES = 32
LANES = VECTOR_BYTES // 2


@njit(cache=True, nogil=True)
def runs_best(
    prefix: np.ndarray,
    origin_row: int,
    origin_col: int,
    run_row: np.ndarray,
    run_lo: np.ndarray,
    run_hi: np.ndarray,
    base_row: int,
    base_col: int,
    reach: int,
    step: int,
    limit_sq: float,
) -> tuple[int, int, int]:
    """The best shift ``base + step * (i, j)``, ``|i|, |j| <= reach``, within the shift disc
    (``drow^2 + dcol^2 <= limit_sq``) for the template pixels of the runs of
    :func:`rotated_runs`: ``(count, drow, dcol)``, ties to the shortest shift, then the
    smallest ``drow``, then ``dcol`` (``_window_best``'s rule); count -1 when no shift of
    the window is in the disc. ``prefix`` is :func:`row_prefix` of a zero-padded piece of
    the painting whose pixel ``(0, 0)`` is the painting's ``(-origin_row, -origin_col)``;
    it must hold every pixel a shifted source reads (and, to count in whole vectors,
    :data:`LANES` columns more on the right).

    The counts are kept in the prefix's integer type: a uint16 prefix (half the memory and
    twice the shifts a vector adds) is exact where the runs hold fewer than 65536 pixels, as
    every count and every partial sum of one is then below 2^16 (the per-run differences
    are taken modulo 2^16 and are never negative)."""
    span = 2 * reach + 1
    unit = VECTOR_BYTES // prefix.itemsize
    lanes = (span + unit - 1) // unit * unit
    # acc[i, k]: shift row base_row + step * (i - reach), column base_col + step * (reach - k)
    # (k runs against j, so the prefix is read forwards).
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
    ``cos``, ``sin`` (:func:`rotated_runs` then :func:`runs_best`, in one call)."""
    run_row, run_lo, run_hi = rotated_runs(d_row, d_col, center_row, center_col, cos, sin)
    return runs_best(
        prefix,
        origin_row,
        origin_col,
        run_row,
        run_lo,
        run_hi,
        base_row,
        base_col,
        reach,
        step,
        limit_sq,
    )
