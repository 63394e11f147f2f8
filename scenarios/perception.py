"""What a person watching the robot paint can see, and nothing more.

Simulated users act on a :class:`Seen` each step, never on the env's true state. The press is
not visible (the tuft is pushed into the paper); what is visible is the **stroke it leaves on
the canvas** and the **brush itself**:

- **The stroke, measured on the raster.** The env hands a small window of the canvas around
  the brush (:func:`canvas_window`, a copy of a few thousand pixels each step).
  :func:`measure_stroke` reads the painted raster in a
  few cross-sections normal to the brush's recent direction of travel, just behind the brush
  (:func:`sections_behind`, from the brush positions a person has watched): in each it takes
  the painted run nearest the brush's path and the red template beside it. It reads the
  stroke in the painted sections nearest the brush (with bristle drag the paint trails the
  brush tip, so the first sections may show only the red line): the width is the mean run
  length of those laid in full (the stroke's front, where the patch has only begun to lay
  it, reads narrower); the red line is *uncovered* where its samples in the sections laid
  in full are unpainted, and the side it is uncovered on is where those samples lie relative
  to the paint.
  Only the sections are read (a few hundred pixels, vectorised), never the whole canvas.
- **From width to press: a belief learnt from example strokes.** A person does not know the
  contact model; the paper's participants chose among six styles "based on an example image"
  (Section 5). :class:`WidthBelief` is what such a person can have learnt: the widths of the
  preset styles' example strokes, *painted by the paint model and measured with*
  :func:`measure_stroke` (along and across the handle's lean axis, :func:`example_widths`),
  and a monotone guess between and beyond them: linear in press between the presets
  (extrapolated from the nearest two), linear in pitch between the upright and tilted ones,
  and for a heading between the two axes the width of an oval with those two widths as axes.
  It never reads ``BrushParams``' numbers or its width law.
- **The brush's tilt** is visible (a person sees the handle), and so is the gap under a lifted
  brush (``lift``).

**Just-noticeable differences.** Changes below a JND are not perceived: the simulated user
holds each percept (stroke width, tilt) and moves it to the newly measured value only when
the two differ by more than one JND, a dead band around the current percept (a hysteresis
quantiser). Why a dead band and not Weber-scaled noise: a JND is the change a person notices,
and below it a person stops correcting; noise of that size, drawn afresh every glance, would
instead make a simulated user chase its own noise at every refractory period (at heavy press
the width-to-press curve is flat, so a 10 % width noise is a 2 mm press noise). The dead band
keeps the run deterministic as well. The values:

- stroke width: a Weber fraction of 0.10 (``width_weber``), the middle of the 0.07-0.14 that
  Solomon, Morgan & Chubb (2011, "Efficiencies for the statistics of size discrimination",
  *Journal of Vision* 11(12):13, doi:10.1167/11.12.13) found necessary for 84 % correct 2AFC
  size (diameter) discrimination;
- brush tilt: 1.2 deg (``tilt_jnd_deg``): orientation discrimination thresholds are about
  0.6 deg near the principal meridians (Heeley & Buchanan-Smith 1990, "Recognition of
  stimulus orientation", *Vision Research* 30(10):1429-1437) and two to four times larger
  for oblique lines (the oblique effect: Appelle 1972, "Perception and discrimination as a
  function of stimulus orientation: the 'oblique effect' in man and animals",
  *Psychological Bulletin* 78(4):266-278; Orban, Vandenbussche & Vogels 1984, "Human
  orientation discrimination tested with long stimuli", *Vision Research* 24(2):121-128);
  a handle tilted 0-40 deg, seen in depth, is taken at twice the meridian value.

A person looks again every ``glance_interval_s`` (0.3 s: fixations in scene viewing last
about 330 ms on average, in reading about 225 ms; Rayner 1998, "Eye movements in reading and
information processing: 20 years of research", *Psychological Bulletin* 124(3):372-422);
between glances the percepts hold.
Delay and noise beyond the JND are the persona's business
(:mod:`acord_bench.scenarios.simulated_user`).
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from acord_bench.scenarios.paint import BrushParams, Canvas
    from acord_bench.scenarios.styles import StyleSpace

#: Cross-sections a glance reads, how far apart along the path and how far behind the brush
#: the nearest one lies (m), and how far to each side of the path each reaches (m).
SECTIONS = 10
SECTION_SPACING = 0.0022
SECTION_SKIP = 0.001
HALF_SPAN = 0.012
#: How many of the painted sections nearest the brush a glance reads the stroke in (11 mm).
NEAREST = 5
#: With the brush not moving (less than this much path behind it, m), the glance reads the
#: blob under the brush across the y axis (as a stroke travelling along x would be read).
STILL_PATH = 0.002
#: The glance reads the path back to where it turned by more than this from the brush's
#: heading (deg).
MAX_TURN_DEG = 45.0
_COS_TURN = math.cos(math.radians(MAX_TURN_DEG))


@dataclass(frozen=True, eq=False)
class CanvasWindow:
    """A small window of the canvas around the brush, what a person's eye takes in: the paint
    and the red line (``template``) over the same pixels, copies, with the world position of
    the window's far-left corner (``x_max``, ``y_max``, as in
    :class:`~acord_bench.scenarios.paint.Canvas`) and its metres per pixel."""

    paint: np.ndarray = field(repr=False)
    template: np.ndarray | None = field(repr=False)
    x_max: float
    y_max: float
    resolution: float

    def __eq__(self, other: object) -> bool:
        """Equal geometry and equal pixels (the env's determinism checks compare infos)."""
        if not isinstance(other, CanvasWindow):
            return NotImplemented
        same_template = (self.template is None and other.template is None) or (
            self.template is not None
            and other.template is not None
            and np.array_equal(self.template, other.template)
        )
        return (
            (self.x_max, self.y_max, self.resolution)
            == (other.x_max, other.y_max, other.resolution)
            and np.array_equal(self.paint, other.paint)
            and same_template
        )

    __hash__ = None  # type: ignore[assignment]


#: How far around the brush (m) the env's window reaches: the sections' reach behind the
#: brush and to each side.
WINDOW_RADIUS = 0.03


def canvas_window(
    canvas: Canvas,
    template: np.ndarray | None,
    centre_xy: Sequence[float] | np.ndarray,
    radius: float = WINDOW_RADIUS,
) -> CanvasWindow:
    """The square window of ``canvas`` (and of ``template``, a raster on its grid) reaching
    ``radius`` around ``centre_xy``: copies of a few thousand pixels, clipped to the canvas."""
    res = canvas.resolution
    h, w = canvas.shape
    r = (canvas.x_max - float(centre_xy[0])) / res
    c = (canvas.y_max - float(centre_xy[1])) / res
    span = radius / res
    r0, r1 = min(max(int(r - span), 0), h), min(max(int(r + span) + 1, 0), h)
    c0, c1 = min(max(int(c - span), 0), w), min(max(int(c + span) + 1, 0), w)
    return CanvasWindow(
        canvas.paint[r0:r1, c0:c1].copy(),
        None if template is None else template[r0:r1, c0:c1].copy(),
        canvas.x_max - r0 * res,
        canvas.y_max - c0 * res,
        res,
    )


@dataclass(frozen=True)
class Seen:
    """One step's view (world units).

    With a ``window`` of the canvas around the brush (the painting env hands one, with the
    red line on it) the user measures the stroke in it behind ``tip_xy``
    (:func:`measure_stroke`); ``stroke_width`` is then unused (0). Without one (a test's
    stand-in, or a non-painting env), ``stroke_width`` is the width the user would have
    measured.
    """

    t: float  #: seconds since the start of the episode
    progress: float  #: fraction of the shape's length painted so far, 0..1
    stroke_width: float  #: a measured stroke width (m) when no window is given; 0 otherwise
    lift: float  #: gap (m) between the tuft and the paper when not touching it; 0 otherwise
    pitch: float  #: the brush's visible tilt (rad), positive: the handle leans to the robot
    tip_xy: tuple[float, float] | None = None  #: where the brush is on the paper (m)
    window: CanvasWindow | None = field(default=None, repr=False, compare=False)

    @classmethod
    def from_info(cls, t: float, info: Mapping[str, Any]) -> Seen:
        """The view of the painting env's ``info`` at time ``t``: the window of the canvas
        around the brush and where the brush is (the stroke is measured from them, not read
        from the env)."""
        tip = info.get("tip_xy")
        return cls(
            float(t),
            float(info["progress"]),
            0.0,
            float(info["lift"]),
            float(info["pitch"]),
            None if tip is None else (float(tip[0]), float(tip[1])),
            info.get("view"),
        )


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
    pts = path_xy.tolist() if isinstance(path_xy, np.ndarray) else list(path_xy)
    if not pts:
        raise ValueError("sections_behind needs at least one brush position")
    pts.reverse()  # from the brush back
    arc = [0.0]
    for (x0, y0), (x1, y1) in zip(pts, pts[1:], strict=False):
        arc.append(arc[-1] + math.hypot(x1 - x0, y1 - y0))
    total = arc[-1]
    if total < STILL_PATH:
        x, y = float(pts[0][0]), float(pts[0][1])
        return np.tile([x, y], (count, 1)), np.tile([0.0, 1.0], (count, 1))
    n = sum(1 for j in range(count) if skip + spacing * j <= total) or 1
    # the path at skip + (j - 1) * spacing, j = 0 .. n + 1: section j's centre is point
    # j + 1, its heading from point j + 2 to point j (a spacing either side)
    grid, i = [], 1
    for j in range(n + 2):
        d = min(max(skip + (j - 1) * spacing, 0.0), total)
        while i < len(arc) - 1 and arc[i] < d:
            i += 1
        seg = arc[i] - arc[i - 1]
        f = (d - arc[i - 1]) / seg if seg > 0.0 else 0.0
        (x0, y0), (x1, y1) = pts[i - 1], pts[i]
        grid.append((x0 + f * (x1 - x0), y0 + f * (y1 - y0)))
    centres, normals = [], []
    first: tuple[float, float] | None = None
    for j in range(n):
        hx, hy = grid[j][0] - grid[j + 2][0], grid[j][1] - grid[j + 2][1]
        norm = math.hypot(hx, hy)
        hx, hy = (hx / norm, hy / norm) if norm > 1e-12 else (1.0, 0.0)
        if first is None:
            first = (hx, hy)
        elif hx * first[0] + hy * first[1] < _COS_TURN:
            # past a sharp turn (the heart's point) a section normal to the path there
            # would cut the stroke laid before the turn lengthwise: read only up to it
            break
        centres.append(grid[j + 1])
        normals.append((-hy, hx))
    return np.array(centres), np.array(normals)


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
    if paint.size == 0 or len(centres) == 0:  # a window off the canvas: nothing to see
        return NOTHING_SEEN
    half = max(1, int(round(half_span / res)))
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
    runs = _nearest_runs(painted, max(1, int(nearest)))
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
        off = ((idx[None, :] - mid[:, None]) * bare).sum(axis=1)
        vec = off @ normals[full] * (res / n_bare)
        gap = (float(vec[0]), float(vec[1]))
    line_seen = int(red.any(axis=1).sum())
    return StrokeMeasure(width, len(runs), line_seen, n_bare / total, gap, heading)


def glance(
    window: CanvasWindow | Canvas,
    path_xy: np.ndarray | Sequence[Sequence[float]],
    template: np.ndarray | None = None,
) -> StrokeMeasure:
    """One glance at a canvas window (or a whole :class:`Canvas`, with ``template`` on its
    grid) just behind a brush that came by ``path_xy`` (oldest first)."""
    centres, normals = sections_behind(path_xy)
    if isinstance(window, CanvasWindow):
        template = window.template
    return measure_stroke(
        window.paint, template, window.x_max, window.y_max, window.resolution, centres, normals
    )


# ---- the width-to-press belief ---------------------------------------------------------------


@dataclass(frozen=True)
class WidthBelief:
    """What a person believes a stroke's width says of the press, learnt from example strokes.

    ``presses`` (m, increasing) and ``pitches`` (rad, increasing) are the preset styles'
    axes; ``along[i][j]`` and ``across[i][j]`` the measured widths (m) of the example stroke
    at ``pitches[i]``, ``presses[j]`` travelling along x (the handle's lean axis) and along y.
    """

    presses: tuple[float, ...]
    pitches: tuple[float, ...]
    along: tuple[tuple[float, ...], ...]
    across: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        if len(self.presses) < 2:
            raise ValueError("WidthBelief needs example strokes at two presses at least")
        for table in (self.along, self.across):
            for row in table:
                if len(row) != len(self.presses) or not all(
                    b > a for a, b in zip(row, row[1:], strict=False)
                ):
                    raise ValueError(
                        f"WidthBelief: the example widths must grow with press ({row})"
                    )

    def expected(self, pitch: float, heading: tuple[float, float]) -> list[float]:
        """The widths (m) the person expects at each of ``presses`` for this tilt and
        direction of travel (plain floats: a handful of numbers, read every glance)."""
        p = abs(float(pitch))
        q = self.pitches
        if len(q) == 1:
            wa, wc = list(self.along[0]), list(self.across[0])
        else:
            k = bisect_left(q, p) - 1
            k = min(max(k, 0), len(q) - 2)
            f = (p - q[k]) / (q[k + 1] - q[k])  # linear, extrapolated past the last
            lo_a, hi_a, lo_c, hi_c = (
                self.along[k],
                self.along[k + 1],
                self.across[k],
                self.across[k + 1],
            )
            wa = [a + f * (b - a) for a, b in zip(lo_a, hi_a, strict=True)]
            wc = [a + f * (b - a) for a, b in zip(lo_c, hi_c, strict=True)]
        cx, cy = heading
        # across the travel the stroke shows the oval's extent normal to the heading
        return [math.hypot(a * cx, c * cy) for a, c in zip(wa, wc, strict=True)]

    def width(self, press: float, pitch: float, heading: tuple[float, float]) -> float:
        """The width (m) the person expects of a stroke at ``press`` (m): the inverse of
        :meth:`press` (0 for a brush not pressed in)."""
        if press <= 0.0:
            return 0.0
        w = self.expected(pitch, heading)
        p = self.presses
        k = min(max(bisect_left(p, press) - 1, 0), len(p) - 2)
        slope = (w[k + 1] - w[k]) / (p[k + 1] - p[k])
        return w[k] + slope * (press - p[k])

    def press(self, width: float, pitch: float, heading: tuple[float, float]) -> float:
        """The press (m) a person reads off a stroke ``width`` (m) wide: linear between the
        example presses, extrapolated from the nearest two, never below 0."""
        w = self.expected(pitch, heading)
        p = self.presses
        k = min(max(bisect_left(w, width) - 1, 0), len(w) - 2)
        slope = (p[k + 1] - p[k]) / max(w[k + 1] - w[k], 1e-9)
        return max(0.0, p[k] + slope * (width - w[k]))


def _example_width(
    brush: BrushParams,
    press: float,
    pitch: float,
    along_x: bool,
    speed: float = 0.04,
    dt: float = 0.05,
    seconds: float = 1.5,
) -> float:
    """The measured width of a straight example stroke at one style, travelling (nearly)
    along x or along y: 1.3 deg off the axis, so that the sections read it at every phase of
    the pixel grid (an axis-aligned stroke would read the same rounding in all of them)."""
    from acord_bench.scenarios.paint import Brush, Canvas

    canvas = Canvas(center_xy=(0.0, 0.0), size_m=(0.12, 0.12))
    b = Brush(brush)
    steps = int(round(seconds / dt))
    drift = 0.0005 / (SECTIONS * SECTION_SPACING)  # one pixel across the sections
    direction = np.array([1.0, drift] if along_x else [drift, 1.0])
    direction /= np.hypot(*direction)
    start = -0.5 * speed * seconds * direction
    lean = np.array([-1.0, 0.0]) if pitch >= 0 else np.array([1.0, 0.0])
    path = []
    for i in range(steps + 1):
        xy = start + direction * speed * dt * i
        b.step(xy, -press, pitch, lean, dt, canvas)
        path.append(xy)
    # read well behind the brush, where the stroke is laid in full whatever the drag
    centres, normals = sections_behind(np.array(path), skip=0.02)
    m = measure_stroke(
        canvas.paint,
        None,
        canvas.x_max,
        canvas.y_max,
        canvas.resolution,
        centres,
        normals,
        nearest=len(centres),
    )
    if not math.isfinite(m.width):  # pragma: no cover - a pressed brush always paints
        raise RuntimeError(f"the example stroke at press {press} m left no paint")
    return m.width


@lru_cache(maxsize=8)
def _belief(
    presses: tuple[float, ...], pitches: tuple[float, ...], brush: BrushParams
) -> WidthBelief:
    along = tuple(tuple(_example_width(brush, p, q, True) for p in presses) for q in pitches)
    across = tuple(tuple(_example_width(brush, p, q, False) for p in presses) for q in pitches)
    return WidthBelief(presses, pitches, along, across)


def example_widths(styles: StyleSpace, brush: BrushParams | None = None) -> WidthBelief:
    """The belief a person forms from the example strokes of ``styles``' presets (their
    distinct presses and pitches, each pair painted once along x and once along y with the
    paint model and measured on the raster). Cached: the same styles give the same belief."""
    from acord_bench.scenarios.paint import BrushParams

    presets = styles.preset_array()
    pressed = presets[presets[:, 0] > 0.0]
    presses = tuple(sorted({round(float(v), 9) for v in pressed[:, 0]}))
    pitches = tuple(sorted({round(abs(float(v)), 9) for v in pressed[:, 1]}))
    if len(presses) < 2:
        raise ValueError(
            "the style presets give fewer than two pressed depths: a person "
            "cannot learn what a stroke's width says of the press from them"
        )
    return _belief(presses, pitches, brush or BrushParams())


__all__ = [
    "HALF_SPAN",
    "WINDOW_RADIUS",
    "CanvasWindow",
    "canvas_window",
    "NOTHING_SEEN",
    "SECTIONS",
    "Seen",
    "StrokeMeasure",
    "WidthBelief",
    "example_widths",
    "glance",
    "measure_stroke",
    "sections_behind",
]
