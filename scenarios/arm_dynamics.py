"""The dynamic arm: PyBullet's physics steps the Gen3, its joints under torque-limited
impedance control, while the brush pushes back on the tip.

The kinematic arm (:mod:`acord_bench.scenarios.world`, ``arm = "kinematic"``) puts the tip
exactly where IK says. Here the same IK, on the same commands, makes a joint *plan*, and the
physical arm follows it: every physics step (``physics_hz``, 240 Hz by default, under the
unchanged 20 Hz control step) each joint gets

    tau = g(q) + M(q) (omega^2 (q_plan - q) + 2 zeta omega (qdot_plan - qdot)),

clipped at Kinova's published efforts (39 N m joints 1-4, 9 N m joints 5-7), with PyBullet's
joint velocity limit set to the published ones. ``g`` is gravity (gravity is on; the arm
carries the URDF's link masses, whose inertias are those of the link cylinders) and ``M``
the joint-space mass matrix, both from PyBullet's inverse dynamics of the measured state once
per control step. So each joint's error behaves as a critically damped second-order system of
natural frequency ``joint_bandwidth_hz``: a finite-bandwidth position servo, the Gen3's own
control mode (joint position targets tracked by torque-sensing actuators) as closely as
PyBullet allows.

Why not PyBullet's ``POSITION_CONTROL`` motor: it is a hard velocity constraint solved with
the contacts, so a load below the torque limit moves nothing at all. It could never let a
press or a tilt disturb the tracing, which is the whole point of this arm. Why the mass
matrix: with diagonal gains, the wrist's small inertias coupled through ``M`` make an
explicit PD at 240 Hz unstable; the mass-matrix form is the textbook computed-torque
controller, stable at any joint, and its stiffness follows the inertia it moves (the light
wrist yields more than the heavy shoulder, as a real arm's does).

The brush pushes back (:func:`brush_force`), on the tuft at the tip, every physics step:

* a **normal force** ``tuft_stiffness * press`` up the world z, the tuft's spring
  (150 N/m: about 1.2 N at 8 mm of press, a soft round brush that splays fully under the
  weight of a hand resting on it);
* a **friction force** against the tip's horizontal velocity and proportional to it,
  ``friction_coefficient * F_normal * v / friction_reference_speed``: a wet tuft on paper is
  lubricated, so its drag is viscous (it grows with speed rather than jumping to a constant),
  and it grows with how hard the bristles are pressed, as any friction does. The coefficient
  0.6 makes it 0.6 of the normal force at the tracer's 40 mm/s, inside the 0.3-0.7 range of
  fibre-on-paper friction; the page ``results/dynamics.md`` shows what it does.

So a firmer press makes the tip lag along the path and swing round corners; a pitch change
about the tip swings the whole wrist, which lags its plan and moves the tip for a moment. The
paint model's own bristle drag (the patch bending off the tip) is unchanged: it acts on the
paint, this on the arm.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from operator import sub
from types import ModuleType
from typing import Any

import numpy as np
import pybullet as p

from acord_bench import tomlfile
from acord_bench.kernel_loader import load_kernels
from acord_bench.scenarios.gen3 import EFFORT_LIMITS, VELOCITY_LIMITS

#: What ``arm`` may be, in a protocol file or for :class:`~acord_bench.scenarios.env.PaintingEnv`.
ARM_MODES = ("kinematic", "dynamic")


@dataclass(frozen=True)
class ArmDynamics:
    """The dynamic arm's constants (SI units); see the module notes for why each is what it is."""

    physics_hz: float = 240.0
    joint_bandwidth_hz: float = 8.0
    damping_ratio: float = 1.0
    tuft_stiffness: float = 150.0  # N/m
    friction_coefficient: float = 0.6
    friction_reference_speed: float = 0.04  # m/s

    def __post_init__(self) -> None:
        # the ranges a protocol file's [protocol.dynamics] allows (benchmark/protocol.py),
        # for an arm made in code too: 10^9 physics steps a second asked for 5.6 GiB
        for name, lo, hi in (
            ("physics_hz", 240.0, 10_000.0),
            ("damping_ratio", 0.01, 100.0),
            ("friction_reference_speed", 1.0e-4, 1.0),
            ("tuft_stiffness", 0.0, 1.0e5),
            ("friction_coefficient", 0.0, 10.0),
        ):
            problem = tomlfile.range_problem(getattr(self, name), lo, hi)
            if problem:
                raise ValueError(f"ArmDynamics.{name} {problem}")
        bandwidth = self.joint_bandwidth_hz
        if not (tomlfile.finite_number(bandwidth) and bandwidth > 0.0):
            raise ValueError(
                f"ArmDynamics.joint_bandwidth_hz must be positive, got {self.joint_bandwidth_hz}"
            )
        # An explicit step of the servo must stay well inside its stability limit.
        omega = 2.0 * math.pi * self.joint_bandwidth_hz
        if omega / self.physics_hz > 0.5:
            raise ValueError(
                f"ArmDynamics.joint_bandwidth_hz = {self.joint_bandwidth_hz:g} is too fast for "
                f"physics_hz = {self.physics_hz:g}: keep 2 pi bandwidth / physics_hz <= 0.5 "
                "(raise physics_hz or lower the bandwidth)"
            )

    @classmethod
    def from_dict(cls, values: dict[str, Any] | None) -> ArmDynamics:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values or {}) - known)
        if unknown:
            raise ValueError(f"unknown arm dynamics field(s) {unknown}; known: {sorted(known)}")
        return cls(**{k: float(v) for k, v in (values or {}).items()})

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    def substeps(self, dt: float) -> int:
        """Physics steps per control step of ``dt`` s (at least ``physics_hz``)."""
        return max(1, math.ceil(dt * self.physics_hz - 1e-9))


