"""Shapes as data: scenario files (TOML) with ordered waypoints and their placement on the paper.

A scenario file has four tables (see ``data/scenarios/heart.toml``):

- ``[scenario]``: ``name``, ``description``
- ``[shape]``: ``points_mm`` (ordered ``[u, v]`` pairs in millimetres, u to the robot's right,
  v away from the robot) and ``closed`` (whether the stroke returns to its start)
- ``[placement]``: ``scale``, ``rotation_deg`` (counter-clockwise as seen from above) and
  ``center_mm``, applied in that order: the points are scaled and rotated about their own
  origin ``[0, 0]``, then that origin is put at ``center_mm`` from the paper centre (give the
  points about ``[0, 0]`` for ``center_mm`` to place the shape's middle)
- ``[task]``: ``waypoint_spacing_mm``, ``reach_tolerance_mm``, ``template_width_mm``, ``max_steps``

The waypoints the robot traces and the red template line are made from the same polyline, so
the line the painting is scored against is exactly the path the task asks for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ClassVar

import numpy as np
from pydantic import AfterValidator, BeforeValidator, model_validator

from acord_bench import tomlfile
from acord_bench.errors import UnknownNameError
from acord_bench.scenarios.file_checks import FileRead, read_checked, stamp

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

_PACKAGE = "acord_bench.scenarios"


@dataclass(frozen=True)
class Scenario:
    """One shape to trace, placed on the paper, with the task's tolerances."""

    name: str
    points_mm: np.ndarray = field(repr=False)
    closed: bool
    description: str = ""
    center_mm: tuple[float, float] = (0.0, 0.0)
    rotation_deg: float = 0.0
    scale: float = 1.0
    waypoint_spacing_mm: float = 8.0
    reach_tolerance_mm: float = 4.0
    template_width_mm: float = 1.5
    max_steps: int = 1500
    source: str = "<memory>"

    def __post_init__(self) -> None:
        # A scenario made in code gets the ranges its file's [task] and [placement] get (a
        # waypoint spacing of 1e-6 mm cut the path into millions of points; 0 divided by
        # zero): the task's numbers here, the shape's own when it is laid out.
        for key, (lo, hi) in (
            ("waypoint_spacing_mm", WAYPOINT_SPACING_MM),
            ("reach_tolerance_mm", REACH_TOLERANCE_MM),
            ("template_width_mm", TEMPLATE_WIDTH_MM),
        ):
            problem = tomlfile.range_problem(getattr(self, key), lo, hi)
            if problem:
                raise ValueError(f"scenario {self.name!r}: {key} {problem}")
        steps, name = self.max_steps, self.name
        if not (isinstance(steps, (int, np.integer)) and not isinstance(steps, bool)) or not (
            1 <= steps <= MAX_STEPS
        ):
            raise ValueError(
                f"scenario {name!r}: max_steps must be a whole number from 1 to {MAX_STEPS:,}, "
                f"got {steps!r}"
            )
        if not (tomlfile.finite_number(self.scale) and self.scale > 0):
            raise ValueError(
                f"scenario {name!r}: scale must be a positive number, got {self.scale!r}"
            )
        problem = tomlfile.range_problem(self.rotation_deg, -360.0, 360.0)
        if problem:
            raise ValueError(f"scenario {name!r}: rotation_deg {problem} (degrees, one turn)")

    def path_xy(self, paper_center: tuple[float, float]) -> np.ndarray:
        """The shape's polyline in world metres (closed shapes repeat their first point).

        A point equal to the one before it (and a closed shape's last point where it repeats
        the first) is left out: it adds no geometry, and a zero-length segment would give the
        waypoints a repeated point whose direction is undefined."""
        pts = distinct_points(self.points_mm, closed=self.closed) * self.scale
        c, s = math.cos(math.radians(self.rotation_deg)), math.sin(math.radians(self.rotation_deg))
        pts = pts @ np.array([[c, s], [-s, c]]) + np.asarray(self.center_mm)
        if self.closed:
            pts = np.vstack([pts, pts[:1]])
        # paper frame (u right, v away from the robot) -> world (x away, y to the robot's left)
        u, v = pts[:, 0] / 1000.0, pts[:, 1] / 1000.0
        return np.stack([paper_center[0] + v, paper_center[1] - u], axis=1)

    def waypoints_xy(self, paper_center: tuple[float, float]) -> np.ndarray:
        """Waypoints along the path, about ``waypoint_spacing_mm`` apart, keeping every corner."""
        return waypoints_along(self.path_xy(paper_center), self.waypoint_spacing_mm)


