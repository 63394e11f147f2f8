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

from acord_bench.scoring import best_alignment, coverage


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
    #: guarded by ``acord-bench check`` with this default tolerance
    regression_tolerance: float | None = None


METRICS: tuple[Metric, ...] = (
    Metric("success", "success", True, "share",
           "share of episodes that traced the whole shape without failure", share=True),
    Metric("coverage", "coverage", True, "share",
           "share of the template line's pixels covered by paint", share=True,
           regression_tolerance=0.02),
    Metric("consistency", "consistency", True, "share",
           "coverage after the best small rigid alignment of the painting onto the template",
           share=True, regression_tolerance=0.01),
    Metric("intent_error", "intent error", False, "normalised style",
           "mean |painted - intended| style, each axis's range = 1"),
    Metric("effort", "effort", False, "device units",
           "the user's input: joystick deflection x time, or slider travel"),
    Metric("style_range", "style range", True, "share",
           "the share of each style axis the painting actually used", share=True),
)

BY_NAME: dict[str, Metric] = {m.name: m for m in METRICS}
#: Metrics ``acord-bench check`` guards, with their default tolerance.
REGRESSION_TOLERANCE: dict[str, float] = {
    m.name: m.regression_tolerance for m in METRICS if m.regression_tolerance is not None}
#: Scores printed by ``acord-bench episode`` besides the metrics.
EPISODE_EXTRAS = ("failure", "steps")


def episode_scores(paint: np.ndarray, template: np.ndarray, resolution: float,
                   trace: dict[str, np.ndarray], styles: Any, *, success: bool,
                   failure: str | None, steps: int, control_dt: float, wall: float,
                   effort: float) -> dict[str, Any]:
    """Every score of one painted episode."""
    alignment = best_alignment(paint, template, resolution=resolution)
    scores: dict[str, Any] = {
        "coverage": coverage(paint, template),
        "consistency": alignment.consistency,
        "success": success,
        "failure": failure,
        "steps": steps,
        "time_s": steps * control_dt,
        "wall_time_s": wall,
        "alignment_shift_mm": [1000 * s for s in alignment.shift_m],
        "alignment_angle_deg": alignment.angle_deg,
        "effort": effort,
    }
    if steps == 0:
        scores.update(intent_error=math.nan, style_range=0.0, style_range_press=0.0,
                      style_range_pitch=0.0)
        return scores
    achieved = styles.normalise(np.stack([trace["press"], trace["pitch"]], axis=1))
    intended = styles.normalise(np.stack([trace["intended_press"], trace["intended_pitch"]], 1))
    # Error in normalised style units (each axis's range = 1), averaged over both axes.
    scores["intent_error"] = float(np.mean(np.abs(achieved - intended)))
    painting = trace["in_contact"].astype(bool)
    span = np.zeros(2)
    if painting.any():
        # 5th to 95th percentile: the styles the painting holds, not the touch-down transient.
        lo, hi = np.percentile(achieved[painting], [5, 95], axis=0)
        span = hi - lo
    scores["style_range_press"], scores["style_range_pitch"] = float(span[0]), float(span[1])
    scores["style_range"] = float(span.mean())
    return scores
