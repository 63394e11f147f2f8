"""The one list of metrics, and the one scorer that computes them for an episode.

Every table, plot, CSV, regression check and command that shows a score reads
:data:`METRICS`; adding a metric means one :class:`Metric` here and its value in
:func:`episode_scores`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from acord_bench.centreline import centreline_scores, linear_percentiles
from acord_bench.scoring import as_rasters, kept_alignment
from acord_bench.scoring_templates import template_of

#: The version of the scoring (this module and :mod:`acord_bench.scoring`): part of every
#: episode's key in the results store, so a change to how episodes are scored re-runs them.
#: Bump it whenever a score of the same episode would change (2: the env's bisector pass
#: rule, ``Painting-v1``, changes which waypoint an open-protocol controller is shown; 3: its
#: cap at turns sharper than 90 deg, ``Painting-v2``; 4: the centre-line measures of
#: :mod:`acord_bench.centreline`).
SCORING_VERSION = "4"


@dataclass(frozen=True)
class Metric:
    """A score every episode gets."""

    name: str  # key in an episode's scores
    title: str  # column title
    higher_is_better: bool
    unit: str
    description: str
    #: a share in [0, 1] (plotted on a 0-1 axis)
    share: bool = False
    #: guarded by ``acord-bench check``, with this floor under the tolerance each baseline
    #: cell gets from its seed-to-seed spread (:mod:`acord_bench.sweep.regression`)
    regression_tolerance: float | None = None
    #: a column of the leaderboard (raw device measures and tail percentiles are stored and
    #: exported, not shown)
    shown: bool = True
    #: in the paired comparisons (not for pass/fail counts, what a protocol fixes, nor the
    #: tail and gap shares that qualify another metric)
    compared: bool = True
    #: the value that is best, for a score neither higher nor lower is better for (a path
    #: ratio of 1 traces the shape once: under 1 skipped part of it, over 1 wandered);
    #: ``higher_is_better`` is then ignored
    best_at: float | None = None

    @property
    def better(self) -> str:
        """Which way is better, in words for a table's glossary and a plot's title."""
        if self.best_at is not None:
            return f"closest to {self.best_at:g} is best"
        return "higher is better" if self.higher_is_better else "lower is better"

    @property
    def arrow(self) -> str:
        """Which way is better, as a column heading's mark."""
        if self.best_at is not None:
            return f"→{self.best_at:g}"
        return "↑" if self.higher_is_better else "↓"

    def shortfall(self, value: float) -> float:
        """How far ``value`` is from the best, in the metric's own direction (smaller is
        better): what the best of a table's column is picked by."""
        if self.best_at is not None:
            return abs(value - self.best_at)
        return -value if self.higher_is_better else value


METRICS: tuple[Metric, ...] = (
    Metric(
        "success",
        "success",
        True,
        "share",
        "share of episodes that reached every waypoint within the reach tolerance, without failure",
        share=True,
        compared=False,
    ),
    Metric(
        "coverage",
        "coverage",
        True,
        "share",
        "share of the template line's pixels covered by paint",
        share=True,
        regression_tolerance=0.002,
    ),
    Metric(
        "consistency",
        "consistency",
        True,
        "share",
        "coverage after the best small rigid alignment of the painting onto the template",
        share=True,
        regression_tolerance=0.002,
    ),
    Metric(
        "centreline_error_mm",
        "centre-line error",
        False,
        "mm",
        "mean distance from the painted stroke's centre to the template line, across the "
        "line, after the best small rigid alignment of that centre onto the line (a wider "
        "stroke does not lower it)",
    ),
    Metric(
        "centreline_offset_mm",
        "centre-line offset",
        False,
        "mm",
        "the same distance on the painting as painted, before any alignment",
    ),
    Metric(
        "centreline_error_p95_mm",
        "centre-line error p95",
        False,
        "mm",
        "95th percentile of the centre-line distance after the alignment (stored and "
        "exported; the leaderboard shows the mean)",
        shown=False,
        compared=False,
    ),
    Metric(
        "centreline_gap",
        "centre-line gap",
        False,
        "share",
        "share of the template line with no stroke within 6 mm (after the alignment); "
        "the centre-line distances are over the rest",
        share=True,
        compared=False,
    ),
    Metric(
        "intent_error",
        "intent error",
        False,
        "normalised style",
        "mean |painted - requested| style, each axis's range = 1",
    ),
    Metric(
        "input_activity",
        "input activity",
        False,
        "share",
        "share of the episode with the hand moving an input (joystick deflected, a slider "
        "moving); a menu pick before the run is none",
        share=True,
    ),
    Metric(
        "corrections",
        "corrections",
        False,
        "count",
        "distinct input movements (a menu pick counts as one)",
    ),
    Metric(
        "effort",
        "device effort",
        False,
        "device units",
        "raw device measure: joystick deflection x time, or slider travel (not comparable "
        "across input kinds; stored, not ranked)",
        shown=False,
    ),
    Metric(
        "style_range",
        "style range",
        True,
        "share",
        "the share of each style axis the painting actually used",
        share=True,
    ),
    Metric(
        "path_ratio",
        "path ratio",
        False,
        "ratio",
        "length of the brush's x-y path over the shape's length (1 traces it once; under 1 "
        "skipped part of it, over 1 wandered or went back)",
        compared=False,
        best_at=1.0,
    ),
    Metric(
        "chatter",
        "chatter",
        False,
        "per s",
        "sign changes per second of the brush's across-path velocity",
        compared=False,
    ),
    Metric("time_s", "time", False, "s", "painting time: the episode's length", compared=False),
)

