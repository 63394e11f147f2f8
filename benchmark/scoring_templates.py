"""What the scores keep of a scenario's template between paintings: of its raster, for the
consistency search (:func:`acord_bench.scoring.best_alignment`), and of its line, for the
centre-line measures (:mod:`acord_bench.centreline`).

A sweep worker scores many paintings of the same few templates, and an episode aligns two
rasters onto its template (the painting for consistency, the stroke's centre line for the
centre-line error). Everything the search needs of the template alone is made once and kept
here: its pixels (``np.argwhere``'s order), their centroid and radius, and, for the compiled
search, the runs of its rotation at each angle searched
(:func:`acord_bench.scoring_kernels.mixed_runs`). Of the template line the centre-line
measures keep its samples (points every step of arc length, their normals and arc positions,
:func:`template_samples`) and the probe layout of their cross-sections on a canvas (the pixel
each probe reads and whether its sample owns it, :func:`probe_layout`). What is kept is the
same array that would be computed afresh, so a kept template changes no bit of a score.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType

import numpy as np
import numpy.typing as npt

__all__ = [
    "OWN_MM",
    "PROBE_STEP_PX",
    "REACH_MM",
    "SEARCH_MM",
    "ProbeLayout",
    "Runs",
    "Template",
    "TemplateSamples",
    "probe_layout",
    "template_of",
    "template_samples",
]

BoolRaster = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]

IntArray = npt.NDArray[np.int64]
#: Row runs (row, lo, hi) and column runs (col, lo, hi) of :func:`acord_bench.scoring_kernels.
#: mixed_runs`.
Runs = tuple[IntArray, IntArray, IntArray, IntArray, IntArray, IntArray]
#: The runs of several angles end to end, with where each angle's row and column runs start.
Packed = tuple[tuple[IntArray, ...], tuple[IntArray, ...]]


class Template:
    """What the search needs of a template raster alone, kept for its next painting: its
    pixels, centroid and radius, and (compiled search) the runs of its rotation at every
    angle searched so far (:func:`acord_bench.scoring_kernels.mixed_runs`)."""

    def __init__(self, t: BoolRaster) -> None:
        # np.argwhere(t), in the same row-major order, at a fifteenth of its cost.
        #: the template pixels' flat indices (``row * W + col``), ascending
        self.flat = np.flatnonzero(t)
        #: the raster's (height, width)
        self.shape = (int(t.shape[0]), int(t.shape[1]))
        rows, cols = np.divmod(self.flat, t.shape[1])
        self.points = np.stack((rows, cols), axis=1).astype(np.float64)
        self.center = self.points.mean(axis=0)
        self.radius = float(np.sqrt(((self.points - self.center) ** 2).sum(axis=1)).max())
        #: the pixels' bounding box, (top, left) and (bottom, right), inclusive
        self.low = (int(rows.min()), int(cols.min()))
        self.high = (int(rows.max()), int(cols.max()))
        d = self.points - self.center
        self._d = (np.ascontiguousarray(d[:, 0]), np.ascontiguousarray(d[:, 1]))
        for kept in (self.flat, self.points, self.center, *self._d):  # shared: kept
            kept.flags.writeable = False
        self._runs: dict[float, Runs] = {}
        self._packs: dict[tuple[float, ...], Packed] = {}

    def painted(self, p: BoolRaster) -> int:
        """How many template pixels the raster ``p`` (of the template's shape) has set:
        ``count_nonzero(p & t)``, read at the template's pixels alone."""
        return int(np.count_nonzero(p.reshape(-1)[self.flat]))

    def rotations(self, kernels: ModuleType) -> Callable[[float], Runs]:
        """``runs(angle)``: the template's runs rotated by ``angle`` degrees, made once."""
        d_row, d_col = self._d
        center_row, center_col = float(self.center[0]), float(self.center[1])
        kept = self._runs

        def runs(angle: float) -> Runs:
            found = kept.get(angle)
            if found is None:
                if len(kept) >= _ANGLES_KEPT:
                    kept.clear()
                a = math.radians(angle)
                found = kernels.mixed_runs(
                    d_row, d_col, center_row, center_col, math.cos(a), math.sin(a)
                )
                kept[angle] = found
            return found

        return runs

    def packed(self, kernels: ModuleType, angles: tuple[float, ...]) -> Packed:
        """The runs of every angle of ``angles`` end to end, as
        :func:`acord_bench.scoring_kernels.blocks_best` takes them: the six run arrays and
        where each angle's row runs and column runs start (one more entry, the end), made
        once per list of angles."""
        found = self._packs.get(angles)
        if found is None:
            if len(self._packs) >= _PACKS_KEPT:
                self._packs.clear()
            rotations = self.rotations(kernels)
            each = [rotations(angle) for angle in angles]
            runs = tuple(np.concatenate([r[k] for r in each]) for k in range(6))
            starts = tuple(
                np.cumsum([0] + [len(r[k]) for r in each], dtype=np.int64) for k in (0, 3)
            )
            for kept in (*runs, *starts):
                kept.flags.writeable = False
            found = self._packs[angles] = (runs, starts)
        return found


#: Templates by their raster (shape and set pixels): a worker scores the same few scenarios.
_TEMPLATES: dict[tuple[tuple[int, ...], bytes], Template] = {}
_TEMPLATES_KEPT = 8
#: Rotations kept per template: the default search's 13 grid and 120 fine angles, and more.
_ANGLES_KEPT = 512
#: Lists of angles packed per template: the grid's, and the fine angles round each grid angle.
_PACKS_KEPT = 64


def template_of(t: BoolRaster) -> Template:
    """The search's view of the template raster ``t``, made once per template (the last
    :data:`_TEMPLATES_KEPT` are kept)."""
    key = (t.shape, np.packbits(t).tobytes())
    found = _TEMPLATES.get(key)
    if found is None:
        while len(_TEMPLATES) >= _TEMPLATES_KEPT:
            del _TEMPLATES[next(iter(_TEMPLATES))]
        found = _TEMPLATES[key] = Template(t)
    return found


# -- the template line's samples and probe layout (the centre-line measures) ------------

#: The nearest paint along a normal must be this close to the line for the sample to count as
#: stroked: the consistency alignment's shift range (a stroke further off is not forgiven).
SEARCH_MM = 6.0
#: How far along a normal a cross-section may reach, either side: wider than any stroke the
#: brush paints (its footprint at the heaviest press is about 10 mm across).
REACH_MM = 12.0
#: A probe belongs to a sample's cross-section if its nearest template sample is at most this
#: far along the line (a few sample steps: the discretisation of a curved polyline).
OWN_MM = 1.5
#: Probes along a normal, in pixels.
PROBE_STEP_PX = 0.5
#: Two samples within OWN_MM of each other, each on the other's line, whose directions differ
#: by at most this (either way along the line) lie on one place the line passes twice.
RETRACE_DEG = 30.0
_RETRACE_COS = math.cos(math.radians(RETRACE_DEG))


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
            _SAMPLE_KEYS.pop(id(_SAMPLES.pop(next(iter(_SAMPLES)))), None)
        _SAMPLES[key] = samples
        _SAMPLE_KEYS[id(samples)] = (samples, _samples_key(samples))
    return samples


#: The content key of each kept sample set (:func:`probe_layout`'s, made once), by the
#: samples' id, with the samples themselves (so that the id is not reused while kept).
_SAMPLE_KEYS: dict[int, tuple[TemplateSamples, tuple[object, ...]]] = {}


def _samples_key(samples: TemplateSamples) -> tuple[object, ...]:
    return (
        samples.points.tobytes(),
        samples.normals.tobytes(),
        samples.arc.tobytes(),
        samples.length,
        samples.closed,
    )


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
class ProbeLayout:
    """Where each probe of each template sample reads the painting: everything about the
    cross-sections that depends on the template line and the canvas alone, not on the paint,
    so it is computed once per scenario and canvas (:func:`probe_layout`)."""

    #: (N, M) flat index (``row * W + col``) of the pixel each probe reads; -1 where the
    #: probe is outside the raster or its pixel belongs to another sample (never painted);
    #: int32 where the raster's indices fit (half the memory a painting's read walks)
    pixels: npt.NDArray[np.int32] | npt.NDArray[np.intp]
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
    kept = _SAMPLE_KEYS.get(id(samples))
    # samples of template_samples are kept read-only, their key with them
    content = kept[1] if kept is not None and kept[0] is samples else _samples_key(samples)
    key = (*content, tuple(shape), resolution, search_mm, reach_mm, own_mm)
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
        mine, theirs = where[:, 0], nearest[back]
        apart = np.abs(samples.arc[theirs] - samples.arc[mine])
        if samples.closed:
            apart = np.minimum(apart, samples.length - apart)
        own = own_mm * px_per_mm + 1e-9
        owned = apart <= own
        # A line that passes the same place again (a stem drawn down and back up, a T's bar
        # drawn from its middle): there the two passes' samples lie on one line, and which
        # one is nearest to a probe is a tie the pixel grid breaks, all one way; the probe is
        # this sample's too, or one pass would take every probe and the other read as
        # unstroked. Each sample must lie on the other's line (within half a probe step) and
        # the two run the same way: two stretches that only meet (a corner, a V down to
        # RETRACE_DEG, the heart's 20 degree point) share no place beyond own_mm of arc.
        other = ~owned
        if other.any():
            a, b = mine[other], theirs[other]
            gap = samples.points[b] - samples.points[a]
            na, nb = samples.normals[a], samples.normals[b]
            on_a = np.abs((gap * na).sum(axis=1)) <= PROBE_STEP_PX
            on_b = np.abs((gap * nb).sum(axis=1)) <= PROBE_STEP_PX
            parallel = np.abs((na * nb).sum(axis=1)) >= _RETRACE_COS
            close = np.hypot(gap[:, 0], gap[:, 1]) <= own
            owned[np.flatnonzero(other)[on_a & on_b & parallel & close]] = True
        pixels[where[owned, 0], where[owned, 1]] = flat[owned]
    near = np.abs(s) <= search_mm * px_per_mm + 1e-9
    if shape[0] * shape[1] < 2**31:
        return ProbeLayout(pixels.astype(np.int32), s, near, shape)
    return ProbeLayout(pixels, s, near, shape)
