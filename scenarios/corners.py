"""Where a tracing controller aims at a sharp corner: :class:`CornerMemory`.

The painting env counts a waypoint reached while the tip is still up to its reach tolerance
(4 mm on the generated shapes) away, and from then on shows only the waypoints after it. A
controller that always heads for the waypoint shown cuts every sharp corner by up to that
much, and the painting loses the corner's point. The scripted tracer remembers the corner and
goes all the way in; the learned painting policies can be given the same memory
(``train --corner-hold``, :class:`~acord_bench.policies.serving.TracingRules`). One rule,
kept here so that both use the same one.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["CORNER_DEG", "CORNER_PRECISION", "CornerMemory", "allclose2"]

#: A turn of the path by more than this many degrees is a sharp corner.
CORNER_DEG = 25.0
#: A remembered corner counts as reached this close (m).
CORNER_PRECISION = 0.0005


def allclose2(a: np.ndarray | Point, b: np.ndarray | Point) -> bool:
    """``np.allclose(a, b)`` of two 2-vectors, the same answer at a fraction of the cost:
    ``|a - b| <= atol + rtol |b|`` with b finite, or ``a == b``, in each entry."""
    a0, a1 = float(a[0]), float(a[1])
    b0, b1 = float(b[0]), float(b[1])
    return (((abs(a0 - b0) <= 1e-8 + 1e-5 * abs(b0)) and math.isfinite(b0)) or a0 == b0) and (
        ((abs(a1 - b1) <= 1e-8 + 1e-5 * abs(b1)) and math.isfinite(b1)) or a1 == b1
    )


def _close(a0: float, a1: float, b0: float, b1: float) -> bool:
    """:func:`allclose2` of two pairs of floats."""
    return (((abs(a0 - b0) <= 1e-8 + 1e-5 * abs(b0)) and math.isfinite(b0)) or a0 == b0) and (
        ((abs(a1 - b1) <= 1e-8 + 1e-5 * abs(b1)) and math.isfinite(b1)) or a1 == b1
    )


def _norm(x: float, y: float) -> float:
    """``np.linalg.norm`` of a 2-vector: the square root of its dot product with itself,
    ``x * x + y * y`` (numpy's dot of two 2-vectors to the bit, tests/scenarios/test_corners.py
    holds the two equal)."""
    return math.sqrt(x * x + y * y)


def _cos(a0: float, a1: float, b0: float, b1: float) -> float:
    na, nb = _norm(a0, a1), _norm(b0, b1)
    return 1.0 if na < 1e-12 or nb < 1e-12 else (a0 * b0 + a1 * b1) / (na * nb)


Point = tuple[float, float]


class CornerMemory:
    """Remembers a sharp corner the env moved past before the tip reached it.

    Each control step, :meth:`aim` takes the tip's x-y and the waypoint the env shows next
    (world, m) and returns the point to head for: that waypoint, or the corner it replaced
    while the tip has not reached it. A corner is remembered when the waypoint shown moves on
    while the tip is still more than ``precision`` from the old one and the path turns there
    by more than ``corner_deg``: the angle between the way the tip was heading (to the old
    waypoint) and the way on, or with ``path_turns`` between the path's own segments into and
    out of the old waypoint (from the waypoint shown before it; the tip's heading for the
    first). It is let go once the tip comes within ``precision``; with ``release_on_pass``
    also once the tip has gone past it (beyond the line through the corner square to that
    incoming direction), so a controller that overshoots by a hair does not turn back for it.

    Why ``path_turns`` for the policies: a tip that runs a millimetre beside the line sees a
    gentle bend as a sharp turn when the env moves on close to the waypoint, and would be
    sent sideways to a point the path does not turn at. The tracer keeps the tip's heading
    (it runs on the line, and its figures stay as they were).
    """

    def __init__(
        self,
        corner_deg: float = CORNER_DEG,
        precision: float = CORNER_PRECISION,
        release_on_pass: bool = False,
        path_turns: bool = False,
    ) -> None:
        if not 0.0 < corner_deg < 180.0:
            raise ValueError(f"corner_deg must be in (0, 180), got {corner_deg}")
        if not precision > 0.0:
            raise ValueError(f"precision must be > 0 m, got {precision}")
        self.corner_cos = math.cos(math.radians(corner_deg))
        self.precision = float(precision)
        self.release_on_pass = bool(release_on_pass)
        self.path_turns = bool(path_turns)
        self.reset()

    def reset(self) -> None:
        # plain floats, a pair per point (numpy's per-call cost on 2-vectors would dominate);
        # every norm, product and difference the numpy code's, in its order
        self._previous: Point | None = None
        self._heading: Point | None = None
        self._corner: Point | None = None
        self._came: Point | None = None

    @property
    def holding(self) -> bool:
        """Whether a corner is remembered (:meth:`aim` returns it)."""
        return self._corner is not None

    def aim(self, tip: np.ndarray | Point, target: np.ndarray | Point) -> np.ndarray:
        """The point to head for, given the tip's x-y and the next waypoint shown."""
        if len(tip) != 2 or len(target) != 2:
            raise ValueError(
                f"CornerMemory.aim takes the tip's and the target's x-y, got {len(tip)} and "
                f"{len(target)} numbers"
            )
        tx, ty = float(tip[0]), float(tip[1])
        gx, gy = float(target[0]), float(target[1])
        heading = self._heading
        if heading is not None and self._corner is None and not _close(gx, gy, *heading):
            hx, hy = heading
            ox, oy = hx - tx, hy - ty  # the way the tip was heading
            previous = self._previous
            came = (
                (ox, oy)
                if not self.path_turns or previous is None
                else (hx - previous[0], hy - previous[1])
            )
            if (
                _norm(ox, oy) > self.precision
                and _cos(came[0], came[1], gx - hx, gy - hy) < self.corner_cos
            ):
                self._corner, self._came = heading, came
            self._previous = heading
        corner = self._corner
        if corner is not None:
            cx, cy = corner
            came = self._came
            passed = (
                self.release_on_pass
                and came is not None
                and (tx - cx) * came[0] + (ty - cy) * came[1] >= 0.0
            )
            if _norm(cx - tx, cy - ty) > self.precision and not passed:
                return np.array(corner)
            self._corner = self._came = None
        self._heading = (gx, gy)
        return np.array((gx, gy))
