"""Shape scores of a painting against its red template line: coverage and consistency.

Both scores take boolean rasters of one shape ``(H, W)``: ``template`` is the red line as
drawn on the paper (about 1.5 mm wide) and ``paint`` is where the brush deposited paint.

* **Coverage** is the share of template pixels that carry paint.
* **Consistency** is the coverage after the best small rigid motion (a translation and a
  rotation) of the painting onto the template. The paper uses it to tell a wrong shape
  from a right shape painted with a constant offset, so the motion must be small enough
  that it cannot turn a wrong shape into a right one.

Search ranges (the defaults of :func:`best_alignment`)
-----------------------------------------------------
* **Translations up to 6 mm** in any direction (a disc, not a square). The constant
  offsets the score is meant to forgive are a few millimetres: the bristle tuft trails the
  tip by a few mm at painting speed and pressure (the paper blames that drag for the RL
  condition's persistent offset), and placing a sheet and calibrating a brush tip by hand
  is good to a few mm as well. Six mm is four widths of the template line: a painting that
  is right up to such an offset scores near 1, while a painting more than a centimetre off
  (or a shape that differs by more than that anywhere) does not.
* **Rotations up to 6 degrees** about the template's centroid, on a 1 degree grid refined
  to 0.1 degree within half a degree of the best one. A sheet placed by hand is a few
  degrees out at most; at the shapes' size (10 to 20 cm across) 6 degrees already moves
  the far end by 5 to 10 mm, the same order as the translation range. Larger ranges would
  start to forgive mirrored, skewed or wrongly proportioned shapes.

The motion and its exactness
----------------------------
An alignment ``(shift, angle)`` moves the painting first by the integer pixel ``shift``
and then rotates it by ``angle`` about the template's centroid ``c``. It is evaluated by
mapping each template pixel ``t`` back into the painting, to the nearest pixel of
``R(-angle) (t - c) + c - shift``, and counting the template pixels whose source is
painted (sources outside the raster are unpainted). :func:`align_painting` applies the
same backward map to every pixel, so the coverage of its output is exactly the reported
consistency.

The search is exact on its grid: for every grid angle the template pixels are rotated
once and then every integer shift of the window is counted at once by gathering the
painting's ``(2m + 1) x (2m + 1)`` neighbourhood of each rotated template pixel and adding
them up; that is the same count a brute-force loop over shifts gives, without the loop.
The work is ``angles x template pixels x shifts`` byte additions, which is cheaper than an
FFT correlation here because the template line is thin. The identity motion is always on
the grid, so consistency is never below coverage.

Ties (a broad stroke can cover the whole template under many motions) go to the smallest
rotation, then the shortest shift, so a painting that needs no correction gets none.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType

import numpy as np
import numpy.typing as npt
from numpy.lib.stride_tricks import sliding_window_view

from acord_bench.kernel_loader import load_kernels
from acord_bench.scoring_templates import Template, template_of

__all__ = [
    "DEFAULT_MAX_ANGLE_DEG",
    "DEFAULT_MAX_SHIFT_M",
    "DEFAULT_RESOLUTION",
    "Alignment",
    "align_painting",
    "as_rasters",
    "best_alignment",
    "consistency",
    "coverage",
    "kept_alignment",
]

DEFAULT_RESOLUTION = 0.0005  # m per pixel, the canvas raster's default
DEFAULT_MAX_SHIFT_M = 0.006
DEFAULT_MAX_ANGLE_DEG = 6.0

# uint16 sums of 0/1 bytes stay exact for this many template pixels per chunk.
_SUM_CHUNK = 65535

BoolRaster = npt.NDArray[np.bool_]


def _kernels() -> ModuleType | None:
    """The compiled run-based count (:mod:`acord_bench.scoring_kernels`, imported on the
    first score), or None where :func:`~acord_bench.kernel_loader.load_kernels` runs numpy
    (numba missing, or ``ACORD_BENCH_NUMPY_KERNELS=1``). Both give the same alignment."""
    return load_kernels("acord_bench.scoring_kernels")


@dataclass(frozen=True)
class Alignment:
    """The best small rigid motion of a painting onto its template, with both scores.

    The painting is moved first by ``shift_px`` (whole pixels, row then column) and then
    rotated by ``angle_deg`` about ``center_px``, the template's centroid. A positive angle
    turns the +column axis towards -row: counter-clockwise on a raster shown with row 0
    at the top.
    """

    shift_px: tuple[int, int]
    angle_deg: float
    consistency: float
    coverage: float
    center_px: tuple[float, float]
    resolution: float = DEFAULT_RESOLUTION

    @property
    def shift_m(self) -> tuple[float, float]:
        """The shift in metres (row, column) at the raster's resolution."""
        return (self.shift_px[0] * self.resolution, self.shift_px[1] * self.resolution)

    @property
    def shift_norm_m(self) -> float:
        """Length of the shift in metres."""
        return math.hypot(*self.shift_m)