BY_NAME: dict[str, Metric] = {m.name: m for m in METRICS}
#: The leaderboard's columns.
SHOWN: tuple[Metric, ...] = tuple(m for m in METRICS if m.shown)
#: The paired comparisons' metrics.
COMPARED: tuple[Metric, ...] = tuple(m for m in SHOWN if m.compared)
#: Metrics ``acord-bench check`` guards, with their tolerance's default floor.
REGRESSION_TOLERANCE: dict[str, float] = {
    m.name: m.regression_tolerance for m in METRICS if m.regression_tolerance is not None
}
#: Scores printed by ``acord-bench episode`` besides the metrics.
EPISODE_EXTRAS = ("failure", "steps")
#: Across-path speeds below this (m/s) are too small to count as a change of direction.
CHATTER_DEADBAND = 0.002
#: A joystick deflection below this reads as the hand at rest (a typical dead zone).
JOYSTICK_REST = 0.05
#: A slider that moves less than this in a step is at rest.
SLIDER_REST = 1e-4


def episode_scores(
    paint: np.ndarray,
    template: np.ndarray,
    resolution: float,
    trace: dict[str, np.ndarray],
    styles: Any,
    *,
    success: bool,
    failure: str | None,
    steps: int,
    control_dt: float,
    wall: float,
    effort: float,
    waypoints: np.ndarray,
    input_kind: str,
    template_line_px: np.ndarray,
) -> dict[str, Any]:
    """Every score of one painted episode. ``template_line_px`` is the polyline the template
    line was drawn along, in the canvas's continuous (row, col) pixel coordinates."""
    p, t = as_rasters(paint, template)
    kept = template_of(t)  # the template read once for both alignments
    alignment = kept_alignment(p, kept, resolution=resolution)  # best_alignment(p, t)
    scores: dict[str, Any] = {
        "coverage": alignment.coverage,  # coverage(paint, template), counted once
        "consistency": alignment.consistency,
        **centreline_scores(p, t, template_line_px, resolution, kept=kept),
        "success": success,
        "failure": failure,
        "steps": steps,
        "time_s": steps * control_dt,
        "wall_time_s": wall,
        "alignment_shift_mm": [1000 * s for s in alignment.shift_m],
        "alignment_angle_deg": alignment.angle_deg,
        "effort": effort,
    }
    scores.update(input_scores(trace.get("input"), input_kind))
    if steps == 0:
        scores.update(
            intent_error=math.nan,
            style_range=0.0,
            style_range_press=0.0,
            style_range_pitch=0.0,
            path_ratio=math.nan,
            chatter=math.nan,
        )
        return scores
    # The painted and the requested (press, pitch) of every step, normalised in one call.
    both = np.empty((2, len(trace["press"]), 2))
    both[0, :, 0], both[0, :, 1] = trace["press"], trace["pitch"]
    both[1, :, 0], both[1, :, 1] = trace["intended_press"], trace["intended_pitch"]
    achieved, intended = styles.normalise(both)
    # Error in normalised style units (each axis's range = 1), averaged over both axes.
    scores["intent_error"] = float(np.mean(np.abs(achieved - intended)))
    painting = trace["in_contact"].astype(bool)
    span = np.zeros(2)
    if painting.any():
        # 5th to 95th percentile: the styles the painting holds, not the touch-down transient.
        held = achieved[painting]
        lo, hi = zip(*(linear_percentiles(held[:, k], (5, 95)) for k in range(2)), strict=True)
        span = np.asarray(hi) - np.asarray(lo)
    scores["style_range_press"], scores["style_range_pitch"] = float(span[0]), float(span[1])
    scores["style_range"] = float(span.mean())
    scores.update(path_scores(trace, waypoints, control_dt))
    return scores


def input_scores(inputs: np.ndarray | None, input_kind: str) -> dict[str, float]:
    """Comparable effort: the share of steps with the hand moving an input, and the number of
    distinct movements (runs of such steps; a menu pick is one)."""
    if input_kind == "menu":
        return {"input_activity": 0.0, "corrections": 1.0}
    if inputs is None or len(inputs) == 0 or input_kind == "none":
        return {"input_activity": 0.0, "corrections": 0.0}
    u = np.asarray(inputs, dtype=float)
    u = u.reshape(len(u), -1)
    if input_kind == "joystick":
        moving = _any_columns(np.abs(u) > JOYSTICK_REST)
    else:  # sliders: the hand moves a slider when its position changes (never at step 0)
        moving = np.zeros(len(u), dtype=bool)
        moving[1:] = _any_columns(np.abs(u[1:] - u[:-1]) > SLIDER_REST)
    n_moving = int(np.count_nonzero(moving))
    starts = int(np.count_nonzero(moving[1:] & ~moving[:-1]) + (1 if moving[0] else 0))
    # the mean of 0/1 is their exact count over the steps, one division, as np.mean has it
    return {"input_activity": n_moving / len(moving), "corrections": float(starts)}


