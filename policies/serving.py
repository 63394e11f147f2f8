"""Serving shipped policies: find them, check them, and run their actors. No training code.

What the controllers need at run time, and nothing that pulls in a training library
(stable-baselines3 is never imported here, nor by anything this imports):

* where the shipped policies live (:func:`shipped_policy_path`, ``policies/trained/``) and
  their names (:data:`ACORD_POLICY_NAME`, :func:`library_policy_name`);
* the manifest format (:data:`POLICY_KIND`, :data:`FORMAT_VERSION`) and its checks
  (:func:`read_manifest`: kind, version, sha256 of the weights, before any tensor is read);
  anything missing, corrupt or tampered with raises :class:`~acord_bench.errors.CheckpointError`;
* the painting observation scaling (:func:`observation_scale`, :func:`scale_observation`,
  and :func:`policy_observation_scale`, the scale a manifest records);
* what stands between a painting policy's output and the env (:class:`PolicyCommand`: the
  speed cap and the low-pass filter its manifest records; :class:`HeldDecision`: its action
  repeat; :class:`TracingRules`: its corner memory and its settle before moving off);
* the actor's forward pass (:class:`DeterministicActor`, loaded by :func:`load_policy`),
  from :mod:`acord_bench.policies.actor`, the one part that imports torch, and only when a
  policy is loaded (planning a sweep reads manifests alone).

Writing policies (``save_policy``) and training checkpoints live in
:mod:`acord_bench.policies.checkpoint`.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from acord_bench.errors import CheckpointError
from acord_bench.scenarios.corners import CornerMemory
from acord_bench.scenarios.env import observation_layout

if TYPE_CHECKING:
    from acord_bench.policies.actor import (
        ACTIVATIONS,
        DeterministicActor,
        load_tensors,
        tensor_section,
    )

__all__ = [
    "ACORD_PAPER_POLICY_NAME",
    "ACORD_POLICY_NAME",
    "ACTIVATIONS",
    "FORMAT_VERSION",
    "LOOKAHEAD",
    "POLICY_KIND",
    "DeterministicActor",
    "acord_policy_name",
    "library_policy_name",
    "load_painting_policy",
    "load_policy",
    "load_tensors",
    "PolicyCommand",
    "cap_speed",
    "low_pass",
    "ACTION_FRAMES",
    "policy_action_filter",
    "policy_action_frame",
    "waypoint_direction",
    "waypoint_frame_to_world",
    "policy_action_repeat",
    "MAX_ACTION_REPEAT",
    "HeldDecision",
    "TracingRules",
    "CORNER_TURNS",
    "observation_scale",
    "policy_observation_entries",
    "policy_observation_scale",
    "policy_paths",
    "previous_action",
    "read_manifest",
    "scale_observation",
    "sha256_file",
    "shipped_policy_path",
    "tensor_section",
]

POLICY_KIND = "acord-bench/policy"
FORMAT_VERSION = 1

#: The shipped ACORD policy's name in ``policies/trained/`` (the ``open`` protocol).
ACORD_POLICY_NAME = "acord"
#: The ``paper`` protocol's ACORD policy (trained to command press and pitch only).
ACORD_PAPER_POLICY_NAME = "acord-paper"
#: Waypoints ahead in the painting policies' observation.
LOOKAHEAD = 2

# -- where the shipped policies are -----------------------------------------------------------


def shipped_policy_path(name: str) -> Path:
    """``policies/trained/<name>`` (no suffix) inside the installed package."""
    return Path(str(resources.files("acord_bench.policies").joinpath("trained", name)))


def acord_policy_name(protocol: str = "open") -> str:
    """The shipped ACORD policy for a protocol: ``acord-paper`` under ``paper``, else
    ``acord``."""
    return ACORD_PAPER_POLICY_NAME if protocol == "paper" else ACORD_POLICY_NAME


def library_policy_name(style: str, protocol: str = "open") -> str:
    """``library-paper-<style>`` under ``paper``, ``library-<style>`` under ``open``."""
    return f"library-paper-{style}" if protocol == "paper" else f"library-{style}"


def policy_paths(path: str | Path) -> tuple[Path, Path]:
    """(weights, manifest) for ``x.pt``, ``x.json`` or ``x``."""
    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".pt", ".json") else path
    return stem.with_name(stem.name + ".pt"), stem.with_name(stem.name + ".json")


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _box_from_json(data: Mapping[str, Any]) -> spaces.Box:
    shape = tuple(int(n) for n in data["shape"])
    low = np.array([float(v) for v in data["low"]], dtype=data["dtype"]).reshape(shape)
    high = np.array([float(v) for v in data["high"]], dtype=data["dtype"]).reshape(shape)
    return spaces.Box(low=low, high=high, shape=shape, dtype=data["dtype"])


# -- observation scaling ------------------------------------------------------------------


def observation_scale(lookahead: int = LOOKAHEAD) -> np.ndarray:
    """Per-entry factors that bring the painting observation to order-one numbers.

    Tip height and waypoint offsets are millimetres that matter; velocities are a few cm/s.
    """
    layout = observation_layout(lookahead)
    scale = np.ones(layout["progress"].stop, dtype=np.float32)
    scale[layout["tip_position"]] = [1.0, 1.0, 100.0]  # height: 1 cm -> 1
    scale[layout["tip_velocity"]] = [10.0, 10.0, 50.0]
    scale[layout["waypoints"]] = 50.0  # 2 cm -> 1
    return scale


def scale_observation(obs: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """The network input for a raw :class:`PaintingEnv` observation."""
    factors = observation_scale() if scale is None else scale
    return (np.asarray(obs, dtype=np.float32) * factors).astype(np.float32)


# -- reading and checking a shipped policy ------------------------------------------------


def read_manifest(path: str | Path, kind: str = POLICY_KIND) -> tuple[dict[str, Any], Path]:
    """Read and check a manifest; return it and the path of its weights file.

    Raises :class:`CheckpointError` for a missing or unreadable manifest, the wrong kind or
    format version, and a weights file that is missing or whose sha256 does not match.
    """
    _, manifest_path = policy_paths(path)
    if not manifest_path.is_file():
        raise CheckpointError(
            f"policy manifest {manifest_path} not found (a policy is a .pt file with a .json "
            "manifest of the same name next to it)"
        )
    try:
        manifest = json.loads(manifest_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(
            f"policy manifest {manifest_path} is unreadable (truncated or corrupt?): {error}"
        ) from error
    if not isinstance(manifest, dict) or manifest.get("kind") != kind:
        found = manifest.get("kind") if isinstance(manifest, dict) else type(manifest).__name__
        raise CheckpointError(f"{manifest_path} is a manifest of kind {found!r}, not {kind!r}")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{manifest_path} has format version {manifest.get('format_version')!r}; this "
            f"acord-bench reads version {FORMAT_VERSION}"
        )
    try:
        weights_path = manifest_path.with_name(manifest["weights"]["file"])
        expected = manifest["weights"]["sha256"]
    except (KeyError, TypeError) as error:
        raise CheckpointError(f"{manifest_path} lacks its weights entry: {error}") from error
    if not weights_path.is_file():
        raise CheckpointError(f"weights file {weights_path} (named in {manifest_path}) not found")
    actual = sha256_file(weights_path)
    if actual != expected:
        raise CheckpointError(
            f"weights file {weights_path} does not match its manifest (sha256 {actual[:12]}..., "
            f"expected {str(expected)[:12]}...): it was modified, truncated or replaced; "
            "refusing to load it"
        )
    return manifest, weights_path


def load_policy(path: str | Path, device: Any = "cpu") -> DeterministicActor:
    """Load a shipped policy as a :class:`DeterministicActor` (verified before reading;
    see :func:`acord_bench.policies.actor.load_actor`).

    :param path: ``name``, ``name.pt`` or ``name.json``.
    :raises CheckpointError: missing, truncated, corrupt, tampered or wrong-kind files.
    """
    from acord_bench.policies.actor import load_actor

    return load_actor(path, device)


_TORCH_NAMES = ("ACTIVATIONS", "DeterministicActor", "load_tensors", "tensor_section")


def __getattr__(name: str) -> Any:
    # The actor's names, from the module that imports torch, only when asked for.
    if name in _TORCH_NAMES:
        from acord_bench.policies import actor

        return getattr(actor, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# -- painting policies, as the controllers load them ----------------------------------------


def policy_observation_scale(actor: DeterministicActor, base_dim: int | None = None
                             ) -> np.ndarray:
    """The observation scale a shipped painting policy was trained with (from its manifest),
    of ``base_dim`` entries (``None``: of any length; its length is then the size of the
    painting observation the policy was trained on)."""
    extra = actor.manifest.get("extra", {})
    scale = extra.get("observation_scale")
    if not isinstance(scale, list) or not scale or (base_dim is not None
                                                     and len(scale) != base_dim):
        size = "" if base_dim is None else f" of {base_dim} entries"
        raise CheckpointError(
            f"policy manifest lacks an observation_scale{size}: it was not "
            "written by acord-bench's painting training"
        )
    return np.asarray(scale, dtype=np.float32)


def policy_observation_entries(actor: DeterministicActor, base_dim: int) -> np.ndarray | None:
    """The entries of the (scaled) painting observation a shipped policy sees, from its
    manifest's ``extra["observation_entries"]``; ``None``: all ``base_dim`` of them."""
    entries = actor.manifest.get("extra", {}).get("observation_entries")
    if entries is None:
        return None
    try:
        index = np.asarray([int(i) for i in entries], dtype=np.intp)
    except (TypeError, ValueError) as error:
        raise CheckpointError(f"policy manifest's observation_entries {entries!r} are not "
                              "integers") from error
    if index.size == 0 or index.min() < 0 or index.max() >= base_dim:
        raise CheckpointError(f"policy manifest's observation_entries {entries!r} do not fit "
                              f"an observation of {base_dim} entries")
    return index


