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
from collections.abc import Callable

import numpy as np

from acord_bench.kernel_loader import load_kernels

__all__ = ["CORNER_DEG", "CORNER_PRECISION", "STATE_SIZE", "CornerMemory", "aim_on", "allclose2"]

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

# The corner rule's state, one float64 array (what :func:`aim_on` and its compiled twin
# :func:`.corners_kernels.aim` step): the settings, then each remembered point as a flag
# (1.0: held) and its x and y, then the point aimed at last.
#: The turn's cosine, the precision (m), release on pass and path turns (1.0 / 0.0).
COS_AT, PRECISION_AT, RELEASE_AT, PATH_AT = 0, 1, 2, 3
#: The waypoint shown before the one headed for, the one headed for, the remembered corner
#: and the way the tip came into it: flag, x, y each.
PREVIOUS_AT, HEADING_AT, CORNER_AT, CAME_AT = 4, 7, 10, 13
#: The point :func:`aim_on` aimed at (x, y).
AIM_AT = 16
STATE_SIZE = 18


def aim_on(state: np.ndarray, tx: float, ty: float, gx: float, gy: float) -> bool:
    """The corner rule's step (:meth:`CornerMemory.aim`) on its ``state`` (float64, laid out
    as above): the point to head for from the tip (``tx``, ``ty``) toward the waypoint shown
    (``gx``, ``gy``), written at :data:`AIM_AT`; whether it is a remembered corner. The
    Python reference of :func:`.corners_kernels.aim`: the entries read as floats, every
    norm, product and difference the numpy code's in its order."""
    (cos, precision, release, path, has_previous, px, py, has_heading, hx, hy, has_corner,
     cx, cy, has_came, k0, k1, _, _) = state.tolist()  # fmt: skip
    if has_heading and not has_corner and not _close(gx, gy, hx, hy):
        ox, oy = hx - tx, hy - ty  # the way the tip was heading
        c0, c1 = (hx - px, hy - py) if path and has_previous else (ox, oy)
        if _norm(ox, oy) > precision and _cos(c0, c1, gx - hx, gy - hy) < cos:
            state[CORNER_AT : CORNER_AT + 6] = (1.0, hx, hy, 1.0, c0, c1)
            has_corner, cx, cy, has_came, k0, k1 = 1.0, hx, hy, 1.0, c0, c1
        state[PREVIOUS_AT : PREVIOUS_AT + 3] = (1.0, hx, hy)
    if has_corner:
        passed = release and has_came and (tx - cx) * k0 + (ty - cy) * k1 >= 0.0
        if _norm(cx - tx, cy - ty) > precision and not passed:
            state[AIM_AT : AIM_AT + 2] = (cx, cy)
            return True
        state[CORNER_AT] = state[CAME_AT] = 0.0
    state[HEADING_AT : HEADING_AT + 3] = (1.0, gx, gy)
    state[AIM_AT : AIM_AT + 2] = (gx, gy)
    return False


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

    The state is one float64 array (:attr:`state`, laid out as :data:`STATE_SIZE` and the
    names before it say), stepped by the compiled :func:`.corners_kernels.aim` where numba
    is here and it gives :func:`aim_on`'s bits on seeded paths, else by :func:`aim_on`.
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
        self.state = np.zeros(STATE_SIZE)
        self.state[:4] = (
            math.cos(math.radians(corner_deg)),
            float(precision),
            float(bool(release_on_pass)),
            float(bool(path_turns)),
        )
        self._steer: Callable[[np.ndarray, float, float, float, float], bool] | None = None

    @property
    def corner_cos(self) -> float:
        return self.state.item(COS_AT)

    @property
    def precision(self) -> float:
        return self.state.item(PRECISION_AT)

    @property
    def release_on_pass(self) -> bool:
        return self.state.item(RELEASE_AT) != 0.0

    @property
    def path_turns(self) -> bool:
        return self.state.item(PATH_AT) != 0.0

    def reset(self) -> None:
        self.state[PREVIOUS_AT:] = 0.0  # no point remembered

    @property
    def holding(self) -> bool:
        """Whether a corner is remembered (:meth:`aim` returns it)."""
        return self.state.item(CORNER_AT) != 0.0

    def aim(self, tip: np.ndarray | Point, target: np.ndarray | Point) -> np.ndarray:
        """The point to head for, given the tip's x-y and the next waypoint shown."""
        if len(tip) != 2 or len(target) != 2:
            raise ValueError(
                f"CornerMemory.aim takes the tip's and the target's x-y, got {len(tip)} and "
                f"{len(target)} numbers"
            )
        self.steer(float(tip[0]), float(tip[1]), float(target[0]), float(target[1]))
        return self.state[AIM_AT : AIM_AT + 2].copy()

    def steer(self, tx: float, ty: float, gx: float, gy: float) -> bool:
        """:meth:`aim` of a tip and a target given as floats, without the array: whether it
        is a remembered corner (its point then :meth:`aimed`, else the target)."""
        steer = self._steer
        if steer is None:
            steer = self._steer = _stepper()
        return steer(self.state, tx, ty, gx, gy)

    def aimed(self) -> Point:
        """The point the last :meth:`aim` or :meth:`steer` headed for."""
        return self.state.item(AIM_AT), self.state.item(AIM_AT + 1)


def _stepper() -> Callable[[np.ndarray, float, float, float, float], bool]:
    """The compiled step where it gives :func:`aim_on`'s bits on seeded paths (checked once
    per process), else :func:`aim_on`."""
    global _CHECKED
    kernels = load_kernels("acord_bench.scenarios.corners_kernels")
    if kernels is None:
        return aim_on
    if _CHECKED is None:
        _CHECKED = _agrees(kernels.aim)
    return kernels.aim if _CHECKED else aim_on


_CHECKED: bool | None = None


def _agrees(compiled: Callable[[np.ndarray, float, float, float, float], bool]) -> bool:
    """Whether ``compiled`` gives :func:`aim_on`'s answers and states, bit for bit, on
    seeded paths with sharp and gentle turns under each setting."""
    rng = np.random.default_rng(20240614)
    for release, path in ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)):
        mine, theirs = np.zeros(STATE_SIZE), np.zeros(STATE_SIZE)
        mine[:4] = theirs[:4] = (
            math.cos(math.radians(CORNER_DEG)),
            CORNER_PRECISION,
            release,
            path,
        )
        tip = np.zeros(2)
        for _ in range(200):
            target = tip + rng.normal(0.0, 0.004, 2)
            for _ in range(int(rng.integers(1, 4))):
                tip = tip + rng.normal(0.0, 0.002, 2)
                args = (float(tip[0]), float(tip[1]), float(target[0]), float(target[1]))
                if aim_on(mine, *args) != compiled(theirs, *args):
                    return False
                if mine.tobytes() != theirs.tobytes():
                    return False
    return True
