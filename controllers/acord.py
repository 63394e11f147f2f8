"""ACORD's controller: two sliders, k1 (press) and k2 (pitch), moved while the robot paints.

The shipped policies were trained so that "k up = more pressure, more tilt" (monotone
discriminators keep that direction): ``policies/trained/acord-paper`` for the ``paper``
protocol (the env moves x-y; the policy commands press and pitch, and k1 = 0 is the lightest
touch that still paints) and ``policies/trained/acord`` for ``open`` (all four axes). The
controller picks one at every reset from ``task.controls_xy``. Each step it receives the
scene's observation, rescaled exactly as in training (the manifest records the scale), with
the slider positions appended.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from acord_bench.controllers.base import Controller, InputKind, TaskInfo, UserInput
from acord_bench.errors import CheckpointError
from acord_bench.policies.serving import (
    ACORD_PAPER_POLICY_NAME,
    ACORD_POLICY_NAME,
    HeadRun,
    PolicyHead,
    PolicyStep,
    lend_step,
    load_painting_policy,
    painting_head,
    policy_fingerprint,
)

if TYPE_CHECKING:
    from acord_bench.policies.serving import ActorRun, DeterministicActor, HeadStep, PlainStep

__all__ = ["AcordController"]

_F32, _F64 = np.dtype(np.float32), np.dtype(np.float64)


class AcordController(Controller):
    """ACORD with two sliders (k1 press, k2 pitch), each in [0, 1].

    :param policy: A policy stem, ``.pt`` or ``.json`` for the ``open`` protocol (default:
        the shipped ``acord``); given alone, it serves both protocols.
    :param paper_policy: The same for the ``paper`` protocol (default: the shipped
        ``acord-paper``, or ``policy`` when that is given).
    :raises CheckpointError: if a policy is missing, truncated or tampered with.
    """

    name = "acord"
    input_kind = InputKind.SLIDERS
    version = "1"

    def __init__(
        self, policy: str | Path | None = None, paper_policy: str | Path | None = None
    ) -> None:
        super().__init__()
        if paper_policy is None and policy is not None:
            paper_policy = policy
        # By protocol: controls_xy True (open) / False (paper): the actor, the size of the
        # raw observation it serves and its head (built from its manifest); its running head
        # and its forward pass on buffers of this controller's own are made when first used.
        self._actors: dict[bool, tuple[DeterministicActor, int, PolicyHead]] = {
            True: self._load(policy, ACORD_POLICY_NAME),
            False: self._load(paper_policy, ACORD_PAPER_POLICY_NAME),
        }
        self._serving: dict[bool, PolicyStep] = {}
        self.controls_xy = True
        self.actor, self._base_dim, _ = self._actors[True]
        self._head: HeadRun | None = None
        self._run: ActorRun | None = None
        self._step: PolicyStep | None = None
        # the served step's one compiled call (None: none), its raw observation's shape,
        # and whether act zeroes its x-y (a four-axis policy under the paper protocol)
        self._plain: PlainStep | None = None
        self._ruled: HeadStep | None = None
        self._shape: tuple[int, ...] = (self._base_dim,)
        self._zero_xy = False
        # k, the slider positions: an array, or None where the served forward pass's input
        # holds them (its two float32 slots after the base observation), as act wrote them
        self._k: np.ndarray | None = None
        self.k = np.full(2, 0.5, np.float32)
        # the forward pass last acted with and its input as float32 slots (a memoryview:
        # an entry written as a float is cast to float32 in C, as numpy casts it)
        self._slots: tuple[ActorRun | None, memoryview[float] | None] = (None, None)

    @property
    def k(self) -> np.ndarray:
        """The slider positions now, (k1, k2) as float32."""
        k = self._k
        if k is None:
            assert self._run is not None
            i = self._base_dim
            k = self._k = self._run.x[i : i + 2].copy()
        return k

    @k.setter
    def k(self, value: np.ndarray) -> None:
        self._k = value

    @staticmethod
    def _load(path: str | Path | None, name: str) -> tuple[DeterministicActor, int, PolicyHead]:
        actor = load_painting_policy(path, name)
        behavior = actor.manifest.get("behavior")
        k_slice = behavior.get("k_slice") if isinstance(behavior, dict) else None
        if not (
            isinstance(k_slice, list)
            and len(k_slice) == 2
            and all(type(i) is int for i in k_slice)
            and k_slice[0] >= 0
            and k_slice[1] - k_slice[0] == 2
            and k_slice[1] == actor.obs_dim
        ):
            raise CheckpointError(
                "the ACORD controller needs a policy with two behaviour k's (its manifest's "
                f"behavior.k_slice [obs_dim - 2, obs_dim]); got {k_slice!r}"
            )
        base_dim = k_slice[0]
        return actor, base_dim, painting_head(actor, base_dim)

    def _serve(self, controls_xy: bool) -> PolicyStep:
        """Serve the policy of a protocol: its actor, running head and forward pass."""
        self.actor, self._base_dim, head = self._actors[controls_xy]
        step = self._serving.get(controls_xy)
        if step is None:
            step = self._serving[controls_xy] = lend_step(self, self.actor, head)
        self._head, self._run, self._step = step.head, step.run, step
        self._plain, self._ruled, self._shape = step._plain, step._ruled, (self._base_dim,)
        self._zero_xy = not controls_xy and step._plain is not None and len(step._plain.low) == 4
        return step

    @classmethod
    def fingerprint(
        cls, policy: str | Path | None = None, paper_policy: str | Path | None = None, **_: object
    ) -> str:
        """The sha256 of both protocols' policy weights (the shipped ones by default)."""
        if paper_policy is None and policy is not None:
            paper_policy = policy
        return (
            "sha256:open="
            + policy_fingerprint(policy, ACORD_POLICY_NAME)
            + ",paper="
            + policy_fingerprint(paper_policy, ACORD_PAPER_POLICY_NAME)
        )

    def reset(self, task: TaskInfo, seed: int, choice: int | None = None) -> None:
        super().reset(task, seed, choice)
        self.controls_xy = bool(task.controls_xy)
        self._serve(self.controls_xy).head.reset()
        self.k = np.full(2, 0.5, np.float32)

    def set_k(self, user_input: UserInput) -> np.ndarray:
        """Take slider positions; out-of-range values are clipped to [0, 1] with a warning."""
        if user_input is None:
            return self.k  # no new slider reading: hold the last one
        self.k = self._sliders(user_input)
        return self.k

    def _sliders(self, user_input: np.ndarray) -> np.ndarray:
        """The float32 slider positions of a reading (clipped to [0, 1] with a warning)."""
        sliders = np.asarray(user_input, dtype=np.float32).reshape(-1)
        values = sliders.tolist()
        if len(values) != 2 or not (math.isfinite(values[0]) and math.isfinite(values[1])):
            raise ValueError(f"ACORD needs two finite slider values, got {user_input!r}")
        if not (0.0 <= values[0] <= 1.0 and 0.0 <= values[1] <= 1.0):
            warnings.warn(
                f"ACORD slider values {values} are outside [0, 1]; clipped",
                UserWarning,
                stacklevel=3,
            )
            return np.clip(sliders, 0.0, 1.0)
        return sliders

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        # A flat float32 observation with a reading as a person's or a simulated user's
        # sliders give it (a float64 pair) in range as float32: one compiled call
        # (actor_kernels.serve_sliders: k written into the network input, rounded as
        # np.asarray rounds it, then the plain step); anything else through _act.
        plain = self._plain
        if (
            plain is not None
            and type(obs) is np.ndarray
            and obs.dtype is _F32
            and obs.shape == self._shape
            and type(user_input) is np.ndarray
            and user_input.dtype is _F64
            and user_input.shape == (2,)
        ):
            command = np.empty(4, np.float32)
            touch = plain.sliders(
                plain.plan,
                plain.head,
                plain.factors,
                plain.low,
                plain.span,
                obs,
                command,
                user_input,
                self._base_dim,
            )
            if touch >= 0:
                self._k = None  # k: what the input's slots hold now
                if touch:
                    head = self._head
                    assert head is not None  # set with self._plain
                    head.rules.touched = True
                if self._zero_xy:
                    command[0] = command[1] = 0.0  # the env's painting policy moves x-y here
                return command
        ruled = self._ruled
        if (
            ruled is not None
            and type(obs) is np.ndarray
            and obs.dtype is _F32
            and obs.shape == self._shape
            and type(user_input) is np.ndarray
            and user_input.dtype is _F64
            and user_input.shape == (2,)
        ):
            # A policy with tracing rules: the rules show the observation, then one compiled
            # call (head_step_kernels.serve_head_sliders: k written, then PolicyStep's own
            # step), for a reading in [0, 1] already (so in range as float32 too: the
            # rounding keeps order, and 0 and 1 are float32 values).
            u0, u1 = user_input.tolist()
            if 0.0 <= u0 <= 1.0 and 0.0 <= u1 <= 1.0:
                head = self._head
                assert head is not None  # set with self._ruled
                rules = head.rules
                shown = rules.show(obs)  # obs itself where the rules change nothing
                command = np.empty(4, np.float32)
                ruled.sliders(
                    ruled.plan,
                    ruled.head,
                    ruled.factors,
                    ruled.low,
                    ruled.span,
                    ruled.floats,
                    shown,
                    command,
                    rules.settle_first and not rules.touched,  # rules.holds_xy
                    user_input,
                    self._base_dim,
                )
                self._k = None  # k: what the input's slots hold now
                if not self.controls_xy:
                    command[0] = command[1] = 0.0  # the env's painting policy moves x-y here
                return command
        return self._act(obs, user_input)

    def _act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        step = self._step
        if step is None:  # acting before any reset: the open protocol's
            step = self._serve(self.controls_xy)
        run = step.run
        # The network sees the scaled observation (the head writes it) and then k: a reading
        # as a person's or a simulated user's sliders give it (a float64 pair) is written
        # into the input's k slots, which round it to float32 as np.asarray does, and taken
        # as it is if in range; any other through _sliders (its checks, the clip and the
        # warning), k's array written after it.
        used, slots = self._slots
        if used is not run or slots is None:
            slots = run.x.data.cast("B").cast("f")
            self._slots = (run, slots)
        i = self._base_dim
        if type(user_input) is np.ndarray and user_input.dtype is _F64 and user_input.shape == (2,):
            slots[i], slots[i + 1] = user_input.tolist()
            k0, k1 = slots[i], slots[i + 1]
            if 0.0 <= k0 <= 1.0 and 0.0 <= k1 <= 1.0:
                self._k = None  # k: what the input's slots hold now
            else:
                self.k = self._sliders(user_input)
                run.x[i:] = self.k
        else:
            if user_input is not None:  # else no new slider reading: hold the last one
                self.k = self._sliders(user_input)
            run.x[i:] = self.k
        base = obs
        if type(base) is not np.ndarray or base.dtype is not _F32 or base.ndim != 1:
            base = np.asarray(obs, dtype=np.float32).reshape(-1)
        if base.shape[0] != self._base_dim:
            raise ValueError(
                f"observation has {base.shape[0]} entries, the policy expects {self._base_dim}"
            )
        # The policy's head: its tracing rules, action repeat, frame, speed cap and low-pass
        # filter (each off for one trained without), exactly as training applied them.
        action = step(base)
        if not self.controls_xy:
            action[0] = action[1] = 0.0  # the env's painting policy moves x-y here
        return action

    def diagnostics(self) -> dict[str, float | list[float]]:
        return {"k": self.k.tolist()}  # float32 values as Python floats, as astype(float)
