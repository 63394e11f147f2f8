"""The painting env's own x-y policy under a protocol's ``reference_speed``
(:class:`~acord_bench.scenarios.env.PaintingEnv`): the brush holds still for the settle
steps, then follows the shape's path at that constant speed through every waypoint and
corner; only the controller's height and pitch act.

:func:`reference_path` is where the brush is at every step, :func:`reference_rates` the
action x and y that move it there, step by step (the step's expressions, made once per
episode: the env's step looks them up).
"""

from __future__ import annotations

import math

import numpy as np


def reference_path(
    waypoints: np.ndarray, start_xy: np.ndarray, speed: float, dt: float, settle_steps: int
) -> np.ndarray:
    """The brush's x-y ((steps + 1, 2), world m) at every step of a ``dt`` s control loop:
    ``settle_steps`` at ``start_xy``, then from there through ``waypoints[1:]`` at ``speed``
    m/s (the last step's move is shorter where the path's length is not a whole number of
    steps)."""
    points = np.vstack([start_xy, waypoints[1:]])
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(1, int(math.ceil(arc[-1] / (speed * dt))))
    s = np.linspace(0.0, arc[-1], n + 1)
    moving = np.stack([np.interp(s, arc, points[:, 0]), np.interp(s, arc, points[:, 1])], axis=1)
    return np.vstack([np.repeat(start_xy[None], settle_steps, axis=0), moving])


def reference_rates(
    points: np.ndarray | list[list[float]], dt: float, scale_x: float, scale_y: float
) -> list[tuple[float, float]]:
    """The action x and y (in [-1, 1] of the action scale ``scale_x``, ``scale_y`` m/s) that
    move the brush from each of ``points`` ((steps + 1, 2), world m) to the next in ``dt`` s:
    ``((x1 - x0) / (dt * scale_x), (y1 - y0) / (dt * scale_y))``, each a Python float (numpy's
    subtraction and division of float64 are the IEEE operations Python's are: the same bits)."""
    moves = np.diff(np.asarray(points, dtype=float).reshape(-1, 2), axis=0)
    rx = moves[:, 0] / (dt * scale_x)
    ry = moves[:, 1] / (dt * scale_y)
    return list(zip(rx.tolist(), ry.tolist(), strict=True))


def reference_steps_bounds(
    waypoints: np.ndarray, speed: float, dt: float, settle_steps: int, start_jitter: float
) -> tuple[int, int]:
    """The fewest and the most steps ``len(reference_path(waypoints, start, speed, dt,
    settle_steps))`` takes over every start within ``start_jitter`` (m, in x and in y) of
    ``waypoints[0]``, as the env draws its starts (bounds: the first leg is the waypoints'
    own, less or plus the start's farthest offset). A step limit under the first holds no
    seed's path; one of the second holds every seed's."""
    legs = np.linalg.norm(np.diff(np.asarray(waypoints, dtype=float), axis=0), axis=1)
    if len(legs) == 0:
        return settle_steps + 2, settle_steps + 2
    rest, offset = float(legs[1:].sum()), math.sqrt(2.0) * start_jitter

    def steps(arc: float, hair: float) -> int:
        # a hair off the arc: rounding in the env's own sum never crosses a whole step
        return settle_steps + max(1, int(math.ceil(arc * hair / (speed * dt)))) + 1

    low = steps(max(0.0, float(legs[0]) - offset) + rest, 1 - 1e-9)
    return low, steps(float(legs[0]) + offset + rest, 1 + 1e-9)
