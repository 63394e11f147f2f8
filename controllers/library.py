"""The discrete RL style library: six SAC policies, one per preset; one pick before the run.

The user chooses a preset from :meth:`StyleLibraryController.menu` (the shared presets of
``styles.toml``); the policy trained for it then paints on its own, with no input after.
Per protocol a set: ``library-paper-<style>`` for ``paper`` (press and pitch only; the env
moves x-y) and ``library-<style>`` for ``open``; each reset picks the set from
``task.controls_xy``. Where no ``library-paper-<style>`` ships, ``paper`` uses the ``open``
policy of that style (its x-y output is ignored there); ``policy_protocol`` and the
``paper_policy`` diagnostic say which served (all six ``library-paper-<style>`` ship:
``results/acord/notes.md`` says how they were trained).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from acord_bench.controllers.base import Controller, InputKind, TaskInfo, UserInput
from acord_bench.errors import AcordBenchError, CheckpointError
from acord_bench.policies.serving import (
    HeadRun,
    PolicyHead,
    PolicyStep,
    lend_step,
    library_policy_name,
    load_painting_policy,
    painting_head,
    policy_fingerprint,
    policy_manifest_path,
    shipped_policy_path,
    verified_painting_policy,
)

if TYPE_CHECKING:
    from acord_bench.policies.serving import ActorRun, DeterministicActor, PlainStep
from acord_bench.scenarios.styles import Style, load_styles

__all__ = ["StyleLibraryController"]

_F32 = np.dtype(np.float32)


class StyleLibraryController(Controller):
    """Six fixed-style SAC policies; ``reset(choice=i)`` picks preset ``i`` of :meth:`menu`.

    :param policy_dir: Directory holding ``library-<style>.pt/.json`` and
        ``library-paper-<style>.pt/.json`` (default: the shipped policies).
    :raises CheckpointError: if any of the twelve is missing, truncated or tampered with.
    """

    name = "library"
    input_kind = InputKind.MENU
    version = "1"

    def __init__(self, policy_dir: str | Path | None = None) -> None:
        super().__init__()
        self.styles: tuple[Style, ...] = load_styles().presets
        # By protocol: controls_xy True (open) / False (paper): the policies in menu order
        # and their heads (each built from its manifest). An episode serves one of them: its
        # running head and forward pass are made at the reset that picks it.
        self._sets: dict[bool, tuple[list[DeterministicActor], list[PolicyHead]]] = {}
        self._serving: dict[tuple[bool, int], PolicyStep] = {}
        #: Per protocol, which policy set serves it ("paper" or, where no paper-protocol
        #: policy of a style ships, "open": its x-y output is then ignored by the env).
        self.policy_protocol: dict[bool, list[str]] = {}
        for controls_xy, protocol in ((True, "open"), (False, "paper")):
            policies: list[DeterministicActor] = []
            heads: list[PolicyHead] = []
            served: list[str] = []
            for style in self.styles:
                name = library_policy_name(style.name, protocol)
                stem = None if policy_dir is None else Path(policy_dir) / name
                # a policy verified before and unchanged is there (no third look at its
                # manifest); else where no paper-protocol one is, the open one serves
                actor = verified_painting_policy(stem, name)
                if actor is None and protocol == "paper" and not _exists(stem, name):
                    name = library_policy_name(style.name, "open")
                    stem = None if policy_dir is None else Path(policy_dir) / name
                served.append(protocol if name.startswith("library-paper-") else "open")
                if actor is None:
                    actor = load_painting_policy(stem, name)
                trained_for = actor.manifest.get("extra", {}).get("style")
                if trained_for != style.name:
                    raise CheckpointError(
                        f"library policy for {style.name!r} says it was trained for {trained_for!r}"
                    )
                policies.append(actor)
                heads.append(painting_head(actor))
            self._sets[controls_xy] = (policies, heads)
            self.policy_protocol[controls_xy] = served
        self.controls_xy = True
        self.policies, self.heads = self._sets[True]
        self.choice: int | None = None
        self._head: HeadRun | None = None
        self._run: ActorRun | None = None
        self._step: PolicyStep | None = None
        # the served step's one compiled call (None: none), its raw observation's shape,
        # and whether act zeroes its x-y (a four-axis policy under the paper protocol)
        self._plain: PlainStep | None = None
        self._shape: tuple[int, ...] = ()
        self._zero_xy = False

    @classmethod
    def fingerprint(cls, policy_dir: str | Path | None = None, **_: object) -> str:
        """The sha256 of the policies' weights for both protocols, in menu order."""
        parts = []
        for style in load_styles().presets:
            for protocol in ("open", "paper"):
                name = library_policy_name(style.name, protocol)
                stem = None if policy_dir is None else Path(policy_dir) / name
                if protocol == "paper" and not _exists(stem, name):
                    continue  # served by the open policy, already counted
                parts.append(f"{style.name}/{protocol}={policy_fingerprint(stem, name)}")
        return "sha256:" + ",".join(parts)

    def menu(self) -> list[Style]:
        return list(self.styles)

    def reset(self, task: TaskInfo, seed: int, choice: int | None = None) -> None:
        super().reset(task, seed, choice)
        self._plain = None  # until a policy is picked
        self.controls_xy = bool(task.controls_xy)
        self.policies, self.heads = self._sets[self.controls_xy]
        if choice is None:
            raise AcordBenchError("the style library needs a menu choice: reset(..., choice=i)")
        if not 0 <= int(choice) < len(self.policies):
            raise AcordBenchError(
                f"menu choice {choice} is out of range: pick 0..{len(self.policies) - 1}"
            )
        self.choice = int(choice)
        which = (self.controls_xy, self.choice)
        step = self._serving.get(which)
        if step is None:
            actor = self.policies[self.choice]
            step = self._serving[which] = lend_step(self, actor, self.heads[self.choice])
        self._head, self._run, self._step = step.head, step.run, step
        plain = self._plain = step._plain
        self._shape = (len(step.head.head.observation_scale),)
        self._zero_xy = not self.controls_xy and plain is not None and len(plain.low) == 4
        step.head.reset()

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        plain = self._plain
        if (
            plain is not None
            and type(obs) is np.ndarray
            and obs.dtype is _F32
            and obs.shape == self._shape
        ):
            # a flat float32 observation of a plain head's policy: one compiled call
            # (actor_kernels.serve_plain), PolicyStep's own
            command = np.empty(4, np.float32)
            if plain.serve(
                plain.plan, plain.head, plain.factors, plain.low, plain.span, obs, command
            ):
                head = self._head
                assert head is not None  # set with self._plain
                head.rules.touched = True
            if self._zero_xy:
                command[0] = command[1] = 0.0  # the env's painting policy moves x-y here
            return command
        step = self._step
        if self.choice is None or step is None:
            raise AcordBenchError("reset(..., choice=i) before act()")
        base = obs
        if type(base) is not np.ndarray or base.dtype is not _F32 or base.ndim != 1:
            base = np.asarray(obs, dtype=np.float32).reshape(-1)
        size = len(step.head.head.observation_scale)
        if base.shape[0] != size:
            raise ValueError(f"observation has {base.shape[0]} entries, the policy expects {size}")
        # The policy's head, exactly as training applied it.
        action = step(base)
        if not self.controls_xy:
            action[0] = action[1] = 0.0  # the env's painting policy moves x-y here
        return action

    def diagnostics(self) -> dict[str, float | list[float]]:
        if self.choice is None:
            return {}
        return {
            "choice": float(self.choice),
            "paper_policy": float(self.policy_protocol[self.controls_xy][self.choice] == "paper"),
        }


def _exists(stem: Path | None, name: str) -> bool:
    """Whether a policy's manifest is there (a damaged one is still refused on loading)."""
    return policy_manifest_path(shipped_policy_path(name) if stem is None else stem).is_file()
