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


def allclose2(a: np.ndarray, b: np.ndarray) -> bool:
    """``np.allclose(a, b)`` of two 2-vectors, the same answer at a fraction of the cost:
    ``|a - b| <= atol + rtol |b|`` with b finite, or ``a == b``, in each entry."""
    a0, a1 = float(a[0]), float(a[1])
    b0, b1 = float(b[0]), float(b[1])
    return (((abs(a0 - b0) <= 1e-8 + 1e-5 * abs(b0)) and math.isfinite(b0)) or a0 == b0) and (
        ((abs(a1 - b1) <= 1e-8 + 1e-5 * abs(b1)) and math.isfinite(b1)) or a1 == b1
    )


def _cos(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    return 1.0 if na < 1e-12 or nb < 1e-12 else float(a @ b) / (na * nb)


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
        self._previous: np.ndarray | None = None
        self._heading: np.ndarray | None = None
        self._corner: np.ndarray | None = None
        self._came: np.ndarray | None = None

    @property
    def holding(self) -> bool:
        """Whether a corner is remembered (:meth:`aim` returns it)."""
        return self._corner is not None

    def aim(self, tip: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The point to head for, given the tip's x-y and the next waypoint shown."""
        tip = np.asarray(tip, dtype=float)
        target = np.asarray(target, dtype=float)
        if (
            self._heading is not None
            and self._corner is None
            and not allclose2(target, self._heading)
        ):
            old_dir = self._heading - tip
            came = (
                old_dir
                if not self.path_turns or self._previous is None
                else self._heading - self._previous
            )
            if (
                np.linalg.norm(old_dir) > self.precision
                and _cos(came, target - self._heading) < self.corner_cos
            ):
                self._corner, self._came = self._heading, came
            self._previous = self._heading
        if self._corner is not None:
            passed = (
                self.release_on_pass
                and self._came is not None
                and float((tip - self._corner) @ self._came) >= 0.0
            )
            if np.linalg.norm(self._corner - tip) > self.precision and not passed:
                return self._corner.copy()
            self._corner = self._came = None
        self._heading = target
        return target.copy()