def _any_columns(flags: np.ndarray) -> np.ndarray:
    """``np.any(flags, axis=1)`` of an (N, k) boolean array, a column at a time."""
    out = flags[:, 0].copy() if flags.shape[1] else np.zeros(len(flags), dtype=bool)
    for k in range(1, flags.shape[1]):
        out |= flags[:, k]
    return out


def path_scores(
    trace: dict[str, np.ndarray], waypoints: np.ndarray, control_dt: float
) -> dict[str, float]:
    """The brush path's length over the shape's, and the across-path chatter."""
    tip_x, tip_y = np.asarray(trace["tip_x"]), np.asarray(trace["tip_y"])
    kind = np.result_type(tip_x, tip_y)  # the type np.stack would give the tip's (x, y)
    kind = kind if kind.kind in "fc" else np.dtype(np.float64)  # inexact, else float
    tip_x, tip_y = tip_x.astype(kind, copy=False), tip_y.astype(kind, copy=False)
    shape_length, tangents = _waypoint_geometry(waypoints)
    dx, dy = tip_x[1:] - tip_x[:-1], tip_y[1:] - tip_y[:-1]
    # np.linalg.norm(moves, axis=1): the square root of dx * dx + dy * dy, to the bit
    path_ratio = (
        float(np.sqrt(dx * dx + dy * dy).sum() / shape_length) if shape_length > 0 else math.nan
    )
    lateral = _lateral(dx, dy, trace["waypoint_index"], tangents, control_dt)
    signs = np.sign(lateral[np.abs(lateral) > CHATTER_DEADBAND])
    flips = int(np.count_nonzero(signs[1:] != signs[:-1]))
    duration = len(tip_x) * control_dt
    return {"path_ratio": path_ratio, "chatter": flips / duration if duration > 0 else 0.0}


#: A shape's length and its segments' unit tangents by its waypoints: a worker scores the
#: same few shapes (:func:`_waypoint_geometry`).
_GEOMETRY: dict[tuple[tuple[int, ...], str, bytes], tuple[float, np.ndarray]] = {}
_GEOMETRY_KEPT = 16


def _waypoint_geometry(waypoints: np.ndarray) -> tuple[float, np.ndarray]:
    """The length of the polyline ``waypoints`` (the norms of its segments, summed) and
    the unit tangent of the segment into each waypoint (row ``j``: from waypoint ``j - 1``
    to ``j``; zero where the two coincide; row 0 unused), made once per shape (the last
    :data:`_GEOMETRY_KEPT` are kept, keyed on the points' bytes; read-only)."""
    w = np.ascontiguousarray(waypoints)
    key = (w.shape, w.dtype.str, w.tobytes())
    found = _GEOMETRY.get(key)
    if found is None:
        length = float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())
        tangents = np.zeros_like(w)
        if len(w) > 1:
            tangent = w[1:] - w[:-1]
            norm = np.linalg.norm(tangent, axis=1, keepdims=True)
            np.divide(tangent, norm, out=tangents[1:], where=norm > 0)
        tangents.flags.writeable = False
        while len(_GEOMETRY) >= _GEOMETRY_KEPT:
            del _GEOMETRY[next(iter(_GEOMETRY))]
        found = _GEOMETRY[key] = (length, tangents)
    return found


def across_path_speed(
    trace: dict[str, np.ndarray], waypoints: np.ndarray, control_dt: float
) -> np.ndarray:
    """The tip's signed speed (m/s) across the path at each step after the first: its move
    against the segment into the waypoint being traced, the direction chatter counts."""
    moves = np.diff(np.stack([trace["tip_x"], trace["tip_y"]], axis=1), axis=0)
    return _across(moves, trace["waypoint_index"], waypoints, control_dt)


def _across(
    moves: np.ndarray, waypoint_index: np.ndarray, waypoints: np.ndarray, control_dt: float
) -> np.ndarray:
    """:func:`across_path_speed` of the tip's moves (the steps' differences)."""
    _, tangents = _waypoint_geometry(waypoints)
    return _lateral(moves[:, 0], moves[:, 1], waypoint_index, tangents, control_dt)


def _lateral(
    dx: np.ndarray,
    dy: np.ndarray,
    waypoint_index: np.ndarray,
    tangents: np.ndarray,
    control_dt: float,
) -> np.ndarray:
    """The moves ``(dx, dy)`` across the segment into the waypoint each step after the
    first traces (``tangents`` of :func:`_waypoint_geometry`), per second."""
    # np.clip(index, 1, n - 1), whose wrapper costs more than its two passes
    idx = np.minimum(np.maximum(np.asarray(waypoint_index)[1:].astype(int), 1), len(tangents) - 1)
    tangent = tangents[idx]
    return (dx * -tangent[:, 1] + dy * tangent[:, 0]) / control_dt
