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
branches of a corner are measured apart. Near a corner the cut puts a wide stroke's
centre off the middle by up to half its width, more so when the stroke is offset (measured on
a zigzag with two 87 degree turns: a 10 mm stroke on the line, 0.26 mm mean distance; 5.7
mm off and aligned back, 0.6 mm); a thin stroke, or one within 4 mm of the line, is not
affected beyond 0.2 mm.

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

__all__ = [
    "CENTRE_WIDTH_MM",
    "OWN_MM",
    "REACH_MM",
    "SAMPLE_STEP_MM",
    "SEARCH_MM",
    "CrossSections",
    "centre_raster",
    "centreline_scores",
    "cross_sections",
    "line_distances",
    "linear_percentiles",
    "moved_points",
    "template_samples",
]

#: Arc length between template samples (one pixel at the canvas's 0.5 mm).
SAMPLE_STEP_MM = 0.5
#: The nearest paint along a normal must be this close to the line for the sample to count as
#: stroked: the consistency alignment's shift range (a stroke further off is not forgiven).
SEARCH_MM = 6.0
#: How far along a normal a cross-section may reach, either side: wider than any stroke the
#: brush paints (its footprint at the heaviest press is about 10 mm across).
REACH_MM = 12.0
#: A probe belongs to a sample's cross-section if its nearest template sample is at most this
#: far along the line (a few sample steps: the discretisation of a curved polyline).
OWN_MM = 1.5
#: The centre line is drawn this wide to be aligned onto the template (the paper's line).
CENTRE_WIDTH_MM = 1.5
#: Probes along a normal, in pixels.
PROBE_STEP_PX = 0.5

FloatArray = npt.NDArray[np.float64]


def _kernels() -> ModuleType | None:
    """The compiled cross-sections and centre raster (:mod:`acord_bench.centreline_kernels`,
    imported on the first score), or None where
    :func:`~acord_bench.kernel_loader.load_kernels` runs numpy (numba missing, or
    ``ACORD_BENCH_NUMPY_KERNELS=1``). Both give the same bits."""
    return load_kernels("acord_bench.centreline_kernels")


@dataclass(frozen=True)
class TemplateSamples:
    """Points along the template line with their unit normals and arc positions (pixels)."""

    points: FloatArray  # (N, 2) continuous (row, col); pixel (i, j) has its centre at +0.5
    normals: FloatArray  # (N, 2)
    arc: FloatArray  # (N,)
    length: float
    closed: bool


#: Template samples by their line and step: a worker scores the same few scenarios.
_SAMPLES: dict[tuple[object, ...], TemplateSamples] = {}
_SAMPLES_KEPT = 16


