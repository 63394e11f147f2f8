"""Where the painted stroke's centre runs against the template line: a tracing measure that
stroke width cannot fill.

Coverage and consistency count template pixels under paint, so a wide enough stroke covers
the line wherever it is roughly right. The centre-line measures ask instead how far the
middle of the stroke is from the line, which a wider brush does not change.

How the centre line of a painted raster is found: cross-sections along the template's normals
---------------------------------------------------------------------------------------------
The template line (the shape's polyline, in pixel coordinates) is sampled every
:data:`SAMPLE_STEP_MM` of arc length, each sample on one segment and taking that segment's
normal. Along each normal the painting is read every quarter pixel out to
:data:`REACH_MM` either side. The stroke's cross-section at that sample is the run of paint
along the normal that holds the painted probe nearest the line, if that probe is within
:data:`SEARCH_MM` of it; its midpoint is the stroke's centre there, and its signed position
along the normal is the sample's *offset*. A stroke of any width whose middle follows the
line at distance ``d`` gives offsets of ``d`` all along, whatever its width.

Why cross-sections and not a skeleton (medial axis) of the paint: a skeleton of a wide stroke
grows spurs at its ends and at every corner and blob, whose length grows with the width, and
its points have to be matched to the template afterwards; a cross-section is measured at a
known place of the template, so every stretch of the template gets exactly one value (or is
counted as unstroked), and the measure needs no new dependency.

Where the line turns sharply, a normal on the inside of the turn runs into the paint of the
other branch. A probe belongs to the cross-section of a sample only if that sample is (within
:data:`OWN_MM` of arc length) the template point nearest to it, the Voronoi cell of the
sample; a run is cut where paint starts to lie nearer another part of the line, so the two
branches of a corner are measured apart. Where the line passes the same place again (a stem
drawn down and back up, a T's bar begun at its middle, the heart's cusp where the two lobes
run together), the passes' samples lie on one line and the nearest is a tie the pixel grid
breaks all one way: there a probe also belongs to a sample whose nearest sample lies on its
own line, running its way, within :data:`OWN_MM` (without that, one pass took every probe and
the other read as unstroked: half an out-and-back line reported as a gap).

Near a corner the cut puts a wide stroke's centre off the middle by up to half its width,
more so when the stroke is offset (measured on a zigzag with two 87 degree turns: a 10 mm
stroke on the line, 0.26 mm mean distance; 5.7 mm off and aligned back, 0.6 mm); a thin
stroke, or one within 4 mm of the line, is not affected beyond 0.2 mm.

Unpainted stretches are not skipped silently: a sample with no paint within
:data:`SEARCH_MM` along its normal (a brush lift, a stroke further off than the consistency
alignment can forgive) has no centre, and the share of such samples is reported as
``centreline_gap``; the distances are means and percentiles over the other samples.

The alignment
-------------
A constant offset (a sheet placed a few mm off, a calibration error) is forgiven as
consistency forgives it: by the best small rigid motion that :func:`acord_bench.scoring.
best_alignment` finds, with consistency's search ranges (6 mm, 6 degrees). It is searched for
the stroke's centre line (drawn :data:`CENTRE_WIDTH_MM` wide, as the template is), not for
the painting: a painting wider than the line covers it equally under many motions, the tie
rule then picks the smallest, and a wide stroke's offset would be kept where a thin one's is
taken out (measured on the tracer's house at 8 mm press: the painting's motion moved its
centre line from 0.7 to 2.2 mm off the line). The stroke's centre points are then moved by
that motion (:func:`moved_points`, the forward form of :func:`acord_bench.scoring.
align_painting`'s map).

The measures (:func:`centreline_scores`)
----------------------------------------
Each is over the stroked samples' centre points, as the distance (mm) from the point to the
nearest point of the template line:

* ``centreline_offset_mm``: the mean distance on the painting as painted;
* ``centreline_error_mm``: the mean distance after the alignment;
* ``centreline_error_p95_mm``: the 95th percentile of those distances after the alignment;
* ``centreline_gap``: the share of template samples with no stroke nearby.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType

import numpy as np
import numpy.typing as npt

from acord_bench.kernel_loader import load_kernels
from acord_bench.scoring import Alignment
from acord_bench.scoring_templates import (
    OWN_MM,
    PROBE_STEP_PX,
    REACH_MM,
    SEARCH_MM,
    ProbeLayout,
    Template,
    TemplateSamples,
    probe_layout,
    template_samples,
)

#: The template line's samples and probe layout are kept in
#: :mod:`acord_bench.scoring_templates`; their names are this module's too.
__all__ = [
    "CENTRE_WIDTH_MM",
    "OWN_MM",
    "PROBE_STEP_PX",
    "REACH_MM",
    "SAMPLE_STEP_MM",
    "SEARCH_MM",
    "CrossSections",
    "ProbeLayout",
    "TemplateSamples",
    "centre_raster",
    "centreline_scores",
    "cross_sections",
    "line_distances",
    "linear_percentiles",
    "moved_distances",
    "moved_points",
    "probe_layout",
    "template_samples",
]

#: Arc length between template samples (one pixel at the canvas's 0.5 mm).
SAMPLE_STEP_MM = 0.5
#: The centre line is drawn this wide to be aligned onto the template (the paper's line).
CENTRE_WIDTH_MM = 1.5

FloatArray = npt.NDArray[np.float64]


def _kernels() -> ModuleType | None:
    """The compiled cross-sections and centre raster (:mod:`acord_bench.centreline_kernels`,
    imported on the first score), or None where
    :func:`~acord_bench.kernel_loader.load_kernels` runs numpy (numba missing, or
    ``ACORD_BENCH_NUMPY_KERNELS=1``). Both give the same bits."""
    return load_kernels("acord_bench.centreline_kernels")


@dataclass(frozen=True)
class CrossSections:
    """The stroke's signed offset (pixels along each sample's normal) at every template
    sample; NaN where no paint is within the search distance."""

    offsets_px: FloatArray
    resolution: float

    @property
    def stroked(self) -> npt.NDArray[np.bool_]:
        return ~np.isnan(self.offsets_px)

    @property
    def gap(self) -> float:
        """Share of the samples with no stroke nearby (their count over the samples', the
        mean of the unstroked flags to the bit)."""
        n = len(self.offsets_px)
        return int(np.count_nonzero(np.isnan(self.offsets_px))) / n if n else 1.0

    def centres(self, samples: TemplateSamples) -> FloatArray:
        """The stroke's centre (continuous (row, col)) at every stroked sample."""
        kernels = _kernels()
        if kernels is not None:
            return kernels.stroke_centres(self.offsets_px, samples.points, samples.normals)
        ok = self.stroked
        return samples.points[ok] + self.offsets_px[ok, None] * samples.normals[ok]