def as_rasters(paint: npt.ArrayLike, template: npt.ArrayLike) -> tuple[BoolRaster, BoolRaster]:
    """The painting and the template as boolean rasters of one shape (nonzero counts as set,
    so 0/1 integer or float masks work too); a :class:`ValueError` says what is wrong with
    them (not 2-D, shapes that differ, a template with no pixel set)."""
    p = np.asarray(paint).astype(bool, copy=False)
    t = np.asarray(template).astype(bool, copy=False)
    if t.ndim != 2:
        raise ValueError(f"template must be a 2-D raster (H, W); got shape {t.shape}")
    if p.shape != t.shape:
        raise ValueError(
            f"paint and template must have the same shape; got paint {p.shape} and "
            f"template {t.shape}"
        )
    if not t.any():
        raise ValueError(
            "template has no pixels set, so there is no line to cover; render the shape's "
            "template line onto the raster before scoring"
        )
    return p, t


def coverage(paint: npt.ArrayLike, template: npt.ArrayLike) -> float:
    """Share of template pixels that carry paint, in [0, 1].

    ``paint`` and ``template`` are rasters of the same shape; any nonzero value counts as
    set. An empty painting scores 0. An empty template has no line to cover and raises
    :class:`ValueError` rather than returning a made-up score.
    """
    p, t = as_rasters(paint, template)
    return float(np.count_nonzero(p & t)) / float(np.count_nonzero(t))


def _rotated_sources(
    points: npt.NDArray[np.float64], center: npt.NDArray[np.float64], angle_deg: float
) -> npt.NDArray[np.intp]:
    """Nearest painting pixel that the backward map at ``angle_deg`` sends each point to.

    Every score and :func:`align_painting` go through this one function, so they round the
    same way and agree to the pixel.
    """
    a = math.radians(angle_deg)
    cos, sin = math.cos(a), math.sin(a)
    d = points - center
    # R(-a) in (row, col) coordinates; R(a) is [[cos, -sin], [sin, cos]].
    rows = cos * d[:, 0] + sin * d[:, 1] + center[0]
    cols = -sin * d[:, 0] + cos * d[:, 1] + center[1]
    return np.rint(np.stack([rows, cols], axis=1)).astype(np.intp)


def _shift_counts(
    padded: npt.NDArray[np.uint8],
    pad: int,
    sources: npt.NDArray[np.intp],
    base: tuple[int, int],
    reach: int,
    step: int,
) -> npt.NDArray[np.int64]:
    """Template pixels covered for every shift ``base + step * (i, j)``, ``|i|, |j| <= reach``.

    Entry ``[i + reach, j + reach]`` counts the sources ``q`` with ``paint[q - shift]`` set.
    ``padded`` is the painting with ``pad`` unpainted pixels on every side, enough that no
    window leaves it.
    """
    span = 2 * reach * step + 1
    windows = sliding_window_view(padded, (span, span))[:, :, ::step, ::step]
    # The window starting at q + pad - base - reach * step holds paint[q - shift] at index
    # reach - shift, so it is read back to front below.
    top = sources[:, 0] + (pad - base[0] - reach * step)
    left = sources[:, 1] + (pad - base[1] - reach * step)
    total = np.zeros((2 * reach + 1) ** 2, dtype=np.int64)
    for start in range(0, len(sources), _SUM_CHUNK):
        stop = start + _SUM_CHUNK
        gathered = windows[top[start:stop], left[start:stop]]
        flat = gathered.reshape(len(gathered), -1)
        total += np.add.reduce(flat, axis=0, dtype=np.uint16)
    return total.reshape(2 * reach + 1, 2 * reach + 1)[::-1, ::-1]


Tables = tuple[npt.NDArray[np.integer], npt.NDArray[np.integer], int, int]
Candidate = tuple[int, float, int, int]


