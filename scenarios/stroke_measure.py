"""Measuring the painted stroke on a raster, in cross-sections just behind the brush.

What a glance reads (:mod:`acord_bench.scenarios.perception` says what a person sees, and
why): a few cross-sections normal to the brush's recent direction of travel
(:func:`sections_behind`, from the brush positions a person has watched), in each the painted
run nearest the brush's path and the red template beside it (:func:`measure_stroke`). Only
the sections are read (a few hundred pixels), never the whole canvas: compiled
(:mod:`.stroke_kernels`) where numba is, the numpy code else, the two to the bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from types import ModuleType

import numpy as np

# NUMPY_KERNELS_ENV: set to 1 to measure with the numpy code even where numba is installed.
from acord_bench.kernel_loader import NUMPY_KERNELS_ENV, load_kernels
from acord_bench.stable_float import hypot as stable_hypot

#: Cross-sections a glance reads, how far apart along the path and how far behind the brush
#: the nearest one lies (m), and how far to each side of the path each reaches (m).
SECTIONS = 10
SECTION_SPACING = 0.0022
SECTION_SKIP = 0.001
HALF_SPAN = 0.012
#: How many of the painted sections nearest the brush a glance reads the stroke in (11 mm).
NEAREST = 5
#: A glance that finds the stroke in fewer sections than this (under 5 mm of it: just past a
#: corner, where the path is read back only to the turn) reads no width from it while a width
#: is held: too little stroke to judge by, the width held from the last readable glance stays.
#: With none held yet (a stroke's first millimetres, a brush just down) what there is is read:
#: a user who kept the lifted brush's percept would press on into the paper. Two sections
#: across a corner's end read a 7.5 mm press as 0-2 mm, and a joystick user pushing against
#: that misreading drove shared autonomy's brush past the workspace (results/validity.md).
MIN_READ_SECTIONS = 3
#: With the brush not moving (less than this much path behind it, m), the glance reads the
#: blob under the brush across the y axis (as a stroke travelling along x would be read).
STILL_PATH = 0.002
#: The glance reads the path back to where it turned by more than this from the brush's
#: heading (deg).
MAX_TURN_DEG = 45.0
_COS_TURN = math.cos(math.radians(MAX_TURN_DEG))


@dataclass(frozen=True)
class StrokeMeasure:
    """What one glance at the canvas near the brush shows (world metres).

    ``width``: the stroke's width across the direction of travel (median over the sections
    that found paint; nan when none did). ``sections``: how many found paint. ``line_seen``:
    how many found the red line. ``uncovered``: the share of the red line's samples in those
    sections left unpainted (0 when no red line was seen). ``gap_xy``: the mean world vector
    from the paint's centre to the uncovered red samples (zero when covered): which side the
    paint is off to. ``heading``: the unit direction of travel at the section nearest the
    brush (``(1, 0)`` when none was read).
    """

    width: float
    sections: int
    line_seen: int
    uncovered: float
    gap_xy: tuple[float, float]
    heading: tuple[float, float] = (1.0, 0.0)


NOTHING_SEEN = StrokeMeasure(math.nan, 0, 0, 0.0, (0.0, 0.0))


def sections_behind(
    path_xy: np.ndarray | Sequence[Sequence[float]],
    count: int = SECTIONS,
    spacing: float = SECTION_SPACING,
    skip: float = SECTION_SKIP,
) -> tuple[np.ndarray, np.ndarray]:
    """Centres and unit normals ``(k, 2)`` of cross-sections along the path the brush came
    by (``path_xy``: its recent positions, oldest first, the last where it is now): at arc
    lengths ``skip``, ``skip + spacing``, ... behind it (``count`` of them), each normal to
    the path there. Sections past the start of the path, or past a turn of more than
    :data:`MAX_TURN_DEG` from the heading at the first, are dropped; a brush that has not
    moved :data:`STILL_PATH` gets ``count`` sections at itself, normal to y."""
    # plain floats: a few dozen points, walked once (numpy's per-call cost would dominate)
    seq = path_xy.tolist() if isinstance(path_xy, np.ndarray) else path_xy
    if not len(seq):
        raise ValueError("sections_behind needs at least one brush position")
    # From the brush back. The sections' grid reaches back at most ``reach``: the walk stops
    # at the first point beyond it (every length the grid reads is then the one a full walk
    # gives: the same sums in the same order, and each clamp at the total leaves a point
    # inside ``reach`` alone).
    reach = max(skip - spacing, skip + spacing * count, STILL_PATH)
    back = reversed(seq)
    here = next(back)
    pts = [here]
    arc = [0.0]
    x0, y0 = here
    total = 0.0
    hypot = stable_hypot  # 3.11's math.hypot on every Python
    for point in back:
        x1, y1 = point
        total = total + hypot(x1 - x0, y1 - y0)
        arc.append(total)
        pts.append(point)
        if total >= reach:
            break
        x0, y0 = x1, y1
    if total < STILL_PATH:
        x, y = float(here[0]), float(here[1])
        return np.tile([x, y], (count, 1)), np.tile([0.0, 1.0], (count, 1))
    n = 0
    for j in range(count):
        if skip + spacing * j <= total:
            n += 1
        elif spacing >= 0.0:  # the rest lie further back still
            break
    n = n or 1
    # the path at skip + (j - 1) * spacing, j = 0 .. n + 1: section j's centre is point
    # j + 1, its heading from point j + 2 to point j (a spacing either side); the clamps are
    # Python's min(max(d, 0.0), total)
    grid: list[tuple[float, float]] = []
    i, last = 1, len(arc) - 1
    for j in range(n + 2):
        d = skip + (j - 1) * spacing
        if d < 0.0:
            d = 0.0
        if total < d:
            d = total
        while i < last and arc[i] < d:
            i += 1
        a0 = arc[i - 1]
        seg = arc[i] - a0
        f = (d - a0) / seg if seg > 0.0 else 0.0
        (x0, y0), (x1, y1) = pts[i - 1], pts[i]
        grid.append((x0 + f * (x1 - x0), y0 + f * (y1 - y0)))
    rows: list[tuple[float, float]] = []  # the centres, then the normals
    normals: list[tuple[float, float]] = []
    fx = fy = 0.0
    for j in range(n):
        (ax, ay), (bx, by) = grid[j], grid[j + 2]
        hx, hy = ax - bx, ay - by
        norm = hypot(hx, hy)
        hx, hy = (hx / norm, hy / norm) if norm > 1e-12 else (1.0, 0.0)
        if j == 0:
            fx, fy = hx, hy
        elif hx * fx + hy * fy < _COS_TURN:
            # past a sharp turn (the heart's point) a section normal to the path there
            # would cut the stroke laid before the turn lengthwise: read only up to it
            break
        rows.append(grid[j + 1])
        normals.append((-hy, hx))
    k = len(rows)
    rows += normals
    both = np.array(rows)
    return both[:k], both[k:]


@lru_cache(maxsize=4)
def _offsets(half: int) -> np.ndarray:
    return np.arange(-half, half + 1, dtype=float)[None, :]


@lru_cache(maxsize=4)
def _sample_index(n: int) -> np.ndarray:
    """Sample indices 0..n-1."""
    return np.arange(n)


def _nearest_runs(on: np.ndarray, limit: int) -> list[tuple[int, int, int]]:
    """The first ``limit`` rows of ``on`` (sections x samples, a boolean array as comparisons
    make them) that hold a True sample, each as ``(row, start, stop)``: the run of True
    samples nearest the middle sample (of two as near, the one before it), ``stop``
    exclusive. Searched in the array's bytes (one a sample, 0 or 1)."""
    k, n = on.shape
    mid = n // 2
    buf = np.ascontiguousarray(on).tobytes()
    runs: list[tuple[int, int, int]] = []
    for row in range(k):
        a, b = row * n, (row + 1) * n
        before = buf.rfind(b"\x01", a, a + mid + 1)  # the nearest True at or before the middle
        after = buf.find(b"\x01", a + mid, b)  # and at or after it
        if before < 0 and after < 0:
            continue
        hit = (
            before if before >= 0 and (after < 0 or a + mid - before <= after - a - mid) else after
        )
        off_before, off_after = buf.rfind(b"\x00", a, hit), buf.find(b"\x00", hit, b)
        runs.append(
            (
                row,
                off_before + 1 - a if off_before >= 0 else 0,
                off_after - a if off_after >= 0 else n,
            )
        )
        if len(runs) == limit:
            break
    return runs