def low_pass(action: np.ndarray, previous: np.ndarray, beta: float,
             axes: Sequence[int] | None = None) -> np.ndarray:
    """The policies' action filter: ``beta * previous + (1 - beta) * clip(action, -1, 1)``
    on ``axes`` (``None``: all 4; the other entries pass clipped but unfiltered).
    ``previous`` is the command the env applied last."""
    action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
    if not beta:
        return action
    on = slice(None) if axes is None else list(axes)
    action[on] = beta * np.asarray(previous, dtype=np.float32)[on] + (1.0 - beta) * action[on]
    return action


def cap_speed(action: np.ndarray, cap: float | None) -> np.ndarray:
    """The policies' x-y speed cap: an x-y command longer than ``cap`` (a share of full
    speed) is scaled down to that length, its direction kept; ``None``: no cap."""
    action = np.asarray(action, dtype=np.float32)
    if cap is None:
        return action
    speed = float(np.hypot(action[0], action[1]))
    if speed <= cap:
        return action
    out = action.copy()
    out[:2] *= cap / speed
    return out


def _manifest_number(actor: DeterministicActor, key: str, default: float | None,
                     inside: Callable[[float], bool], where: str) -> float | None:
    value = actor.manifest.get("extra", {}).get(key, default)
    if value is None:
        return None
    try:
        number = float(value)
    except (TypeError, ValueError) as error:
        raise CheckpointError(f"policy manifest's {key} {value!r} is not a number") from error
    if not inside(number):
        raise CheckpointError(f"policy manifest's {key} {value!r} is not in {where}")
    return number


