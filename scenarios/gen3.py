"""A Kinova Gen3 7-DOF arm holding a paint brush, written as URDF from Kinova's kinematics.

The joint origins, axes, limits and link masses follow Kinova's published description of the
Gen3 (see the brief's joint table). The link shapes are primitives of about the real sizes:
one cylinder per link, spanning from the link's joint to the next joint, so that the geometry
an observer sees and the geometry that collides are the same. Inertias are those of the
cylinders, with Kinova's link masses; the dynamic arm (``arm = "dynamic"``,
:mod:`acord_bench.scenarios.arm_dynamics`) steps them, the kinematic arm never does.

Continuous joints (1, 3, 5, 7) are written as URDF ``continuous`` joints. PyBullet loads
them as revolute joints without limits (lower 0 > upper -1), and its inverse kinematics
handles them fine as long as the caller passes explicit ranges for the null-space terms,
which :mod:`acord_bench.scenarios.world` does.

The brush hangs off the tool flange along the flange's +z axis: a wooden handle, a metal
ferrule, then the bristle tuft. The tuft has no collision shape: bristles are soft, and their
contact with the paper belongs to the paint model. A massless ``brush_tip`` frame marks the
end of the tuft and has the flange's orientation.
"""

from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROBOT_NAME = "kinova_gen3_brush"
BASE_LINK = "base_link"
TOOL_FLANGE_LINK = "tool_flange"
BRUSH_HANDLE_LINK = "brush_handle"
BRUSH_FERRULE_LINK = "brush_ferrule"
BRUSH_TUFT_LINK = "brush_tuft"
BRUSH_TIP_LINK = "brush_tip"

ARM_LINKS: tuple[str, ...] = (
    "base_link",
    "shoulder_link",
    "half_arm_1_link",
    "half_arm_2_link",
    "forearm_link",
    "spherical_wrist_1_link",
    "spherical_wrist_2_link",
    "bracelet_link",
)
JOINT_NAMES: tuple[str, ...] = tuple(f"joint_{i}" for i in range(1, 8))

# Kinova's values, joints 1..7. None marks a continuous joint.
JOINT_LIMITS: tuple[tuple[float, float] | None, ...] = (
    None,
    (-2.41, 2.41),
    None,
    (-2.66, 2.66),
    None,
    (-2.23, 2.23),
    None,
)
VELOCITY_LIMITS: tuple[float, ...] = (1.3963,) * 4 + (1.2218,) * 3
EFFORT_LIMITS: tuple[float, ...] = (39.0,) * 4 + (9.0,) * 3

# Joint origin in the parent link's frame: xyz (m), rpy (rad). Entry i places joint i+1; the
# last entry is the fixed bracelet -> tool flange joint.
_PI = math.pi
_JOINT_ORIGINS: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...] = (
    ((0.0, 0.0, 0.15643), (_PI, 0.0, 0.0)),
    ((0.0, 0.005375, -0.12838), (_PI / 2, 0.0, 0.0)),
    ((0.0, -0.21038, -0.006375), (-_PI / 2, 0.0, 0.0)),
    ((0.0, 0.006375, -0.21038), (_PI / 2, 0.0, 0.0)),
    ((0.0, -0.20843, -0.006375), (-_PI / 2, 0.0, 0.0)),
    ((0.0, 0.00017505, -0.10593), (_PI / 2, 0.0, 0.0)),
    ((0.0, -0.10593, -0.00017505), (-_PI / 2, 0.0, 0.0)),
    ((0.0, 0.0, -0.061525), (_PI, 0.0, 0.0)),
)
LINK_MASSES: tuple[float, ...] = (1.697, 1.377, 1.164, 1.164, 0.930, 0.678, 0.678, 0.501)
# Joints 1-4 carry Kinova's large actuators, 5-7 the small ones; each link's cylinder takes
# the size of the actuator housing it runs into.
LINK_RADII: tuple[float, ...] = (0.050, 0.046, 0.046, 0.046, 0.045, 0.037, 0.037, 0.037)