def _tables(p: BoolRaster, pad: int, template: Template, kernels: ModuleType) -> Tables:
    """The row and column prefix tables of the painting around the template (``pad`` pixels
    round its bounding box, zero outside the raster; :data:`LANES` columns wider on the
    right, so that every run counts in whole vectors) and the table's top left pixel."""
    r0, c0 = template.low[0] - pad, template.low[1] - pad
    r1, c1 = template.high[0] + pad, template.high[1] + pad
    shape = (r1 - r0 + 2, c1 - c0 + 2 + kernels.LANES)
    # uint16 counts are exact below 2^16 template pixels (scoring_kernels.runs_best)
    small = max(shape) < 2**16 and len(template.points) < 2**16
    counts = np.uint16 if small else np.int32
    rows = np.empty((shape[0], shape[1] + 1), counts)
    cols = np.empty((shape[0] + 1, shape[1]), counts)
    kernels.piece_prefixes(p.view(np.uint8), r0, c0, c1 - c0 + 2, rows, cols)
    return rows, cols, int(r0), int(c0)


#: ``search(angles, base, reach, best, settle)``: the best (count, angle, drow, dcol) of
#: ``best`` and every shift ``base + step * (i, j)``, ``|i|, |j| <= reach``, in the disc, of
#: every angle in turn, stopping after angle 0 where it covers ``settle`` pixels.
Search = Callable[[tuple[float, ...], tuple[int, int], int, Candidate, int], Candidate]
#: No candidate yet: any count beats it.
_NONE: Candidate = (-1, 0.0, 0, 0)


def _searcher(
    p: BoolRaster, pad: int, template: Template, step: int, max_shift_px: float
) -> Search:
    """The search of some angles (:data:`Search`): compiled and run-based where numba is,
    every angle in one call (:func:`~acord_bench.scoring_kernels.grid_best`), the numpy
    gather of each angle in turn else. ``pad`` is how far any source, shifted, can land
    outside the template's bounding box."""
    kernels = _kernels()
    if kernels is None:
        padded = np.pad(p.view(np.uint8), pad)
        points, center = template.points, template.center

        def gather(
            angles: tuple[float, ...],
            base: tuple[int, int],
            reach: int,
            best: Candidate,
            settle: int,
        ) -> Candidate:
            candidates = [best] if best[0] >= 0 else []
            for angle in angles:
                sources = _rotated_sources(points, center, angle)
                counts = _shift_counts(padded, pad, sources, base, reach, step)
                found = _window_best(counts, base, reach, step, max_shift_px, angle)
                if found is not None:
                    candidates.append(found)
                    if angle == 0.0 and found[0] == settle:
                        break
            return _best(candidates)

        return gather
    prefix, col_prefix, r0, c0 = _tables(p, pad, template, kernels)
    limit_sq = max_shift_px**2 + 1e-9

    def runs(
        angles: tuple[float, ...], base: tuple[int, int], reach: int, best: Candidate, settle: int
    ) -> Candidate:
        packed, starts = template.packed(kernels, angles)
        count, angle, drow, dcol = kernels.grid_best(
            prefix,
            col_prefix,
            -r0,
            -c0,
            packed,
            starts,
            np.array(angles, np.float64),
            base[0],
            base[1],
            reach,
            step,
            limit_sq,
            best,
            settle,
        )
        return (int(count), float(angle), int(drow), int(dcol))

    return runs


def _angle_grid(max_angle_deg: float, step_deg: float) -> list[float]:
    n = math.floor(max_angle_deg / step_deg + 1e-9)
    return [k * step_deg for k in range(-n, n + 1)]


def _best(candidates: list[tuple[int, float, int, int]]) -> tuple[int, float, int, int]:
    # Most covered pixels first; among equals the smallest motion, then a fixed order so
    # the result does not depend on how the grid was walked.
    def key(c: tuple[int, float, int, int]) -> tuple[int, float, int, float, int, int]:
        count, angle, drow, dcol = c
        return (-count, abs(angle), drow**2 + dcol**2, angle, drow, dcol)

    return min(candidates, key=key)