def brush_force(
    dynamics: ArmDynamics, press: float, velocity_xy: tuple[float, float]
) -> tuple[float, float, float]:
    """The force (N, world frame) that the paper puts on the brush tip at ``press`` (m, > 0
    when pressed in) moving at ``velocity_xy`` (m/s): the tuft's spring up, viscous friction
    against the motion. Zero above the paper."""
    if press <= 0.0:
        return 0.0, 0.0, 0.0
    normal = dynamics.tuft_stiffness * press
    drag = dynamics.friction_coefficient * normal / dynamics.friction_reference_speed
    return -drag * velocity_xy[0], -drag * velocity_xy[1], normal


def _kernels() -> ModuleType | None:
    """The compiled plan gains (:mod:`.arm_kernels`, imported on the first control step), or
    None where :func:`~acord_bench.kernel_loader.load_kernels` runs numpy (numba missing,
    or ``ACORD_BENCH_NUMPY_KERNELS=1``). Both give the same bits."""
    return load_kernels("acord_bench.scenarios.arm_kernels")


def _drive_kernels() -> ModuleType | None:
    """The compiled physics step's torques (:mod:`.drive_kernels`, imported on the first
    control step), or None where :func:`~acord_bench.kernel_loader.load_kernels` runs
    Python (numba missing, or ``ACORD_BENCH_NUMPY_KERNELS=1``). Both give the same bits."""
    return load_kernels("acord_bench.scenarios.drive_kernels")


#: What ``p.getJointStates`` gives for the arm's joints: per joint (angle, rate, the reaction
#: wrench, the applied torque).
JointStates = tuple[tuple[float, float, tuple[float, ...], float], ...]
#: A control step's plan (:meth:`JointImpedanceDrive._plan`): its physics steps, their
#: length, the plan's fraction of the control step at each (as a column and flat).
_Plan = tuple[int, float, np.ndarray, np.ndarray]
#: The compiled torques' frame for a control step (:func:`.drive_kernels.servo_frame`), its
#: mass matrix and plan rows (views, written each control step), and the compiled plan
#: rows' call with numpy's dgemm (None and 0 where it would not give numpy's bits).
_Frame = tuple[np.ndarray, np.ndarray, np.ndarray, Callable[..., None] | None, int]