def policy_action_filter(actor: DeterministicActor) -> float:
    """The low-pass filter's beta a painting policy was trained behind (its manifest's
    ``extra["action_filter"]``; 0: none). The controllers apply it: it is part of the policy."""
    beta = _manifest_number(actor, "action_filter", 0.0, lambda b: 0.0 <= b < 1.0, "[0, 1)")
    assert beta is not None
    return beta


def _filter_axes(actor: DeterministicActor) -> tuple[int, ...] | None:
    """The action entries the filter covers (``extra["action_filter_axes"]``; absent: all)."""
    axes = actor.manifest.get("extra", {}).get("action_filter_axes")
    if axes is None:
        return None
    dim = int(actor.manifest.get("architecture", {}).get("actor", {}).get("action_dim", 4))
    if not isinstance(axes, list) or not axes or not all(
            isinstance(a, int) and not isinstance(a, bool) and 0 <= a < dim for a in axes):
        raise CheckpointError(f"policy manifest's action_filter_axes {axes!r} is not a list "
                              f"of action entries (integers in [0, {dim}))")
    return tuple(axes)


#: The frames a painting policy's x-y action can be read in (``train --action-frame``):
#: ``world`` (the env's x and y) or ``waypoint`` (along and across the line from the brush to
#: the next waypoint; :func:`waypoint_frame_to_world`).
ACTION_FRAMES = ("world", "waypoint")


