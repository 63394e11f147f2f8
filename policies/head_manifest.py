"""What a painting policy's manifest says of its head: the ``extra`` keys, the values each may
take, and their reader.

The leaf of the head's modules (it imports only the errors): the head itself
(:mod:`acord_bench.policies.head`), the command (:mod:`acord_bench.policies.head_command`) and
the tracing rules (:mod:`acord_bench.policies.tracing_rules`) all take their allowed values
from here, and a manifest is read in one place. No torch and no training library here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from acord_bench.errors import CheckpointError

__all__ = ["ACTION_FRAMES", "CORNER_TURNS", "MAX_ACTION_REPEAT", "head_fields"]

#: The frames a painting policy's x-y action can be read in: ``world`` (the env's x and y) or
#: ``waypoint`` (along and across the line from the brush to the next waypoint;
#: :func:`~acord_bench.policies.head_command.waypoint_frame_to_world`).
ACTION_FRAMES = ("world", "waypoint")
#: How :class:`~acord_bench.policies.tracing_rules.TracingRules` tells a sharp corner: ``tip``
#: (the angle between the tip's heading and the way on, the tracer's rule) or ``path`` (the
#: angle between the path's own segments; :class:`~acord_bench.scenarios.corners.CornerMemory`).
CORNER_TURNS = ("tip", "path")
#: The longest action repeat a policy may hold (0.4 s at 20 Hz).
MAX_ACTION_REPEAT = 8


def head_fields(extra: Mapping[str, Any], dim: int | None) -> dict[str, Any]:
    """The head's settings in a manifest's ``extra`` (each key at its default where absent);
    a malformed one is a :class:`CheckpointError` naming the key. ``dim``: the actor's output
    size (``None``: the filter's axes are not read)."""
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
