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
  Only the sections are read (a few hundred pixels), never the whole canvas; the
  measuring is :mod:`acord_bench.scenarios.stroke_measure`'s.
- **From width to press: a belief learnt from example strokes.** A person does not know the
  contact model; the paper's participants chose among six styles "based on an example image"
  (Section 5). :class:`WidthBelief` is what such a person can have learnt: the widths of the
  preset styles' example strokes, *painted by the paint model and measured with*
  :func:`measure_stroke` (along and across the handle's lean axis, :func:`example_widths`),
  and a monotone guess between and beyond them: linear in press between the presets
  (extrapolated from the nearest two), linear in pitch between the upright and tilted ones,
  and for a heading between the two axes the width of an oval with those two widths as axes.
  It never reads ``BrushParams``' numbers or its width law
  (:mod:`acord_bench.scenarios.width_belief`).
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

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

# What a glance measures, and what the width says of the press: their own modules, their
# names importable from here as well.
from acord_bench.scenarios.stroke_measure import (
    HALF_SPAN,
    MAX_TURN_DEG,
    NOTHING_SEEN,
    SECTIONS,
    StrokeMeasure,
    measure_stroke,
    sections_behind,
)
from acord_bench.scenarios.stroke_measure import _nearest_runs as _nearest_runs
from acord_bench.scenarios.width_belief import WidthBelief, example_widths

if TYPE_CHECKING:
    from acord_bench.scenarios.paint import Canvas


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


def _window(
    paint: np.ndarray, template: np.ndarray | None, x_max: float, y_max: float, resolution: float
) -> CanvasWindow:
    """``CanvasWindow(paint, template, x_max, y_max, resolution)``, made without the frozen
    dataclass's one ``object.__setattr__`` per field (the env makes one every step)."""
    window = object.__new__(CanvasWindow)
    window.__dict__.update(
        paint=paint, template=template, x_max=x_max, y_max=y_max, resolution=resolution
    )
    return window


def window_of(
    canvas: Canvas, paint: np.ndarray, template: np.ndarray | None, r0: int, c0: int
) -> CanvasWindow:
    """The :class:`CanvasWindow` of copies ``paint`` and ``template`` of ``canvas``'s rasters
    from row ``r0`` and column ``c0`` (as :func:`canvas_window` cuts them; the env's view,
    :class:`.env_view.StepView`, makes its window so from the copies it cuts where read)."""
    res = canvas.resolution
    return _window(paint, template, canvas.x_max - r0 * res, canvas.y_max - c0 * res, res)


#: float64's dtype (numpy's one instance: an ``is`` test where ``==`` costs more).
_F64 = np.dtype(np.float64)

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
    cx, cy = float(centre_xy[0]), float(centre_xy[1])
    res = canvas.resolution
    h, w = canvas.shape
    r = (canvas.x_max - cx) / res
    c = (canvas.y_max - cy) / res
    span = radius / res
    r0, r1 = min(max(int(r - span), 0), h), min(max(int(r + span) + 1, 0), h)
    c0, c1 = min(max(int(c - span), 0), w), min(max(int(c + span) + 1, 0), w)
    return _window(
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
        tip = tip_of(info)
        # made without the frozen dataclass's one object.__setattr__ per field (once a step)
        seen = object.__new__(cls)
        seen.__dict__.update(
            t=float(t),
            progress=float(info["progress"]),
            stroke_width=0.0,
            lift=float(info["lift"]),
            pitch=float(info["pitch"]),
            tip_xy=tip,
            window=info.get("view"),
        )
        return seen


def tip_of(info: Mapping[str, Any]) -> tuple[float, float] | None:
    """Where the brush is in the painting env's ``info`` (``tip_xy``), as two Python floats
    (None where the info has no ``tip_xy``)."""
    tip = info.get("tip_xy")
    if tip is None:
        return None
    if type(tip) is np.ndarray and tip.dtype is _F64 and tip.shape == (2,):
        x, y = tip.tolist()  # Python floats already
        return x, y
    if isinstance(tip, np.ndarray):
        tip = tip.tolist()
    return float(tip[0]), float(tip[1])


def kept(seen: Seen) -> Seen:
    """``seen`` with copies of its window's rasters (to be read later as they are now),
    made as :meth:`Seen.from_info` makes a view (no dataclass machinery: a hand-free user
    keeps one a glance). A window not yet cut from the canvas
    (:class:`~acord_bench.scenarios.env_view.StepView`, ``cut`` False) is kept as it is: the
    env cuts one still held before it paints again, and its copies are its own step's."""
    window = seen.window
    if window is None or getattr(window, "cut", True) is False:
        return seen
    template = window.template
    copies = _window(
        window.paint.copy(),
        None if template is None else template.copy(),
        window.x_max,
        window.y_max,
        window.resolution,
    )
    out = object.__new__(Seen)
    out.__dict__.update(seen.__dict__, window=copies)
    return out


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


__all__ = [
    "HALF_SPAN",
    "MAX_TURN_DEG",
    "WINDOW_RADIUS",
    "CanvasWindow",
    "canvas_window",
    "window_of",
    "NOTHING_SEEN",
    "SECTIONS",
    "Seen",
    "StrokeMeasure",
    "WidthBelief",
    "example_widths",
    "glance",
    "kept",
    "tip_of",
    "measure_stroke",
    "sections_behind",
]