def _window_best(
    counts: npt.NDArray[np.int64],
    base: tuple[int, int],
    reach: int,
    step: int,
    max_shift_px: float,
    angle_deg: float,
) -> tuple[int, float, int, int] | None:
    """Best (count, angle, drow, dcol) of one window of shifts, limited to the shift disc."""
    offsets = np.arange(-reach, reach + 1) * step
    drow = base[0] + offsets[:, None]
    dcol = base[1] + offsets[None, :]
    inside = drow**2 + dcol**2 <= max_shift_px**2 + 1e-9
    if not inside.any():
        return None
    masked = np.where(inside, counts, -1)
    top = masked.max()
    ties = np.argwhere(masked == top)
    return _best([(int(top), angle_deg, int(drow[i, 0]), int(dcol[0, j])) for i, j in ties])


def best_alignment(
    paint: npt.ArrayLike,
    template: npt.ArrayLike,
    *,
    resolution: float = DEFAULT_RESOLUTION,
    max_shift_m: float = DEFAULT_MAX_SHIFT_M,
    max_angle_deg: float = DEFAULT_MAX_ANGLE_DEG,
    angle_step_deg: float = 1.0,
    shift_step_px: int = 1,
    refine_step_deg: float | None = 0.1,
) -> Alignment:
    """The small rigid motion of the painting that covers the most template pixels.

    Searches every angle ``k * angle_step_deg`` within ``max_angle_deg`` and, for each,
    every shift that is a multiple of ``shift_step_px`` and at most ``max_shift_m`` long
    (at ``resolution`` metres per pixel); the result equals a brute-force search over that
    grid. With ``refine_step_deg`` set, the angles within half a grid step of the best one
    are then tried at that finer step (still within ``max_angle_deg``), each with the
    shifts around the best one that half a grid step of rotation can move a template pixel
    by. The refinement only ever raises the score; pass ``None`` to search the grid alone.

    Both scores are in the returned :class:`Alignment`; see the module docstring for the
    motion's definition, the default ranges and the tie rule.
    """
    p, t = as_rasters(paint, template)
    return kept_alignment(
        p,
        template_of(t),
        resolution=resolution,
        max_shift_m=max_shift_m,
        max_angle_deg=max_angle_deg,
        angle_step_deg=angle_step_deg,
        shift_step_px=shift_step_px,
        refine_step_deg=refine_step_deg,
    )


def kept_alignment(
    p: BoolRaster,
    template_: Template,
    *,
    resolution: float = DEFAULT_RESOLUTION,
    max_shift_m: float = DEFAULT_MAX_SHIFT_M,
    max_angle_deg: float = DEFAULT_MAX_ANGLE_DEG,
    angle_step_deg: float = 1.0,
    shift_step_px: int = 1,
    refine_step_deg: float | None = 0.1,
) -> Alignment:
    """:func:`best_alignment` of the boolean raster ``p`` onto a template kept by
    :func:`~acord_bench.scoring_templates.template_of` (read once for several paintings)."""
    if p.dtype != np.bool_ or p.shape != template_.shape:
        want = f"a boolean raster of the template's shape {template_.shape}"
        raise ValueError(f"paint must be {want}; got {p.dtype} {p.shape}")
    if resolution <= 0:
        raise ValueError(f"resolution must be positive (m per pixel); got {resolution}")
    if max_shift_m < 0 or max_angle_deg < 0:
        raise ValueError(
            f"search ranges must be non-negative; got max_shift_m={max_shift_m}, "
            f"max_angle_deg={max_angle_deg}"
        )
    if angle_step_deg <= 0 or shift_step_px < 1:
        raise ValueError(
            f"angle_step_deg must be positive and shift_step_px at least 1; got "
            f"{angle_step_deg} and {shift_step_px}"
        )
    if refine_step_deg is not None and refine_step_deg <= 0:
        raise ValueError(f"refine_step_deg must be positive or None; got {refine_step_deg}")
    points, center, radius = template_.points, template_.center, template_.radius
    n_template = len(points)
    base_coverage = float(template_.painted(p)) / n_template
    center_px = (float(center[0]), float(center[1]))
    if base_coverage == 0.0 and not p.any():  # paint on the template is paint
        return Alignment((0, 0), 0.0, 0.0, 0.0, center_px, resolution)

    max_shift_px = max_shift_m / resolution
    reach = math.floor(max_shift_px / shift_step_px + 1e-9)
    # Rotated sources can leave the raster by up to the largest arc a template pixel moves.
    sweep = math.ceil(math.radians(max_angle_deg) * radius) + 1
    # Refinement windows are centred on a shift up to ``reach`` steps out and reach as far
    # again.
    pad = 2 * reach * shift_step_px + sweep
    search = _searcher(p, pad, template_, shift_step_px, max_shift_px)
    # The identity's rotation first: where it covers every template pixel nothing can beat
    # it (a tie at another angle loses on the angle, and so does every refined angle).
    grid = tuple(sorted(_angle_grid(max_angle_deg, angle_step_deg), key=abs))
    best = search(grid, (0, 0), reach, _NONE, n_template)
    settled = best[0] == n_template and best[1] == 0.0

    if not settled and refine_step_deg is not None and refine_step_deg < angle_step_deg:
        # Only half a step each way: an optimum further out is nearer the neighbouring grid
        # angle, which then would have scored better. Half a step of rotation moves a
        # template pixel by at most ``local`` pixels, so the best shift of a fine angle lies
        # that close to the coarse best shift.
        half = angle_step_deg / 2
        local = math.ceil(math.radians(half) * radius / shift_step_px) + 1
        local = min(local, reach)
        n_fine = math.floor(half / refine_step_deg + 1e-9)
        fine = []
        for k in range(-n_fine, n_fine + 1):
            # Rounded so that the reported angle is the one that was scored, to the bit.
            angle = round(best[1] + k * refine_step_deg, 10)
            if k != 0 and abs(angle) <= max_angle_deg + 1e-9:
                fine.append(angle)
        if fine:
            best = search(tuple(fine), (best[2], best[3]), local, best, -1)

    count, angle, drow, dcol = best
    return Alignment(
        shift_px=(drow, dcol),
        angle_deg=angle,
        consistency=count / n_template,
        coverage=base_coverage,
        center_px=center_px,
        resolution=resolution,
    )