def cross_sections(
    paint: npt.ArrayLike,
    samples: TemplateSamples,
    resolution: float,
    *,
    search_mm: float = SEARCH_MM,
    reach_mm: float = REACH_MM,
    own_mm: float = OWN_MM,
) -> CrossSections:
    """The stroke's centre along every sample's normal (see the module docstring)."""
    p = np.asarray(paint).astype(bool, copy=False)
    if p.ndim != 2:
        raise ValueError(f"paint must be a 2-D raster (H, W); got shape {p.shape}")
    layout = probe_layout(
        samples,
        (p.shape[0], p.shape[1]),
        resolution,
        search_mm=search_mm,
        reach_mm=reach_mm,
        own_mm=own_mm,
    )
    flat = np.ascontiguousarray(p).reshape(-1).view(np.uint8)
    kernels = _kernels()
    if kernels is not None:
        return CrossSections(
            kernels.section_offsets(flat, layout.pixels, layout.s, layout.near), resolution
        )
    return CrossSections(_section_offsets(flat, layout), resolution)


def _section_offsets(flat: npt.NDArray[np.uint8], layout: ProbeLayout) -> FloatArray:
    """:func:`acord_bench.centreline_kernels.section_offsets` in numpy."""
    s, pixels = layout.s, layout.pixels
    painted = (pixels >= 0) & (flat[np.maximum(pixels, 0)] != 0)
    n, m = painted.shape
    near = painted & layout.near[None, :]
    offsets = np.full(n, np.nan)
    hit = near.any(axis=1)
    if hit.any():
        cols_m = np.arange(m)
        # the painted probe nearest the line (ties: the lower side, deterministic)
        dist = np.where(near, np.abs(s)[None, :], np.inf)
        k0 = dist.argmin(axis=1)
        gaps = ~painted
        lo = np.where(gaps & (cols_m[None, :] < k0[:, None]), cols_m[None, :], -1).max(axis=1)
        hi = np.where(gaps & (cols_m[None, :] > k0[:, None]), cols_m[None, :], m).min(axis=1)
        # the run is probes lo + 1 .. hi - 1
        mid = (s[np.clip(lo + 1, 0, m - 1)] + s[np.clip(hi - 1, 0, m - 1)]) / 2
        offsets[hit] = mid[hit]
    return offsets