def waypoint_direction(observation: np.ndarray) -> np.ndarray | None:
    """Unit x-y vector from the brush to the next waypoint, read from a painting observation
    (raw or scaled: only the direction of its first waypoint offset is used); ``None`` on the
    waypoint itself."""
    rel = np.asarray(observation, dtype=np.float64).reshape(-1)[
        observation_layout(LOOKAHEAD)["waypoints"]][:2]
    dist = float(np.hypot(rel[0], rel[1]))
    return None if dist < 1e-12 else rel / dist


def waypoint_frame_to_world(action: np.ndarray, observation: np.ndarray) -> np.ndarray:
    """A ``waypoint``-frame action as the env's: its x-y entries, (along, across) the line
    from the brush to the next waypoint (across: 90 deg counter-clockwise from along), turned
    into world x-y, then shortened to at most full speed (length 1) so no per-axis clip bends
    its direction. The other entries pass clipped to [-1, 1]. ``observation`` is the painting
    observation acted on, raw or scaled (only the direction of its first waypoint offset is
    read). On the waypoint itself the frame is the world's.

    Why a frame: in world x-y, tracing a shape asks the network for an output that turns with
    every segment; along the line it is one constant (the speed, 0 across), the motion of the
    scripted tracer. The policy can still command any x-y motion: this is a rotation."""
    action = np.clip(np.asarray(action, dtype=np.float32).reshape(-1), -1.0, 1.0)
    direction = waypoint_direction(observation)
    along = np.array([1.0, 0.0]) if direction is None else direction
    across = np.array([-along[1], along[0]])
    xy = float(action[0]) * along + float(action[1]) * across
    speed = float(np.hypot(xy[0], xy[1]))
    if speed > 1.0:
        xy /= speed
    out = action.copy()
    out[:2] = xy
    return out


def policy_action_frame(actor: DeterministicActor) -> str:
    """The frame a painting policy's x-y action is read in (its manifest's
    ``extra["action_frame"]``; absent: ``world``)."""
    frame = actor.manifest.get("extra", {}).get("action_frame", "world")
    if frame not in ACTION_FRAMES:
        raise CheckpointError(f"policy manifest's action_frame {frame!r} is not one of "
                              f"{list(ACTION_FRAMES)}")
    return str(frame)


