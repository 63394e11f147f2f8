"""Shapes as data: scenario files (TOML) with ordered waypoints and their placement on the paper.

A scenario file has four tables (see ``heart.toml``):

- ``[scenario]``: ``name``, ``description``
- ``[shape]``: ``points_mm`` (ordered ``[u, v]`` pairs in millimetres, u to the robot's right,
  v away from the robot) and ``closed`` (whether the stroke returns to its start)
- ``[placement]``: ``center_mm`` (shape centre relative to the paper centre), ``rotation_deg``
  (counter-clockwise as seen from above), ``scale``
- ``[task]``: ``waypoint_spacing_mm``, ``reach_tolerance_mm``, ``template_width_mm``, ``max_steps``

The waypoints the robot traces and the red template line are made from the same polyline, so
the line the painting is scored against is exactly the path the task asks for.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.errors import ConfigFileError, UnknownNameError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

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

    def path_xy(self, paper_center: tuple[float, float]) -> np.ndarray:
        """The shape's polyline in world metres (closed shapes repeat their first point)."""
        pts = np.asarray(self.points_mm, dtype=float) * self.scale
        c, s = math.cos(math.radians(self.rotation_deg)), math.sin(math.radians(self.rotation_deg))
        pts = pts @ np.array([[c, s], [-s, c]]) + np.asarray(self.center_mm)
        if self.closed:
            pts = np.vstack([pts, pts[:1]])
        # paper frame (u right, v away from the robot) -> world (x away, y to the robot's left)
        u, v = pts[:, 0] / 1000.0, pts[:, 1] / 1000.0
        return np.stack([paper_center[0] + v, paper_center[1] - u], axis=1)

    def waypoints_xy(self, paper_center: tuple[float, float]) -> np.ndarray:
        """Waypoints along the path, about ``waypoint_spacing_mm`` apart, keeping every corner."""
        path = self.path_xy(paper_center)
        spacing = self.waypoint_spacing_mm / 1000.0
        out = [path[0]]
        for a, b in zip(path[:-1], path[1:]):
            n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing))
            for i in range(1, n + 1):
                out.append(a + (b - a) * (i / n))
        return np.asarray(out)


#: Data files beside the scenarios that are not scenarios.
_NOT_SCENARIOS = frozenset({"styles.toml", "personas.toml"})


