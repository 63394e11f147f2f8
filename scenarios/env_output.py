"""What :class:`~acord_bench.scenarios.env.PaintingEnv` hands back each reset and step: the
observation (its layout is :func:`~acord_bench.scenarios.env_spaces.observation_layout`) and
the info. Both read the world's and the tracker's Python floats as they stand, and make one
float32 array and one dict; the info's ``view`` is the step's :class:`.env_view.StepView`.
"""

from __future__ import annotations

import struct as _struct
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from acord_bench.scenarios.env_view import StepView
    from acord_bench.scenarios.waypoints import WaypointTracker
    from acord_bench.scenarios.world import PaintingWorld

_FLOAT32 = np.float32
_pack_24 = _struct.Struct("24f").pack  # the observation of lookahead 2


def _float32_array(values: tuple[float, ...] | list[float]) -> np.ndarray:
    """``np.array(values, dtype=np.float32)``, a new writable array: the doubles rounded to
    float32 by the C cast both that and ``struct``'s ``"f"`` format use (the same bits,
    NaN and infinity included), packed at about a third of the cost; a double beyond
    float32's range (which ``struct`` refuses rather than round to infinity) takes the
    numpy route."""
    try:
        packed = (
            _pack_24(*values) if len(values) == 24 else _struct.pack(f"{len(values)}f", *values)
        )
    except OverflowError:
        return np.array(values, dtype=_FLOAT32)
    return np.frombuffer(bytearray(packed), dtype=_FLOAT32)


def observation(
    world: PaintingWorld, tracker: WaypointTracker, previous: list[float], lookahead: int
) -> np.ndarray:
    """The observation (:func:`.env_spaces.observation_layout`) of ``lookahead`` waypoints
    as the world and the tracker stand, the last action ``previous`` (four floats)."""
    tx, ty, tz = world._tip  # world.tip_values() and flange_pose_values(), read here
    vx, vy, vz = world._velocity
    flange = world._flange
    (fx, fy, fz), (qx, qy, qz, qw) = flange if flange is not None else world.flange_pose_values()
    points = tracker.points
    index, n = tracker.index, len(points)
    last = n - 1
    p0, p1, p2, p3 = previous
    progress = (index if index < n else n) / n
    if lookahead == 2:  # every protocol's: the layout's numbers in one tuple
        wx, wy = points[index if index < last else last]
        nx, ny = points[index + 1 if index + 1 < last else last]
        values: tuple[float, ...] | list[float] = (
            tx,
            ty,
            tz,
            world._pitch,
            vx,
            vy,
            vz,
            world._pitch_rate,
            fx,
            fy,
            fz,
            qx,
            qy,
            qz,
            qw,
            wx - tx,
            wy - ty,
            nx - tx,
            ny - ty,
            p0,
            p1,
            p2,
            p3,
            progress,
        )
    else:
        ahead = [tx, ty, tz, world._pitch, vx, vy, vz, world._pitch_rate]
        ahead += (fx, fy, fz, qx, qy, qz, qw)
        for i in range(index, index + lookahead):
            wx, wy = points[i if i < last else last]
            ahead += (wx - tx, wy - ty)
        ahead += (p0, p1, p2, p3, progress)
        values = ahead
    return _float32_array(values)


def step_info(
    world: PaintingWorld,
    tracker: WaypointTracker,
    view: StepView | None,
    touching: bool | None,
    progress: float,
    failure: str | None,
    success: bool,
) -> dict[str, Any]:
    """The info of a reset or a step: ``view`` what a person sees of the painting
    (:meth:`.perception.Seen.from_info`: a small window of the canvas and the red line
    around the brush, copies cut when read), whether the brush touched (None before a step),
    the fraction of the shape painted, the failure, whether the episode was won in it."""
    tx, ty, tz = world._tip  # world.tip_values(), read here
    touching = bool(touching)
    n = len(tracker.points)
    target = world._target  # world.commanded_xy(), read here
    return {
        "missed_waypoints": n - tracker.n_reached,
        "progress": float(progress),
        "view": view,
        "lift": 0.0 if touching else max(0.0, tz),
        "success": success,
        "failure": failure,
        "waypoint_index": tracker.index,
        "n_waypoints": n,
        "tip_xy": np.array((tx, ty)),
        # Where the commands have put the tip: the dynamic arm's tip lags and swings off
        # it (on the kinematic arm they agree to the IK's residual).
        "commanded_xy": np.array((target[0], target[1])),
        "tip_z": tz,
        "press": -tz,
        "pitch": world._pitch,
        "in_contact": touching,
    }
