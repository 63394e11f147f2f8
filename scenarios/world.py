"""The painting scene in PyBullet: a table, a sheet of paper, a Gen3 arm holding a brush.

The frame, the tip's pose and the limits a step is checked against are in
:mod:`acord_bench.scenarios.world_pose` (its names are importable from here too); building
the scene is :mod:`acord_bench.scenarios.world_build`.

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

A step's bookkeeping is Python floats (the joints, the commanded target, the tip and its
rates): the same IEEE operations numpy did on arrays of four and seven, without a numpy
call's overhead for each. Arrays are made only where a caller asks for one.
"""

from __future__ import annotations

import contextlib
import math
import weakref
from collections.abc import Sequence
from operator import add, sub, truediv
from types import TracebackType

import numpy as np
import pybullet as p

from acord_bench.errors import AcordBenchError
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

# The table's geometry, the pose conventions and the limits, still importable from here.
from acord_bench.scenarios.world_build import PAPER_TOP as PAPER_TOP
from acord_bench.scenarios.world_build import TABLE_CENTER as TABLE_CENTER
from acord_bench.scenarios.world_build import TABLE_HALF_EXTENTS as TABLE_HALF_EXTENTS
from acord_bench.scenarios.world_build import build_scene, connect, filter_collisions, index_links
from acord_bench.scenarios.world_kinematics import ArmKinematics
from acord_bench.scenarios.world_pose import DEFAULT_BRUSH as DEFAULT_BRUSH
from acord_bench.scenarios.world_pose import DEFAULT_PAPER_CENTER as DEFAULT_PAPER_CENTER
from acord_bench.scenarios.world_pose import DEFAULT_PAPER_SIZE as DEFAULT_PAPER_SIZE
from acord_bench.scenarios.world_pose import FAILURE_REASONS as FAILURE_REASONS
from acord_bench.scenarios.world_pose import HEIGHT_RANGE as HEIGHT_RANGE
from acord_bench.scenarios.world_pose import HOME_JOINTS as HOME_JOINTS
from acord_bench.scenarios.world_pose import IK_ANGLE_TOLERANCE as IK_ANGLE_TOLERANCE
from acord_bench.scenarios.world_pose import IK_FAILURE_STEPS as IK_FAILURE_STEPS
from acord_bench.scenarios.world_pose import IK_POSITION_TOLERANCE as IK_POSITION_TOLERANCE
from acord_bench.scenarios.world_pose import JOINT_LIMIT_MARGIN as JOINT_LIMIT_MARGIN
from acord_bench.scenarios.world_pose import MAX_ABS_PITCH as MAX_ABS_PITCH
from acord_bench.scenarios.world_pose import TipState as TipState
from acord_bench.scenarios.world_pose import brush_axis as brush_axis
from acord_bench.scenarios.world_pose import flange_orientation as flange_orientation

_IK_POSITION_TOLERANCE_SQ = IK_POSITION_TOLERANCE**2
_HEIGHT_LOW, _HEIGHT_HIGH = HEIGHT_RANGE


