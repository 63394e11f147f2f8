"""What a placed shape must meet before it is painted: that it fits on the paper with its
margins (:func:`check_on_paper`, also asked by a sweep's plan, which builds no world) and that
its reach tolerance can be met at a protocol's pace (:func:`check_reach_per_step`). Each error
names the scenario's file and field."""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from acord_bench.errors import ConfigFileError

if TYPE_CHECKING:
    from acord_bench.scenarios.shapes import Scenario

#: The paper the arm paints on, centre (x, y) and size (x, y) in metres in the robot's base
#: frame (``PaintingWorld``'s defaults).
DEFAULT_PAPER_CENTER: tuple[float, float] = (0.47, 0.0)
DEFAULT_PAPER_SIZE: tuple[float, float] = (0.26, 0.26)


def check_on_paper(
    scenario: Scenario,
    paper_center: tuple[float, float],
    paper_size: tuple[float, float],
    margin: float = 0.02,
    *,
    path: np.ndarray | None = None,
) -> None:
    """Raise if the shape does not fit on the paper with ``margin`` metres to spare.
    ``path``: ``scenario.path_xy(paper_center)`` where the caller has it already."""
    if path is None:
        path = scenario.path_xy(paper_center)
    points = np.ascontiguousarray(path, dtype=float)
    centre, size = tuple(map(float, paper_center)), tuple(map(float, paper_size))
    if _fits(points.tobytes(), points.shape, centre, size, float(margin)):
        return
    lo = np.asarray(paper_center) - np.asarray(paper_size) / 2 + margin
    hi = np.asarray(paper_center) + np.asarray(paper_size) / 2 - margin
    if not _within(path, lo, hi):
        raise ConfigFileError(
            scenario.source,
            "placement",
            _off_paper(scenario, path, paper_center, paper_size, margin),
        )


def _off_paper(
    scenario: Scenario,
    path: np.ndarray,
    paper_center: tuple[float, float],
    paper_size: tuple[float, float],
    margin: float,
) -> str:
    """Why the placed ``path`` is off the paper and what placement would put it on: where it
    lies (paper mm, u to the right and v away from the robot, about the paper's centre) and
    either the ``center_mm`` that centres it, where only its position is wrong, or the
    largest ``scale`` that fits, where it is too big. ``center_mm`` is where the points'
    origin goes, not their middle: points given about some other origin land off-centre."""
    with np.errstate(invalid="ignore", over="ignore"):  # a path of infinities says inf
        u = (paper_center[1] - path[:, 1]) * 1000
        v = (path[:, 0] - paper_center[0]) * 1000
        box = np.array([[u.min(), v.min()], [u.max(), v.max()]])
        extent = box[1] - box[0]
    room = (np.array([paper_size[1], paper_size[0]]) - 2 * margin) * 1000
    sheet = f"the {paper_size[1] * 1000:.0f} x {paper_size[0] * 1000:.0f} mm paper"
    what = (
        f"the shape ({_mm(extent[0])} x {_mm(extent[1])} mm after scale and rotation, from "
        f"u {_mm(box[0, 0])} to {_mm(box[1, 0])} mm and v {_mm(box[0, 1])} to {_mm(box[1, 1])} "
        f"mm of the paper's centre) does not fit on {sheet} with {margin * 1000:.0f} mm margins"
    )
    if not np.isfinite(box).all():
        return f"{what}; give the points in mm and placement.scale near 1"
    middle = box.mean(axis=0)
    centred = np.asarray(scenario.center_mm, dtype=float) - middle
    at = f"[{_place(centred[0])}, {_place(centred[1])}]"
    if (extent <= room).all():
        return (
            f"{what}; it is off-centre: placement.center_mm = {at} centres it "
            "(center_mm is where the points' [0, 0] goes, not the shape's middle)"
        )
    fit = float(np.min(room / np.maximum(extent, 1e-12))) * scenario.scale
    return (
        f"{what}; reduce placement.scale to at most {_figures(fit)} "
        f"(with placement.center_mm = {at} centring it)"
    )


def _figures(value: float) -> str:
    """A largest scale, rounded down to three figures (rounding up could not fit)."""
    if value <= 0:
        return f"{value:.3g}"
    digits = 2 - int(np.floor(np.log10(value)))
    step = 10.0**-digits
    floored = np.floor(value / step) * step
    if not 1e-3 <= value < 1e6:  # 2.2e-18, not eighteen zeros
        return f"{floored:.3g}"
    return f"{floored:.{max(digits, 0)}f}"


def _place(value: float) -> str:
    """A ``center_mm`` coordinate to a tenth of a millimetre, or in three figures where it is
    a million or more (a shape placed absurdly far reads as one short number)."""
    return f"{value:.1f}" if abs(value) < 1e6 else f"{value:.3g}"


def _mm(value: float) -> str:
    """A size in whole millimetres, or in three figures where it is a million or more (a
    shape placed a light-year wide, or a path that overflowed, reads as one short number)."""
    return f"{value:.0f}" if abs(value) < 1e6 else f"{value:.3g}"


def check_reach_per_step(scenario: Scenario, tolerance_m: float, step_m: float) -> None:
    """Raise if a tip moved ``step_m`` metres a control step (a painting policy's fixed pace)
    and checked once a step can miss a waypoint wherever it goes: a waypoint can lie half a
    step from every point the tip is checked at, so the tolerance in use (``tolerance_m``)
    must be more than that. The error names the scenario's file and its
    ``task.reach_tolerance_mm``."""
    if tolerance_m > step_m / 2:
        return
    raise ConfigFileError(
        scenario.source,
        "task.reach_tolerance_mm",
        f"{tolerance_m * 1000:g} mm cannot be met: the painting policy moves the brush "
        f"{step_m * 1000:g} mm a step, so a waypoint can lie {step_m * 500:g} mm from every "
        f"point the tip is checked at; raise it above {step_m * 500:g} mm (or slow the "
        "protocol's reference_speed_mm_s)",
    )


@lru_cache(maxsize=64)
def _fits(
    path: bytes,
    shape: tuple[int, ...],
    paper_center: tuple[float, ...],
    paper_size: tuple[float, ...],
    margin: float,
) -> bool:
    """Whether the path with these bytes lies within the paper with ``margin`` to spare (what
    :func:`check_on_paper` checks, once per distinct path and paper in a process: an env
    checks its shape at every episode of a worker)."""
    points = np.frombuffer(path, dtype=float).reshape(shape)
    lo = np.asarray(paper_center) - np.asarray(paper_size) / 2 + margin
    hi = np.asarray(paper_center) + np.asarray(paper_size) / 2 - margin
    return _within(points, lo, hi)


def _within(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether every point lies in the box ``[lo, hi]``: asked as "inside", so that a NaN
    (a placement that overflowed) is outside, where "outside" (``< lo`` or ``> hi``) is
    false for it."""
    return bool(((points >= lo) & (points <= hi)).all())