def centre_raster(
    centres: FloatArray,
    shape: tuple[int, int],
    resolution: float,
    width_mm: float = CENTRE_WIDTH_MM,
) -> npt.NDArray[np.bool_]:
    """The stroke's centre line as a raster: every pixel whose centre (idx + 0.5) is within
    ``width_mm / 2`` of a centre point, as the template line is drawn (the points are closer
    than that, so they join into a line).

    Only pixels within ``ceil(radius) + 1`` (a disc of whole pixels) of the own pixel of a
    centre inside the raster are candidates, which every pixel within the radius of such a
    centre is; the distance is ``sqrt(dr * dr + dc * dc)``, as a nearest-neighbour query
    gives it."""
    radius = width_mm / 2 / (resolution * 1000.0)
    reach = math.ceil(radius) + 1
    c = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2)
    kernels = _kernels()
    if kernels is not None:
        return kernels.centre_pixels(c, int(shape[0]), int(shape[1]), radius, reach)
    return _centre_pixels(c, (int(shape[0]), int(shape[1])), radius, reach)


def _centre_pixels(
    centres: FloatArray, shape: tuple[int, int], radius: float, reach: int
) -> npt.NDArray[np.bool_]:
    """:func:`acord_bench.centreline_kernels.centre_pixels` in numpy."""
    h, w = shape
    out = np.zeros(shape, dtype=bool)
    if not len(centres):
        return out
    idx = np.floor(centres).astype(np.intp)
    yy, xx = np.mgrid[-reach : reach + 1, -reach : reach + 1]
    # Candidates: the disc around the own pixel of every centre inside the raster.
    own = idx[(idx[:, 0] >= 0) & (idx[:, 0] < h) & (idx[:, 1] >= 0) & (idx[:, 1] < w)]
    disc = (yy**2 + xx**2) <= reach * reach
    rows = (own[:, 0, None] + yy[disc][None, :]).ravel()
    cols = (own[:, 1, None] + xx[disc][None, :]).ravel()
    ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    candidate = np.zeros(shape, dtype=bool)
    candidate[rows[ok], cols[ok]] = True
    # Every centre's square of pixels, kept where a pixel is a candidate and near enough.
    rows = idx[:, 0, None] + yy.ravel()[None, :]
    cols = idx[:, 1, None] + xx.ravel()[None, :]
    ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    rows, cols = rows[ok], cols[ok]
    near = np.broadcast_to(centres[:, None, :], (*ok.shape, 2))[ok]
    dr = (rows + 0.5) - near[:, 0]
    dc = (cols + 0.5) - near[:, 1]
    keep = candidate[rows, cols] & (np.sqrt(dr * dr + dc * dc) <= radius + 1e-9)
    out[rows[keep], cols[keep]] = True
    return out