class PaintingWorld(ArmKinematics):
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
        #: the open env this world is lent to (:meth:`lend`), weakly: a dropped env frees it
        self._borrower: weakref.ref[object] | None = None
        self.brush: BrushGeometry = brush if brush is not None else DEFAULT_BRUSH
        self.paper_center = (float(paper_center[0]), float(paper_center[1]))
        self.paper_size = (float(paper_size[0]), float(paper_size[1]))
        if not (self.paper_size[0] > 0 and self.paper_size[1] > 0):
            raise AcordBenchError(f"paper_size must be positive, got {paper_size}")
        if len(home_joints) != 7:
            raise AcordBenchError(f"home_joints needs 7 angles, got {len(home_joints)}")
        self._init_kinematics(tuple(float(q) for q in home_joints))
        # The paper's centre and half sizes, for the workspace check.
        self._paper_box = (
            self.paper_center[0],
            self.paper_center[1],
            0.5 * self.paper_size[0],
            0.5 * self.paper_size[1],
        )
        self.client = connect(gui)
        self._closed = False
        self.template_bodies: list[int] = []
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
        self._bind(cid, self.robot, self._links[BRUSH_TIP_LINK], self._links[TOOL_FLANGE_LINK])
        self._colliding_links = filter_collisions(cid, self.robot, self.table, self._parents)
        self._handle_links = {self._links[BRUSH_HANDLE_LINK], self._links[BRUSH_FERRULE_LINK]}

        self._vmax = np.asarray(VELOCITY_LIMITS, dtype=float)
        # (joint, lower, upper) with the margin, as floats: the step's check is three
        # comparisons of Python floats, not four numpy calls.
        self._rev_limits = [
            (j, float(lim[0] + JOINT_LIMIT_MARGIN), float(lim[1] - JOINT_LIMIT_MARGIN))
            for j, lim in enumerate(JOINT_LIMITS)
            if lim is not None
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
        wanted = dynamics if dynamics is not None else ArmDynamics()
        if arm == "dynamic" and self._drive is not None and self._drive.dynamics == wanted:
            # The same physical arm again (a sweep worker's next episode): its client is kept
            # (a new one costs about 30 ms, connecting and loading the arm), and the drive's
            # renew() starts it as a new drive would (test_arm_dynamics holds the two to the bit).
            self._drive.renew()
        elif self._drive is not None:
            self._drive.close()
            self._drive = None
        if arm == "dynamic" and self._drive is None:
            self._drive = JointImpedanceDrive(self.brush, PAPER_TOP, wanted)
        if self._drive is not None:
            # Where the arm stands now (reset() places it again).
            self._drive.place(self._q)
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

    # ----------------------------------------------------------------- step
    def apply(self, tip_velocity: Sequence[float] | np.ndarray, dt: float) -> str | None:
        """Move the tip at ``tip_velocity`` = (vx, vy, vz m/s, vpitch rad/s) for ``dt`` s.

        The commanded pose integrates the command exactly (the arm's own error never feeds
        back into it); IK turns it into joint angles, each joint moves at most its velocity
        limit times dt (the whole step shrinks when one joint would exceed it), and the joints
        are set directly, or, on the dynamic arm, become the plan the physical arm follows.
        Returns the failure, one of :data:`FAILURE_REASONS`, or None.
        """
        v = np.asarray(tip_velocity, dtype=float)
        values: list[float] = v.tolist()
        if v.shape != (4,) or not all(map(math.isfinite, values)):
            raise AcordBenchError(f"tip_velocity must be 4 finite numbers, got {tip_velocity!r}")
        if not dt > 0:
            raise AcordBenchError(f"dt must be > 0, got {dt}")
        vx, vy, vz, vp = values
        return self._move(vx, vy, vz, vp, dt)

    def _move(self, vx: float, vy: float, vz: float, vp: float, dt: float) -> str | None:
        """:meth:`apply` after its checks: the velocity's four parts finite floats, ``dt`` > 0
        (the env's step hands its own, checked once there)."""
        t = self._target
        t[0] += vx * dt
        t[1] += vy * dt
        t[2] += vz * dt
        t[3] += vp * dt
        if self._drive is not None:
            return self._move_dynamic(self._drive, dt)
        # The kinematic arm: _planned_step, _set_joints, _record_motion, _count_ik_miss and
        # _failure inline, joint by joint (the same operations, in the same order; Python's
        # max of seven numbers is max of the seven in a row).
        q_ik = self._solve_ik()
        a0, a1, a2, a3, a4, a5, a6 = self._q
        d0, d1, d2, d3 = q_ik[0] - a0, q_ik[1] - a1, q_ik[2] - a2, q_ik[3] - a3
        d4, d5, d6 = q_ik[4] - a4, q_ik[5] - a5, q_ik[6] - a6
        if dt != self._step_dt:
            self._step_dt, self._step_vmax = dt, (self._vmax * dt).tolist()
        v0, v1, v2, v3, v4, v5, v6 = self._step_vmax
        ratio = max(
            abs(d0) / v0,
            abs(d1) / v1,
            abs(d2) / v2,
            abs(d3) / v3,
            abs(d4) / v4,
            abs(d5) / v5,
            abs(d6) / v6,
        )
        if ratio > 1.0:
            a0, a1, a2, a3 = a0 + d0 / ratio, a1 + d1 / ratio, a2 + d2 / ratio, a3 + d3 / ratio
            a4, a5, a6 = a4 + d4 / ratio, a5 + d5 / ratio, a6 + d6 / ratio
        else:
            a0, a1, a2, a3, a4, a5, a6 = (
                a0 + d0,
                a1 + d1,
                a2 + d2,
                a3 + d3,
                a4 + d4,
                a5 + d5,
                a6 + d6,
            )
        self._flange = None
        p.resetJointStatesMultiDof(
            self.robot,
            self._joint_ids,
            [[a0], [a1], [a2], [a3], [a4], [a5], [a6]],
            physicsClientId=self.client,
        )
        q = self._q = [a0, a1, a2, a3, a4, a5, a6]
        x, y, z, pitch, axis_error = self._measure_tip()
        height = z - PAPER_TOP
        inv_dt = 1.0 / dt
        tx, ty, th = self._tip
        self._velocity = ((x - tx) * inv_dt, (y - ty) * inv_dt, (height - th) * inv_dt)
        self._pitch_rate = (pitch - self._pitch) * inv_dt
        self._tip = (x, y, height)
        self._pitch = pitch
        self._tip_state = None
        err2 = (x - t[0]) ** 2 + (y - t[1]) ** 2 + (z - t[2]) ** 2
        if err2 > _IK_POSITION_TOLERANCE_SQ or axis_error > IK_ANGLE_TOLERANCE:
            self._ik_misses += 1
        else:
            self._ik_misses = 0
        cx, cy, hx, hy = self._paper_box
        if (
            abs(x - cx) > hx
            or abs(y - cy) > hy
            or not _HEIGHT_LOW <= height <= _HEIGHT_HIGH
            or abs(pitch) > MAX_ABS_PITCH
        ):
            return "workspace"
        hit = self.collision()
        if hit is not None:
            return hit
        for j, lower, upper in self._rev_limits:
            if q[j] <= lower or q[j] >= upper:
                return "joint_limit"
        if self._ik_misses >= IK_FAILURE_STEPS:
            return "ik"
        return None

    def _planned_step(self, dt: float) -> list[float]:
        """The joints IK gives for the commanded target, the step from the plan's last
        joints shrunk to the velocity limits. The body must stand at the plan's joints."""
        q_ik = self._solve_ik()
        # Scaling the whole step, rather than clipping joints one by one, keeps the joints
        # moving in the direction IK chose, so a too-fast command makes the tip lag along
        # its path instead of veering off it. Every joint still stays within its limit.
        q = self._q
        dq = list(map(sub, q_ik[:7], q))
        if dt != self._step_dt:
            self._step_dt, self._step_vmax = dt, (self._vmax * dt).tolist()
        ratio = max(map(truediv, map(abs, dq), self._step_vmax))
        if ratio > 1.0:
            return [a + d / ratio for a, d in zip(q, dq)]
        return list(map(add, q, dq))

    def _move_dynamic(self, drive: JointImpedanceDrive, dt: float) -> str | None:
        """One control step of the dynamic arm: the kinematic arm's plan, then physics.

        The plan is made exactly as the kinematic arm moves (IK seeded by the plan's own last
        joints), on the world's body put at the plan for the purpose; the drive steps the
        physical arm (in its own client) after the plan, and the world's body is put where
        the physical arm ended. An IK miss is the plan's (the IK could not follow the
        command); how far the physical tip lags its plan is the dynamics, not a failure.
        """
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
        tx, ty, th = self._tip
        self._velocity = ((x - tx) * inv_dt, (y - ty) * inv_dt, (height - th) * inv_dt)
        self._pitch_rate = (pitch - self._pitch) * inv_dt
        self._tip = (x, y, height)
        self._pitch = pitch
        self._tip_state = None

    def _count_ik_miss(self, x: float, y: float, z: float, axis_error: float) -> None:
        t = self._target
        err2 = (x - t[0]) ** 2 + (y - t[1]) ** 2 + (z - t[2]) ** 2
        if err2 > _IK_POSITION_TOLERANCE_SQ or axis_error > IK_ANGLE_TOLERANCE:
            self._ik_misses += 1
        else:
            self._ik_misses = 0

    def _failure(self, x: float, y: float, height: float, pitch: float) -> str | None:
        cx, cy, hx, hy = self._paper_box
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

        Contact queries after one collision pass: the broadphase skips far pairs, so this
        costs a few microseconds, where a getClosestPoints sweep would cost a millisecond.
        Contacts count only when the shapes interpenetrate; Bullet also reports pairs
        within its contact margin.
        """
        cid, body = self.client, self.robot
        p.performCollisionDetection(physicsClientId=cid)
        for contact in p.getContactPoints(bodyA=body, bodyB=self.table, physicsClientId=cid):
            if contact[8] < 0.0:
                return "table_collision"
        for contact in p.getContactPoints(bodyA=body, bodyB=body, physicsClientId=cid):
            if contact[8] < 0.0:
                return "self_collision"
        return None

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

    @property
    def holder(self) -> object | None:
        """The env this world is lent to now (:meth:`lend`), or None."""
        return self._borrower() if self._borrower is not None else None

    def lend(self, env: object) -> None:
        """Lend this world to ``env`` until :meth:`release`: one open env at a time. Two
        open envs on one world would move one arm between them (each step of the second
        moving the first's brush), so a second is refused while the first is open."""
        holder = self.holder
        if holder is not None and holder is not env:
            raise AcordBenchError(
                "this PaintingWorld is lent to another env that is still open: close that "
                "env first (env.close()), or give each env a world of its own (leave out "
                "world=)"
            )
        self._borrower = weakref.ref(env)

    def release(self, env: object) -> None:
        """``env`` gives this world back (:meth:`lend`); nothing if it did not hold it."""
        if self._borrower is not None and self._borrower() is env:
            self._borrower = None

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
