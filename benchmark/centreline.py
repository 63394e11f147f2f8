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

import numpy as np
import numpy.typing as npt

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


@dataclass(frozen=True)
class TemplateSamples:
    """Points along the template line with their unit normals and arc positions (pixels)."""

    points: FloatArray  # (N, 2) continuous (row, col); pixel (i, j) has its centre at +0.5
    normals: FloatArray  # (N, 2)
    arc: FloatArray  # (N,)
    length: float
    closed: bool


def template_samples(line_px: npt.ArrayLike, step_px: float) -> TemplateSamples:
    """Samples every ``step_px`` of arc length along the polyline ``line_px`` (continuous
    (row, col)), each at the middle of its stretch, with the normal of its segment. A line
    whose last point is its first is closed."""
    pts = np.asarray(line_px, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError(f"the template line must be (N >= 2, 2) points; got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError("the template line's points must be finite")
    if step_px <= 0:
        raise ValueError(f"step_px must be positive; got {step_px}")
    seg = np.diff(pts, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    keep = seg_len > 1e-9  # a repeated point is no segment
    starts, seg, seg_len = pts[:-1][keep], seg[keep], seg_len[keep]
    if len(seg) == 0:
        raise ValueError("the template line has no length (all its points coincide)")
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    length = float(cum[-1])
    n = max(1, math.floor(length / step_px))
    arc = (np.arange(n) + 0.5) * (length / n)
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
    from scipy.spatial import cKDTree

    p = np.asarray(paint).astype(bool, copy=False)
    if p.ndim != 2:
        raise ValueError(f"paint must be a 2-D raster (H, W); got shape {p.shape}")
    if resolution <= 0:
        raise ValueError(f"resolution must be positive (m per pixel); got {resolution}")
    px_per_mm = 1.0 / (resolution * 1000.0)
    k = math.ceil(reach_mm * px_per_mm / PROBE_STEP_PX)
    # (M,) probe positions along the normal, half a step off the line either side: a line on
    # the pixel grid then has no probe on a pixel edge, which would bias its runs one way.
    s = (np.arange(-k, k) + 0.5) * PROBE_STEP_PX
    probes = samples.points[:, None, :] + s[None, :, None] * samples.normals[:, None, :]
    idx = np.floor(probes).astype(np.intp)
    rows, cols = idx[..., 0], idx[..., 1]
    inside = (rows >= 0) & (rows < p.shape[0]) & (cols >= 0) & (cols < p.shape[1])
    painted = np.zeros(rows.shape, dtype=bool)
    painted[inside] = p[rows[inside], cols[inside]]

    # Ownership: a painted probe counts for this sample only if the nearest template sample
    # to its pixel's centre is this one, up to own_mm of arc (the sample's Voronoi cell, give
    # or take the discretisation). Asked once per distinct pixel.
    where = np.argwhere(painted)
    if len(where):
        flat = rows[painted] * p.shape[1] + cols[painted]
        pixels, back = np.unique(flat, return_inverse=True)
        centres = np.stack([pixels // p.shape[1], pixels % p.shape[1]], axis=1) + 0.5
        _, nearest = cKDTree(samples.points).query(centres)
        apart = np.abs(samples.arc[nearest[back]] - samples.arc[where[:, 0]])
        if samples.closed:
            apart = np.minimum(apart, samples.length - apart)
        painted[where[:, 0], where[:, 1]] = apart <= own_mm * px_per_mm + 1e-9

    n, m = painted.shape
    near = painted & (np.abs(s)[None, :] <= search_mm * px_per_mm + 1e-9)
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
    return CrossSections(offsets, resolution)


def centre_raster(
    centres: FloatArray,
    shape: tuple[int, int],
    resolution: float,
    width_mm: float = CENTRE_WIDTH_MM,
) -> npt.NDArray[np.bool_]:
    """The stroke's centre line as a raster: every pixel whose centre (idx + 0.5) is within
    ``width_mm / 2`` of a centre point, as the template line is drawn (the points are closer
    than that, so they join into a line)."""
    from scipy.ndimage import binary_dilation
    from scipy.spatial import cKDTree

    out = np.zeros(shape, dtype=bool)
    if not len(centres):
        return out
    radius = width_mm / 2 / (resolution * 1000.0)
    # Candidates: the pixels within radius + 1 of a centre's own pixel.
    idx = np.floor(centres).astype(np.intp)
    inside = (idx[:, 0] >= 0) & (idx[:, 0] < shape[0]) & (idx[:, 1] >= 0) & (idx[:, 1] < shape[1])
    seeds = np.zeros(shape, dtype=bool)
    seeds[idx[inside, 0], idx[inside, 1]] = True
    r = math.ceil(radius) + 1
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    candidates = np.argwhere(binary_dilation(seeds, structure=(yy**2 + xx**2) <= r * r))
    if len(candidates):
        d, _ = cKDTree(centres).query(candidates + 0.5)
        keep = candidates[d <= radius + 1e-9]
        out[keep[:, 0], keep[:, 1]] = True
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
        "centreline_error_p95_mm": float(np.percentile(after, 95)),
        "centreline_gap": sections.gap,
    }
