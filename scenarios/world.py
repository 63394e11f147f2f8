"""The painting scene in PyBullet: a table, a sheet of paper, a Gen3 arm holding a brush.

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
* Control is a tip velocity (vx, vy, vz, vpitch) held for dt; see :meth:`PaintingWorld.apply`.

By default (``arm="kinematic"``) the arm is moved kinematically: joint angles are set
directly (``resetJointStatesMultiDof``) and the physics is never stepped. That makes a run a
pure function of its commands (no solver tolerances, no contact impulses), costs a fraction
of a dynamics step, and loses nothing the kinematic protocols need: the brush touches the
paper only through the soft tuft, and the tuft's interaction with the paper belongs to the
paint model, not to rigid-body physics. Rigid collisions (arm or handle with the table, arm
with itself) end the episode instead of being resolved.

With ``arm="dynamic"`` the same IK on the same commands makes a joint plan, and PyBullet's
physics steps the arm after it under torque-limited joint impedance control while the brush
pushes back on the tip (:mod:`acord_bench.scenarios.arm_dynamics`): a press or a tilt then
disturbs the tracing, as on the real arm. Rigid collisions still end the episode.

Reachability: the Gen3's wrist centre (joint 6) sits flange_to_tip + 0.1675 m up the brush
axis from the tip, and it can be between about 0.20 m (elbow folded to its ±2.66 limit) and
0.735 m (arm straight) from the shoulder (joint 2). Tilting the brush by ±0.6 rad swings the
wrist ±0.565·(flange_to_tip + 0.1675) m in x, so the paper centre and the brush length
together decide which styles can be painted everywhere on the paper. The defaults here
(paper centre x = 0.47 m, flange to tip 0.10 m) are chosen so that the whole paper centre
± 0.09 m, heights -0.012 to 0.02 m and pitches ±0.6 rad are reachable with margins on
both sides. With the paper centred at x = 0.55 m the far corners cannot be reached at
pitches below about -0.25 rad (0.15 m brush) or -0.3 rad (0.10 m brush).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from types import TracebackType
from typing import Any

import numpy as np
import pybullet as p

from acord_bench.errors import AcordBenchError, SimulationError
from acord_bench.scenarios.arm_dynamics import ARM_MODES, ArmDynamics, JointImpedanceDrive
from acord_bench.scenarios.gen3 import (
    BRUSH_FERRULE_LINK,
    BRUSH_HANDLE_LINK,
    BRUSH_TIP_LINK,
    JOINT_LIMITS,
    TOOL_FLANGE_LINK,
    VELOCITY_LIMITS,
    BrushGeometry,
)
from acord_bench.scenarios.template_line import draw_template_line, remove_bodies
from acord_bench.scenarios.world_build import (
    PAPER_TOP,
    arm_collision,
    build_scene,
    connect,
    filter_collisions,
    ik_bounds,
    index_links,
)

# The table's geometry, still importable from here.
from acord_bench.scenarios.world_build import TABLE_CENTER as TABLE_CENTER
from acord_bench.scenarios.world_build import TABLE_HALF_EXTENTS as TABLE_HALF_EXTENTS

DEFAULT_PAPER_CENTER: tuple[float, float] = (0.47, 0.0)
DEFAULT_PAPER_SIZE: tuple[float, float] = (0.26, 0.26)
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

# The IK is damped least squares. With PyBullet's default damping the tip settles
# millimetres off the target at strong pitches; 1e-3 converges to the exact pose.
_IK_DAMPING = [1e-3] * 7
_RESET_SUBSTEP = 0.01  # m or rad of tip motion per continuation step in reset()
_RESET_TOLERANCE = 1e-6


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


def _flange_z(quat: tuple[float, float, float, float] | Any) -> tuple[float, float, float]:
    """Third column of the rotation matrix of ``quat``: the flange's (and brush's) +z."""
    x, y, z, w = quat
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


class PaintingWorld:
    """One PyBullet client holding the table, the paper and the Gen3 with its brush.

    Use as a context manager or call :meth:`close`; a world opened in a ``with`` block is
    closed at its end. Every world has its own client, so several can live in one process.
    """

    def __init__(
        self,
        *,
        gui: bool = False,
        paper_center: tuple[float, float] = DEFAULT_PAPER_CENTER,
        paper_size: tuple[float, float] = DEFAULT_PAPER_SIZE,
        brush: BrushGeometry | None = None,
        home_joints: tuple[float, ...] = HOME_JOINTS,
        arm: str = "kinematic",
        dynamics: ArmDynamics | None = None,
    ) -> None:
        self.client = -1
        self._closed = True
        self.brush: BrushGeometry = brush if brush is not None else DEFAULT_BRUSH
        self.paper_center = (float(paper_center[0]), float(paper_center[1]))
        self.paper_size = (float(paper_size[0]), float(paper_size[1]))
        if not (self.paper_size[0] > 0 and self.paper_size[1] > 0):
            raise AcordBenchError(f"paper_size must be positive, got {paper_size}")
        if len(home_joints) != 7:
            raise AcordBenchError(f"home_joints needs 7 angles, got {len(home_joints)}")
        self.home_joints = tuple(float(q) for q in home_joints)
        self.client = connect(gui)
        self._closed = False
        self.template_bodies: list[int] = []
        self._flange: tuple[Any, Any] | None = None
        self._tip_state: TipState | None = None
        self._step_dt, self._step_vmax = math.nan, [0.0] * 7
        self.arm = "kinematic"
        self._drive: JointImpedanceDrive | None = None
        try:
            self._build()
            self.set_arm(arm, dynamics)
            self.reset(self.paper_center, 0.02, 0.0)
        except BaseException:
            self.close()
            raise

    # ----------------------------------------------------------------- set-up
    def _build(self) -> None:
        cid = self.client
        self.table, self.paper, self.robot = build_scene(
            cid, self.paper_center, self.paper_size, self.brush
        )
        self._links, self._parents = index_links(cid, self.robot)
        self.tip_link = self._links[BRUSH_TIP_LINK]
        self.flange_link = self._links[TOOL_FLANGE_LINK]
        self._colliding_links = filter_collisions(cid, self.robot, self.table, self._parents)
        self._handle_links = {self._links[BRUSH_HANDLE_LINK], self._links[BRUSH_FERRULE_LINK]}

        # Everything apply() hands to PyBullet, built once.
        self._joint_ids = list(range(7))
        self._ik_lower, self._ik_upper, self._ik_ranges = ik_bounds(self.home_joints)
        self._ik_rest = list(self.home_joints)
        self._vmax = np.asarray(VELOCITY_LIMITS, dtype=float)
        revolute = [j for j, lim in enumerate(JOINT_LIMITS) if lim is not None]
        # (joint, lower, upper) with the margin, as floats: the step's check is three
        # comparisons of Python floats, not four numpy calls.
        self._rev_limits = [
            (
                j,
                float(JOINT_LIMITS[j][0] + JOINT_LIMIT_MARGIN),
                float(JOINT_LIMITS[j][1] - JOINT_LIMIT_MARGIN),
            )
            for j in revolute
        ]

    def set_arm(self, arm: str = "kinematic", dynamics: ArmDynamics | None = None) -> None:
        """Drive the arm ``"kinematic"``-ally (joints set from IK) or ``"dynamic"``-ally
        (physics after the IK's plan, with ``dynamics``, default :class:`ArmDynamics`).

        An env sets this on the world it borrows; call :meth:`reset` after it. The kinematic
        arm never steps the physics, so a world driven dynamically before gives the same
        kinematic episodes as a new one.
        """
        if arm not in ARM_MODES:
            raise AcordBenchError(f"arm must be one of {', '.join(ARM_MODES)}, got {arm!r}")
        if self._drive is not None:
            self._drive.close()
            self._drive = None
        if arm == "dynamic":
            self._drive = JointImpedanceDrive(
                self.brush, PAPER_TOP, dynamics if dynamics is not None else ArmDynamics()
            )
            # Where the arm stands now (reset() places it again).
            self._drive.place(getattr(self, "_q", np.asarray(self.home_joints)))
        self.arm = arm

    @property
    def dynamics(self) -> ArmDynamics | None:
        """The dynamic arm's constants, or None for the kinematic arm."""
        return self._drive.dynamics if self._drive is not None else None

    # ------------------------------------------------------------- template
    def draw_template(
        self, points_xy: np.ndarray, closed: bool, width: float = 0.0015
    ) -> list[int]:
        """Draw the red template line through ``points_xy`` ((N, 2) world m) on the paper.

        The line is visual only: one thin box per segment, sixteen boxes to a link (PyBullet's
        limit for one visual shape array), all links in one body. Returns the body ids.
        See :func:`acord_bench.scenarios.template_line.draw_template_line`.
        """
        body = draw_template_line(self.client, points_xy, closed, width)
        self.template_bodies.append(body)
        return [body]

    def clear_template(self) -> None:
        """Remove every template line drawn so far."""
        remove_bodies(self.client, self.template_bodies)
        self.template_bodies = []

    # ------------------------------------------------------------ kinematics
    def _set_joints(self, q: Any) -> None:
        # One call for all seven joints: a third of the cost of seven resetJointState calls.
        self._flange = None  # the flange pose of the last forward kinematics is stale now
        values = q.tolist() if isinstance(q, np.ndarray) else q  # floats, not numpy scalars
        p.resetJointStatesMultiDof(
            self.robot,
            self._joint_ids,
            [
                [values[0]],
                [values[1]],
                [values[2]],
                [values[3]],
                [values[4]],
                [values[5]],
                [values[6]],
            ],
            physicsClientId=self.client,
        )

    def joint_positions(self) -> np.ndarray:
        """The seven joint angles (rad) the arm stands at (on the dynamic arm, the measured
        ones, not the plan's)."""
        return (self._q if self._drive is None else self._q_arm).copy()

    def _measure_tip(self) -> tuple[float, float, float, float, float]:
        """Achieved tip (x, y, world z, pitch) and the angle from commanded to actual axis.

        One forward-kinematics pass gives the flange's pose too (the observation's), which
        :meth:`flange_pose` then reads until the joints move again."""
        tip_state, flange_state = p.getLinkStates(
            self.robot,
            [self.tip_link, self.flange_link],
            computeForwardKinematics=True,
            physicsClientId=self.client,
        )
        self._flange = (flange_state[4], flange_state[5])
        (x, y, z), quat = tip_state[4], tip_state[5]
        zx, zy, zz = _flange_z(quat)
        pitch = math.atan2(zx, -zz)
        # The brush axis is -z; compare it with the commanded one.
        theta = self._target[3]
        cos_err = zx * math.sin(theta) - zz * math.cos(theta)
        axis_error = math.acos(max(-1.0, min(1.0, cos_err)))
        return x, y, z, pitch, axis_error

    def _solve_ik(self) -> tuple[float, ...]:
        """Joint angles that put the tip at the commanded target, seeded by the current state.

        Two passes. PyBullet's null-space variant pulls the joints toward home and away from
        their limits but leaves millimetres of tip error; a plain damped-least-squares pass
        from its answer then closes that error with the smallest joint change, so the arm
        keeps the posture the first pass chose. Both passes seed from the body's joint
        state: PyBullet's ``currentPositions`` argument gave wrong answers in tests, and the
        body state is the current joint state anyway. The first pass changes that state,
        so it is always restored or overwritten by the caller.
        """
        cid, body, tip = self.client, self.robot, self.tip_link
        t = self._target.tolist()
        pos = (t[0], t[1], t[2])
        quat = flange_orientation(t[3])
        q = p.calculateInverseKinematics(
            body,
            tip,
            pos,
            quat,
            lowerLimits=self._ik_lower,
            upperLimits=self._ik_upper,
            jointRanges=self._ik_ranges,
            restPoses=self._ik_rest,
            maxNumIterations=1,
            physicsClientId=cid,
        )
        self._set_joints(q)
        return p.calculateInverseKinematics(
            body,
            tip,
            pos,
            quat,
            jointDamping=_IK_DAMPING,
            maxNumIterations=10,
            residualThreshold=1e-7,
            physicsClientId=cid,
        )

    # --------------------------------------------------------------- public
    def reset(self, tip_xy: Any, height: float, pitch: float) -> None:
        """Put the tip at (x, y, height) with ``pitch`` and forget the past.

        The arm starts from the home posture and the target moves there in small straight
        steps, each solved by IK, then the last one is polished; the result depends on the
        arguments only. Raises SimulationError if the pose cannot be reached.
        """
        goal = np.array(
            [float(tip_xy[0]), float(tip_xy[1]), float(height) + PAPER_TOP, float(pitch)]
        )
        if not np.isfinite(goal).all():
            raise AcordBenchError(f"reset pose must be finite, got {tip_xy}, {height}, {pitch}")
        self._q = np.asarray(self.home_joints, dtype=float)
        self._set_joints(self._q)
        start = self._tip_pose()
        span = float(np.max(np.abs(goal - start)))
        steps = max(1, math.ceil(span / _RESET_SUBSTEP))
        for k in range(1, steps + 1):
            self._target = start + (goal - start) * (k / steps)
            self._q = np.asarray(self._solve_ik())
            self._set_joints(self._q)
        for _ in range(50):
            x, y, z, _, axis_error = self._measure_tip()
            err = math.dist((x, y, z), goal[:3])
            if err < _RESET_TOLERANCE and axis_error < _RESET_TOLERANCE:
                break
            self._q = np.asarray(self._solve_ik())
            self._set_joints(self._q)
        x, y, z, _, axis_error = self._measure_tip()
        err = math.dist((x, y, z), goal[:3])
        if err > 1e-4 or axis_error > 1e-3:
            raise SimulationError(
                f"cannot put the brush tip at x={goal[0]:.3f}, y={goal[1]:.3f}, "
                f"height={height:.4f}, pitch={pitch:.3f}: IK is {err * 1e3:.1f} mm and "
                f"{axis_error:.3f} rad off. The pose is probably out of the arm's reach."
            )
        self._target = goal
        self._q_arm = self._q.copy()
        if self._drive is not None:
            self._drive.place(self._q)
        self._forget_motion()

    def _tip_pose(self) -> np.ndarray:
        """Achieved tip (x, y, world z, pitch)."""
        state = p.getLinkState(
            self.robot, self.tip_link, computeForwardKinematics=True, physicsClientId=self.client
        )
        zx, _, zz = _flange_z(state[5])
        return np.array([*state[4], math.atan2(zx, -zz)])

    def _forget_motion(self) -> None:
        """Take the tip as it stands, at rest, with no IK misses behind it."""
        pose = self._tip_pose()
        self._tip = np.array([pose[0], pose[1], pose[2] - PAPER_TOP])
        self._pitch = float(pose[3])
        self._velocity = np.zeros(3)
        self._pitch_rate = 0.0
        self._ik_misses = 0
        self._tip_state = None

    def apply(self, tip_velocity: Any, dt: float) -> str | None:
        """Move the tip at ``tip_velocity`` = (vx, vy, vz m/s, vpitch rad/s) for ``dt`` s.

        The commanded pose integrates the command exactly (the arm's own error never feeds
        back into it); IK turns it into joint angles, each joint moves at most its velocity
        limit times dt (the whole step shrinks when one joint would exceed it), and the joints
        are set directly, or, on the dynamic arm, become the plan the physical arm follows.
        Returns the failure, one of :data:`FAILURE_REASONS`, or None.
        """
        v = np.asarray(tip_velocity, dtype=float)
        if v.shape != (4,) or not all(map(math.isfinite, v.tolist())):
            raise AcordBenchError(f"tip_velocity must be 4 finite numbers, got {tip_velocity!r}")
        if not dt > 0:
            raise AcordBenchError(f"dt must be > 0, got {dt}")
        if self._drive is not None:
            return self._apply_dynamic(v, dt)
        self._target += v * dt
        q = self._planned_step(dt)
        self._set_joints(q)
        self._q = q

        x, y, z, pitch, axis_error = self._measure_tip()
        self._record_motion(x, y, z, pitch, dt)
        self._count_ik_miss(x, y, z, axis_error)
        return self._failure(x, y, z - PAPER_TOP, pitch)

    def _planned_step(self, dt: float) -> np.ndarray:
        """The joints IK gives for the commanded target, the step from the plan's last
        joints shrunk to the velocity limits. The body must stand at the plan's joints."""
        q_ik = self._solve_ik()
        # Scaling the whole step, rather than clipping joints one by one, keeps the joints
        # moving in the direction IK chose, so a too-fast command makes the tip lag along
        # its path instead of veering off it. Every joint still stays within its limit.
        # (Seven floats: Python arithmetic, the same IEEE operations as numpy's.)
        q = self._q.tolist()
        dq = [q_ik[j] - q[j] for j in range(7)]
        if dt != self._step_dt:
            self._step_dt, self._step_vmax = dt, (self._vmax * dt).tolist()
        ratio = max([abs(d) / vmax for d, vmax in zip(dq, self._step_vmax)])
        if ratio > 1.0:
            return np.array([q[j] + dq[j] / ratio for j in range(7)])
        return np.array([q[j] + dq[j] for j in range(7)])

    def _apply_dynamic(self, v: np.ndarray, dt: float) -> str | None:
        """One control step of the dynamic arm: the kinematic arm's plan, then physics.

        The plan is made exactly as the kinematic arm moves (IK seeded by the plan's own last
        joints), on the world's body put at the plan for the purpose; the drive steps the
        physical arm (in its own client) after the plan, and the world's body is put where
        the physical arm ended. An IK miss is the plan's (the IK could not follow the
        command); how far the physical tip lags its plan is the dynamics, not a failure.
        """
        drive = self._drive
        assert drive is not None
        self._target += v * dt
        self._set_joints(self._q)
        plan = self._planned_step(dt)
        self._set_joints(plan)
        x, y, z, _, axis_error = self._measure_tip()
        self._count_ik_miss(x, y, z, axis_error)
        q_from, self._q = self._q, plan
        self._q_arm = drive.follow(q_from, plan, dt)
        # The world's body stands where the physical arm does, for the tip, the flange and
        # the collision check.
        self._set_joints(self._q_arm)
        x, y, z, pitch, _ = self._measure_tip()
        self._record_motion(x, y, z, pitch, dt)
        return self._failure(x, y, z - PAPER_TOP, pitch)

    def _record_motion(self, x: float, y: float, z: float, pitch: float, dt: float) -> None:
        """The tip now stands at (x, y, world z, pitch); its rates over the last ``dt``."""
        height = z - PAPER_TOP
        inv_dt = 1.0 / dt
        tip = self._tip
        self._velocity = np.array(
            [(x - tip[0]) * inv_dt, (y - tip[1]) * inv_dt, (height - tip[2]) * inv_dt]
        )
        self._pitch_rate = (pitch - self._pitch) * inv_dt
        self._tip = np.array([x, y, height])
        self._pitch = pitch
        self._tip_state = None

    def _count_ik_miss(self, x: float, y: float, z: float, axis_error: float) -> None:
        t = self._target
        err2 = (x - t[0]) ** 2 + (y - t[1]) ** 2 + (z - t[2]) ** 2
        if err2 > IK_POSITION_TOLERANCE**2 or axis_error > IK_ANGLE_TOLERANCE:
            self._ik_misses += 1
        else:
            self._ik_misses = 0

    def _failure(self, x: float, y: float, height: float, pitch: float) -> str | None:
        cx, cy = self.paper_center
        hx, hy = 0.5 * self.paper_size[0], 0.5 * self.paper_size[1]
        if (
            abs(x - cx) > hx
            or abs(y - cy) > hy
            or not HEIGHT_RANGE[0] <= height <= HEIGHT_RANGE[1]
            or abs(pitch) > MAX_ABS_PITCH
        ):
            return "workspace"
        hit = self.collision()
        if hit is not None:
            return hit
        q = self._q if self._drive is None else self._q_arm
        for j, lower, upper in self._rev_limits:
            if q[j] <= lower or q[j] >= upper:
                return "joint_limit"
        if self._ik_misses >= IK_FAILURE_STEPS:
            return "ik"
        return None

    def collision(self) -> str | None:
        """Whether the arm as it stands now hits the table or itself.

        Returns "table_collision", "self_collision" or None.

        See :func:`acord_bench.scenarios.world_build.arm_collision`.
        """
        return arm_collision(self.client, self.robot, self.table)

    def set_joint_positions(self, q: Any) -> None:
        """Put the arm at joint angles ``q`` (7,) directly, as for a replay.

        The commanded tip becomes wherever the tip ends up, and rates are zero. Nothing is
        checked: call :meth:`collision` or :meth:`apply` for that.
        """
        joints = np.asarray(q, dtype=float)
        if joints.shape != (7,) or not np.isfinite(joints).all():
            raise AcordBenchError(f"joint positions must be 7 finite numbers, got {q!r}")
        self._q = joints.copy()
        self._q_arm = joints.copy()
        if self._drive is not None:
            self._drive.place(joints)
        self._set_joints(self._q)
        self._target = self._tip_pose()
        self._forget_motion()

    def tip_state(self) -> TipState:
        """The tip as the last reset() or apply() left it (read-only arrays: the env reads
        it three times a step, so it is made once per move)."""
        if self._tip_state is None:
            # Every move makes new arrays (nothing writes into them), so they are handed
            # out as they are, made read-only, not copied.
            position, velocity = self._tip, self._velocity
            position.flags.writeable = False
            velocity.flags.writeable = False
            self._tip_state = TipState(
                position=position,
                pitch=float(self._pitch),
                velocity=velocity,
                pitch_rate=float(self._pitch_rate),
            )
        return self._tip_state

    def commanded_tip(self) -> np.ndarray:
        """The commanded tip (x, y, height, pitch) that apply() integrates."""
        out = self._target.copy()
        out[2] -= PAPER_TOP
        return out

    def flange_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Tool flange position (3,) and quaternion (4,) x, y, z, w in the world frame."""
        position, quaternion = self.flange_pose_values()
        return np.array(position), np.array(quaternion)

    def flange_pose_values(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """:meth:`flange_pose` as PyBullet gives it: two tuples of floats, no arrays made
        (the env's observation reads it every step)."""
        if self._flange is None:
            state = p.getLinkState(
                self.robot,
                self.flange_link,
                computeForwardKinematics=True,
                physicsClientId=self.client,
            )
            self._flange = (state[4], state[5])
        return self._flange

    # ------------------------------------------------------------- lifetime
    def close(self) -> None:
        """Disconnect the client; safe to call more than once."""
        if self._closed:
            return
        self._closed = True
        if self._drive is not None:
            self._drive.close()
        try:
            if p.isConnected(physicsClientId=self.client):
                p.disconnect(physicsClientId=self.client)
        except p.error:
            pass

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> PaintingWorld:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:
        # Interpreter shutdown may already have torn pybullet down; nothing to do then.
        with contextlib.suppress(Exception):
            self.close()