def moved_points(points: FloatArray, alignment: Alignment) -> FloatArray:
    """Continuous (row, col) points moved as :func:`acord_bench.scoring.align_painting` moves
    the painting: shifted by ``shift_px``, then turned by ``angle_deg`` about the template's
    centroid (the forward form of the backward map the scores use; the centroid is in pixel
    indices, whose centres are at +0.5 in continuous coordinates)."""
    a = math.radians(alignment.angle_deg)
    cos, sin = math.cos(a), math.sin(a)
    c = np.asarray(alignment.center_px, dtype=np.float64) + 0.5
    d = points + np.asarray(alignment.shift_px, dtype=np.float64) - c
    # R(a) in (row, col) coordinates, the inverse of the scores' R(-a)
    return np.stack([cos * d[:, 0] - sin * d[:, 1], sin * d[:, 0] + cos * d[:, 1]], axis=1) + c


def moved_distances(points: FloatArray, alignment: Alignment, line_px: npt.ArrayLike) -> FloatArray:
    """``line_distances(moved_points(points, alignment), line_px)``, in one compiled call
    where numba is (the same floating-point operations, so the same bits)."""
    kernels = _kernels()
    if kernels is None:
        return line_distances(moved_points(points, alignment), line_px)
    a = math.radians(alignment.angle_deg)
    (row, col), (c_row, c_col) = alignment.shift_px, alignment.center_px
    motion = (math.cos(a), math.sin(a), float(row), float(col), c_row + 0.5, c_col + 0.5)
    line = np.ascontiguousarray(line_px, dtype=np.float64)
    points = np.ascontiguousarray(points, dtype=np.float64)
    return kernels.moved_line_distances(points, line, _line_index(kernels, line), motion)


def line_distances(points: FloatArray, line_px: npt.ArrayLike) -> FloatArray:
    """Each point's distance (pixels) to the nearest point of the polyline ``line_px``."""
    pts = np.asarray(line_px, dtype=np.float64)
    kernels = _kernels()
    if kernels is not None:
        line = np.ascontiguousarray(pts)
        index = _line_index(kernels, line)
        points = np.ascontiguousarray(points, dtype=np.float64)
        return kernels.indexed_line_distances(points, line, index)
    a, b = pts[:-1], pts[1:]
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    out = np.full(len(points), np.inf)
    for start in range(0, len(points), 1024):  # (chunk x segments) at a time
        q = points[start : start + 1024, None, :]
        t = np.einsum("psk,sk->ps", q - a[None], ab) / np.where(length2 > 0, length2, 1.0)
        foot = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
        out[start : start + 1024] = np.sqrt(((q - foot) ** 2).sum(axis=2)).min(axis=1)
    return out


#: Line indexes (:func:`acord_bench.centreline_kernels.line_index`) by the line's points: a
#: worker measures against the same few template lines.
_LINE_INDEXES: dict[tuple[tuple[int, ...], bytes], tuple[object, ...]] = {}
_LINE_INDEXES_KEPT = 16


def _line_index(kernels: ModuleType, line: FloatArray) -> tuple[object, ...]:
    """The index of ``line`` (C-contiguous float64), made once per line (the last
    :data:`_LINE_INDEXES_KEPT` are kept, keyed on its bytes; read-only)."""
    key = (line.shape, line.tobytes())
    found = _LINE_INDEXES.get(key)
    if found is None:
        found = tuple(kernels.line_index(line))
        for part in found[:2]:
            assert isinstance(part, np.ndarray)
            part.flags.writeable = False
        while len(_LINE_INDEXES) >= _LINE_INDEXES_KEPT:
            del _LINE_INDEXES[next(iter(_LINE_INDEXES))]
        _LINE_INDEXES[key] = found
    return found


