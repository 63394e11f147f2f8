"""The painting world's frame, the brush tip's pose and the limits a step is checked against.

Conventions every other module relies on:

* World frame: the robot base is at the origin, the table top is the plane z = 0 and the
  paper's top surface is at z = :data:`PAPER_TOP`. x points away from the robot.
* Tip *height* is the world z of the brush tip minus :data:`PAPER_TOP`; negative means the
  tuft is pressed into the paper.
* Tip *pitch* θ tilts the brush about the world y axis through the tip. The unit vector
  from the tip up the handle is (-sin θ, 0, cos θ): θ > 0 leans the handle toward the robot.
  The brush never yaws. The tool flange sits at tip + flange_to_tip · axis, with its +z
  pointing from the flange to the tip and, fixed by the pitch alone, its +x along
  (cos θ, 0, sin θ) and its +y along world -y. As a quaternion (x, y, z, w) that is
  (cos θ/2, 0, sin θ/2, 0): a half turn about the unit vector (cos θ/2, 0, sin θ/2).
* Control is a tip velocity (vx, vy, vz, vpitch) held for dt; see
  :meth:`acord_bench.scenarios.world.PaintingWorld.apply`.

Reachability: the Gen3's wrist centre (joint 6) sits flange_to_tip + 0.1675 m up the brush
axis from the tip, and it can be between about 0.20 m (elbow folded to its ±2.66 limit) and
0.735 m (arm straight) from the shoulder (joint 2). Tilting the brush by ±0.6 rad swings the
wrist ±0.565·(flange_to_tip + 0.1675) m in x, so the paper centre and the brush length
together decide which styles can be painted everywhere on the paper. The defaults here
(paper centre x = 0.47 m, flange to tip 0.10 m) are chosen so that the whole paper centre
± 0.09 m, heights -0.012 to 0.02 m and pitches ±0.6 rad are reachable with margins on
both sides. With the paper centred at x = 0.55 m the far corners cannot be reached at
pitches below about -0.25 rad (0.15 m brush) or -0.3 rad (0.10 m brush).

Nothing here touches PyBullet.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from acord_bench.scenarios.gen3 import BrushGeometry
from acord_bench.scenarios.paper_checks import DEFAULT_PAPER_CENTER as _PAPER_CENTER
from acord_bench.scenarios.paper_checks import DEFAULT_PAPER_SIZE as _PAPER_SIZE
from acord_bench.scenarios.world_build import PAPER_TOP

__all__ = [
    "DEFAULT_BRUSH",
    "DEFAULT_PAPER_CENTER",
    "DEFAULT_PAPER_SIZE",
    "FAILURE_REASONS",
    "HEIGHT_RANGE",
    "HOME_JOINTS",
    "IK_ANGLE_TOLERANCE",
    "IK_FAILURE_STEPS",
    "IK_POSITION_TOLERANCE",
    "JOINT_LIMIT_MARGIN",
    "MAX_ABS_PITCH",
    "PAPER_TOP",
    "TipState",
    "brush_axis",
    "flange_orientation",
    "flange_z",
]

# The paper's place and size live with what must fit on it (paper_checks, also asked by a
# sweep's plan, which builds no world)
DEFAULT_PAPER_CENTER: tuple[float, float] = _PAPER_CENTER
DEFAULT_PAPER_SIZE: tuple[float, float] = _PAPER_SIZE
# Handle 0.06 + ferrule 0.018 + tuft 0.022: 0.10 m from flange to tip (see the module notes).
DEFAULT_BRUSH = BrushGeometry()

HEIGHT_RANGE = (-0.012, 0.10)
MAX_ABS_PITCH = 0.8
JOINT_LIMIT_MARGIN = 0.005
IK_POSITION_TOLERANCE = 0.005
IK_ANGLE_TOLERANCE = 0.05
IK_FAILURE_STEPS = 3

# Elbow-up posture with the tip 0.02 m above the centre of the default paper, brush vertical.
# q3 = π turns the second half of the upper arm round so that joints 2, 4 and 6 bend in the
# same plane, the posture Kinova's own "home" uses. Resets start from here, and it is the
# rest pose of the IK's null-space term, which keeps the redundant elbow from drifting.
HOME_JOINTS: tuple[float, ...] = (0.0030, 0.8509, 3.1414, -1.7800, 0.0003, -0.5106, 0.0026)

FAILURE_REASONS = ("workspace", "table_collision", "self_collision", "joint_limit", "ik")


@dataclass(frozen=True)
class TipState:
    """Brush tip: position (world x, world y, height above the paper), pitch, rates."""

    position: np.ndarray
    pitch: float
    velocity: np.ndarray
    pitch_rate: float


def brush_axis(pitch: float) -> np.ndarray:
    """Unit vector from the tip up the handle for a brush at ``pitch``."""
    return np.array([-math.sin(pitch), 0.0, math.cos(pitch)])


def flange_orientation(pitch: float) -> tuple[float, float, float, float]:
    """Flange quaternion (x, y, z, w) for a brush at ``pitch`` (see the module notes)."""
    return (math.cos(0.5 * pitch), 0.0, math.sin(0.5 * pitch), 0.0)


def flange_z(quat: Sequence[float]) -> tuple[float, float, float]:
    """Third column of the rotation matrix of ``quat``: the flange's (and brush's) +z."""
    x, y, z, w = quat
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))