@dataclass(frozen=True)
class PolicyCommand:
    """What stands between a painting policy's output and the env, as its manifest records
    it: its action frame (``extra["action_frame"]``, :func:`waypoint_frame_to_world`), the
    x-y speed cap (``extra["speed_cap"]``), then the low-pass filter
    (``extra["action_filter"]``, on the entries ``extra["action_filter_axes"]`` names, all
    when absent). All are part of the policy: training applied them in the same order (the
    cap before the filter, so the filtered command stays within it)."""

    action_filter: float = 0.0
    speed_cap: float | None = None
    filter_axes: tuple[int, ...] | None = None
    action_frame: str = "world"

    @classmethod
    def of(cls, actor: DeterministicActor) -> PolicyCommand:
        return cls(policy_action_filter(actor),
                   _manifest_number(actor, "speed_cap", None, lambda c: 0.0 < c <= 1.0,
                                    "(0, 1]"),
                   _filter_axes(actor), policy_action_frame(actor))

    def __call__(self, action: np.ndarray, observation: np.ndarray) -> np.ndarray:
        """The command sent for the raw painting ``observation`` acted on: ``action``
        (clipped to [-1, 1]) turned into world x-y (``waypoint`` frame), capped, then
        filtered against the command the env applied last (the observation's
        ``previous_action``)."""
        action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
        if self.action_frame == "waypoint":
            action = waypoint_frame_to_world(action, observation)
        return low_pass(cap_speed(action, self.speed_cap), previous_action(observation),
                        self.action_filter, self.filter_axes)


#: The longest action repeat a policy may hold (``train --action-repeat``; 0.4 s at 20 Hz).
MAX_ACTION_REPEAT = 8


def policy_action_repeat(actor: DeterministicActor) -> int:
    """How many control steps a painting policy holds each decision (its manifest's
    ``extra["action_repeat"]``; absent: 1, a decision every step)."""
    value = actor.manifest.get("extra", {}).get("action_repeat", 1)
    if isinstance(value, bool) or not isinstance(value, int) \
            or not 1 <= value <= MAX_ACTION_REPEAT:
        raise CheckpointError(f"policy manifest's action_repeat {value!r} is not an integer "
                              f"in 1..{MAX_ACTION_REPEAT}")
    return value


class HeldDecision:
    """A policy's decisions held for its action repeat, as training's ``ActionRepeat`` held
    them: the policy is asked on the first step after :meth:`reset` and every ``repeat``-th
    step after; in between, its last answer stands (an ACORD slider moved in between is
    taken at the next decision, as training drew a new k between decisions)."""

    def __init__(self, repeat: int = 1) -> None:
        self.repeat = int(repeat)
        self.reset()

    def reset(self) -> None:
        self._held: np.ndarray | None = None
        self._left = 0

    def __call__(self, decide: Callable[[], np.ndarray]) -> np.ndarray:
        if self._held is None or self._left == 0:
            self._held = np.asarray(decide(), dtype=np.float32).copy()
            self._left = self.repeat
        self._left -= 1
        return self._held.copy()


#: How :class:`TracingRules` tells a sharp corner (``train --corner-turns``): ``tip`` (the
#: angle between the tip's heading and the way on, the tracer's rule) or ``path`` (the angle
#: between the path's own segments; :class:`~acord_bench.scenarios.corners.CornerMemory`).
CORNER_TURNS = ("tip", "path")