def builtin_scenarios() -> list[str]:
    """Names of the scenario files shipped with the package."""
    root = resources.files(_PACKAGE)
    return sorted(p.name[:-5] for p in root.iterdir()
                  if p.name.endswith(".toml") and p.name not in _NOT_SCENARIOS)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name (``heart``) or a scenario file by path."""
    text = str(name_or_path)
    path = Path(text)
    if text.endswith(".toml") or path.exists() or "/" in text:
        if not path.is_file():
            raise ConfigFileError(path, None, "no such scenario file")
        return parse_scenario(path.read_text(encoding="utf-8"), source=str(path))
    known = builtin_scenarios()
    if text not in known:
        raise UnknownNameError("scenario", text, known)
    data = resources.files(_PACKAGE).joinpath(f"{text}.toml").read_text(encoding="utf-8")
    return parse_scenario(data, source=f"{text}.toml (built-in)")


def parse_scenario(text: str, *, source: str = "<string>") -> Scenario:
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigFileError(source, None, f"not valid TOML ({exc})") from exc
    r = _Reader(raw, source)
    points = r.points("shape.points_mm")
    scenario = Scenario(
        name=r.get("scenario.name", str),
        description=r.get("scenario.description", str, ""),
        points_mm=points,
        closed=r.get("shape.closed", bool),
        center_mm=tuple(r.vector("placement.center_mm", 2, (0.0, 0.0))),  # type: ignore[arg-type]
        rotation_deg=r.number("placement.rotation_deg", 0.0),
        scale=r.number("placement.scale", 1.0, positive=True),
        waypoint_spacing_mm=r.number("task.waypoint_spacing_mm", 8.0, positive=True),
        reach_tolerance_mm=r.number("task.reach_tolerance_mm", 4.0, positive=True),
        template_width_mm=r.number("task.template_width_mm", 1.5, positive=True),
        max_steps=int(r.number("task.max_steps", 1500, positive=True)),
        source=source,
    )
    r.reject_unknown()
    return scenario


def check_on_paper(scenario: Scenario, paper_center: tuple[float, float],
                   paper_size: tuple[float, float], margin: float = 0.02) -> None:
    """Raise if the shape does not fit on the paper with ``margin`` metres to spare."""
    path = scenario.path_xy(paper_center)
    lo = np.asarray(paper_center) - np.asarray(paper_size) / 2 + margin
    hi = np.asarray(paper_center) + np.asarray(paper_size) / 2 - margin
    if (path < lo).any() or (path > hi).any():
        extent = (path.max(0) - path.min(0)) * 1000
        raise ConfigFileError(
            scenario.source, "placement",
            f"the shape ({extent[1]:.0f} x {extent[0]:.0f} mm after scale and rotation) does not "
            f"fit on the {paper_size[1] * 1000:.0f} x {paper_size[0] * 1000:.0f} mm paper with "
            f"{margin * 1000:.0f} mm margins; reduce placement.scale or move placement.center_mm",
        )


_KNOWN_FIELDS = {
    "scenario": {"name", "description"},
    "shape": {"points_mm", "closed"},
    "placement": {"center_mm", "rotation_deg", "scale"},
    "task": {"waypoint_spacing_mm", "reach_tolerance_mm", "template_width_mm", "max_steps"},
}


class _Reader:
    """Typed access to a parsed TOML document, with errors that name the file and the field."""

    _MISSING = object()

    def __init__(self, raw: dict[str, Any], source: str) -> None:
        self.raw, self.source = raw, source

    def _lookup(self, dotted: str, default: Any) -> Any:
        node: Any = self.raw
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                if default is self._MISSING:
                    raise ConfigFileError(self.source, dotted, "missing (it is required)")
                return default
            node = node[part]
        return node

    def get(self, dotted: str, kind: type, default: Any = _MISSING) -> Any:
        value = self._lookup(dotted, default)
        if not isinstance(value, kind):
            raise ConfigFileError(self.source, dotted,
                                  f"must be a {kind.__name__}, got {type(value).__name__}")
        return value

    def number(self, dotted: str, default: float, *, positive: bool = False) -> float:
        value = self._lookup(dotted, default)
        numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not numeric or not math.isfinite(value):
            raise ConfigFileError(self.source, dotted, f"must be a finite number, got {value!r}")
        if positive and value <= 0:
            raise ConfigFileError(self.source, dotted, f"must be positive, got {value!r}")
        return float(value)

    def vector(self, dotted: str, n: int, default: Any) -> list[float]:
        value = self._lookup(dotted, default)
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise ConfigFileError(self.source, dotted, f"must be a list of {n} numbers")
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigFileError(self.source, dotted, f"must hold numbers, got {v!r}")
        return [float(v) for v in value]

    def points(self, dotted: str) -> np.ndarray:
        value = self._lookup(dotted, self._MISSING)
        if not isinstance(value, list) or len(value) < 2:
            raise ConfigFileError(self.source, dotted,
                                  "must be a list of at least two [u, v] pairs")
        for i, p in enumerate(value):
            ok = isinstance(p, list) and len(p) == 2 and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                for c in p)
            if not ok:
                raise ConfigFileError(self.source, f"{dotted}[{i}]",
                                      f"must be a pair of numbers [u, v] in mm, got {p!r}")
        pts = np.asarray(value, dtype=float)
        if (np.linalg.norm(np.diff(pts, axis=0), axis=1) == 0).any():
            raise ConfigFileError(self.source, dotted, "has two identical consecutive points")
        return pts

    def reject_unknown(self) -> None:
        for table, content in self.raw.items():
            if table not in _KNOWN_FIELDS:
                raise ConfigFileError(self.source, table,
                                      f"unknown table; expected one of {sorted(_KNOWN_FIELDS)}")
            if not isinstance(content, dict):
                raise ConfigFileError(self.source, table, "must be a table")
            for key in content:
                if key not in _KNOWN_FIELDS[table]:
                    raise ConfigFileError(
                        self.source, f"{table}.{key}",
                        f"unknown field; expected one of {sorted(_KNOWN_FIELDS[table])}")


def random_scenario(rng: np.random.Generator, *, max_extent_mm: float = 140.0,
                    max_steps: int = 1500) -> Scenario:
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
    return Scenario(name="generated", points_mm=pts, closed=closed,
                    rotation_deg=float(rng.uniform(-180, 180)), max_steps=max_steps,
                    source="random_scenario")
