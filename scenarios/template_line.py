"""The red template line drawn on the paper: PyBullet visual shapes only, never collided with.

:meth:`PaintingWorld.draw_template <acord_bench.scenarios.world.PaintingWorld.draw_template>`
and ``clear_template`` delegate here; each function takes the PyBullet client id.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from functools import lru_cache

import numpy as np
import pybullet as p

from acord_bench.errors import AcordBenchError
from acord_bench.scenarios.world_build import PAPER_TOP

_THICKNESS = 0.0002  # m, the line's boxes


def draw_template_line(cid: int, points_xy: np.ndarray, closed: bool, width: float = 0.0015) -> int:
    """Draw the red template line through ``points_xy`` ((N, 2) world m) on the paper.

    The line is visual only: one thin box per segment, sixteen boxes to a link (PyBullet's
    limit for one visual shape array), all links in one body. Returns the body id.
    """
    pts = np.asarray(points_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise AcordBenchError(f"points_xy must be (N >= 2, 2), got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise AcordBenchError("points_xy contains NaN or infinite values")
    if not width > 0:
        raise AcordBenchError(f"template width must be > 0, got {width}")
    visuals = [
        p.createVisualShapeArray(
            shapeTypes=[p.GEOM_BOX] * len(halves),
            halfExtents=halves,
            visualFramePositions=positions,
            visualFrameOrientations=orientations,
            physicsClientId=cid,
        )
        for halves, positions, orientations in _boxes(
            pts.tobytes(), pts.shape, bool(closed), float(width)
        )
    ]
    n = len(visuals) - 1
    body = p.createMultiBody(
        baseMass=0.0,
        baseVisualShapeIndex=visuals[0],
        linkMasses=[0.0] * n,
        linkCollisionShapeIndices=[-1] * n,
        linkVisualShapeIndices=visuals[1:],
        linkPositions=[[0.0, 0.0, 0.0]] * n,
        linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
        linkInertialFramePositions=[[0.0, 0.0, 0.0]] * n,
        linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
        linkParentIndices=[0] * n,
        linkJointTypes=[p.JOINT_FIXED] * n,
        linkJointAxis=[[0.0, 0.0, 1.0]] * n,
        physicsClientId=cid,
    )
    for link in range(-1, n):
        p.changeVisualShape(body, link, rgbaColor=[0.85, 0.05, 0.05, 1.0], physicsClientId=cid)
    return body


def remove_bodies(cid: int, bodies: Iterable[int]) -> None:
    """Remove the template line ``bodies`` from client ``cid``."""
    for body in bodies:
        p.removeBody(body, physicsClientId=cid)


_Boxes = tuple[list[list[float]], list[list[float]], list[list[float]]]


@lru_cache(maxsize=32)
def _boxes(data: bytes, shape: tuple[int, ...], closed: bool, width: float) -> tuple[_Boxes, ...]:
    """The line's boxes through the points with these bytes, sixteen to a visual shape
    array: each array's half extents, positions and orientations (a pure function of the
    points, made once per process for each line: a worker draws the same few every
    episode; PyBullet only reads the lists)."""
    pts = np.frombuffer(data, dtype=float).reshape(shape)
    if closed and not np.allclose(pts[0], pts[-1]):
        pts = np.vstack([pts, pts[:1]])
    starts, ends = pts[:-1], pts[1:]
    lengths = np.linalg.norm(ends - starts, axis=1)
    keep = lengths > 1e-9
    starts, ends, lengths = starts[keep], ends[keep], lengths[keep]
    if len(lengths) == 0:
        raise AcordBenchError("points_xy has no two distinct consecutive points")
    mids = 0.5 * (starts + ends)
    # libm's atan2 (math), not numpy's arctan2: on an AVX-512 CPU that is numpy's own SIMD
    # code, which differs in the last bit for some segments, and the scene would then differ
    # from machine to machine
    yaws = [
        math.atan2(dy, dx)
        for dx, dy in zip(
            (ends[:, 0] - starts[:, 0]).tolist(), (ends[:, 1] - starts[:, 1]).tolist()
        )
    ]
    # Just above the paper so that the renderer does not mix the two surfaces.
    z = PAPER_TOP + 0.5 * _THICKNESS + 0.0001
    boxes = []
    for lo in range(0, len(lengths), 16):
        hi = min(lo + 16, len(lengths))
        # Each box is one width longer than its segment, so corners close up.
        halves = [
            [0.5 * (lengths[k] + width), 0.5 * width, 0.5 * _THICKNESS] for k in range(lo, hi)
        ]
        positions = [[mids[k, 0], mids[k, 1], z] for k in range(lo, hi)]
        orientations = [
            [0.0, 0.0, math.sin(0.5 * yaws[k]), math.cos(0.5 * yaws[k])] for k in range(lo, hi)
        ]
        boxes.append((halves, positions, orientations))
    return tuple(boxes)