class TracingRules:
    """Two rules of the scripted tracer, as part of an ``open`` painting policy (its
    manifest's ``extra["corner_hold"]`` and ``extra["settle_first"]``; ``train
    --corner-hold --settle-first``). Stateful: :meth:`reset` at every episode.

    * ``corner_hold``: :meth:`observe` shows the policy a sharp corner the env moved past
      before the tip reached it as its next waypoint (the env's next one after it) until
      the tip reaches it or goes past it (:class:`~acord_bench.scenarios.corners.
      CornerMemory`). Why: the env moves on 4 mm before a waypoint and a policy that sees only
      the waypoints ahead then cuts every sharp point by 3-4 mm; that was the open ACORD's
      whole consistency gap to the tracer on the unseen stars (``results/acord-open/
      notes.md``, session 14).
    * ``settle_first``: :meth:`command` holds the x-y command at zero until the brush tip
      first touches the paper, as the tracer settles before moving off. Why: a policy that
      moves while it lowers the brush leaves the first millimetres of the stroke unpainted.

    Training applies the same object between the env and everything else
    (``painting_task.TracingRulesWrapper``), so the policy learns with what it serves with.
    """

    def __init__(self, corner_hold: bool = False, settle_first: bool = False,
                 corner_turns: str = "tip") -> None:
        if corner_turns not in CORNER_TURNS:
            raise ValueError(f"corner_turns must be one of {list(CORNER_TURNS)}, got "
                             f"{corner_turns!r}")
        self.corner_hold, self.settle_first = bool(corner_hold), bool(settle_first)
        self.corner_turns = corner_turns
        self.corners = CornerMemory(release_on_pass=True, path_turns=corner_turns == "path")
        self._layout = observation_layout(LOOKAHEAD)
        self.reset()

    @classmethod
    def of(cls, actor: DeterministicActor) -> TracingRules:
        extra = actor.manifest.get("extra", {})
        flags = []
        for key in ("corner_hold", "settle_first"):
            value = extra.get(key, False)
            if not isinstance(value, bool):
                raise CheckpointError(f"policy manifest's {key} {value!r} is not true or false")
            flags.append(value)
        turns = extra.get("corner_turns", "tip")
        if turns not in CORNER_TURNS:
            raise CheckpointError(f"policy manifest's corner_turns {turns!r} is not one of "
                                  f"{list(CORNER_TURNS)}")
        return cls(*flags, corner_turns=turns)

    @property
    def active(self) -> bool:
        return self.corner_hold or self.settle_first

    def reset(self) -> None:
        self.corners.reset()
        self.touched = False

    def observe(self, observation: np.ndarray) -> np.ndarray:
        """The raw painting observation as the policy is shown it (a copy; unchanged
        without ``corner_hold`` or while no corner is held)."""
        obs = np.array(observation, dtype=np.float32).reshape(-1)
        tip = obs[self._layout["tip_position"]].astype(float)
        if tip[2] <= 0.0:
            self.touched = True
        if not self.corner_hold:
            return obs
        waypoints = self._layout["waypoints"]
        ahead = obs[waypoints].astype(float).reshape(-1, 2)
        aim = self.corners.aim(tip[:2], tip[:2] + ahead[0])
        if self.corners.holding:
            shown = np.concatenate([[aim - tip[:2]], ahead[:-1]]).reshape(-1)
            obs[waypoints] = shown.astype(np.float32)
        return obs

    def command(self, action: np.ndarray) -> np.ndarray:
        """The env's command (a copy): x-y held at zero before the first touch with
        ``settle_first``."""
        out = np.array(action, dtype=np.float32).reshape(-1)
        if self.settle_first and not self.touched:
            out[:2] = 0.0
        return out


def previous_action(observation: np.ndarray) -> np.ndarray:
    """The command the env applied last, as the painting observation reports it."""
    return np.asarray(observation, dtype=np.float32)[observation_layout(LOOKAHEAD)
                                                     ["previous_action"]]


def policy_fingerprint(path: str | Path | None, default_name: str) -> str:
    """What decides a painting policy's episodes: the sha256 of its weights (checked against
    its manifest) and of its whole manifest, whose ``extra`` says how the controller serves
    it (the filter, the action frame, the tracing rules...): an edited setting is a new
    fingerprint, so a store never serves a row made under the old one. ``None`` means the
    shipped one. Raises :class:`CheckpointError` like :func:`read_manifest`."""
    import hashlib

    manifest, _ = read_manifest(shipped_policy_path(default_name) if path is None else path)
    text = json.dumps(manifest, sort_keys=True, separators=(",", ":"), allow_nan=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    return f"{manifest['weights']['sha256']}+manifest:{digest}"


def load_painting_policy(path: str | Path | None, default_name: str) -> DeterministicActor:
    """Load (and sha256-check) a painting policy; ``None`` means the shipped one."""
    return load_policy(shipped_policy_path(default_name) if path is None else path)