def distinct_points(points_mm: Any, *, closed: bool) -> np.ndarray:
    """``points_mm`` as an (N, 2) float array without a point equal to the one before it and,
    for a ``closed`` shape, without a last point equal to the first (the stroke returns there
    anyway). A new array; the points themselves where none repeats."""
    pts = np.array(points_mm, dtype=float).reshape(-1, 2)
    if len(pts) > 1:
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = (pts[1:] != pts[:-1]).any(axis=1)
        pts = pts[keep]
        if closed and len(pts) > 2 and (pts[-1] == pts[0]).all():
            pts = pts[:-1]
    return pts


def waypoints_along(path: np.ndarray, spacing_mm: float) -> np.ndarray:
    """Waypoints along ``path`` ((N, 2) world m), about ``spacing_mm`` apart, keeping every
    corner: each segment cut into the fewest equal steps no longer than the spacing."""
    spacing = spacing_mm / 1000.0
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
        for i in range(1, n + 1):
            out.append(a + (b - a) * (i / n))
    return np.asarray(out)


@lru_cache(maxsize=1)
def _data() -> Traversable:
    # The package's own data folder: where it is does not change while the package runs.
    return resources.files(_PACKAGE) / "data" / "scenarios"


def builtin_scenarios() -> list[str]:
    """Names of the scenario files shipped with the package (``data/scenarios/``)."""
    return list(_shipped_names())