def template_samples(line_px: npt.ArrayLike, step_px: float) -> TemplateSamples:
    """Samples every ``step_px`` of arc length along the polyline ``line_px`` (continuous
    (row, col)), each at the middle of its stretch, with the normal of its segment. A line
    whose last point is its first is closed. The samples of a line are made once (the last
    :data:`_SAMPLES_KEPT` lines' are kept; their arrays are read-only)."""
    pts = np.asarray(line_px, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError(f"the template line must be (N >= 2, 2) points; got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError("the template line's points must be finite")
    if step_px <= 0:
        raise ValueError(f"step_px must be positive; got {step_px}")
    key = (pts.shape, pts.tobytes(), float(step_px))
    samples = _SAMPLES.get(key)
    if samples is None:
        samples = _template_samples(pts, float(step_px))
        for array in (samples.points, samples.normals, samples.arc):
            array.flags.writeable = False
        while len(_SAMPLES) >= _SAMPLES_KEPT:
            del _SAMPLES[next(iter(_SAMPLES))]
        _SAMPLES[key] = samples
    return samples


def _template_samples(pts: FloatArray, step_px: float) -> TemplateSamples:
    seg = np.diff(pts, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    keep = seg_len > 1e-9  # a repeated point is no segment
    starts, seg, seg_len = pts[:-1][keep], seg[keep], seg_len[keep]
    if len(seg) == 0:
        raise ValueError("the template line has no length (all its points coincide)")
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    length = float(cum[-1])
    n = max(1, math.floor(length / step_px))
    arc = ((np.arange(n) + 0.5) * (length / n)).astype(np.float64, copy=False)
    which = np.clip(np.searchsorted(cum, arc, side="right") - 1, 0, len(seg) - 1)
    t = (arc - cum[which]) / seg_len[which]
    points = starts[which] + seg[which] * t[:, None]
    tangent = seg[which] / seg_len[which][:, None]
    normals = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    closed = bool(np.linalg.norm(pts[-1] - pts[0]) < 1e-6)
    return TemplateSamples(points, normals, arc, length, closed)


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
        """Share of the samples with no stroke nearby."""
        return float(np.mean(~self.stroked)) if len(self.offsets_px) else 1.0

    def centres(self, samples: TemplateSamples) -> FloatArray:
        """The stroke's centre (continuous (row, col)) at every stroked sample."""
        ok = self.stroked
        return samples.points[ok] + self.offsets_px[ok, None] * samples.normals[ok]


@dataclass(frozen=True)
class ProbeLayout:
    """Where each probe of each template sample reads the painting: everything about the
    cross-sections that depends on the template line and the canvas alone, not on the paint,
    so it is computed once per scenario and canvas (:func:`probe_layout`)."""

    #: (N, M) flat index (``row * W + col``) of the pixel each probe reads; -1 where the
    #: probe is outside the raster or its pixel belongs to another sample (never painted)
    pixels: npt.NDArray[np.intp]
    #: (M,) the probes' signed positions along the normal, pixels
    s: FloatArray
    #: (M,) the probes within the search distance of the line
    near: npt.NDArray[np.bool_]
    shape: tuple[int, int]


#: Probe layouts by their inputs: a worker scores the same few scenarios on one canvas.
_LAYOUTS: dict[tuple[object, ...], ProbeLayout] = {}
_LAYOUTS_KEPT = 16


def probe_layout(
    samples: TemplateSamples,
    shape: tuple[int, int],
    resolution: float,
    *,
    search_mm: float = SEARCH_MM,
    reach_mm: float = REACH_MM,
    own_mm: float = OWN_MM,
) -> ProbeLayout:
    """The probes of :func:`cross_sections` on a raster of ``shape``, with their pixels'
    ownership (module docstring), kept for the next painting of the same template (the
    last :data:`_LAYOUTS_KEPT` layouts are kept)."""
    if resolution <= 0:
        raise ValueError(f"resolution must be positive (m per pixel); got {resolution}")
    key = (
        samples.points.tobytes(),
        samples.normals.tobytes(),
        samples.arc.tobytes(),
        samples.length,
        samples.closed,
        tuple(shape),
        resolution,
        search_mm,
        reach_mm,
        own_mm,
    )
    layout = _LAYOUTS.get(key)
    if layout is None:
        layout = _probe_layout(
            samples, (int(shape[0]), int(shape[1])), resolution, search_mm, reach_mm, own_mm
        )
        while len(_LAYOUTS) >= _LAYOUTS_KEPT:
            del _LAYOUTS[next(iter(_LAYOUTS))]
        _LAYOUTS[key] = layout
    return layout


def _probe_layout(
    samples: TemplateSamples,
    shape: tuple[int, int],
    resolution: float,
    search_mm: float,
    reach_mm: float,
    own_mm: float,
) -> ProbeLayout:
    from scipy.spatial import KDTree

    px_per_mm = 1.0 / (resolution * 1000.0)
    k = math.ceil(reach_mm * px_per_mm / PROBE_STEP_PX)
    # (M,) probe positions along the normal, half a step off the line either side: a line on
    # the pixel grid then has no probe on a pixel edge, which would bias its runs one way.
    s = ((np.arange(-k, k) + 0.5) * PROBE_STEP_PX).astype(np.float64, copy=False)
    probes = samples.points[:, None, :] + s[None, :, None] * samples.normals[:, None, :]
    idx = np.floor(probes).astype(np.intp)
    rows, cols = idx[..., 0], idx[..., 1]
    inside = (rows >= 0) & (rows < shape[0]) & (cols >= 0) & (cols < shape[1])
    # Ownership: a probe counts for this sample only if the nearest template sample to its
    # pixel's centre is this one, up to own_mm of arc (the sample's Voronoi cell, give or
    # take the discretisation). Asked once per distinct pixel.
    pixels = np.full(rows.shape, -1, dtype=np.intp)
    where = np.argwhere(inside)
    if len(where):
        flat = rows[inside] * shape[1] + cols[inside]
        distinct, back = np.unique(flat, return_inverse=True)
        centres = np.stack([distinct // shape[1], distinct % shape[1]], axis=1) + 0.5
        nearest = np.asarray(KDTree(samples.points).query(centres)[1], dtype=np.intp)
        apart = np.abs(samples.arc[nearest[back]] - samples.arc[where[:, 0]])
        if samples.closed:
            apart = np.minimum(apart, samples.length - apart)
        owned = apart <= own_mm * px_per_mm + 1e-9
        pixels[where[owned, 0], where[owned, 1]] = flat[owned]
    near = np.abs(s) <= search_mm * px_per_mm + 1e-9
    return ProbeLayout(pixels, s, near, shape)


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


def line_distances(points: FloatArray, line_px: npt.ArrayLike) -> FloatArray:
    """Each point's distance (pixels) to the nearest point of the polyline ``line_px``."""
    pts = np.asarray(line_px, dtype=np.float64)
    kernels = _kernels()
    if kernels is not None:
        return kernels.line_distances(
            np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(pts)
        )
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


def linear_percentiles(values: FloatArray, percents: tuple[float, ...]) -> list[float]:
    """``np.percentile(values, percents)`` of a 1-D float64 array to the bit, at a tenth of
    its time: numpy's order statistics (``np.partition`` at numpy's points, so that 0.0 and
    -0.0 land as there) and its ``_lerp`` (``a + (b - a) * t``, from ``t = 0.5``
    ``b - (b - a) * (1 - t)``). NaN, empty or other arrays are left to ``np.percentile``."""
    a = np.asarray(values)
    n = len(a) if a.ndim == 1 else 0
    if n == 0 or a.dtype != np.float64 or np.isnan(a).any():
        return [float(x) for x in np.percentile(a, percents)]
    picks = []
    for percent in percents:
        virtual = (n - 1) * (percent / 100)
        lo = math.floor(virtual)  # at or past the last index, both neighbours are index -1
        picks.append((virtual - lo, lo, lo + 1) if virtual < n - 1 else (virtual + 1, -1, -1))
    ranked = np.partition(a, sorted({0, -1, *(i for _, lo, hi in picks for i in (lo, hi))}))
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
) -> dict[str, float]:
    """The centre-line measures of one painting against its template (module docstring).

    ``template`` is the template raster (the red line as scored), ``template_line_px`` the
    polyline it was drawn along, in continuous (row, col) pixel coordinates.
    """
    from acord_bench.scoring import best_alignment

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
    mm = resolution * 1000.0
    before = line_distances(centres, template_line_px) * mm
    alignment = best_alignment(
        centre_raster(centres, p.shape, resolution), t, resolution=resolution
    )
    after = line_distances(moved_points(centres, alignment), template_line_px) * mm
    return {
        "centreline_offset_mm": float(before.mean()),
        "centreline_error_mm": float(after.mean()),
        "centreline_error_p95_mm": linear_percentiles(after, (95,))[0],
        "centreline_gap": sections.gap,
    }
