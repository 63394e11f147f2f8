"""The policy head: everything that stands between a painting policy's network and the env.

One object, :class:`PolicyHead`, says what the network sees (the observation scale and the
entries a style-observation policy is given) and what its output becomes (padded to the four
axes, read in its action frame, capped, low-pass filtered, held for its action repeat, and the
scripted tracer's rules on corners and on settling first). A manifest records it
(:meth:`PolicyHead.extra`, read back by :meth:`PolicyHead.from_manifest`); a training
configuration's ``[head]`` section builds it for training. :meth:`PolicyHead.start` gives
the stateful :class:`HeadRun` that both the controllers
(:mod:`acord_bench.controllers.acord`, :mod:`acord_bench.controllers.library`) and training's
one generic wrapper (:class:`~acord_bench.policies.painting_task.TrainingHead`) call, so the
two cannot disagree. No torch and no training library here.

Its parts, one job each (their names are importable from here too): what the network sees
(:mod:`~acord_bench.policies.head_observation`), what its output becomes
(:mod:`~acord_bench.policies.head_command`), the tracing rules
(:mod:`~acord_bench.policies.tracing_rules`) and the manifest's keys
(:mod:`~acord_bench.policies.head_manifest`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from acord_bench.errors import CheckpointError
from acord_bench.policies.head_command import (
    HeldDecision,
    PolicyCommand,
    cap_speed,
    low_pass,
    waypoint_frame_to_world,
)
from acord_bench.policies.head_manifest import (
    ACTION_FRAMES,
    CORNER_TURNS,
    MAX_ACTION_REPEAT,
    head_fields,
)
from acord_bench.policies.head_observation import (
    LOOKAHEAD,
    layout,
    observation_scale,
    previous_action,
    scale_observation,
    waypoint_direction,
)
from acord_bench.policies.tracing_rules import TracingRules

_F32 = np.dtype(np.float32)

__all__ = [
    "ACTION_FRAMES",
    "CORNER_TURNS",
    "LOOKAHEAD",
    "MAX_ACTION_REPEAT",
    "HeadRun",
    "HeldDecision",
    "NetworkRun",
    "PolicyCommand",
    "PolicyHead",
    "TracingRules",
    "cap_speed",
    "low_pass",
    "observation_scale",
    "previous_action",
    "scale_observation",
    "waypoint_direction",
    "waypoint_frame_to_world",
]


# -- the head -------------------------------------------------------------------------------


@dataclass(frozen=True)
class PolicyHead:
    """What a painting policy sees and what its output becomes (see the module's doc).

    :param observation_scale: Factors per raw observation entry (the network sees
        ``raw * scale``).
    :param observation_entries: The scaled entries the network is given (``None``: all).
    :param action_dim: The network's output: 4 (x, y, height rate, pitch rate) or 2 (height
        and pitch rate; padded with zero x-y, which the env moves itself).
    :param action_frame: :data:`ACTION_FRAMES`.
    :param speed_cap: The x-y speed cap, a share of full speed (``None``: none).
    :param action_filter: The low-pass filter's beta (0: none).
    :param filter_axes: The command entries the filter covers (``None``: all).
    :param action_repeat: Control steps each decision is held for.
    :param corner_hold: :class:`TracingRules`.
    :param settle_first: :class:`TracingRules`.
    :param corner_turns: :class:`TracingRules` (:data:`CORNER_TURNS`).
    """

    observation_scale: tuple[float, ...]
    observation_entries: tuple[int, ...] | None = None
    action_dim: int = 4
    action_frame: str = "world"
    speed_cap: float | None = None
    action_filter: float = 0.0
    filter_axes: tuple[int, ...] | None = None
    action_repeat: int = 1
    corner_hold: bool = False
    settle_first: bool = False
    corner_turns: str = "tip"

    def __post_init__(self) -> None:
        problems = _head_problems(self)
        if problems:
            raise ValueError("; ".join(problems))

    @classmethod
    def from_manifest(cls, manifest: Mapping[str, Any], base_dim: int | None = None) -> PolicyHead:
        """The head a policy's manifest records (its ``extra`` keys, the actor's action
        size); ``base_dim``: the raw observation's size the scale must have (``None``: any).
        Anything malformed is a :class:`CheckpointError` naming the key."""
        extra = manifest.get("extra", {}) or {}
        dim = int(manifest.get("architecture", {}).get("actor", {}).get("action_dim", 4))
        scale = extra.get("observation_scale")
        if (
            not isinstance(scale, list)
            or not scale
            or (base_dim is not None and len(scale) != base_dim)
        ):
            size = "" if base_dim is None else f" of {base_dim} entries"
            raise CheckpointError(
                f"policy manifest lacks an observation_scale{size}: it was "
                "not written by acord-bench's painting training"
            )
        entries = extra.get("observation_entries")
        if entries is not None:
            if not isinstance(entries, list) or not all(
                isinstance(i, int) and not isinstance(i, bool) for i in entries
            ):
                raise CheckpointError(
                    f"policy manifest's observation_entries {entries!r} are not integers"
                )
            if not entries or min(entries) < 0 or max(entries) >= len(scale):
                raise CheckpointError(
                    f"policy manifest's observation_entries {entries!r} do "
                    f"not fit an observation of {len(scale)} entries"
                )
        if not all(
            type(v) in (int, float) and math.isfinite(v) and v > 0.0 for v in scale
        ):  # each a factor the network's input is multiplied by
            raise CheckpointError(
                f"policy manifest's observation_scale must be positive finite numbers, got "
                f"{[v if type(v) in (int, float) else type(v).__name__ for v in scale][:8]}"
            )
        fields = head_fields(extra, dim)
        return cls(
            observation_scale=tuple(float(s) for s in scale),
            observation_entries=None if entries is None else tuple(entries),
            action_dim=dim,
            **fields,
        )

    def extra(self) -> dict[str, Any]:
        """The manifest's ``extra`` keys that record this head (a key at its default is left
        out, as manifests have always done; :meth:`from_manifest` reads them back)."""
        out: dict[str, Any] = {"observation_scale": [float(s) for s in self.observation_scale]}
        if self.action_filter:
            out["action_filter"] = self.action_filter
            if self.filter_axes is not None:
                out["action_filter_axes"] = list(self.filter_axes)
        if self.speed_cap is not None:
            out["speed_cap"] = self.speed_cap
        if self.action_repeat != 1:
            out["action_repeat"] = self.action_repeat
        if self.action_frame != "world":
            out["action_frame"] = self.action_frame
        if self.corner_hold:
            out["corner_hold"] = True
            if self.corner_turns != "tip":
                out["corner_turns"] = self.corner_turns
        if self.settle_first:
            out["settle_first"] = True
        if self.observation_entries is not None:
            out["observation_entries"] = list(self.observation_entries)
        return out

    @property
    def input_size(self) -> int:
        """How many numbers of the observation the network gets."""
        entries = self.observation_entries
        return len(self.observation_scale) if entries is None else len(entries)

    def start(self) -> HeadRun:
        """A fresh running head (its tracing rules' and held decision's state)."""
        return HeadRun(self)


class NetworkRun(Protocol):
    """A network's forward pass on buffers of its own (the actor's ``run()``): the input is
    written into ``x``, then a call gives the output."""

    @property
    def x(self) -> np.ndarray: ...

    def __call__(self) -> np.ndarray: ...


class HeadRun:
    """A :class:`PolicyHead` serving one episode at a time: :meth:`reset` at each episode,
    :meth:`act` (or :meth:`observe`, :meth:`network_input`, :meth:`command`) each step."""

    def __init__(self, head: PolicyHead) -> None:
        self.head = head
        self.rules = TracingRules(head.corner_hold, head.settle_first, head.corner_turns)
        self.held = HeldDecision(head.action_repeat)
        self._command = PolicyCommand(
            head.action_filter, head.speed_cap, head.filter_axes, head.action_frame
        )
        self._scale = np.asarray(head.observation_scale, dtype=np.float32)
        self._entries = (
            None
            if head.observation_entries is None
            else np.asarray(head.observation_entries, dtype=np.intp)
        )
        # the scale of the entries picked, in their order (network_input's product), and the
        # entries as a slice where they are a run (a view, where an index array copies)
        self._entry_scale = self._scale if self._entries is None else self._scale[self._entries]
        entries = head.observation_entries
        self._picked: slice | np.ndarray | None = self._entries
        if entries is not None and list(entries) == list(range(entries[0], entries[-1] + 1)):
            self._picked = slice(entries[0], entries[-1] + 1)
        # serve's: the raw observation's shape it takes as it comes (flat float32), and the
        # network buffer last written into with the view of it the product goes to
        self._shape = (len(head.observation_scale),)
        self._x: np.ndarray | None = None
        self._into: np.ndarray = self._entry_scale
        # a head with no tracing rule, no held decision and a command that only clips: serve
        # takes its whole step in one place (the same operations: _forward, command_values)
        self._plain = (
            not (head.corner_hold or head.settle_first)
            and head.action_repeat == 1
            and self._command.clips_only
        )
        self._tip_z = layout()["tip_position"].start + 2
        # a plain head given a few entries (a style-observation policy's two) writes each
        # product as a float into the input's float32 slots (a memoryview: the float32
        # product of two float32 values is exact in float64, the slot's C cast rounds it
        # once, as numpy's float32 multiply does); more go through numpy's multiply
        self._few: tuple[tuple[int, float], ...] | None = None
        if entries is not None and len(entries) <= 4:
            self._few = tuple(zip(entries, self._entry_scale.tolist(), strict=True))
        self._slots: memoryview[float] | None = None

    def reset(self) -> None:
        self.rules.reset()
        self.held.reset()

    def observe(self, raw: np.ndarray) -> np.ndarray:
        """The raw observation as the policy is shown it (its tracing rules applied)."""
        return self.rules.observe(raw)

    def network_input(self, shown: np.ndarray) -> np.ndarray:
        """What the network gets of a shown observation: scaled, and its entries picked."""
        scaled = np.asarray(shown, dtype=np.float32) * self._scale
        return scaled if self._entries is None else scaled[self._entries]

    def command(self, output: np.ndarray, shown: np.ndarray) -> np.ndarray:
        """The env's four-axis command for the network's ``output`` (4 entries, or 2: a
        style-only policy, whose x-y the env moves itself, is padded with zero x-y) on
        ``shown``: the command's steps (:class:`PolicyCommand`), then the tracing rules'."""
        return np.array(self.command_values(output, shown), dtype=np.float32)

    def command_values(self, output: np.ndarray, shown: np.ndarray) -> list[float]:
        """:meth:`command`'s four entries as floats (each a float32 value)."""
        if type(output) is np.ndarray and output.dtype is _F32 and output.ndim == 1:
            values = output.tolist()  # the network's own output, as it comes
        else:
            values = np.asarray(output, dtype=np.float32).reshape(-1).tolist()
        if len(values) == 2:
            values = [0.0, 0.0, *values]  # clipped with the rest in values()
        elif len(values) != 4:
            raise ValueError(
                f"the policy's output has {len(values)} entries; a painting head takes 2 or 4"
            )
        command = self._command.values(values, shown)
        if self.rules.holds_xy:
            command[0] = command[1] = 0.0
        return command

    def act(self, raw: np.ndarray, decide: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """The command for a raw observation; ``decide`` maps the network input to the
        network's output (asked only when the held decision is due)."""
        shown = self.rules.observe(raw)
        if self.held.repeat == 1:  # asked every step: the held decision is the answer
            return self.command(decide(self.network_input(shown)), shown)
        output = self.held(lambda: decide(self.network_input(shown)))
        return self.command(output, shown)

    def serve(self, raw: np.ndarray, network: NetworkRun) -> list[float]:
        """:meth:`act` with the network run on its own buffers (``network``, the actor's
        ``run()``), as :meth:`command_values`: the shown observation, scaled and its entries
        picked, is written into the first entries of ``network.x`` (a caller that adds
        entries of its own, ACORD's k, writes them after these). The same operations, bit for
        bit (``tests/policies/test_head.py`` checks it)."""
        if type(raw) is np.ndarray and raw.dtype is _F32 and raw.shape == self._shape:
            if self._plain:
                return self._serve_plain(raw, network)
            shown = self.rules.show(raw)  # raw itself where the rules change nothing
        else:
            shown = self.rules.observe(raw)
        if self.held.repeat == 1:
            output = self._forward(network, shown)
        else:
            output = self.held(lambda: self._forward(network, shown))
        return self.command_values(output, shown)

    def _serve_plain(self, raw: np.ndarray, network: NetworkRun) -> list[float]:
        """:meth:`serve` of a plain head (see ``_plain``) on a flat float32 observation: the
        rules' touch (TracingRules.show), the product (_forward) and the clip of the output
        (command_values, PolicyCommand.values), in one call."""
        if raw.item(self._tip_z) <= 0.0:
            self.rules.touched = True
        if network.x is not self._x:
            self._bind_input(network.x)
        few, slots = self._few, self._slots
        if few is not None and slots is not None:
            for i, (entry, factor) in enumerate(few):
                slots[i] = raw.item(entry) * factor
        else:
            picked = self._picked
            np.multiply(raw if picked is None else raw[picked], self._entry_scale, out=self._into)
        output = network()
        if type(output) is np.ndarray and output.dtype is _F32 and output.shape == (2,):
            # np.clip(a, -1, 1), NaN and -0.0 passed as numpy passes them
            v2, v3 = output.tolist()
            return [
                0.0,
                0.0,
                -1.0 if v2 < -1.0 else 1.0 if v2 > 1.0 else v2,
                -1.0 if v3 < -1.0 else 1.0 if v3 > 1.0 else v3,
            ]
        return self.command_values(output, raw)

    def plain_inputs(self) -> tuple[tuple[int, ...], np.ndarray, int, int] | None:
        """For a plain head (no tracing rule, no held decision, a command that only clips):
        the raw observation's entries the network is given, in order, their float32
        factors, where the raw observation holds the tip height, and its size (what
        :func:`.actor_kernels.plain_step` serves in one call); else None."""
        if not self._plain:
            return None
        size = len(self.head.observation_scale)
        entries = self.head.observation_entries
        picks = tuple(range(size)) if entries is None else tuple(entries)
        return picks, self._entry_scale, self._tip_z, size

    def step_inputs(
        self,
    ) -> (
        tuple[tuple[int, ...], np.ndarray, int, tuple[int, int, int, int, tuple[float, ...]]] | None
    ):
        """For a head whose decision is taken every step (no held decision): the raw
        observation's entries the network is given, in order, their float32 factors, the
        raw observation's size and the command's compiled arguments
        (:meth:`.PolicyCommand.compiled_arguments`): what
        :func:`.head_step_kernels.head_step` serves in one call after the tracing rules
        show the observation; else None."""
        if self.held.repeat != 1:
            return None
        size = len(self.head.observation_scale)
        entries = self.head.observation_entries
        picks = tuple(range(size)) if entries is None else tuple(entries)
        return picks, self._entry_scale, size, self._command.compiled_arguments()

    def _bind_input(self, x: np.ndarray) -> None:
        """The views of a network's input buffer the head writes through (made once per
        buffer): its first entries, and a float32 memoryview where the buffer is flat
        float32."""
        self._into = x[: len(self._entry_scale)]
        float32 = x.dtype is _F32 and x.ndim == 1 and x.flags.c_contiguous
        self._slots = x.data.cast("B").cast("f") if float32 else None
        self._x = x

    def _forward(self, network: NetworkRun, shown: np.ndarray) -> np.ndarray:
        # network_input's product, written where the network reads it (the view of its
        # buffer made once per buffer)
        if network.x is not self._x:
            self._bind_input(network.x)
        picked = self._picked
        np.multiply(shown if picked is None else shown[picked], self._entry_scale, out=self._into)
        return network()


def _head_problems(head: PolicyHead) -> list[str]:
    problems: list[str] = []
    if head.action_dim not in (2, 4):
        problems.append(f"action_dim must be 2 or 4, got {head.action_dim}")
    if head.action_frame not in ACTION_FRAMES:
        problems.append(
            f"action_frame must be one of {list(ACTION_FRAMES)}, got {head.action_frame!r}"
        )
    if head.corner_turns not in CORNER_TURNS:
        problems.append(
            f"corner_turns must be one of {list(CORNER_TURNS)}, got {head.corner_turns!r}"
        )
    if not 0.0 <= head.action_filter < 1.0:
        problems.append(f"action_filter must be in [0, 1), got {head.action_filter}")
    if head.speed_cap is not None and not 0.0 < head.speed_cap <= 1.0:
        problems.append(f"speed_cap must be in (0, 1], got {head.speed_cap}")
    if head.filter_axes is not None and not all(0 <= a < 4 for a in head.filter_axes):
        problems.append(f"filter_axes must be command entries in 0..3, got {head.filter_axes}")
    if not 1 <= head.action_repeat <= MAX_ACTION_REPEAT:
        problems.append(
            f"action_repeat must be in 1..{MAX_ACTION_REPEAT}, got {head.action_repeat}"
        )
    return problems