@lru_cache(maxsize=1)
def _shipped_names() -> tuple[str, ...]:
    # The package's own data files: fixed while it runs, and listed for every env a worker
    # builds (a sweep names its scenario by name), so listed once. A file's text is kept
    # only while its stamp holds (:func:`_file_text`), so an edited built-in file is read and
    # parsed again.
    return tuple(sorted(p.name[:-5] for p in _data().iterdir() if p.name.endswith(".toml")))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name (``heart``) or a scenario file by path.

    A built-in's name is the built-in even where the working folder holds a file or folder of
    that name (an earlier ``--out heart`` made one): a name ending in ``.toml``, one with a
    folder in it (``./heart``), or an existing file not named like a built-in is read as a
    file."""
    text = str(name_or_path)
    path = Path(text)
    known = _shipped_names()
    if (
        text.endswith(".toml")
        or "/" in text
        or "\\" in text
        or (text not in known and path.exists())
    ):
        text = _file_text(path, what="scenario")
        return parse_scenario(text, source=str(path))
    if text not in known:
        raise UnknownNameError("scenario", text, known)
    source = f"data/scenarios/{text}.toml (built-in)"
    data = _file_text(_data() / f"{text}.toml", source=source)
    return parse_scenario(data, source=source)


#: Each scenario file read lately, by the path it was read by, with its stamp then
#: (:mod:`.file_checks`); :data:`TEXTS_KEPT` at most, the oldest going first.
_TEXTS: dict[str, FileRead] = {}
TEXTS_KEPT = 32


def _file_text(node: Path | Traversable, *, source: str | None = None, what: str = "") -> str:
    """``tomlfile.read_toml_text(node, source=source, what=what)``, kept across calls for a
    file on disk while its stamp (:func:`.file_checks.stamp`) stays the same: a worker
    builds an env for every episode, almost always from the same one or two files. A file
    whose stamp changed, or that was written less than :data:`.file_checks.SETTLED_NS` before
    it was read, is read again; one not there, or not a regular file, raises as
    ``read_toml_text`` does."""
    if not isinstance(node, Path):  # a resource inside an archive: read every time
        return tomlfile.read_toml_text(node, source=source, what=what)
    key = str(node)
    kept = _TEXTS.get(key)
    if kept is not None and kept.stamp is not None and stamp(node) == kept.stamp:
        return kept.text
    read = read_checked(node, source=source, what=what)
    _TEXTS.pop(key, None)
    if read.stamp is not None:  # the stamp taken before the read: a later write shows
        while len(_TEXTS) >= TEXTS_KEPT:
            del _TEXTS[next(iter(_TEXTS))]
        _TEXTS[key] = read
    return read.text


def parse_scenario(text: str, *, source: str = "<string>") -> Scenario:
    """A scenario from the TOML text of a scenario file (``source`` names it in errors)."""
    return _to_scenario(_validated(text, source), source)


@lru_cache(maxsize=64)
def _validated(text: str, source: str) -> ScenarioFile:
    # A worker builds an env for every episode, almost always from the same few files: the
    # parse and validation (about 1 ms) is a pure function of the text, so it is done once
    # per text. The model stays private: _to_scenario copies what it reads into a new
    # Scenario (its own points array). A file whose text changes is parsed again; an
    # invalid one raises every time (lru_cache keeps no exceptions).
    return tomlfile.read_text(ScenarioFile, text, source)


def _to_scenario(f: ScenarioFile, source: str) -> Scenario:
    return Scenario(
        name=f.scenario.name,
        description=f.scenario.description,
        points_mm=np.asarray(f.shape.points_mm, dtype=float),
        closed=f.shape.closed,
        center_mm=(f.placement.center_mm[0], f.placement.center_mm[1]),
        rotation_deg=f.placement.rotation_deg,
        scale=f.placement.scale,
        waypoint_spacing_mm=f.task.waypoint_spacing_mm,
        reach_tolerance_mm=f.task.reach_tolerance_mm,
        template_width_mm=f.task.template_width_mm,
        max_steps=f.task.max_steps,
        source=source,
    )


# ---- the file's schema ------------------------------------------------------------------------


def _check_point(value: Any) -> list[float]:
    ok = (
        isinstance(value, list)
        and len(value) == 2
        and all(
            isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
            for c in value
        )
    )
    if not ok:
        raise tomlfile.fail(f"must be a pair of numbers [u, v] in mm, got {value!r}")
    return [float(c) for c in value]


#: The most points a shape's file may list: a digitised outline has a few thousand, and each
#: point is validated and cut into the path (a million took 33 s and 3 GB).
MAX_POINTS = 100_000


def _not_too_many(value: Any) -> Any:
    if isinstance(value, list) and len(value) > MAX_POINTS:
        raise tomlfile.fail(
            f"holds {len(value):,} points, more than the {MAX_POINTS:,} a shape may have; "
            "thin the outline (points a few millimetres apart trace it as well)"
        )
    return value


def _check_points(value: list[list[float]]) -> list[list[float]]:
    if len(value) < 2:
        raise tomlfile.fail("must be a list of at least two [u, v] pairs")
    # A point repeating the one before it is allowed (exported and digitised outlines have
    # them) and left out of the path (:meth:`Scenario.path_xy`); a shape needs two others.
    if len(distinct_points(value, closed=False)) < 2:
        raise tomlfile.fail(
            f"must hold at least two different [u, v] points; all {len(value)} are {value[0]}"
        )
    return value


Point = Annotated[Any, AfterValidator(_check_point)]


class ScenarioTable(tomlfile.FileModel):
    name: tomlfile.Name
    description: str = ""


class ShapeTable(tomlfile.FileModel):
    points_mm: Annotated[list[Point], BeforeValidator(_not_too_many), AfterValidator(_check_points)]
    closed: bool


class PlacementTable(tomlfile.FileModel):
    center_mm: tomlfile.Pair = [0.0, 0.0]
    #: within one turn either way (a larger angle is the same placement, and past ~1e16
    #: degrees float's spacing makes it any angle at all)
    rotation_deg: Annotated[float, tomlfile.Between(-360.0, 360.0)] = 0.0
    scale: tomlfile.Positive = 1.0


#: Bounds derived from the brush (its tuft paints a stroke about 1-12 mm wide): waypoints closer
#: than 1 mm are below the reach tolerance's resolution, further than 50 mm apart cut corners of
#: any shape that fits the paper; a template line under 0.5 mm is one raster pixel, over 12 mm
#: (``BrushParams.width_max``) is wider than the widest stroke the brush can paint: the tracer
#: on a straight line at the deepest press (11.5 mm) covered 0.885 of a 12 mm line and 0.51
#: of a 20 mm one (0.41 at its usual press), so above 12 mm coverage and consistency measure
#: the line's width, not the painting.
WAYPOINT_SPACING_MM = (1.0, 50.0)
TEMPLATE_WIDTH_MM = (0.5, 12.0)
#: The reach tolerance: a waypoint is reached when the tip comes this close. The paper
#: protocol's painting policy moves the tip 2 mm a control step (40 mm/s x 0.05 s) and the
#: tip is checked once a step, so a waypoint can lie 1 mm from every point the tip is checked
#: at, and the dynamic arm strays from its plan a little more: under the paper protocols the
#: tracer missed waypoints at 0.6 mm on both arms and at 1.0 mm on the dynamic one (three
#: seeds each), and met 1.2 mm on both; 1.5 mm leaves a margin. Over 12 mm, the widest stroke
#: the brush paints, the tip reaches waypoints its stroke never comes near (at 200 mm the open
#: protocol's tracer "succeeded" in one step, painting nothing). A protocol of 60 mm/s or
#: faster needs more than 1.5 mm; the env checks that on reset
#: (:func:`.paper_checks.check_reach_per_step`).
REACH_TOLERANCE_MM = (1.5, 12.0)
#: The smallest shape, across its widest side after ``placement.scale``: under 10 mm one dab of
#: a stroke 1-12 mm wide covers it, whatever path the brush takes, so its coverage and
#: consistency say nothing about the path.
MIN_EXTENT_MM = 10.0


#: The most steps a scenario file may give an episode: 100,000 steps are 83 minutes of
#: painting at the protocols' 20 Hz, over 60 times the paper shapes' 1500. More lets a
#: controller that never finishes hold a sweep's worker for hours (a file's 10^9: weeks),
#: its trace growing all the while.
MAX_STEPS = 100_000


def _check_max_steps(value: int) -> int:
    if value > MAX_STEPS:
        raise tomlfile.fail(
            f"must be at most {MAX_STEPS:,} steps ({MAX_STEPS / 20 / 60:.0f} minutes at 20 Hz), "
            f"got {value:,}; give the steps a long shape needs (the env says how many at least)"
        )
    return value


class TaskTable(tomlfile.FileModel):
    waypoint_spacing_mm: tomlfile.between(*WAYPOINT_SPACING_MM) = 8.0  # type: ignore[valid-type]
    reach_tolerance_mm: tomlfile.between(*REACH_TOLERANCE_MM) = 4.0  # type: ignore[valid-type]
    template_width_mm: tomlfile.between(*TEMPLATE_WIDTH_MM) = 1.5  # type: ignore[valid-type]
    max_steps: Annotated[tomlfile.PositiveInt, AfterValidator(_check_max_steps)] = 1500


class ScenarioFile(tomlfile.FileModel):
    """A scenario file: the four tables of the module docstring."""

    entry: ClassVar[str] = "table"

    scenario: ScenarioTable
    shape: ShapeTable
    placement: PlacementTable = PlacementTable()
    task: TaskTable = TaskTable()

    OWN_TABLES: ClassVar[tuple[str, ...]] = ("scenario", "shape")
    OTHER_FILES: ClassVar[dict[str, str]] = {
        "user": "a user file, not a scenario file: give it as the user (--users, --user)",
        "population": "a population file, not a scenario file: give it as --population",
        "intent": "an intent file, not a scenario file: name it in a user file's intent",
        "protocol": "a protocol file, not a scenario file: give it as the protocol (--protocol)",
    }

    @model_validator(mode="after")
    def _a_task_to_do(self) -> ScenarioFile:
        """What the tables say together: the placed shape is finite, at least
        :data:`MIN_EXTENT_MM` across, and not within the reach tolerance of its start (where
        every waypoint is reached before the brush moves)."""
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused below
            pts = distinct_points(self.shape.points_mm, closed=False) * self.placement.scale
            placed = pts + np.asarray(self.placement.center_mm)
            extent = float((pts.max(0) - pts.min(0)).max())
            farthest = float(np.hypot(*(pts - pts[0]).T).max())
        if not np.isfinite(placed).all():
            raise tomlfile.fail(
                f"the points times placement.scale = {self.placement.scale:g} are too large to "
                "place (they overflow); give the points in mm and the scale near 1",
                "shape",
                "points_mm",
            )
        if extent < MIN_EXTENT_MM:
            raise tomlfile.fail(
                f"the shape is {extent:.3g} mm across after placement.scale = "
                f"{self.placement.scale:g}, under the {MIN_EXTENT_MM:g} mm a shape needs (one "
                "dab of the brush covers a smaller one); spread the points or raise the scale",
                "shape",
                "points_mm",
            )
        tolerance = self.task.reach_tolerance_mm
        if farthest <= tolerance:
            raise tomlfile.fail(
                f"{tolerance:g} mm reaches every point of the shape from its start (the "
                f"farthest is {farthest:.3g} mm away), so the task is done before the brush "
                "moves; lower the tolerance or make the shape larger",
                "task",
                "reach_tolerance_mm",
            )
        return self


def random_scenario(
    rng: np.random.Generator, *, max_extent_mm: float = 140.0, max_steps: int = 1500
) -> Scenario:
    """A shape for training, drawn from a generator that never makes the heart or the house.

    Half are smooth closed curves (an ellipse with random low-order Fourier wobbles, traced
    either way round), half open polylines of 3 to 6 straight strokes with corners, like the
    house; both fit in ``max_extent_mm`` and start anywhere along their path.
    """
    if rng.random() < 0.5:
        n = 48
        t = np.linspace(0.0, 2 * np.pi, n, endpoint=False) + rng.uniform(0, 2 * np.pi)
        radius = np.ones(n)
        for order in (2, 3, 4):
            radius += rng.uniform(-0.18, 0.18) * np.cos(order * t + rng.uniform(0, 2 * np.pi))
        aspect = rng.uniform(0.6, 1.0)
        pts = np.stack([radius * np.cos(t), aspect * radius * np.sin(t)], axis=1)
        if rng.random() < 0.5:
            pts = pts[::-1]
        closed = True
    else:
        k = int(rng.integers(4, 8))
        pts = rng.uniform(-1.0, 1.0, size=(k, 2))
        # keep strokes long enough to be strokes, not jitter
        keep = [pts[0]]
        for p in pts[1:]:
            if np.linalg.norm(p - keep[-1]) > 0.5:
                keep.append(p)
        if len(keep) < 3:
            keep = [np.array([-1.0, -1.0]), np.array([1.0, -1.0]), np.array([0.0, 1.0])]
        pts = np.asarray(keep)
        closed = False
    pts = pts - (pts.max(0) + pts.min(0)) / 2
    pts *= (max_extent_mm / 2) * rng.uniform(0.6, 1.0) / np.abs(pts).max()
    return Scenario(
        name="generated",
        points_mm=pts,
        closed=closed,
        rotation_deg=float(rng.uniform(-180, 180)),
        max_steps=max_steps,
        source="random_scenario",
    )


#: The families of :func:`unseen_scenarios`: what the training generator never draws.
UNSEEN_FAMILIES = ("corners", "strokes", "spiral")


def unseen_scenarios(
    seed: int = 2026, per_family: int = 2, *, max_extent_mm: float = 140.0
) -> list[Scenario]:
    """Generated shapes for evaluating learned controllers away from their training set:
    ``corners`` (closed stars of 5-7 points with acute tips), ``strokes`` (open zigzags of
    3-6 sharp turns), ``spiral`` (open Archimedean spirals of 1.5-2.5 turns). Training's
    generator (:func:`random_scenario`) makes smooth closed curves and open polylines of
    blunt random strokes, never these; ``seed`` is the evaluation's own."""
    rng = np.random.default_rng(seed)
    out = []
    for family in UNSEEN_FAMILIES:
        for i in range(per_family):
            if family == "corners":
                n = int(rng.integers(5, 8))
                inner = rng.uniform(0.35, 0.55)
                t = np.arange(2 * n) * (np.pi / n) + rng.uniform(0, 2 * np.pi)
                r = np.where(np.arange(2 * n) % 2 == 0, 1.0, inner)
                pts, closed = np.stack([r * np.cos(t), r * np.sin(t)], axis=1), True
            elif family == "strokes":
                turns = int(rng.integers(3, 7))
                x = np.linspace(-1.0, 1.0, turns + 1)
                y = np.where(np.arange(turns + 1) % 2 == 0, -1.0, 1.0) * rng.uniform(0.5, 1.0)
                pts, closed = np.stack([x, y], axis=1), False
            else:
                turns = rng.uniform(1.5, 2.5)
                t = np.linspace(0.0, 2 * np.pi * turns, int(36 * turns))
                r = 0.15 + 0.85 * t / t[-1]
                pts, closed = np.stack([r * np.cos(t), r * np.sin(t)], axis=1), False
            pts = pts - (pts.max(0) + pts.min(0)) / 2
            pts *= (max_extent_mm / 2) * rng.uniform(0.8, 1.0) / np.abs(pts).max()
            out.append(
                Scenario(
                    name=f"{family}-{i + 1}",
                    points_mm=pts,
                    closed=closed,
                    rotation_deg=float(rng.uniform(-180, 180)),
                    source=f"unseen_scenarios(seed={seed})",
                )
            )
    return out
