"""Building the painting scene in PyBullet: the client, the table, the paper, the Gen3 arm.

The construction half of :class:`~acord_bench.scenarios.world.PaintingWorld`: connecting a
client, loading the bodies, indexing the arm's links and filtering the contacts that are
artefacts of its primitive shapes, and the few things built from those (the IK's joint
bounds, the arm's contact query). Every function takes the PyBullet client id; the world
keeps the ids these return. The frame conventions are those of
:mod:`acord_bench.scenarios.world`.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Sequence

import pybullet as p

from acord_bench.errors import SimulationError
from acord_bench.scenarios.gen3 import (
    ARM_LINKS,
    JOINT_LIMITS,
    JOINT_NAMES,
    BrushGeometry,
    write_gen3_urdf,
)

PAPER_TOP = 0.0005

# Table top: x from -0.30 m (behind the base) to 1.00 m, y ±0.60 m, 0.04 m thick.
TABLE_HALF_EXTENTS = (0.65, 0.60, 0.02)
TABLE_CENTER = (0.35, 0.0, -0.02)

#: The GUI window's size in pixels (width, height): the slider panel is on its right.
GUI_WINDOW = (1280, 800)
#: The GUI camera (distance m, yaw deg, pitch deg) at the paper's centre: from above, yaw -90
#: (the robot's side of the table at the bottom), so +x (away from the robot) is up on the
#: screen and a shape reads as its template image does.
GUI_CAMERA = (0.55, -90.0, -89.0)

# Continuous joints have no limits, but the null-space term needs a range for them: ±π
# around home is far more than painting needs, so it never pushes on them in practice.
_CONTINUOUS_SPAN = math.pi
# The null-space pass keeps revolute joints this far inside their limits.
_LIMIT_BUFFER = 0.05


def connect(gui: bool) -> int:
    """A new PyBullet client, GUI or DIRECT; raises SimulationError when none opens."""
    if gui:
        # Without a display PyBullet's GUI kills the process instead of failing.
        if sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            raise SimulationError(
                "gui=True needs a display, and DISPLAY is not set. Run without gui, "
                "or under a desktop session or xvfb-run."
            )
        try:
            width, height = GUI_WINDOW
            client = p.connect(p.GUI, options=f"--width={width} --height={height}")
        except p.error as exc:  # only one GUI client per process
            raise SimulationError(
                f"could not open the PyBullet GUI ({exc}); only one GUI world can be "
                "open per process: close the other one or use gui=False."
            ) from exc
    else:
        client = p.connect(p.DIRECT)
    if client < 0:
        raise SimulationError(
            "PyBullet refused the connection"
            + (" to its GUI; check the display, or use gui=False." if gui else ".")
        )
    return client


def configure_gui(cid: int, paper_center: tuple[float, float]) -> None:
    """The GUI as a person at the controls needs it: the panel of sliders and buttons drawn
    (PyBullet draws debug parameters only with its GUI panel on), its camera previews off,
    no shadows (they cost a render pass per frame and stripe the paper), and the camera on
    the operator's side: above the paper, the robot at the bottom of the screen, so a shape
    reads as its template image does (the heart's point toward the robot, at the bottom)."""
    for flag, value in (
        (p.COV_ENABLE_RENDERING, 0),  # while loading: build_scene turns it on
        (p.COV_ENABLE_GUI, 1),
        (p.COV_ENABLE_RGB_BUFFER_PREVIEW, 0),
        (p.COV_ENABLE_DEPTH_BUFFER_PREVIEW, 0),
        (p.COV_ENABLE_SEGMENTATION_MARK_PREVIEW, 0),
        (p.COV_ENABLE_SHADOWS, 0),
    ):
        p.configureDebugVisualizer(flag, value, physicsClientId=cid)
    distance, yaw, pitch = GUI_CAMERA
    p.resetDebugVisualizerCamera(
        distance, yaw, pitch, [paper_center[0], paper_center[1], 0.0], physicsClientId=cid
    )


def build_scene(
    cid: int,
    paper_center: tuple[float, float],
    paper_size: tuple[float, float],
    brush: BrushGeometry,
) -> tuple[int, int, int]:
    """Reset client ``cid`` and load the table, the paper and the arm with ``brush``.

    Returns the body ids (table, paper, robot).
    """
    p.resetSimulation(physicsClientId=cid)
    p.setGravity(0.0, 0.0, -9.81, physicsClientId=cid)
    if p.getConnectionInfo(physicsClientId=cid)["connectionMethod"] == p.GUI:
        configure_gui(cid, paper_center)

    table_col = p.createCollisionShape(
        p.GEOM_BOX, halfExtents=TABLE_HALF_EXTENTS, physicsClientId=cid
    )
    table_vis = p.createVisualShape(
        p.GEOM_BOX,
        halfExtents=TABLE_HALF_EXTENTS,
        rgbaColor=[0.62, 0.50, 0.36, 1.0],
        physicsClientId=cid,
    )
    table = p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=table_col,
        baseVisualShapeIndex=table_vis,
        basePosition=TABLE_CENTER,
        physicsClientId=cid,
    )
    # The paper is drawn, never collided with: the brush meets it through the paint model.
    half_paper = [0.5 * paper_size[0], 0.5 * paper_size[1], 0.5 * PAPER_TOP]
    paper_vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=half_paper, rgbaColor=[1, 1, 1, 1], physicsClientId=cid
    )
    paper = p.createMultiBody(
        baseMass=0.0,
        baseVisualShapeIndex=paper_vis,
        basePosition=[paper_center[0], paper_center[1], 0.5 * PAPER_TOP],
        physicsClientId=cid,
    )

    urdf = write_gen3_urdf(brush=brush)
    robot = p.loadURDF(
        str(urdf),
        basePosition=[0.0, 0.0, 0.0],
        useFixedBase=True,
        flags=p.URDF_USE_SELF_COLLISION,
        physicsClientId=cid,
    )
    if p.getConnectionInfo(physicsClientId=cid)["connectionMethod"] == p.GUI:
        p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1, physicsClientId=cid)
    return table, paper, robot


