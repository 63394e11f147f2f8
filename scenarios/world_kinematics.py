"""The Gen3 in the painting world's PyBullet client: where it stands and how IK puts it there.

:class:`ArmKinematics` is the half of :class:`~acord_bench.scenarios.world.PaintingWorld`
that sets the joints, reads the tip and the flange by forward kinematics, solves the
two-pass IK for the commanded tip, and walks the tip to a pose on reset; the world adds the
scene, the arm's mode, the control step and its checks. Frame conventions are those of
:mod:`acord_bench.scenarios.world_pose`.

Its state is Python floats (the joints, the commanded target, the tip and its rates): the
same IEEE operations numpy did on arrays of four and seven, without a numpy call's overhead
for each; arrays are made only where a caller asks for one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pybullet as p

from acord_bench.errors import AcordBenchError, SimulationError
from acord_bench.scenarios.arm_dynamics import JointImpedanceDrive
from acord_bench.scenarios.world_build import PAPER_TOP, ik_bounds
from acord_bench.scenarios.world_pose import TipState, flange_z
from acord_bench.stable_float import dist

# The step's trigonometry, looked up once.
_acos, _atan2, _cos, _sin = math.acos, math.atan2, math.cos, math.sin

# The IK is damped least squares. With PyBullet's default damping the tip settles
# millimetres off the target at strong pitches; 1e-3 converges to the exact pose.
_IK_DAMPING = [1e-3] * 7
_RESET_SUBSTEP = 0.01  # m or rad of tip motion per continuation step in reset()
_RESET_TOLERANCE = 1e-6


class ArmKinematics:
    """The arm ``robot`` (tip link ``tip_link``, flange ``flange_link``) in client
    ``client``, its IK's null space pulled toward ``home_joints``.

    A base of :class:`~acord_bench.scenarios.world.PaintingWorld`, which calls
    :meth:`_init_kinematics` once the scene is built and sets ``_drive`` (the dynamic arm's,
    placed wherever :meth:`reset` puts the arm).
    """

    client: int
    robot: int
    tip_link: int
    flange_link: int
    home_joints: tuple[float, ...]
    _drive: JointImpedanceDrive | None

    def _init_kinematics(self, home_joints: tuple[float, ...]) -> None:
        """The motion state before the first :meth:`reset`, and what IK hands PyBullet."""
        self.home_joints = home_joints
        # The plan's joints, the physical arm's (the dynamic arm's; the plan's on the
        # kinematic arm), the commanded tip (x, y, world z, pitch), the tip (x, y, height),
        # its pitch and rates.
        self._q: list[float] = list(home_joints)
        self._q_arm: list[float] = list(home_joints)
        self._target: list[float] = [math.nan] * 4
        self._tip: tuple[float, float, float] = (math.nan, math.nan, math.nan)
        self._pitch = math.nan
        self._velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._pitch_rate = 0.0
        self._ik_misses = 0
        self._flange: tuple[Any, Any] | None = None
        self._tip_state: TipState | None = None
        self._joint_ids = list(range(7))
        self._ik_lower, self._ik_upper, self._ik_ranges = ik_bounds(home_joints)
        self._ik_rest = list(home_joints)

    def _bind(self, client: int, robot: int, tip_link: int, flange_link: int) -> None:
        """The client and the arm's body and links, once the scene is built."""
        self.client, self.robot = client, robot
        self.tip_link, self.flange_link = tip_link, flange_link
        self._fk_links = [tip_link, flange_link]

    def _set_joints(self, q: Sequence[float]) -> None:
        # One call for all seven joints: a third of the cost of seven resetJointState calls.
        self._flange = None  # the flange pose of the last forward kinematics is stale now
        p.resetJointStatesMultiDof(
            self.robot,
            self._joint_ids,
            [[q[0]], [q[1]], [q[2]], [q[3]], [q[4]], [q[5]], [q[6]]],
            physicsClientId=self.client,
        )

    def joint_positions(self) -> np.ndarray:
        """The seven joint angles (rad) the arm stands at (on the dynamic arm, the measured
        ones, not the plan's)."""
        return np.array(self._q if self._drive is None else self._q_arm)

    def _measure_tip(self) -> tuple[float, float, float, float, float]:
        """Achieved tip (x, y, world z, pitch) and the angle from commanded to actual axis.

        One forward-kinematics pass gives the flange's pose too (the observation's), which
        :meth:`flange_pose` then reads until the joints move again."""
        tip_state, flange_state = p.getLinkStates(
            self.robot, self._fk_links, computeForwardKinematics=True, physicsClientId=self.client
        )
        self._flange = (flange_state[4], flange_state[5])
        (x, y, z), (qx, qy, qz, qw) = tip_state[4], tip_state[5]
        # The flange's +z (flange_z), its x and z parts.
        zx, zz = 2.0 * (qx * qz + qw * qy), 1.0 - 2.0 * (qx * qx + qy * qy)
        pitch = _atan2(zx, -zz)
        # The brush axis is -z; compare it with the commanded one.
        theta = self._target[3]
        cos_err = zx * _sin(theta) - zz * _cos(theta)
        # max(-1.0, min(1.0, cos_err)), a NaN taken as 1.0 as min takes it
        cos_err = cos_err if cos_err < 1.0 else 1.0
        return x, y, z, pitch, _acos(cos_err if cos_err > -1.0 else -1.0)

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
        t = self._target
        pos = (t[0], t[1], t[2])
        half = 0.5 * t[3]
        quat = (_cos(half), 0.0, _sin(half), 0.0)  # flange_orientation(t[3])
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
        self._flange = None  # _set_joints(q), inline
        p.resetJointStatesMultiDof(
            body,
            self._joint_ids,
            [[q[0]], [q[1]], [q[2]], [q[3]], [q[4]], [q[5]], [q[6]]],
            physicsClientId=cid,
        )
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

    def reset(self, tip_xy: Sequence[float], height: float, pitch: float) -> None:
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
        self._q = list(self.home_joints)
        self._set_joints(self._q)
        start = self._tip_pose()
        span = float(np.max(np.abs(goal - start)))
        steps = max(1, math.ceil(span / _RESET_SUBSTEP))
        for k in range(1, steps + 1):
            self._target = (start + (goal - start) * (k / steps)).tolist()
            self._q = list(self._solve_ik())
            self._set_joints(self._q)
        target = goal.tolist()
        for _ in range(50):
            x, y, z, _, axis_error = self._measure_tip()
            err = dist((x, y, z), target[:3])
            if err < _RESET_TOLERANCE and axis_error < _RESET_TOLERANCE:
                break
            self._q = list(self._solve_ik())
            self._set_joints(self._q)
        x, y, z, _, axis_error = self._measure_tip()
        err = dist((x, y, z), target[:3])
        if err > 1e-4 or axis_error > 1e-3:
            raise SimulationError(
                f"cannot put the brush tip at x={goal[0]:.3f}, y={goal[1]:.3f}, "
                f"height={height:.4f}, pitch={pitch:.3f}: IK is {err * 1e3:.1f} mm and "
                f"{axis_error:.3f} rad off. The pose is probably out of the arm's reach."
            )
        self._target = target
        self._q_arm = list(self._q)
        if self._drive is not None:
            self._drive.place(self._q)
        self._forget_motion()

    def _tip_pose(self) -> np.ndarray:
        """Achieved tip (x, y, world z, pitch)."""
        state = p.getLinkState(
            self.robot, self.tip_link, computeForwardKinematics=True, physicsClientId=self.client
        )
        zx, _, zz = flange_z(state[5])
        return np.array([*state[4], math.atan2(zx, -zz)])

    def _forget_motion(self) -> None:
        """Take the tip as it stands, at rest, with no IK misses behind it."""
        x, y, z, pitch = self._tip_pose().tolist()
        self._tip = (x, y, z - PAPER_TOP)
        self._pitch = pitch
        self._velocity = (0.0, 0.0, 0.0)
        self._pitch_rate = 0.0
        self._ik_misses = 0
        self._tip_state = None

    def set_joint_positions(self, q: Sequence[float] | np.ndarray) -> None:
        """Put the arm at joint angles ``q`` (7,) directly, as for a replay.

        The commanded tip becomes wherever the tip ends up, and rates are zero. Nothing is
        checked: call :meth:`collision` or :meth:`apply` for that.
        """
        joints = np.asarray(q, dtype=float)
        if joints.shape != (7,) or not np.isfinite(joints).all():
            raise AcordBenchError(f"joint positions must be 7 finite numbers, got {q!r}")
        self._q = joints.tolist()
        self._q_arm = joints.tolist()
        if self._drive is not None:
            self._drive.place(self._q)
        self._set_joints(self._q)
        self._target = self._tip_pose().tolist()
        self._forget_motion()

    def tip_values(
        self,
    ) -> tuple[tuple[float, float, float], float, tuple[float, float, float], float]:
        """:meth:`tip_state` as Python floats, no arrays made: the tip (x, y, height), its
        pitch, its velocity and its pitch rate (the env reads them every step)."""
        return self._tip, self._pitch, self._velocity, self._pitch_rate

    def tip_state(self) -> TipState:
        """The tip as the last reset() or apply() left it (read-only arrays, made once per
        move)."""
        if self._tip_state is None:
            position, velocity = np.array(self._tip), np.array(self._velocity)
            position.flags.writeable = False
            velocity.flags.writeable = False
            self._tip_state = TipState(
                position=position, pitch=self._pitch, velocity=velocity, pitch_rate=self._pitch_rate
            )
        return self._tip_state

    def commanded_tip(self) -> np.ndarray:
        """The commanded tip (x, y, height, pitch) that apply() integrates."""
        out = np.array(self._target)
        out[2] -= PAPER_TOP
        return out

    def commanded_xy(self) -> tuple[float, float]:
        """Where the commands have put the tip in x-y (world m)."""
        return self._target[0], self._target[1]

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