def consistency(
    paint: npt.ArrayLike,
    template: npt.ArrayLike,
    *,
    resolution: float = DEFAULT_RESOLUTION,
    max_shift_m: float = DEFAULT_MAX_SHIFT_M,
    max_angle_deg: float = DEFAULT_MAX_ANGLE_DEG,
    angle_step_deg: float = 1.0,
    shift_step_px: int = 1,
    refine_step_deg: float | None = 0.1,
) -> float:
    """Coverage after the best small rigid alignment; never below :func:`coverage`.

    The keywords are those of :func:`best_alignment`.
    """
    return best_alignment(
        paint,
        template,
        resolution=resolution,
        max_shift_m=max_shift_m,
        max_angle_deg=max_angle_deg,
        angle_step_deg=angle_step_deg,
        shift_step_px=shift_step_px,
        refine_step_deg=refine_step_deg,
    ).consistency


def align_painting(
    paint: npt.ArrayLike,
    alignment: Alignment,
    template_shape: tuple[int, int],
    window: tuple[int, int, int, int] | None = None,
) -> BoolRaster:
    """The painting moved by ``alignment``, on a raster of ``template_shape``.

    Every output pixel takes the painting's value at its backward-mapped source (nearest
    pixel; unpainted outside the painting), the same map the scores use, so
    ``coverage(align_painting(paint, a, template.shape), template)`` equals
    ``a.consistency``. Layering the aligned paintings of one condition shows where its
    shapes go wrong once constant offsets are taken out. With ``window`` (top, left,
    bottom, right; bottom and right exclusive) only those pixels are mapped and the rest are
    left unpainted: a window holding the whole template keeps that equality, for a fraction
    of the work.
    """
    p = np.asarray(paint).astype(bool, copy=False)
    if p.ndim != 2:
        raise ValueError(f"paint must be a 2-D raster (H, W); got shape {p.shape}")
    h, w = template_shape
    top, left, bottom, right = window if window is not None else (0, 0, h, w)
    grid = np.indices((bottom - top, right - left)).reshape(2, -1).T.astype(np.float64)
    grid += (top, left)
    center = np.asarray(alignment.center_px, dtype=np.float64)
    sources = _rotated_sources(grid, center, alignment.angle_deg)
    sources -= np.asarray(alignment.shift_px, dtype=np.intp)
    rows, cols = sources[:, 0], sources[:, 1]
    inside = (rows >= 0) & (rows < p.shape[0]) & (cols >= 0) & (cols < p.shape[1])
    values = np.zeros(len(grid), dtype=bool)
    values[inside] = p[rows[inside], cols[inside]]
    out = np.zeros((h, w), dtype=bool)
    out[top:bottom, left:right] = values.reshape(bottom - top, right - left)
    return out