def _kernels() -> ModuleType | None:
    """The compiled section reader (:mod:`.stroke_kernels`, imported on the first glance), or
    None where numba is not installed or :data:`NUMPY_KERNELS_ENV` asks for numpy
    (:func:`~acord_bench.kernel_loader.load_kernels`). Both measure the same bits."""
    return load_kernels("acord_bench.scenarios.stroke_kernels")


def measure_stroke(
    paint: np.ndarray,
    template: np.ndarray | None,
    x_max: float,
    y_max: float,
    resolution: float,
    centres: np.ndarray,
    normals: np.ndarray,
    half_span: float = HALF_SPAN,
    nearest: int = NEAREST,
) -> StrokeMeasure:
    """Measure the painted stroke (and, with ``template``, the red line) in cross-sections.

    ``paint`` and ``template`` are a canvas's boolean rasters (row ``= (x_max - x) / res``,
    column ``= (y_max - y) / res``, as in :class:`~acord_bench.scenarios.paint.Canvas`);
    ``centres`` and ``normals`` ``(k, 2)`` the sections, nearest the brush first
    (:func:`sections_behind`), each read at one-pixel steps out to ``half_span`` on both
    sides; samples off the raster read as unpainted. In each section the painted run nearest
    the brush's path counts. Of the ``nearest`` sections nearest the brush that found paint,
    those laid in full (a run at least 3/4 of the second longest: the stroke's front, where
    the patch has only begun to lay it, reads narrower) give the width, their mean run
    length, and the red line's coverage: its samples within 3 mm of the paint's run, bare
    where unpainted.
    """
    res = float(resolution)
    if not res > 0.0:
        raise ValueError(f"measure_stroke: resolution must be positive, got {resolution}")
    centres = np.asarray(centres, dtype=float)
    normals = np.asarray(normals, dtype=float)
    if len(centres) and (
        centres.ndim != 2 or centres.shape[1] != 2 or normals.shape != centres.shape
    ):
        raise ValueError(
            f"measure_stroke: centres and normals must both be (k, 2) arrays, got "
            f"{centres.shape} and {normals.shape}"
        )
    if template is not None and template.shape != paint.shape:
        raise ValueError(
            f"measure_stroke: the template ({template.shape}) must be on the paint's grid "
            f"({paint.shape})"
        )
    if paint.size == 0 or len(centres) == 0:  # a window off the canvas: nothing to see
        return NOTHING_SEEN
    half = max(1, int(round(half_span / res)))
    limit = max(1, int(nearest))
    kernels = _kernels()
    if (
        kernels is None
        or paint.ndim != 2
        or paint.dtype != np.bool_
        or (template is not None and template.dtype != np.bool_)
    ):
        return _measure_numpy(paint, template, x_max, y_max, res, centres, normals, half, limit)
    margin = 3.0e-3 / res
    found, rows, laid_sum, offsets, total, n_bare, line_seen = kernels.read_sections(
        paint,
        paint if template is None else template,
        template is not None,
        float(x_max),
        float(y_max),
        res,
        centres,
        normals,
        half,
        limit,
        margin,
    )
    return _measured(
        normals, res, template is not None, found, rows, laid_sum, offsets, total, n_bare, line_seen
    )


