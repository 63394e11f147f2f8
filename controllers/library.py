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
    HeldDecision,
    PolicyCommand,
    TracingRules,
    library_policy_name,
    load_painting_policy,
    policy_action_repeat,
    policy_fingerprint,
    policy_observation_entries,
    policy_observation_scale,
    policy_paths,
    shipped_policy_path,
)

if TYPE_CHECKING:
    from acord_bench.policies.serving import DeterministicActor
from acord_bench.scenarios.styles import Style, load_styles

__all__ = ["StyleLibraryController"]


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
        # By protocol: controls_xy True (open) / False (paper).
        self._sets: dict[bool, tuple[list[DeterministicActor], list[np.ndarray],
                                     list[np.ndarray | None], list[PolicyCommand]]] = {}
        #: Per protocol, which policy set serves it ("paper" or, where no paper-protocol
        #: policy of a style ships, "open": its x-y output is then ignored by the env).
        self.policy_protocol: dict[bool, list[str]] = {}
        #: Per protocol, each policy's action repeat (its decisions held as in training).
        self._decisions: dict[bool, list[HeldDecision]] = {}
        #: Per protocol, each policy's tracing rules (corner memory, settle first).
        self._rules: dict[bool, list[TracingRules]] = {}
        for controls_xy, protocol in ((True, "open"), (False, "paper")):
            policies: list[DeterministicActor] = []
            scales: list[np.ndarray] = []
            inputs: list[np.ndarray | None] = []  # observation entries a policy sees
            commands: list[PolicyCommand] = []  # each policy's speed cap and filter
            served: list[str] = []
            for style in self.styles:
                name = library_policy_name(style.name, protocol)
                stem = None if policy_dir is None else Path(policy_dir) / name
                if protocol == "paper" and not _exists(stem, name):
                    name = library_policy_name(style.name, "open")
                    stem = None if policy_dir is None else Path(policy_dir) / name
                served.append(protocol if name.startswith("library-paper-") else "open")
                actor = load_painting_policy(stem, name)
                trained_for = actor.manifest.get("extra", {}).get("style")
                if trained_for != style.name:
                    raise CheckpointError(f"library policy for {style.name!r} says it was "
                                          f"trained for {trained_for!r}")
                policies.append(actor)
                scale = policy_observation_scale(actor)
                entries = policy_observation_entries(actor, scale.shape[0])
                width = scale.shape[0] if entries is None else entries.shape[0]
                if width != actor.obs_dim:
                    raise CheckpointError(f"library policy {name!r} takes {actor.obs_dim} "
                                          f"inputs, its manifest names {width}")
                scales.append(scale)
                inputs.append(entries)
                commands.append(PolicyCommand.of(actor))
            self._sets[controls_xy] = (policies, scales, inputs, commands)
            self._decisions[controls_xy] = [HeldDecision(policy_action_repeat(actor))
                                            for actor in policies]
            self._rules[controls_xy] = [TracingRules.of(actor) for actor in policies]
            self.policy_protocol[controls_xy] = served
        self.controls_xy = True
        self.policies, self.scales, self.inputs, self.commands = self._sets[True]
        self.choice: int | None = None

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
        self.controls_xy = bool(task.controls_xy)
        self.policies, self.scales, self.inputs, self.commands = self._sets[self.controls_xy]
        if choice is None:
            raise AcordBenchError("the style library needs a menu choice: reset(..., choice=i)")
        if not 0 <= int(choice) < len(self.policies):
            raise AcordBenchError(
                f"menu choice {choice} is out of range: pick 0..{len(self.policies) - 1}"
            )
        self.choice = int(choice)
        self._decisions[self.controls_xy][self.choice].reset()
        self._rules[self.controls_xy][self.choice].reset()

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        if self.choice is None:
            raise AcordBenchError("reset(..., choice=i) before act()")
        base = np.asarray(obs, dtype=np.float32).reshape(-1)
        scale, entries = self.scales[self.choice], self.inputs[self.choice]
        if base.shape != scale.shape:
            raise ValueError(f"observation has {base.shape[0]} entries, the policy expects "
                             f"{scale.shape[0]}")
        rules = self._rules[self.controls_xy][self.choice]
        base = rules.observe(base)
        scaled = base * scale
        policy = self.policies[self.choice]
        action = self._decisions[self.controls_xy][self.choice](
            lambda: policy.act(scaled if entries is None else scaled[entries]))
        action = _four_axes(np.clip(action, -1.0, 1.0))
        action = rules.command(self.commands[self.choice](action, base))
        if not self.controls_xy:
            action[:2] = 0.0  # the env's painting policy moves x-y under this protocol
        return action

    def diagnostics(self) -> dict[str, float | list[float]]:
        if self.choice is None:
            return {}
        return {"choice": float(self.choice),
                "paper_policy": float(self.policy_protocol[self.controls_xy][self.choice]
                                      == "paper")}


def _exists(stem: Path | None, name: str) -> bool:
    """Whether a policy's manifest is there (a damaged one is still refused on loading)."""
    return policy_paths(shipped_policy_path(name) if stem is None else stem)[1].is_file()


def _four_axes(action: np.ndarray) -> np.ndarray:
    """A style-only policy's (height rate, pitch rate) as the env's four axes (x-y zero)."""
    action = np.asarray(action, dtype=np.float32).reshape(-1)
    if action.shape == (2,):
        return np.array([0.0, 0.0, action[0], action[1]], dtype=np.float32)
    return action