def linear_percentiles(values: FloatArray, percents: tuple[float, ...]) -> list[float]:
    """``np.percentile(values, percents)`` of a 1-D float64 array to the bit, at a tenth of
    its time: numpy's order statistics (``np.partition`` at numpy's points, so that 0.0 and
    -0.0 land as there) and its ``_lerp`` (``a + (b - a) * t``, from ``t = 0.5``
    ``b - (b - a) * (1 - t)``). NaN, empty or other arrays are left to ``np.percentile``."""
    a = np.asarray(values)
    n = len(a) if a.ndim == 1 else 0
    if n == 0 or a.dtype != np.float64:
        return [float(x) for x in np.percentile(a, percents)]
    picks = []
    for percent in percents:
        virtual = (n - 1) * (percent / 100)
        lo = math.floor(virtual)  # at or past the last index, both neighbours are index -1
        picks.append((virtual - lo, lo, lo + 1) if virtual < n - 1 else (virtual + 1, -1, -1))
    ranked = np.partition(a, sorted({0, -1, *(i for _, lo, hi in picks for i in (lo, hi))}))
    if ranked[-1] != ranked[-1]:  # NaN sorts last: the array holds one
        return [float(x) for x in np.percentile(a, percents)]
    out = []
    for t, lo, hi in picks:
        below, above = float(ranked[lo]), float(ranked[hi])
        out.append(above - (above - below) * (1 - t) if t >= 0.5 else below + (above - below) * t)
    return out


def centreline_scores(
    paint: npt.ArrayLike,
    template: npt.ArrayLike,
    template_line_px: npt.ArrayLike,
    resolution: float,
    *,
    kept: Template | None = None,
) -> dict[str, float]:
    """The centre-line measures of one painting against its template (module docstring).

    ``template`` is the template raster (the red line as scored), ``template_line_px`` the
    polyline it was drawn along, in continuous (row, col) pixel coordinates. ``kept``:
    :func:`~acord_bench.scoring_templates.template_of` of ``template``, where the caller has
    it already (the template raster is then not read again).
    """
    from acord_bench.scoring import kept_alignment
    from acord_bench.scoring_templates import template_of

    p = np.asarray(paint).astype(bool, copy=False)
    t = np.asarray(template).astype(bool, copy=False)
    if p.shape != t.shape or p.ndim != 2:
        raise ValueError(
            f"paint and template must be 2-D rasters of the same shape; got "
            f"paint {p.shape} and template {t.shape}"
        )
    samples = template_samples(template_line_px, SAMPLE_STEP_MM / (resolution * 1000.0))
    sections = cross_sections(p, samples, resolution)
    centres = sections.centres(samples)
    if not len(centres):
        return {
            "centreline_offset_mm": math.nan,
            "centreline_error_mm": math.nan,
            "centreline_error_p95_mm": math.nan,
            "centreline_gap": 1.0,
        }
    if kept is None:
        if not t.any():
            raise ValueError(
                "template has no pixels set, so there is no line to align onto; render the "
                "shape's template line onto the raster before scoring"
            )
        kept = template_of(t)
    mm = resolution * 1000.0
    before = line_distances(centres, template_line_px) * mm
    raster = centre_raster(centres, (p.shape[0], p.shape[1]), resolution)
    alignment = kept_alignment(raster, kept, resolution=resolution)
    after = moved_distances(centres, alignment, template_line_px) * mm
    return {
        "centreline_offset_mm": _mean(before),
        "centreline_error_mm": _mean(after),
        "centreline_error_p95_mm": linear_percentiles(after, (95,))[0],
        "centreline_gap": sections.gap,
    }


def _mean(values: FloatArray) -> float:
    """``float(values.mean())`` of a 1-D float64 array: numpy's own sum (``np.add.reduce``,
    its pairwise order) over the count, one division, as ``np.mean`` does it."""
    return float(np.add.reduce(values)) / len(values)