def _measured(
    normals: np.ndarray,
    res: float,
    with_template: bool,
    found: int,
    rows: np.ndarray,
    laid_sum: int,
    offsets: np.ndarray,
    total: int,
    n_bare: int,
    line_seen: int,
) -> StrokeMeasure:
    """The measure of what the compiled reader (:func:`.stroke_kernels.read_sections`) read."""
    if found == 0:
        return NOTHING_SEEN
    heading = (float(normals[0, 1]), float(-normals[0, 0]))
    # the mean run length of the sections laid in full (a Python int over an int: the
    # correctly rounded quotient, as the numpy code's sum over its list divides)
    width = laid_sum / len(rows) * res
    if not with_template or total == 0:
        return _measure(width, found, 0, 0.0, (0.0, 0.0), heading)
    gap = _mean_offset(offsets, rows, normals, res, n_bare) if n_bare else (0.0, 0.0)
    return _measure(width, found, line_seen, n_bare / total, gap, heading)


def _measure(
    width: float,
    sections: int,
    line_seen: int,
    uncovered: float,
    gap_xy: tuple[float, float],
    heading: tuple[float, float],
) -> StrokeMeasure:
    """``StrokeMeasure(...)`` made without the frozen dataclass's one ``object.__setattr__``
    per field (a glance makes one)."""
    measure = object.__new__(StrokeMeasure)
    measure.__dict__.update(
        width=width,
        sections=sections,
        line_seen=line_seen,
        uncovered=uncovered,
        gap_xy=gap_xy,
        heading=heading,
    )
    return measure


