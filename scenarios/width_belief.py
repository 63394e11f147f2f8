"""What a person believes a stroke's width says of the press, learnt from example strokes.

A person does not know the contact model; the paper's participants chose among six styles
"based on an example image" (Section 5). :class:`WidthBelief` is what such a person can have
learnt: the widths of the preset styles' example strokes, *painted by the paint model and
measured with* :func:`~acord_bench.scenarios.stroke_measure.measure_stroke` (along and across
the handle's lean axis, :func:`example_widths`), and a monotone guess between and beyond them:
linear in press between the presets (extrapolated from the nearest two), linear in pitch
between the upright and tilted ones, and for a heading between the two axes the width of an
oval with those two widths as axes. It never reads ``BrushParams``' numbers or its width law.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from acord_bench.scenarios.stroke_measure import (
    SECTION_SPACING,
    SECTIONS,
    measure_stroke,
    sections_behind,
)
from acord_bench.stable_float import hypot

if TYPE_CHECKING:
    from acord_bench.scenarios.paint import BrushParams
    from acord_bench.scenarios.styles import StyleSpace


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
    #: the widths along and across at each tilt asked for (:func:`_widths_at_tilt`)
    _at_tilt: dict[float, tuple[tuple[float, ...], tuple[float, ...]]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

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
        known = self._at_tilt
        widths = known.get(p)
        if widths is None:
            if len(known) >= 64:
                known.clear()
            widths = known[p] = _widths_at_tilt(self, p)
        wa, wc = widths
        cx, cy = heading
        # across the travel the stroke shows the oval's extent normal to the heading (3.11's
        # math.hypot on every Python, as the compiled glance's twin)
        return [hypot(a * cx, c * cy) for a, c in zip(wa, wc, strict=True)]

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


def _widths_at_tilt(belief: WidthBelief, p: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The example widths along and across at each press for a tilt of ``p`` rad (>= 0):
    linear in tilt between the examples', extrapolated past the last. Cached: a person's held
    tilt changes only past its JND, so the same few tilts come back glance after glance
    (:attr:`WidthBelief._at_tilt` keeps them)."""
    q = belief.pitches
    if len(q) == 1:
        return belief.along[0], belief.across[0]
    k = bisect_left(q, p) - 1
    k = min(max(k, 0), len(q) - 2)
    f = (p - q[k]) / (q[k + 1] - q[k])
    lo_a, hi_a = belief.along[k], belief.along[k + 1]
    lo_c, hi_c = belief.across[k], belief.across[k + 1]
    return (
        tuple(a + f * (b - a) for a, b in zip(lo_a, hi_a, strict=True)),
        tuple(a + f * (b - a) for a, b in zip(lo_c, hi_c, strict=True)),
    )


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


#: The belief of the default brush, by the id of the styles it was made for (each entry holds
#: those styles, so their id is not reused while it is kept): a simulated user is made for
#: every episode, with the same styles.
_DEFAULT_BELIEFS: dict[int, tuple[StyleSpace, WidthBelief]] = {}


def example_widths(styles: StyleSpace, brush: BrushParams | None = None) -> WidthBelief:
    """The belief a person forms from the example strokes of ``styles``' presets (their
    distinct presses and pitches, each pair painted once along x and once along y with the
    paint model and measured on the raster). Cached: the same styles give the same belief."""
    if brush is None:
        kept = _DEFAULT_BELIEFS.get(id(styles))
        if kept is not None and kept[0] is styles:
            return kept[1]
        if len(_DEFAULT_BELIEFS) >= 8:
            _DEFAULT_BELIEFS.clear()
        belief = _example_widths_of(styles, None)
        _DEFAULT_BELIEFS[id(styles)] = (styles, belief)
        return belief
    return _example_widths_of(styles, brush)


def _example_widths_of(styles: StyleSpace, brush: BrushParams | None) -> WidthBelief:
    """:func:`example_widths`, its belief looked up (or made) by value."""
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


__all__ = ["WidthBelief", "example_widths"]