def index_links(cid: int, body: int) -> tuple[dict[str, int], dict[int, int]]:
    """The arm's link indices by name (the base is -1) and each link's parent link.

    Raises SimulationError if the URDF's moving joints are not the Gen3's.
    """
    names: dict[str, int] = {ARM_LINKS[0]: -1}
    parents: dict[int, int] = {}
    joints: list[str] = []
    for j in range(p.getNumJoints(body, physicsClientId=cid)):
        info = p.getJointInfo(body, j, physicsClientId=cid)
        names[info[12].decode()] = j
        parents[j] = info[16]
        if info[2] != p.JOINT_FIXED:
            joints.append(info[1].decode())
    if tuple(joints) != JOINT_NAMES:
        raise SimulationError(f"unexpected joints in the Gen3 URDF: {joints}")
    return names, parents


def chain_depth(parents: dict[int, int], link: int) -> int:
    depth = 0
    while link != -1:
        link = parents[link]
        depth += 1
    return depth


def filter_collisions(cid: int, body: int, table: int, parents: dict[int, int]) -> list[int]:
    """Drop contacts that are artefacts of the primitive shapes; returns the colliding links.

    Neighbouring cylinders overlap at every joint, and so do links two apart (the
    short link between them is shorter than the cylinders' radii), so links within two
    steps along the chain never count as colliding. The chain is a single branch, so
    the distance between two links is the difference of their depths.
    """
    colliding = [
        link
        for link in [-1, *range(p.getNumJoints(body, physicsClientId=cid))]
        if p.getCollisionShapeData(body, link, physicsClientId=cid)
    ]
    depth = {link: chain_depth(parents, link) for link in colliding}
    for i, a in enumerate(colliding):
        for b in colliding[i + 1 :]:
            if abs(depth[a] - depth[b]) <= 2:
                p.setCollisionFilterPair(body, body, a, b, 0, physicsClientId=cid)
    # The base is bolted to the table top it stands on.
    p.setCollisionFilterPair(body, table, -1, -1, 0, physicsClientId=cid)
    return colliding


def ik_bounds(home_joints: Sequence[float]) -> tuple[list[float], list[float], list[float]]:
    """The IK null-space term's joint bounds (lower, upper, ranges) around ``home_joints``."""
    lower, upper, ranges = [], [], []
    for j, limits in enumerate(JOINT_LIMITS):
        if limits is None:
            lo = home_joints[j] - _CONTINUOUS_SPAN
            hi = home_joints[j] + _CONTINUOUS_SPAN
        else:
            lo, hi = limits[0] + _LIMIT_BUFFER, limits[1] - _LIMIT_BUFFER
        lower.append(lo)
        upper.append(hi)
        ranges.append(hi - lo)
    return lower, upper, ranges