def _mean_offset(
    offsets: np.ndarray, rows: np.ndarray | list[int], normals: np.ndarray, res: float, n_bare: int
) -> tuple[float, float]:
    """The mean world vector from the paint's centre to the ``n_bare`` bare red samples of the
    runs laid in full in sections ``rows`` (``offsets``: laid sections x samples, each bare
    sample's offset in pixels from its run's middle, 0 elsewhere)."""
    vec = offsets.sum(axis=1) @ normals[rows] * (res / n_bare)
    return (float(vec[0]), float(vec[1]))


def _measure_numpy(
    paint: np.ndarray,
    template: np.ndarray | None,
    x_max: float,
    y_max: float,
    res: float,
    centres: np.ndarray,
    normals: np.ndarray,
    half: int,
    limit: int,
) -> StrokeMeasure:
    """:func:`measure_stroke` in numpy (where numba is not installed)."""
    steps = _offsets(half)  # -half .. half, in pixels
    # continuous (row, col) of every sample: row = (x_max - x) / res, col = (y_max - y) / res
    rows = ((x_max - centres[:, 0:1]) / res) - steps * normals[:, 0:1]
    cols = ((y_max - centres[:, 1:2]) / res) - steps * normals[:, 1:2]
    h, w = paint.shape
    inside = (rows >= 0.0) & (rows < h) & (cols >= 0.0) & (cols < w)
    flat = rows.astype(np.intp) * w + cols.astype(np.intp)  # truncation is floor inside
    flat[~inside] = 0
    painted = paint.ravel().take(flat)
    painted &= inside
    runs = _nearest_runs(painted, limit)
    if not runs:
        return NOTHING_SEEN
    heading = (float(normals[0, 1]), float(-normals[0, 0]))
    lengths = [stop - start for _, start, stop in runs]
    # the stroke laid in full: sections at least 3/4 as wide as the second widest (one
    # section across older paint does not set the scale)
    ref = sorted(lengths)[-2] if len(lengths) > 1 else lengths[0]
    laid = [run for run, n in zip(runs, lengths, strict=True) if n >= 0.75 * ref]
    full = [row for row, _, _ in laid]
    width = sum(stop - start for _, start, stop in laid) / len(full) * res
    if template is None:
        return StrokeMeasure(width, len(runs), 0, 0.0, (0.0, 0.0), heading)
    # the red line beside this stroke: its samples within 3 mm of the paint's run
    margin = 3.0e-3 / res
    lo = np.array([start for _, start, _ in laid]) - margin
    hi = np.array([stop for _, _, stop in laid]) + margin
    idx = _sample_index(2 * half + 1)
    near = (idx >= lo[:, None]) & (idx < hi[:, None])
    red = template.ravel().take(flat[full])
    red &= inside[full]
    red &= near
    total = int(np.count_nonzero(red))
    if total == 0:
        return StrokeMeasure(width, len(runs), 0, 0.0, (0.0, 0.0), heading)
    bare = red & ~painted[full]
    n_bare = int(np.count_nonzero(bare))
    gap = (0.0, 0.0)
    if n_bare:
        # the mean vector from the paint's centre to the bare red samples
        mid = 0.5 * (lo + hi - 1.0)
        gap = _mean_offset((idx[None, :] - mid[:, None]) * bare, full, normals, res, n_bare)
    line_seen = int(red.any(axis=1).sum())
    return StrokeMeasure(width, len(runs), line_seen, n_bare / total, gap, heading)


__all__ = [
    "HALF_SPAN",
    "MAX_TURN_DEG",
    "MIN_READ_SECTIONS",
    "NEAREST",
    "NOTHING_SEEN",
    "NUMPY_KERNELS_ENV",
    "SECTIONS",
    "SECTION_SKIP",
    "SECTION_SPACING",
    "STILL_PATH",
    "StrokeMeasure",
    "measure_stroke",
    "sections_behind",
]
