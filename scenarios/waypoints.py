"""Following a shape's waypoints: which one the tip heads for, which it has reached, how far
along the path it is, and the pass rules that say when a waypoint is left behind.

:class:`WaypointTracker` is the painting env's bookkeeping of a path
(:class:`~acord_bench.scenarios.env.PaintingEnv`): a waypoint is *reached* when the tip comes
within the tolerance of it (every waypoint is checked, not only the next: where the path
doubles back, the heart's cusp, the tip can pass one out of the traced order), and the next
waypoint moves on when the tip reaches it or *passes* it: within ``pass_radius_factor``
tolerances of it and across its pass line (:func:`pass_normals`).

Each step's work is Python floats on the waypoints near the tip (a grid of cells two
tolerances wide finds them): the same IEEE operations, in the same order, as the numpy
expressions on every waypoint that it stands in for, without a numpy call's overhead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from types import ModuleType

import numpy as np

from acord_bench.kernel_loader import load_kernels

__all__ = [
    "PASS_LINE_MIN_DEG",
    "PASS_RADIUS_FACTOR",
    "PASS_RULES",
    "WaypointTracker",
    "pass_normals",
]

#: The benchmark's pass rule: a waypoint within this many tolerances, once passed, is left
#: behind (and scored missed unless reached).
PASS_RADIUS_FACTOR = 2.5

#: What "the tip passed the waypoint" means (see :class:`~acord_bench.scenarios.env.PaintingEnv`).
PASS_RULES = ("capped-bisector", "bisector", "next-segment")
#: ``"capped-bisector"``: the pass line never lies nearer the incoming segment than this.
PASS_LINE_MIN_DEG = 45.0


def _kernels() -> ModuleType | None:
    """The compiled update (:mod:`.waypoint_kernels`, imported on the first one), or None
    where :func:`~acord_bench.kernel_loader.load_kernels` runs Python (numba missing, or
    ``ACORD_BENCH_NUMPY_KERNELS=1``). Both give the same answers."""
    return load_kernels("acord_bench.scenarios.waypoint_kernels")


def pass_normals(waypoints: np.ndarray, rule: str) -> np.ndarray:
    """Per waypoint, the normal of the line a tip must cross to pass it (row i, waypoint i).

    ``"bisector"``: the sum of the unit incoming and outgoing directions; where the path
    turns straight back (they cancel) the incoming direction, so the tip must overshoot.
    ``"capped-bisector"``: the bisector up to a 90 deg turn; past it, the normal stays
    :data:`PASS_LINE_MIN_DEG` from the incoming direction, turned toward the outgoing side
    (at a straight reversal, the incoming direction). Why: past 90 deg the bisector's line
    closes on the incoming segment (at a 178 deg hairpin it lies 1 deg off it), so a tip
    still on that segment, 0.3-1.3 mm to one side and 6-9 mm short of the apex, counted as
    past it (``results/acord-open/notes.md``).
    ``"next-segment"``: the outgoing segment. The first and last rows are never used (the
    brush starts on the first waypoint; the last must be reached).
    """
    step = np.diff(waypoints, axis=0)
    if rule == "next-segment":
        return np.vstack([step, np.zeros((1, 2))])
    length = np.linalg.norm(step, axis=1, keepdims=True)
    unit = np.divide(step, length, out=np.zeros_like(step), where=length > 0)
    incoming = np.vstack([np.zeros((1, 2)), unit])
    outgoing = np.vstack([unit, np.zeros((1, 2))])
    normal = incoming + outgoing
    if rule == "capped-bisector":
        sharp = np.einsum("ij,ij->i", incoming, outgoing) < 0.0  # turns of more than 90 deg
        cross = incoming[:, 0] * outgoing[:, 1] - incoming[:, 1] * outgoing[:, 0]
        side = np.where(np.abs(cross) < 1e-9, 0.0, np.sign(cross))
        left = np.stack([-incoming[:, 1], incoming[:, 0]], axis=1)  # incoming turned +90 deg
        cap = math.radians(PASS_LINE_MIN_DEG)
        capped = math.cos(cap) * incoming + math.sin(cap) * side[:, None] * left
        capped[side == 0.0] = incoming[side == 0.0]  # a straight reversal: overshoot it
        normal[sharp] = capped[sharp]
    reversal = np.linalg.norm(normal, axis=1) < 1e-9
    normal[reversal] = incoming[reversal]
    return normal


class WaypointTracker:
    """The next waypoint of ``waypoints`` ((N, 2) world m) and those reached, for a tip that
    reaches one within ``tolerance`` (m) and passes one under ``pass_rule`` within
    ``pass_radius_factor`` tolerances.

    :meth:`start` puts the tip on the first waypoint, heading for the second; call
    :meth:`advance` and :meth:`mark_reached` with each new tip position.
    """

    def __init__(
        self,
        waypoints: np.ndarray,
        tolerance: float,
        pass_rule: str,
        pass_radius_factor: float = PASS_RADIUS_FACTOR,
    ) -> None:
        self.waypoints = np.asarray(waypoints, dtype=float)
        self.tolerance = float(tolerance)
        self.tolerance_sq = self.tolerance**2
        self.pass_radius_factor = float(pass_radius_factor)
        # A worker builds a tracker for every episode on the same few shapes: what follows
        # from the waypoints, the tolerance and the rule alone is made once per process
        # (_path_tables, _rule_tables); the tracker holds its own lists and arrays.
        self._key = (self.waypoints.tobytes(), self.waypoints.shape)
        points, arc, cells = _path_tables(*self._key, self.tolerance)
        self.points: list[tuple[float, float]] = list(points)
        #: arc length (m) of the path at each waypoint
        self.arc: list[float] = list(arc)
        # Every waypoint in a cell of a grid two tolerances wide: those within a tolerance
        # of a tip lie in the (at most) 2 x 2 cells its tolerance box touches.
        self._cell = 2.0 * self.tolerance
        self._reach = 1.001 * self.tolerance  # the box's half size, over the tolerance
        self._cells: dict[tuple[int, int], tuple[tuple[int, float, float], ...]] = cells
        self.set_pass_rule(pass_rule)
        self.clear()

    def set_pass_rule(self, rule: str) -> None:
        """Pass waypoints under ``rule`` from now on (one of :data:`PASS_RULES`)."""
        if rule not in PASS_RULES:
            raise ValueError(f"pass_rule must be one of {PASS_RULES}, got {rule!r}")
        self.pass_rule = rule
        normals, normal_list, table = _rule_tables(*self._key, rule)
        self.normals = normals.copy()
        self._normals: list[tuple[float, float]] = list(normal_list)
        # The compiled update's table: rows the waypoints' x and y, the normals' x and y
        # (one array argument, not four).
        self._table = table.copy()

    def clear(self) -> None:
        """Nothing reached, heading for the first waypoint."""
        self.index = 0
        #: which waypoints the tip has reached
        self.reached = np.zeros(len(self.points), dtype=bool)
        self.n_reached = 0
        # The waypoints not reached yet, by cell (a reached one is never tested again): made
        # from ``reached`` when the Python path first needs it (:meth:`_fresh_grid`; the
        # compiled update never does), and kept up to date by the Python path after.
        self._grid: dict[tuple[int, int], list[tuple[int, float, float]]] = {}
        self._grid_stale = True

    def start(self) -> None:
        """The tip starts on the first waypoint (reached); tracing begins at the second."""
        self.clear()
        self.index = 1
        self._reach_now(0)

    def target(self) -> tuple[float, float]:
        """The waypoint the tip heads for (the last, once every one is behind it)."""
        return self.points[min(self.index, len(self.points) - 1)]

    def update(self, tx: float, ty: float) -> None:
        """:meth:`advance`, then :meth:`mark_reached`, for a tip at (tx, ty) (floats): one
        compiled call where numba is (:mod:`.waypoint_kernels`)."""
        kernels = _kernels()
        if kernels is None:
            self.advance(tx, ty)
            self.mark_reached(tx, ty)
            return
        index, count = kernels.update(
            self._table,
            self.reached,
            self.index,
            tx,
            ty,
            self.tolerance,
            self.pass_radius_factor * self.tolerance,
            self.tolerance_sq,
        )
        self.updated(index, count)

    def compiled_args(self) -> tuple[np.ndarray, np.ndarray, int, float, float, float] | None:
        """:func:`.waypoint_kernels.update`'s arguments but the tip's (the table, ``reached``,
        the index, the tolerance, the pass radius, the tolerance squared), for a compiled
        call that holds the update (then :meth:`updated`), or None where the tracker runs in
        Python."""
        if _kernels() is None:
            return None
        tolerance = self.tolerance
        return (
            self._table,
            self.reached,
            self.index,
            tolerance,
            self.pass_radius_factor * tolerance,
            self.tolerance_sq,
        )

    def updated(self, index: int, count: int) -> None:
        """What :func:`.waypoint_kernels.update` did (here or in a compiled call that holds
        it, :meth:`.paint.Brush.touch_and_look`'s): the next waypoint is ``index``, ``count``
        more are marked in :attr:`reached`."""
        self.index = index
        if count:
            self.n_reached += count
            self._grid_stale = True  # the Python path's grid still holds them

    def advance(self, tx: float, ty: float) -> None:
        """Move the next waypoint on past every one the tip at (tx, ty) reaches or passes."""
        points, normals = self.points, self._normals
        n = len(points)
        tol = self.tolerance
        near = self.pass_radius_factor * tol
        i = self.index
        while i < n:
            wx, wy = points[i]
            ox, oy = tx - wx, ty - wy
            dist = math.sqrt(ox * ox + oy * oy)
            if dist <= tol:
                i += 1
                continue
            if i + 1 < n and dist <= near:
                nx, ny = normals[i]
                if ox * nx + oy * ny > 0.0:
                    i += 1
                    continue
            break
        self.index = i

    def would_pass(self, index: int, tip_xy: Sequence[float] | np.ndarray, factor: float) -> bool:
        """Whether a tip at ``tip_xy``, outside the tolerance of waypoint ``index``, counts as
        past it under the pass rule with ``pass_radius_factor = factor``."""
        wx, wy = self.points[index]
        ox, oy = float(tip_xy[0]) - wx, float(tip_xy[1]) - wy
        dist = math.sqrt(ox * ox + oy * oy)
        if not (dist > self.tolerance and index + 1 < len(self.points)):
            return False
        nx, ny = self._normals[index]
        return dist <= factor * self.tolerance and ox * nx + oy * ny > 0.0

    def mark_reached(self, tx: float, ty: float) -> None:
        """Mark every waypoint within the tolerance of a tip at (tx, ty) reached."""
        if not (math.isfinite(tx) and math.isfinite(ty)):
            return  # nothing is within a tolerance of it (every comparison is false)
        cell, reach, grid = self._cell, self._reach, self._fresh_grid()
        x0, x1 = math.floor((tx - reach) / cell), math.floor((tx + reach) / cell)
        y0, y1 = math.floor((ty - reach) / cell), math.floor((ty + reach) / cell)
        tol_sq = self.tolerance_sq
        for cx in range(x0, x1 + 1):
            for cy in range(y0, y1 + 1):
                cell = grid.get((cx, cy))
                if not cell:
                    continue
                hits = []
                for i, wx, wy in cell:
                    dx, dy = wx - tx, wy - ty
                    if dx * dx + dy * dy <= tol_sq:
                        hits.append(i)
                for i in hits:
                    self._reach_now(i)

    def _reach_now(self, i: int) -> None:
        """Waypoint ``i`` is reached (it was not)."""
        self.reached[i] = True
        self.n_reached += 1
        if self._grid_stale:  # the grid, when it is made, is made without it
            return
        x, y = self.points[i]
        cell = self._grid[(math.floor(x / self._cell), math.floor(y / self._cell))]
        cell[:] = [entry for entry in cell if entry[0] != i]

    def _fresh_grid(self) -> dict[tuple[int, int], list[tuple[int, float, float]]]:
        """The waypoints not reached yet, by cell, in each cell's order: made anew from
        ``reached`` where the compiled update (or :meth:`clear`) left it stale."""
        if self._grid_stale:
            reached = self.reached.tolist()
            self._grid = {
                key: [entry for entry in cell if not reached[entry[0]]]
                for key, cell in self._cells.items()
            }
            self._grid_stale = False
        return self._grid

    def projected_progress(self, tx: float, ty: float) -> float:
        """Fraction of the path's length up to the tip's closest point on the segment into
        the next waypoint (so a closed shape's end does not read as its start)."""
        points, arc = self.points, self.arc
        i = min(max(self.index, 1), len(points) - 1)
        (ax, ay), (bx, by) = points[i - 1], points[i]
        abx, aby = bx - ax, by - ay
        along = (tx - ax) * abx + (ty - ay) * aby
        u = min(max(along / max(abx * abx + aby * aby, 1e-18), 0.0), 1.0)
        total = arc[-1]
        return (arc[i - 1] + u * (arc[i] - arc[i - 1])) / total if total > 0 else 1.0

    def upcoming(self, lookahead: int) -> np.ndarray:
        """The next ``lookahead`` waypoints ((lookahead, 2); the last repeats at the end)."""
        idx = np.minimum(np.arange(self.index, self.index + lookahead), len(self.points) - 1)
        return self.waypoints[idx]


def _waypoints_of(data: bytes, shape: tuple[int, ...]) -> np.ndarray:
    return np.frombuffer(data, dtype=float).reshape(shape)


@lru_cache(maxsize=32)
def _path_tables(
    data: bytes, shape: tuple[int, ...], tolerance: float
) -> tuple[
    tuple[tuple[float, float], ...],
    tuple[float, ...],
    dict[tuple[int, int], tuple[tuple[int, float, float], ...]],
]:
    """The waypoints with these bytes as float pairs, the path's arc length at each, and
    the waypoints (index, x, y) by cell of a grid two ``tolerance`` wide (the caller never
    changes the cells: :meth:`WaypointTracker.clear` copies them)."""
    waypoints = _waypoints_of(data, shape)
    points = tuple((float(x), float(y)) for x, y in waypoints)
    seg = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    arc = tuple(np.concatenate([[0.0], np.cumsum(seg)]).tolist())
    cell = 2.0 * tolerance
    cells: dict[tuple[int, int], list[tuple[int, float, float]]] = {}
    for i, (x, y) in enumerate(points):
        key = (math.floor(x / cell), math.floor(y / cell))
        cells.setdefault(key, []).append((i, x, y))
    return points, arc, {key: tuple(entries) for key, entries in cells.items()}


@lru_cache(maxsize=32)
def _rule_tables(
    data: bytes, shape: tuple[int, ...], rule: str
) -> tuple[np.ndarray, tuple[tuple[float, float], ...], np.ndarray]:
    """The pass normals of the waypoints with these bytes under ``rule``, as an array and
    as float pairs, and the compiled update's table (read-only: the caller copies them)."""
    waypoints = _waypoints_of(data, shape)
    normals = pass_normals(waypoints, rule)
    pairs = tuple((float(x), float(y)) for x, y in normals)
    table = np.ascontiguousarray(
        np.stack([waypoints[:, 0], waypoints[:, 1], *normals.T]), dtype=float
    )
    normals.flags.writeable = False
    table.flags.writeable = False
    return normals, pairs, table