class JointImpedanceDrive:
    """The physical arm: its own PyBullet client holding only the Gen3 with ``brush``,
    stepped after a joint plan under :class:`ArmDynamics`.

    Why a client of its own: the painting world's client holds the table and checks the arm's
    collisions once per control step, and a collision ends the episode rather than being
    resolved, so the physics needs no contacts. Bullet's collision detection is two thirds of
    a physics step in the world's client (77 against 21 us); here the arm has none.

    Call :meth:`place` at every reset, :meth:`follow` every control step, and :meth:`close`.
    """

    def __init__(self, brush: Any, paper_top: float, dynamics: ArmDynamics) -> None:
        from acord_bench.scenarios.gen3 import BRUSH_TIP_LINK, BRUSH_TUFT_LINK, write_gen3_urdf

        self.paper_top = paper_top
        self.dynamics = dynamics
        self._joints = list(range(7))
        self._effort = np.asarray(EFFORT_LIMITS, dtype=float)
        # -effort and effort per joint (as numpy negated them): the torque's clip.
        self._lows, self._highs = (-self._effort).tolist(), self._effort.tolist()
        self._omega = 2.0 * math.pi * dynamics.joint_bandwidth_hz
        self._kp, self._kd = self._omega**2, 2.0 * dynamics.damping_ratio * self._omega
        self._zero = [0.0] * 7
        self._plans: dict[float, _Plan] = {}  # by dt
        self._frames: dict[float, _Frame] = {}  # by dt, for the compiled torques
        self._time_step = math.nan  # what the client's fixedTimeStep was last set to
        # Chosen at the first control step after the drive is made or renewed: the compiled
        # plan gains (or None: numpy's), and the compiled torques' call with numpy's dgemv
        # (or None: Python's).
        self._servo: tuple[Callable[..., Sequence[float]] | None, int] | None = None
        self._gains: ModuleType | None = None
        # the joint states the last follow() ended at; None once place() moved the arm
        self._states: JointStates | None = None
        self.cid = p.connect(p.DIRECT)
        try:
            p.setGravity(0.0, 0.0, -9.81, physicsClientId=self.cid)
            self.body = p.loadURDF(
                str(write_gen3_urdf(brush=brush)),
                basePosition=[0, 0, 0],
                useFixedBase=True,
                physicsClientId=self.cid,
            )
            links = {
                p.getJointInfo(self.body, j, physicsClientId=self.cid)[12].decode(): j
                for j in range(p.getNumJoints(self.body, physicsClientId=self.cid))
            }
            self.tip_link, self.force_link = links[BRUSH_TIP_LINK], links[BRUSH_TUFT_LINK]
            for link in [-1, *links.values()]:
                p.setCollisionFilterGroupMask(self.body, link, 0, 0, physicsClientId=self.cid)
            # PyBullet's default velocity motors would hold every joint: off. The published
            # velocity limits on, no artificial damping.
            p.setJointMotorControlArray(
                self.body,
                self._joints,
                p.VELOCITY_CONTROL,
                forces=self._zero,
                physicsClientId=self.cid,
            )
            for j in self._joints:
                p.changeDynamics(
                    self.body,
                    j,
                    maxJointVelocity=VELOCITY_LIMITS[j],
                    linearDamping=0.0,
                    angularDamping=0.0,
                    jointDamping=0.0,
                    physicsClientId=self.cid,
                )
        except BaseException:
            self.close()
            raise

    def renew(self) -> None:
        """Start again as a new drive would, on this client: nothing of the episodes it ran
        is left (the arm is placed at rest by :meth:`place`, the time step stays the one it
        set, the plans depend on ``dt`` alone; the kernels are chosen again)."""
        self._states = None
        self._servo = None

    def _choose_kernels(self) -> None:
        """The compiled plan gains and torques where :func:`_kernels` and
        :func:`_drive_kernels` give them (the torques only where numpy's dgemv is found),
        each called straight (:func:`.drive_kernels.direct`)."""
        self._gains = _kernels()
        compiled = _drive_kernels()
        dgemv = (compiled.numpy_dgemv() or 0) if compiled is not None else 0
        if compiled is None or not dgemv:
            self._servo = (None, 0)
            return
        frame = compiled.servo_frame(self._kp, self._kd, self._lows, self._highs, 1)
        call = compiled.direct(compiled.servo_torques, *self._zero, *self._zero, frame, 0, dgemv)
        self._servo = (call, dgemv)

    def _plan(self, dt: float) -> _Plan:
        """A control step of ``dt``: its physics steps, their length and the plan's fraction
        of the step at each (as a column and flat)."""
        n = self.dynamics.substeps(dt)
        fractions = np.arange(1, n + 1, dtype=float) / n
        return n, dt / n, fractions[:, None], fractions

    def _frame(self, n: int) -> _Frame:
        """The compiled torques' frame for ``n`` physics steps, its mass matrix and rows,
        and the compiled plan rows called straight with numpy's dgemm where it gives
        numpy's bits for ``n`` (else None and 0)."""
        compiled = _drive_kernels()
        assert compiled is not None  # the compiled torques were chosen
        frame = compiled.servo_frame(self._kp, self._kd, self._lows, self._highs, n)
        dgemm = compiled.numpy_dgemm(n) or 0
        plan_rows = None
        if dgemm:
            zeros = [0.0] * 21
            plan_rows = compiled.direct(compiled.plan_rows, *zeros, 0.05, frame, n, dgemm)
        return frame, compiled.mass_of(frame), compiled.planned_of(frame, n), plan_rows, dgemm

    def _terms(
        self,
        q_from: Sequence[float],
        q_to: Sequence[float],
        fractions: np.ndarray,
        flat: np.ndarray,
        dt: float,
    ) -> np.ndarray:
        """The plan's gains at every physics step: compiled where :func:`_kernels` gives
        them, else numpy's (the same bits)."""
        kp, kd = self._kp, self._kd
        start, end = np.array(q_from, dtype=float), np.array(q_to, dtype=float)
        if self._gains is not None:
            return self._gains.plan_gains(start, end, flat, kp, kd, dt)
        step = end - start
        return kp * (start + fractions * step) + kd * (step / dt)

    def place(self, q: Sequence[float]) -> None:
        """Put the arm at joint angles ``q``, at rest."""
        self._states = None
        p.resetJointStatesMultiDof(
            self.body,
            self._joints,
            [[float(a)] for a in q],
            targetVelocities=[[0.0]] * 7,
            physicsClientId=self.cid,
        )

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The measured joint angles and rates."""
        q, qd = self._measure()
        return np.array(q), np.array(qd)

    def _measure(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        q, qd, _, _ = zip(*p.getJointStates(self.body, self._joints, physicsClientId=self.cid))
        return q, qd

    def follow(self, q_from: Sequence[float], q_to: Sequence[float], dt: float) -> list[float]:
        """Track the plan from ``q_from`` to ``q_to`` (moving at a constant joint rate) for
        one control step of ``dt`` s; returns the joint angles the arm ends at.

        The servo's arithmetic on the seven joints is Python floats (the same IEEE operations
        as numpy's on arrays of seven), but for the mass matrix's products, which stay
        numpy's (its matrix-vector product sums in its own order). Where numba is, the plan's
        rows are one compiled call a control step and each physics step's torques another
        (:mod:`.drive_kernels`, calling numpy's own BLAS routines for the products, where
        they give numpy's bits; else the plan's gains alone compiled, :mod:`.arm_kernels`);
        the same bits."""
        cid, body, joints = self.cid, self.body, self._joints
        if self._servo is None:
            self._choose_kernels()
        servo, dgemv = self._servo or (None, 0)
        plan = self._plans.get(dt)
        if plan is None:
            plan = self._plans[dt] = self._plan(dt)
        n, h, fractions, flat = plan
        if h != self._time_step:  # the drive's client is its own: set once, kept
            p.setPhysicsEngineParameter(fixedTimeStep=h, physicsClientId=cid)
            self._time_step = h
        # The state the last step ended at, unless the arm was placed since.
        states = self._states
        if states is None:
            states = p.getJointStates(body, joints, physicsClientId=cid)
        q = [state[0] for state in states]
        # Gravity and the mass matrix once per control step: over 50 ms the arm moves a few
        # milliradians, and the servo's own feedback absorbs what that changes.
        gravity = p.calculateInverseDynamics(body, q, self._zero, self._zero, physicsClientId=cid)
        matrix = p.calculateMassMatrix(body, q, physicsClientId=cid)
        # tau_i = g + M (kp (q_plan_i - q) + kd (qd_plan - qd)): the plan's part of every
        # physics step at once, so each step only subtracts M (kp q + kd qd).
        rows: list[list[float]] = []
        frame = None
        if servo is not None:
            # Into the compiled call's frame: the numbers numpy's new arrays would hold.
            made = self._frames.get(dt)
            if made is None:
                made = self._frames[dt] = self._frame(n)
            frame, mass, planned, plan_rows, dgemm = made
            mass[:] = matrix
            if plan_rows is not None:  # the gains, numpy's product and the sum, compiled
                plan_rows(*q_from, *q_to, *gravity, dt, frame, n, dgemm)
            else:
                terms = self._terms(q_from, q_to, fractions, flat, dt)
                np.add(np.matmul(terms, mass.T, out=planned), gravity, out=planned)
        else:
            mass = np.array(matrix)
            terms = self._terms(q_from, q_to, fractions, flat, dt)
            rows = (terms @ mass.T + np.array(gravity)).tolist()
        dot = mass.dot
        tip, tuft, paper_top = self.tip_link, self.force_link, self.paper_top
        # brush_force's constants: the normal force's stiffness and the friction's gain.
        stiffness = self.dynamics.tuft_stiffness
        friction = self.dynamics.friction_coefficient
        reference = self.dynamics.friction_reference_speed
        get_states, get_link = p.getJointStates, p.getLinkState
        set_torques, push = p.setJointMotorControlArray, p.applyExternalForce
        step_simulation = p.stepSimulation
        torque, world_frame = p.TORQUE_CONTROL, p.WORLD_FRAME
        unused = self._zero
        # The five PyBullet calls of a physics step take their arguments by position, the
        # client id last: keyword parsing cost 0.2-0.5 us a call (PyBullet's argument
        # lists: getJointStates(body, joints, client), setJointMotorControlArray(body,
        # joints, mode, targetPositions, targetVelocities, forces, positionGains,
        # velocityGains, client), of which torque control reads only the forces;
        # getLinkState(body, link, computeLinkVelocity, computeForwardKinematics, client);
        # applyExternalForce(body, link, force, position, flags, client); stepSimulation(client)).
        for i in range(n):
            if servo is not None:
                # The fourteen floats straight to one compiled call: the same bits as the
                # Python arithmetic (:mod:`.drive_kernels`).
                (
                    (a0, b0, _, _),
                    (a1, b1, _, _),
                    (a2, b2, _, _),
                    (a3, b3, _, _),
                    (a4, b4, _, _),
                    (a5, b5, _, _),
                    (a6, b6, _, _),
                ) = states
                forces = servo(
                    a0, b0, a1, b1, a2, b2, a3, b3, a4, b4, a5, b5, a6, b6, frame, i, dgemv
                )  # fmt: skip
            else:
                forces = self._torques_numpy(states, rows[i], dot)
            set_torques(body, joints, torque, unused, unused, forces, unused, unused, cid)
            # The paper's force on the tip, for the next physics step (PyBullet clears
            # external forces after each): brush_force, written out.
            link = get_link(body, tip, 1, 0, cid)  # with the link's velocity
            position = link[4]
            press = paper_top - position[2]
            if press > 0.0:
                normal = stiffness * press
                if normal > 0.0:
                    drag = friction * normal / reference
                    velocity = link[6]
                    force = (-drag * velocity[0], -drag * velocity[1], normal)
                    push(body, tuft, force, position, world_frame, cid)
            step_simulation(cid)
            states = get_states(body, joints, cid)
        self._states = states
        return [state[0] for state in states]

    def _torques_numpy(
        self, states: JointStates, row: list[float], dot: Callable[[np.ndarray], np.ndarray]
    ) -> list[float]:
        """One physics step's torques from its joint ``states`` and the plan's ``row``, in
        Python and numpy (``dot``: the mass matrix's); the reference of
        :func:`.drive_kernels.servo_torques`."""
        kp, kd, lows, highs = self._kp, self._kd, self._lows, self._highs
        # M (kp q + kd qd): numpy's matrix-vector product (dot and @ call the same BLAS
        # routine), on the seven gains summed in Python.
        gains = [kp * state[0] + kd * state[1] for state in states]
        feedback = dot(np.array(gains)).tolist()
        # tau = planned - feedback, clipped at the efforts as np.minimum(np.maximum(..))
        # does (a NaN stays NaN).
        return [
            low if tau < low else high if tau > high else tau
            for tau, low, high in zip(map(sub, row, feedback), lows, highs)
        ]

    def close(self) -> None:
        """Disconnect the drive's client; safe to call more than once."""
        cid, self.cid = getattr(self, "cid", -1), -1
        if cid >= 0:
            try:
                if p.isConnected(physicsClientId=cid):
                    p.disconnect(physicsClientId=cid)
            except p.error:
                pass