@dataclass(frozen=True)
class BrushGeometry:
    """Sizes of the paint brush (m), from the tool flange outwards along the flange's +z.

    The default reaches 0.10 m from flange to tip. A longer brush swings the Gen3's wrist
    further for the same tilt, and at 0.15 m the arm can no longer hold ±0.6 rad of pitch
    over a whole 0.18 m wide drawing (see :mod:`acord_bench.scenarios.world`).
    """

    handle_length: float = 0.060
    handle_radius: float = 0.005
    tuft_length: float = 0.022
    tuft_radius: float = 0.004
    ferrule_length: float = 0.018
    ferrule_radius: float = 0.0045
    handle_mass: float = 0.012
    ferrule_mass: float = 0.006
    tuft_mass: float = 0.002

    def __post_init__(self) -> None:
        for name in ("handle_length", "handle_radius", "tuft_length", "tuft_radius"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"BrushGeometry.{name} must be > 0, got {getattr(self, name)}")
        for name in ("ferrule_length", "ferrule_radius"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"BrushGeometry.{name} must be >= 0, got {getattr(self, name)}")

    @property
    def flange_to_tip(self) -> float:
        """Distance from the tool flange to the bristle tip along the flange's +z (m)."""
        return self.handle_length + self.ferrule_length + self.tuft_length


