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
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from acord_bench.errors import CheckpointError
from acord_bench.scenarios.corners import CornerMemory
from acord_bench.scenarios.env import observation_layout

__all__ = [
    "ACTION_FRAMES",
    "CORNER_TURNS",
    "LOOKAHEAD",
    "MAX_ACTION_REPEAT",
    "HeadRun",
    "HeldDecision",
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

#: Waypoints ahead in the painting policies' observation.
LOOKAHEAD = 2
#: The frames a painting policy's x-y action can be read in: ``world`` (the env's x and y) or
#: ``waypoint`` (along and across the line from the brush to the next waypoint;
#: :func:`waypoint_frame_to_world`).
ACTION_FRAMES = ("world", "waypoint")
#: How :class:`TracingRules` tells a sharp corner: ``tip`` (the angle between the tip's
#: heading and the way on, the tracer's rule) or ``path`` (the angle between the path's own
#: segments; :class:`~acord_bench.scenarios.corners.CornerMemory`).
CORNER_TURNS = ("tip", "path")
#: The longest action repeat a policy may hold (0.4 s at 20 Hz).
MAX_ACTION_REPEAT = 8


# -- observation ----------------------------------------------------------------------------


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


def previous_action(observation: np.ndarray) -> np.ndarray:
    """The command the env applied last, as the painting observation reports it."""
    return np.asarray(observation, dtype=np.float32)[
        observation_layout(LOOKAHEAD)["previous_action"]
    ]


def waypoint_direction(observation: np.ndarray) -> np.ndarray | None:
    """Unit x-y vector from the brush to the next waypoint, read from a painting observation
    (raw or scaled: only the direction of its first waypoint offset is used); ``None`` on the
    waypoint itself."""
    rel = np.asarray(observation, dtype=np.float64).reshape(-1)[
        observation_layout(LOOKAHEAD)["waypoints"]
    ][:2]
    dist = float(np.hypot(rel[0], rel[1]))
    return None if dist < 1e-12 else rel / dist


# -- the command ------------------------------------------------------------------------------


def low_pass(
    action: np.ndarray, previous: np.ndarray, beta: float, axes: Sequence[int] | None = None
) -> np.ndarray:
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


@dataclass(frozen=True)
class PolicyCommand:
    """The policy's (four-axis) output as the env's command: turned into world x-y
    (``waypoint`` frame), capped, then low-pass filtered (on ``filter_axes``; all when
    ``None``) against the command the env applied last. The cap comes before the filter, so
    the filtered command stays within it."""

    action_filter: float = 0.0
    speed_cap: float | None = None
    filter_axes: tuple[int, ...] | None = None
    action_frame: str = "world"

    def __call__(self, action: np.ndarray, observation: np.ndarray) -> np.ndarray:
        """The command sent for the raw painting ``observation`` acted on."""
        action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
        if self.action_frame == "waypoint":
            action = waypoint_frame_to_world(action, observation)
        return low_pass(
            cap_speed(action, self.speed_cap),
            previous_action(observation),
            self.action_filter,
            self.filter_axes,
        )


class HeldDecision:
    """A policy's decisions held for its action repeat: the policy is asked on the first step
    after :meth:`reset` and every ``repeat``-th step after; in between, its last answer stands
    (an ACORD slider moved in between is taken at the next decision)."""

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


class TracingRules:
    """Two rules of the scripted tracer, as part of an ``open`` painting policy. Stateful:
    :meth:`reset` at every episode.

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
    """

    def __init__(
        self, corner_hold: bool = False, settle_first: bool = False, corner_turns: str = "tip"
    ) -> None:
        if corner_turns not in CORNER_TURNS:
            raise ValueError(
                f"corner_turns must be one of {list(CORNER_TURNS)}, got {corner_turns!r}"
            )
        self.corner_hold, self.settle_first = bool(corner_hold), bool(settle_first)
        self.corner_turns = corner_turns
        self.corners = CornerMemory(release_on_pass=True, path_turns=corner_turns == "path")
        self._layout = observation_layout(LOOKAHEAD)
        self.reset()

    @classmethod
    def of(cls, actor: Any) -> TracingRules:
        """The rules an actor's manifest records."""
        head = _head_fields(actor.manifest.get("extra", {}), None)
        return cls(head["corner_hold"], head["settle_first"], head["corner_turns"])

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
        fields = _head_fields(extra, dim)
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
        """The env's four-axis command for the network's ``output`` on ``shown``."""
        action = np.clip(np.asarray(output, dtype=np.float32).reshape(-1), -1.0, 1.0)
        if action.shape == (2,):  # a style-only policy: the env moves x-y itself
            action = np.array([0.0, 0.0, action[0], action[1]], dtype=np.float32)
        return self.rules.command(self._command(action, shown))

    def act(self, raw: np.ndarray, decide: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """The command for a raw observation; ``decide`` maps the network input to the
        network's output (asked only when the held decision is due)."""
        shown = self.observe(raw)
        output = self.held(lambda: decide(self.network_input(shown)))
        return self.command(output, shown)


def _head_fields(extra: Mapping[str, Any], dim: int | None) -> dict[str, Any]:
    """The head's settings in a manifest's ``extra``; malformed ones are a
    :class:`CheckpointError` naming the key. ``dim``: the actor's output size (``None``: the
    filter's axes are not read)."""
    out: dict[str, Any] = {}
    out["action_filter"] = _number(extra, "action_filter", 0.0, lambda b: 0.0 <= b < 1.0, "[0, 1)")
    out["speed_cap"] = _number(extra, "speed_cap", None, lambda c: 0.0 < c <= 1.0, "(0, 1]")
    if dim is not None:
        axes = extra.get("action_filter_axes")
        if axes is not None and (
            not isinstance(axes, list)
            or not axes
            or not all(
                isinstance(a, int) and not isinstance(a, bool) and 0 <= a < dim for a in axes
            )
        ):
            raise CheckpointError(
                f"policy manifest's action_filter_axes {axes!r} is not a "
                f"list of action entries (integers in [0, {dim}))"
            )
        out["filter_axes"] = None if axes is None else tuple(axes)
    frame = extra.get("action_frame", "world")
    if frame not in ACTION_FRAMES:
        raise CheckpointError(
            f"policy manifest's action_frame {frame!r} is not one of {list(ACTION_FRAMES)}"
        )
    out["action_frame"] = str(frame)
    repeat = extra.get("action_repeat", 1)
    if (
        isinstance(repeat, bool)
        or not isinstance(repeat, int)
        or not 1 <= repeat <= MAX_ACTION_REPEAT
    ):
        raise CheckpointError(
            f"policy manifest's action_repeat {repeat!r} is not an integer "
            f"in 1..{MAX_ACTION_REPEAT}"
        )
    out["action_repeat"] = repeat
    for key in ("corner_hold", "settle_first"):
        value = extra.get(key, False)
        if not isinstance(value, bool):
            raise CheckpointError(f"policy manifest's {key} {value!r} is not true or false")
        out[key] = value
    turns = extra.get("corner_turns", "tip")
    if turns not in CORNER_TURNS:
        raise CheckpointError(
            f"policy manifest's corner_turns {turns!r} is not one of {list(CORNER_TURNS)}"
        )
    out["corner_turns"] = turns
    return out


def _number(
    extra: Mapping[str, Any],
    key: str,
    default: float | None,
    inside: Callable[[float], bool],
    where: str,
) -> float | None:
    value = extra.get(key, default)
    if value is None:
        return None
    if isinstance(value, bool):
        raise CheckpointError(f"policy manifest's {key} {value!r} is not a number")
    try:
        number = float(value)
    except (TypeError, ValueError) as error:
        raise CheckpointError(f"policy manifest's {key} {value!r} is not a number") from error
    if not inside(number):
        raise CheckpointError(f"policy manifest's {key} {value!r} is not in {where}")
    return number


def _head_problems(head: PolicyHead) -> list[str]:
    problems = []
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
    if not 1 <= head.action_repeat <= MAX_ACTION_REPEAT:
        problems.append(
            f"action_repeat must be in 1..{MAX_ACTION_REPEAT}, got {head.action_repeat}"
        )
    return problems
