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
end); the prefix tables are read from the painting itself (:func:`piece_prefixes`). The
grid's windows go by branch and bound (:func:`_bounded`): a bound on every block of five
shift rows costs a fifth of their count (a column run reads the union of its shifted rows
once), and only the blocks whose bound could beat the best so far are counted, largest
bound first: the same alignment, ties included, in half the time on real paintings.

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
def piece_prefixes(
    paint: np.ndarray, top: int, left: int, wide: int, rows: np.ndarray, cols: np.ndarray
) -> None:
    """Fills ``rows`` with the row-wise prefix sums ``P`` of the piece of ``paint`` (0/1
    bytes) whose pixel ``(0, 0)`` is the painting's ``(top, left)`` (``rows.shape[0]`` by
    ``cols.shape[1]``; zero outside the painting and from column ``wide`` on), ``P[r, c]``
    = painted pixels of row ``r`` left of column ``c``, and ``cols`` with its column-wise
    sums ``Q``, ``Q[r, c]`` = painted pixels of column ``c`` above row ``r`` (one more row
    than the piece), in one pass and without the piece. Slices indexed from 0 (no negative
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
#: :func:`_bounded` bounds the counts of blocks of this many consecutive shift rows.
BLOCK_ROWS = 5

Runs = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
#: ``P``, ``Q`` (:func:`piece_prefixes`), the painting's ``-(origin_row, origin_col)`` at (0, 0)
Tables = tuple[np.ndarray, np.ndarray, int, int]
#: ``(base_row, base_col, reach, step, limit_sq)``: the shifts ``base + step * (i, j)``,
#: ``|i|, |j| <= reach``, with ``drow^2 + dcol^2 <= limit_sq``
Window = tuple[int, int, int, int, float]
Candidate = tuple[int, float, int, int]


@njit(cache=True, nogil=True)
def runs_best(tables: Tables, runs: Runs, window: Window) -> tuple[int, int, int]:
    """The best shift of the window (:data:`Window`) for the template pixels of the row and
    column runs of :func:`mixed_runs`: ``(count, drow, dcol)``, ties to the shortest shift,
    then the smallest ``drow``, then ``dcol`` (``_window_best``'s rule); count -1 when no
    shift of the window is in the disc. The tables (:data:`Tables`, of a zero-padded piece
    of the painting) must hold every pixel a shifted source reads (and, to count in whole
    vectors, :data:`LANES` columns more on the right). A row run covers ``P[row, end] -
    P[row, start]`` painted pixels, a column run ``Q[end, col] - Q[start, col]``.

    The counts are kept in the tables' integer type: uint16 (half the memory and twice the
    shifts a vector adds) is exact where the runs hold fewer than 65536 pixels, as every
    count and every partial sum of one is then below 2^16 (the per-run differences are
    taken modulo 2^16 and are never negative)."""
    acc = _window(tables[0], 2 * window[2] + 1)
    _counts(tables, runs, window, 0, len(acc), acc)
    return _pick(acc, window, 0, len(acc))


@njit(cache=True, nogil=True)
def _window(prefix: np.ndarray, span: int) -> np.ndarray:
    """Zero counts of ``span`` by ``span`` shifts in the prefix's type, each row of shifts
    in whole vectors (:func:`_counts`' layout)."""
    return np.zeros((span, _lanes(prefix, span)), dtype=prefix.dtype)


@njit(cache=True, nogil=True)
def _lanes(prefix: np.ndarray, span: int) -> int:
    unit = VECTOR_BYTES // prefix.itemsize
    return (span + unit - 1) // unit * unit


@njit(cache=True, nogil=True)
def _counts(
    tables: Tables, runs: Runs, window: Window, first: int, stop: int, acc: np.ndarray
) -> None:
    """Adds :func:`runs_best`'s counts of the shift rows ``first .. stop - 1`` into ``acc``
    (:func:`_window`): ``acc[i, k]`` covers shift row ``base_row + step * (i - reach)``,
    column ``base_col + step * (reach - k)`` (k runs against j, so the prefix is read
    forwards); lanes past ``2 * reach + 1`` are unread."""
    prefix, col_prefix, origin_row, origin_col = tables
    base_row, base_col, reach, step, _ = window
    run_row, run_lo, run_hi, col_run, col_lo, col_hi = runs
    span, lanes = acc.shape
    height, width = prefix.shape
    for q in range(len(run_row)):
        row = run_row[q] + origin_row
        lo = run_lo[q] + origin_col - base_col - step * reach
        hi = run_hi[q] + origin_col - base_col - step * reach
        if min(row - base_row - step * reach, lo) < 0 or row - base_row + step * reach >= height:
            raise IndexError("window_best: a shifted source falls outside the prefix")
        if hi + step * (span - 1) >= width:
            raise IndexError("window_best: a shifted source falls outside the prefix")
        if step == 1 and hi + lanes <= width:  # whole vectors; lanes past span are unread
            for i in range(first, stop):
                line = prefix[row - (base_row + i - reach)]
                out = acc[i]
                ends = line[hi : hi + lanes]
                starts = line[lo : lo + lanes]
                for k in range(lanes):
                    out[k] += ends[k] - starts[k]
        else:
            for i in range(first, stop):
                line = prefix[row - (base_row + step * (i - reach))]
                out = acc[i]
                for k in range(span):
                    out[k] += line[hi + step * k] - line[lo + step * k]
    height, width = col_prefix.shape
    for q in range(len(col_run)):
        col = col_run[q] + origin_col - base_col - step * reach
        lo = col_lo[q] + origin_row
        hi = col_hi[q] + origin_row
        if min(lo - base_row - step * reach, col) < 0 or hi - base_row + step * reach >= height:
            raise IndexError("window_best: a shifted source falls outside the prefix")
        if col + step * (span - 1) >= width:
            raise IndexError("window_best: a shifted source falls outside the prefix")
        if step == 1 and col + lanes <= width:  # whole vectors; lanes past span are unread
            for i in range(first, stop):
                shift = base_row + i - reach
                out = acc[i]
                ends = col_prefix[hi - shift, col : col + lanes]
                starts = col_prefix[lo - shift, col : col + lanes]
                for k in range(lanes):
                    out[k] += ends[k] - starts[k]
        else:
            for i in range(first, stop):
                shift = base_row + step * (i - reach)
                ends = col_prefix[hi - shift]
                starts = col_prefix[lo - shift]
                out = acc[i]
                for k in range(span):
                    out[k] += ends[col + step * k] - starts[col + step * k]


@njit(cache=True, nogil=True)
def _pick(acc: np.ndarray, window: Window, first: int, stop: int) -> tuple[int, int, int]:
    """The best ``(count, drow, dcol)`` of :func:`_counts`' shift rows ``first .. stop - 1``
    within the disc (:func:`runs_best`'s rule; count -1 where no shift is in it)."""
    base_row, base_col, reach, step, limit_sq = window
    best, best_d2, best_row, best_col = -1, 0, 0, 0
    for i in range(first, stop):
        drow = base_row + step * (i - reach)
        for j in range(2 * reach + 1):
            dcol = base_col + step * (j - reach)
            d2 = drow * drow + dcol * dcol
            count = int(np.int64(acc[i, 2 * reach - j]))  # signed: int() keeps uint16
            if d2 <= limit_sq and (count, -d2, -drow, -dcol) > (
                best,
                -best_d2,
                -best_row,
                -best_col,
            ):
                best, best_d2, best_row, best_col = count, d2, drow, dcol
    return best, best_row, best_col


@njit(cache=True, nogil=True)
def _before(count: int, angle: float, d2: int, drow: int, dcol: int, other: Candidate) -> bool:
    """Whether ``(count, angle, drow, dcol)`` comes before ``other`` by ``scoring._best``'s
    key: more pixels, then the smaller rotation, the shorter shift, the angle, drow, dcol."""
    o_count, o_angle, o_row, o_col = other
    if count != o_count:
        return count > o_count
    o_d2 = o_row * o_row + o_col * o_col
    return (abs(angle), d2, angle, drow, dcol) < (abs(o_angle), o_d2, o_angle, o_row, o_col)


@njit(cache=True, nogil=True)
def _rows_best(
    tables: Tables, runs: Runs, angle: float, window: Window, best: Candidate, rows: tuple[int, int]
) -> Candidate:
    """``best`` or the best shift of the shift rows ``rows[0] .. rows[1] - 1`` at ``angle``,
    whichever comes first by ``scoring._best``'s key."""
    acc = _window(tables[0], 2 * window[2] + 1)
    _counts(tables, runs, window, rows[0], rows[1], acc)
    count, drow, dcol = _pick(acc, window, rows[0], rows[1])
    if count >= 0 and _before(count, angle, drow * drow + dcol * dcol, drow, dcol, best):
        return (count, angle, drow, dcol)
    return best


@njit(cache=True, nogil=True)
def _bounds(tables: Tables, runs: Runs, window: Window, lanes: int) -> np.ndarray:
    """``bound[b, k]``, at least the count of lane ``k`` (:func:`_counts`' layout) in each
    shift row of block ``b`` (rows ``b * BLOCK_ROWS`` on; step 1): a row run adds its
    largest count over the block's rows, a column run the painted pixels of the union of
    the rows its shifts in the block read, at most its length (one read a block, not one a
    row: a column run, most of the runs, costs a fifth of its count). No block (shape
    ``(0, lanes)``) where a run would read past the tables or a whole vector."""
    prefix, col_prefix, o_row, o_col = tables
    run_row, run_lo, run_hi, col_run, col_lo, col_hi = runs
    reach = window[2]
    o_row, o_col = o_row - window[0] + reach, o_col - window[1] - reach  # shift (reach, -reach)
    span = 2 * reach + 1
    n_blocks = (span + BLOCK_ROWS - 1) // BLOCK_ROWS
    bound = np.zeros((n_blocks, lanes), dtype=prefix.dtype)
    top = np.empty(lanes, dtype=prefix.dtype)
    kind = prefix.dtype.type  # differences and lengths in the prefix's type: vector min, max
    for q in range(len(run_row)):
        row, lo, hi = run_row[q] + o_row, run_lo[q] + o_col, run_hi[q] + o_col
        if row < 2 * reach or row >= prefix.shape[0] or lo < 0 or hi + lanes > prefix.shape[1]:
            return bound[:0]
        for b in range(n_blocks):
            top[:] = 0
            for i in range(b * BLOCK_ROWS, min(b * BLOCK_ROWS + BLOCK_ROWS, span)):
                ends, starts = prefix[row - i, hi : hi + lanes], prefix[row - i, lo : lo + lanes]
                for k in range(lanes):
                    top[k] = max(top[k], kind(ends[k] - starts[k]))
            out = bound[b]
            for k in range(lanes):
                out[k] += top[k]
    for q in range(len(col_run)):
        col, cap = col_run[q] + o_col, kind(col_hi[q] - col_lo[q])
        lo, hi = col_lo[q] + o_row, col_hi[q] + o_row
        if col < 0 or col + lanes > col_prefix.shape[1] or lo < 2 * reach or hi >= len(col_prefix):
            return bound[:0]
        for b in range(n_blocks):
            # the rows read at the block's first (smallest) and last shift
            first, last = b * BLOCK_ROWS, min(b * BLOCK_ROWS + BLOCK_ROWS, span) - 1
            ends = col_prefix[hi - first, col : col + lanes]
            starts = col_prefix[lo - last, col : col + lanes]
            out = bound[b]
            for k in range(lanes):
                out[k] += min(kind(ends[k] - starts[k]), cap)
    return bound


@njit(cache=True, nogil=True)
def _bounded(
    tables: Tables, runs: Runs, angle: float, window: Window, best: Candidate
) -> Candidate:
    """:func:`_rows_best` of the whole window by branch and bound (step 1): the blocks of
    shift rows in the order of their largest bound in the disc (:func:`_bounds`), each
    counted unless no shift of it, with its bound for a count, would come before the best
    so far. A count is at most its bound, so no block left out holds a shift that would
    have come first: the result is that of counting the whole window, ties included."""
    base_row, base_col, reach, _, limit_sq = window
    span = 2 * reach + 1
    bound = _bounds(tables, runs, window, _lanes(tables[0], span))
    if len(bound) == 0:  # a run reads outside: the whole count says where
        return _rows_best(tables, runs, angle, window, best, (0, span))
    top = np.full(len(bound), -1, dtype=np.int64)  # each block's largest bound in the disc
    near = np.full(len(bound), 2**62, dtype=np.int64)  # and its shortest shift there
    for i in range(span):
        for j in range(span):
            drow, dcol = base_row + i - reach, base_col + j - reach
            if drow * drow + dcol * dcol <= limit_sq:
                b = i // BLOCK_ROWS
                top[b] = max(top[b], bound[b, span - 1 - j])
                near[b] = min(near[b], drow * drow + dcol * dcol)
    for _ in range(len(bound)):
        b = 0  # the largest bound first; of equal ones the shortest shift (ties go to it)
        for c in range(len(bound)):
            b = c if (top[c], -near[c]) > (top[b], -near[b]) else b
        if top[b] < 0 or top[b] < best[0]:
            break  # the other blocks' bounds are no larger
        first, stop = b * BLOCK_ROWS, min(b * BLOCK_ROWS + BLOCK_ROWS, span)
        may = top[b] > best[0]
        for i in range(first, stop):  # a bound equal to the best: may a shift win the tie?
            for j in range(span):
                drow, dcol = base_row + i - reach, base_col + j - reach
                d2 = drow * drow + dcol * dcol
                if not may and d2 <= limit_sq:
                    top_count = int(np.int64(bound[b, span - 1 - j]))
                    may = _before(top_count, angle, d2, drow, dcol, best)
        top[b] = -1
        if may:
            best = _rows_best(tables, runs, angle, window, best, (first, stop))
    return best


@njit(cache=True, nogil=True)
def _angle_runs(runs: Runs, starts: tuple[np.ndarray, np.ndarray], a: int) -> Runs:
    (r0, r1), (c0, c1) = (starts[0][a], starts[0][a + 1]), (starts[1][a], starts[1][a + 1])
    rows, lo, hi, cols, col_lo, col_hi = runs
    return rows[r0:r1], lo[r0:r1], hi[r0:r1], cols[c0:c1], col_lo[c0:c1], col_hi[c0:c1]


@njit(cache=True, nogil=True)
def grid_best(
    prefix: np.ndarray,
    col_prefix: np.ndarray,
    origin_row: int,
    origin_col: int,
    runs: Runs,
    starts: tuple[np.ndarray, np.ndarray],
    angles: np.ndarray,
    base_row: int,
    base_col: int,
    reach: int,
    step: int,
    limit_sq: float,
    best: Candidate,
    settle: int,
) -> Candidate:
    """The best ``(count, angle, drow, dcol)`` by ``scoring._best``'s key of ``best`` and of
    :func:`runs_best` of every angle ``angles[a]`` in turn, its row runs
    ``runs[0:3][starts[0][a]:starts[0][a + 1]]``, its column runs ``runs[3:6]`` from
    ``starts[1]``: the search's angles in one call. The search stops after angle 0 where it
    covers ``settle`` pixels (the whole template: nothing after it can win; -1: never).
    Windows of three blocks of shift rows or more go by branch and bound
    (:func:`_bounded`), the same result for a fraction of the counting."""
    tables = (prefix, col_prefix, origin_row, origin_col)
    window = (base_row, base_col, reach, step, limit_sq)
    span = 2 * reach + 1
    for a in range(len(angles)):
        these = _angle_runs(runs, starts, a)
        if step == 1 and span >= 3 * BLOCK_ROWS:
            best = _bounded(tables, these, angles[a], window, best)
        else:
            best = _rows_best(tables, these, angles[a], window, best, (0, span))
        if angles[a] == 0.0 and best[0] == settle and best[1] == 0.0:
            break  # angle 0 covers the whole template: nothing after it can win
    return best
