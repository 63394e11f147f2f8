"""What a :class:`~acord_bench.scenarios.env.PaintingEnv` derives from its scenario and its
canvas alone: the shape's path and waypoints on the paper, and the template raster.

A sweep worker builds an env for every episode on its one shared world, almost always from
the same few scenarios; these are pure functions of the scenario's numbers and the canvas's
geometry, so each is made once per process (a small LRU cache keyed on those numbers: the
points' bytes, the placement, the spacing, the line's width, the canvas's centre, size and
resolution) and every env gets its own copy, the same bits a new computation gives. A
:class:`~acord_bench.scenarios.shapes.Scenario` subclass (which may place its shape its own
way) is computed afresh every time.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from acord_bench.scenarios.canvas import Canvas
from acord_bench.scenarios.paper_checks import check_on_paper
from acord_bench.scenarios.raster import stroke_polyline
from acord_bench.scenarios.shapes import Scenario, waypoints_along

if TYPE_CHECKING:
    from acord_bench.scenarios.world import PaintingWorld


@dataclass(frozen=True)
class ScenarioLayout:
    """The path (N, 2) and waypoints (M, 2) in world metres and the template raster (on the
    canvas's grid): the env's own copies."""

    path: np.ndarray
    waypoints: np.ndarray
    template: np.ndarray


def scenario_layout(
    scenario: Scenario,
    paper_center: tuple[float, float],
    canvas: Canvas,
    *,
    paper_size: tuple[float, float] | None = None,
) -> ScenarioLayout:
    """``scenario``'s path and waypoints placed at ``paper_center`` and its template line
    rastered on ``canvas``'s grid (the line ``template_width_mm`` wide): new arrays, from the
    process's cache where the same numbers were laid out before.

    With ``paper_size``, the placed path is checked to fit on the paper
    (:func:`~acord_bench.scenarios.paper_checks.check_on_paper`, the error naming the file) before
    it is cut into waypoints: a shape placed kilometres wide (a point of 1e8 mm, a scale of
    1e6) would otherwise be cut into a waypoint every few millimetres first, for minutes and
    gigabytes, or overflow, before the check said it does not fit."""
    if type(scenario) is not Scenario:
        path = scenario.path_xy(paper_center)
        if paper_size is not None:
            check_on_paper(scenario, paper_center, paper_size, path=path)
        waypoints = scenario.waypoints_xy(paper_center)
        return ScenarioLayout(path, waypoints, _template(canvas, path, scenario.template_width_mm))
    points = np.asarray(scenario.points_mm, dtype=float)
    path = _placed_path(
        points.tobytes(),
        points.shape,
        scenario.closed,
        (float(scenario.center_mm[0]), float(scenario.center_mm[1])),
        scenario.rotation_deg,
        scenario.scale,
        (float(paper_center[0]), float(paper_center[1])),
    )
    if paper_size is not None:
        check_on_paper(scenario, paper_center, paper_size, path=path)
    waypoints = _waypoints(path.tobytes(), path.shape, scenario.waypoint_spacing_mm)
    template = _cached_template(
        path.tobytes(),
        path.shape,
        scenario.template_width_mm,
        canvas.center_xy,
        canvas.size_m,
        canvas.resolution,
    )
    return ScenarioLayout(path.copy(), waypoints.copy(), template.copy())


@lru_cache(maxsize=32)
def _placed_path(
    points: bytes,
    shape: tuple[int, ...],
    closed: bool,
    center_mm: tuple[float, float],
    rotation_deg: float,
    scale: float,
    paper_center: tuple[float, float],
) -> np.ndarray:
    """:meth:`Scenario.path_xy` of a scenario with these numbers (read-only: the callers
    copy it)."""
    scenario = Scenario(
        name="<layout>",
        points_mm=np.frombuffer(points, dtype=float).reshape(shape),
        closed=closed,
        center_mm=center_mm,
        rotation_deg=rotation_deg,
        scale=scale,
    )
    path = scenario.path_xy(paper_center)
    path.flags.writeable = False
    return path


@lru_cache(maxsize=32)
def _waypoints(path: bytes, shape: tuple[int, ...], spacing_mm: float) -> np.ndarray:
    """:meth:`Scenario.waypoints_xy` of the path with these bytes (read-only: the callers
    copy them)."""
    waypoints = waypoints_along(np.frombuffer(path, dtype=float).reshape(shape), spacing_mm)
    waypoints.flags.writeable = False
    return waypoints


@lru_cache(maxsize=8)
def _cached_template(
    path: bytes,
    shape: tuple[int, ...],
    width_mm: float,
    center_xy: tuple[float, float],
    size_m: tuple[float, float],
    resolution: float,
) -> np.ndarray:
    """The template raster of the path with these bytes on a canvas with this geometry
    (read-only: the callers copy it). A handful of canvases' worth of pixels at most."""
    canvas = Canvas(center_xy=center_xy, size_m=size_m, resolution=resolution)
    points = np.frombuffer(path, dtype=float).reshape(shape)
    template = _template(canvas, points, width_mm)
    template.flags.writeable = False
    return template


def _template(canvas: Canvas, path: np.ndarray, width_mm: float) -> np.ndarray:
    """The template line along ``path`` (world m), ``width_mm`` wide, rastered on
    ``canvas``'s grid: a new raster."""
    template = np.zeros_like(canvas.paint)
    stroke_polyline(
        template, canvas.world_to_pixel(path), width_mm / 2000.0 / canvas.resolution, closed=False
    )
    return template


#: Where a worker's world keeps the line of the last shape it showed while no env shows it:
#: far under the floor, out of every camera's sight (a parked body is visual only).
_PARKED_AT = (0.0, 0.0, -100.0)
#: Per open world, the line :func:`show_template` drew there: the line's numbers, its body,
#: and the world's list of template bodies it went into (the list object itself).
_SHOWN: weakref.WeakKeyDictionary[Any, tuple[tuple[Any, ...], int, list[int]]] = (
    weakref.WeakKeyDictionary()
)
#: Per open world, the line :func:`put_away_template` parked: its numbers and its body.
_PARKED: weakref.WeakKeyDictionary[Any, tuple[tuple[Any, ...], int]] = weakref.WeakKeyDictionary()


def show_template(world: PaintingWorld, path: np.ndarray, width: float) -> None:
    """Show the template line along ``path`` ((N, 2) world m, an open polyline) ``width`` m
    wide in ``world``, and no other line: ``world.clear_template()``, then
    ``world.draw_template(path, closed=False, width=width)``, except that where
    :func:`put_away_template` parked this same line (the same path's bytes and width) in this
    world, that body comes back where it was drawn instead of a new one being made."""
    import pybullet as p

    points = np.ascontiguousarray(path, dtype=float)
    key = (points.tobytes(), points.shape, float(width))
    parked = _PARKED.pop(world, None)
    _SHOWN.pop(world, None)
    world.clear_template()
    if parked is not None and parked[0] == key:
        body = parked[1]
        p.resetBasePositionAndOrientation(
            body, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), physicsClientId=world.client
        )
        world.template_bodies.append(body)
    else:
        if parked is not None:
            p.removeBody(parked[1], physicsClientId=world.client)
        (body,) = world.draw_template(points, closed=False, width=width)
    _SHOWN[world] = (key, body, world.template_bodies)


def put_away_template(world: PaintingWorld) -> None:
    """Take every template line out of ``world``'s sight, as ``world.clear_template()`` does
    (``world.template_bodies`` is empty after), but where the world shows just the line
    :func:`show_template` last put there (its template bodies untouched since: the same list,
    holding that one body; ``clear_template`` makes a new list and ``draw_template`` adds to
    it), that body is parked out of sight, for the next :func:`show_template` of that line."""
    import pybullet as p

    shown = _SHOWN.pop(world, None)
    if shown is None or world.template_bodies is not shown[2] or shown[2] != [shown[1]]:
        world.clear_template()
        return
    key, body, _ = shown
    stale = _PARKED.pop(world, None)
    if stale is not None:  # cannot be: show_template took it; removed all the same
        p.removeBody(stale[1], physicsClientId=world.client)
    p.resetBasePositionAndOrientation(
        body, _PARKED_AT, (0.0, 0.0, 0.0, 1.0), physicsClientId=world.client
    )
    world.template_bodies = []
    _PARKED[world] = (key, body)