def _rpy_from_z_to(direction: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy of a frame whose z axis points along ``direction``; cylinders lie along z."""
    d = direction / np.linalg.norm(direction)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    s, c = float(np.linalg.norm(axis)), float(np.dot(z, d))
    if s < 1e-12:
        rot = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = axis / s
        kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        rot = np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)
    # URDF rpy is R = Rz(yaw) Ry(pitch) Rx(roll).
    pitch = math.asin(max(-1.0, min(1.0, -rot[2, 0])))
    roll = math.atan2(rot[2, 1], rot[2, 2])
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    return roll, pitch, yaw


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def _cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """Principal moments (ixx, iyy, izz) of a solid cylinder along z."""
    side = mass * (3.0 * radius**2 + length**2) / 12.0
    return side, side, 0.5 * mass * radius**2


def _inertial(
    mass: float, xyz: Sequence[float], rpy: Sequence[float], moments: Sequence[float]
) -> str:
    ixx, iyy, izz = moments
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>\n'
        f'      <mass value="{mass:.9g}"/>\n'
        f'      <inertia ixx="{ixx:.9g}" ixy="0" ixz="0" iyy="{iyy:.9g}" iyz="0"'
        f' izz="{izz:.9g}"/>\n'
        "    </inertial>\n"
    )


def _cylinder(
    tag: str,
    radius: float,
    length: float,
    xyz: Sequence[float],
    rpy: Sequence[float],
    material: str | None = None,
) -> str:
    mat = f'      <material name="{material}"/>\n' if material else ""
    return (
        f"    <{tag}>\n"
        f'      <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>\n'
        f'      <geometry><cylinder radius="{radius:.9g}" length="{length:.9g}"/></geometry>\n'
        f"{mat}"
        f"    </{tag}>\n"
    )


def _fixed_joint(name: str, parent: str, child: str, z: float, rpy: Sequence[float]) -> str:
    return (
        f'  <joint name="{name}" type="fixed">\n'
        f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        f'    <origin xyz="0 0 {z:.9g}" rpy="{_fmt(rpy)}"/>\n'
        "  </joint>\n"
    )


def _frame_link(name: str) -> str:
    """A massless frame. Its inertial origin is its link origin on purpose: PyBullet's IK and
    getLinkState()[0:2] refer to the inertial frame. Without an explicit inertial element
    PyBullet would give the link a mass of 1 kg."""
    return (
        f'  <link name="{name}">\n'
        + _inertial(0.0, (0, 0, 0), (0, 0, 0), (0, 0, 0))
        + "  </link>\n"
    )


def _arm_link(index: int) -> str:
    """Link ``index`` (0 = base) with a cylinder from its origin to the next joint's origin."""
    name = ARM_LINKS[index]
    end = np.array(_JOINT_ORIGINS[index][0])
    length = float(np.linalg.norm(end))
    centre = (0.5 * end).tolist()
    rpy = _rpy_from_z_to(end)
    radius = LINK_RADII[index]
    moments = _cylinder_inertia(LINK_MASSES[index], radius, length)
    material = "gen3_grey" if index % 2 == 0 else "gen3_silver"
    return (
        f'  <link name="{name}">\n'
        + _inertial(LINK_MASSES[index], centre, rpy, moments)
        + _cylinder("visual", radius, length, centre, rpy, material)
        + _cylinder("collision", radius, length, centre, rpy)
        + "  </link>\n"
    )


def _arm_joint(index: int) -> str:
    """Joint ``index`` + 1, between arm link ``index`` and ``index`` + 1."""
    xyz, rpy = _JOINT_ORIGINS[index]
    limits = JOINT_LIMITS[index]
    kind = "continuous" if limits is None else "revolute"
    bounds = "" if limits is None else f'lower="{limits[0]:.9g}" upper="{limits[1]:.9g}" '
    return (
        f'  <joint name="{JOINT_NAMES[index]}" type="{kind}">\n'
        f'    <parent link="{ARM_LINKS[index]}"/>\n'
        f'    <child link="{ARM_LINKS[index + 1]}"/>\n'
        f'    <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>\n'
        '    <axis xyz="0 0 1"/>\n'
        f'    <limit {bounds}effort="{EFFORT_LIMITS[index]:.9g}" '
        f'velocity="{VELOCITY_LIMITS[index]:.9g}"/>\n'
        "  </joint>\n"
    )


def _brush(brush: BrushGeometry) -> str:
    zero = (0.0, 0.0, 0.0)
    out = []
    # The flange frame carries no mass of its own; the bracelet's mass includes the interface.
    out.append(_frame_link(TOOL_FLANGE_LINK))
    out.append(
        _fixed_joint("tool_frame_joint", ARM_LINKS[-1], TOOL_FLANGE_LINK, -0.061525, (_PI, 0, 0))
    )

    def piece(
        name: str, radius: float, length: float, mass: float, colour: str, collide: bool
    ) -> str:
        centre = (0.0, 0.0, 0.5 * length)
        text = f'  <link name="{name}">\n'
        text += _inertial(mass, centre, zero, _cylinder_inertia(mass, radius, length))
        text += _cylinder("visual", radius, length, centre, zero, colour)
        if collide:
            text += _cylinder("collision", radius, length, centre, zero)
        return text + "  </link>\n"

    out.append(
        piece(
            BRUSH_HANDLE_LINK,
            brush.handle_radius,
            brush.handle_length,
            brush.handle_mass,
            "brush_wood",
            True,
        )
    )
    out.append(_fixed_joint("brush_handle_joint", TOOL_FLANGE_LINK, BRUSH_HANDLE_LINK, 0.0, zero))
    parent, offset = BRUSH_HANDLE_LINK, brush.handle_length
    if brush.ferrule_length > 0.0 and brush.ferrule_radius > 0.0:
        out.append(
            piece(
                BRUSH_FERRULE_LINK,
                brush.ferrule_radius,
                brush.ferrule_length,
                brush.ferrule_mass,
                "brush_metal",
                True,
            )
        )
        out.append(_fixed_joint("brush_ferrule_joint", parent, BRUSH_FERRULE_LINK, offset, zero))
        parent, offset = BRUSH_FERRULE_LINK, brush.ferrule_length
    else:
        # A zero-length ferrule still gets its frame so link indices never depend on the sizes.
        out.append(_frame_link(BRUSH_FERRULE_LINK))
        out.append(_fixed_joint("brush_ferrule_joint", parent, BRUSH_FERRULE_LINK, offset, zero))
        parent, offset = BRUSH_FERRULE_LINK, 0.0
    # Bristles taper towards the tip: a full-width belly and a thinner point, visual only.
    belly, point = 0.6 * brush.tuft_length, 0.4 * brush.tuft_length
    tuft = f'  <link name="{BRUSH_TUFT_LINK}">\n'
    tuft += _inertial(
        brush.tuft_mass,
        (0.0, 0.0, 0.5 * brush.tuft_length),
        zero,
        _cylinder_inertia(brush.tuft_mass, brush.tuft_radius, brush.tuft_length),
    )
    tuft += _cylinder("visual", brush.tuft_radius, belly, (0, 0, 0.5 * belly), zero, "bristle")
    tuft += _cylinder(
        "visual", 0.55 * brush.tuft_radius, point, (0, 0, belly + 0.5 * point), zero, "bristle"
    )
    tuft += "  </link>\n"
    out.append(tuft)
    out.append(_fixed_joint("brush_tuft_joint", parent, BRUSH_TUFT_LINK, offset, zero))
    out.append(_frame_link(BRUSH_TIP_LINK))
    out.append(
        _fixed_joint("brush_tip_joint", BRUSH_TUFT_LINK, BRUSH_TIP_LINK, brush.tuft_length, zero)
    )
    return "".join(out)


_MATERIALS = (
    '  <material name="gen3_grey"><color rgba="0.35 0.36 0.38 1"/></material>\n'
    '  <material name="gen3_silver"><color rgba="0.75 0.76 0.78 1"/></material>\n'
    '  <material name="brush_wood"><color rgba="0.55 0.33 0.16 1"/></material>\n'
    '  <material name="brush_metal"><color rgba="0.80 0.80 0.82 1"/></material>\n'
    '  <material name="bristle"><color rgba="0.12 0.09 0.07 1"/></material>\n'
)


def gen3_urdf(brush: BrushGeometry | None = None) -> str:
    """The URDF text of the Gen3 arm with ``brush`` (default sizes if None) at its flange."""
    brush = brush if brush is not None else BrushGeometry()
    parts = [f'<?xml version="1.0"?>\n<robot name="{ROBOT_NAME}">\n', _MATERIALS]
    for i in range(len(ARM_LINKS)):
        parts.append(_arm_link(i))
        if i < len(JOINT_NAMES):
            parts.append(_arm_joint(i))
    parts.append(_brush(brush))
    parts.append("</robot>\n")
    return "".join(parts)


_cache: dict[tuple[int, BrushGeometry], Path] = {}


def _shared_dir() -> Path | None:
    """This user's folder of URDFs in the temporary folder, shared by all its processes (its
    files are named by their content, so a process never needs to remove one: a folder a
    process made for itself was left behind by every worker that ended with os._exit, as
    multiprocessing's, gymnasium's and SB3's do). None where it is not this user's own
    folder (another user's, a link): then a folder of the process's own."""
    getuid = getattr(os, "getuid", None)
    folder = Path(tempfile.gettempdir()) / f"acord_bench_gen3-{getuid() if getuid else 'user'}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        st = folder.lstat()
    except OSError:
        return None
    import stat

    mine = getuid is None or st.st_uid == getuid()
    return folder if stat.S_ISDIR(st.st_mode) and mine else None


def _own_dir() -> Path:
    """A folder of this process's own, removed when it exits (where no shared one is)."""
    folder = Path(tempfile.mkdtemp(prefix="acord_bench_gen3_"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


def write_gen3_urdf(path: str | Path | None = None, brush: BrushGeometry | None = None) -> Path:
    """Write the URDF and return its path.

    With ``path`` None the file goes to this user's shared temporary folder, named by its
    content (``gen3_<sha256>.urdf``: written whole, then renamed into place, so that
    processes writing it at once each leave the same file), once per brush geometry in a
    process; later calls return the same file.
    """
    import hashlib

    brush = brush if brush is not None else BrushGeometry()
    if path is not None:
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(gen3_urdf(brush), encoding="utf-8")
        return target
    key = (os.getpid(), brush)
    cached = _cache.get(key)
    if cached is not None and cached.exists():
        return cached
    text = gen3_urdf(brush)
    folder = _shared_dir() or _own_dir()
    target = folder / f"gen3_{hashlib.sha256(text.encode()).hexdigest()[:16]}.urdf"
    if not (target.is_file() and target.read_text(encoding="utf-8") == text):
        partial = folder / f".{target.name}.{os.getpid()}.tmp"
        partial.write_text(text, encoding="utf-8")
        os.replace(partial, target)
    _cache[key] = target
    return target
