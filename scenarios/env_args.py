"""The checks of :class:`~acord_bench.scenarios.env.PaintingEnv`'s arguments, each a
``ValueError`` naming the argument and what it may be, before anything is built (a value
numpy or PyBullet would take and misuse, or refuse later with a message of its own)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from acord_bench.scenarios.arm_dynamics import ARM_MODES
from acord_bench.scenarios.env_spaces import ActionScale
from acord_bench.scenarios.waypoints import PASS_RULES

#: The longest episode an env is made for (as a scenario file's ``task.max_steps``).
MAX_STEPS = 100_000
#: The most waypoints the observation looks ahead.
MAX_LOOKAHEAD = 20
#: The env's defaults a sweep's plan checks a scenario against before any env is made: the
#: control period (s), the brush's start offset (m, in x and y, drawn per seed) and how long
#: the brush holds still before a protocol's painting policy moves it (s).
CONTROL_DT = 0.05
START_JITTER = 0.002
SETTLE_S = 1.0


def _whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_env_args(
    *,
    world: Any,
    world_kwargs: Any,
    render_mode: str | None,
    render_modes: Sequence[str],
    reference_speed: float | None,
    pass_radius_factor: float,
    reach_margin_mm: float,
    arm: str,
    arm_dynamics: Any,
    pass_rule: str,
    settle_s: float,
    control_dt: float,
    action_scale: ActionScale,
    lookahead: int,
    start_jitter: float,
    max_steps: int | None,
) -> None:
    """Raise a ``ValueError`` for the first argument the env cannot be made with."""
    if world is not None and (world_kwargs or render_mode == "human"):
        raise ValueError(
            "pass either world (an open PaintingWorld to borrow) or "
            "world_kwargs / render_mode='human', not both"
        )
    if world is not None and world.closed:
        raise ValueError("the PaintingWorld passed as world is closed")
    scale = action_scale.as_array().tolist()
    if not all(_number(v) and v > 0.0 for v in scale):
        raise ValueError(
            f"action_scale's rates must be positive finite numbers, got {action_scale}"
        )
    if reference_speed is not None and not (
        _number(reference_speed) and 0.0 < reference_speed <= action_scale.speed
    ):
        raise ValueError(
            f"reference_speed must be in (0, {action_scale.speed}] m/s, got {reference_speed}"
        )
    if not pass_radius_factor >= 1.0:
        raise ValueError(f"pass_radius_factor must be >= 1, got {pass_radius_factor}")
    if not reach_margin_mm >= 0.0:  # below each shape's tolerance: checked on reset
        raise ValueError(f"reach_margin_mm must be >= 0, got {reach_margin_mm}")
    if arm not in ARM_MODES:
        raise ValueError(f"arm must be one of {ARM_MODES}, got {arm!r}")
    if arm_dynamics and arm != "dynamic":
        raise ValueError("arm_dynamics is for arm='dynamic' only")
    if pass_rule not in PASS_RULES:
        raise ValueError(f"pass_rule must be one of {PASS_RULES}, got {pass_rule!r}")
    if not (_number(control_dt) and control_dt > 0.0):
        raise ValueError(f"control_dt must be a positive number of seconds, got {control_dt}")
    if not (_number(settle_s) and 0.0 <= settle_s <= MAX_STEPS * control_dt):
        raise ValueError(
            f"settle_s must be from 0 to {MAX_STEPS * control_dt:g} s (at most "
            f"{MAX_STEPS:,} steps), got {settle_s}"
        )
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"render_mode must be one of {list(render_modes)}, got {render_mode!r}")
    if not (_whole(lookahead) and 1 <= lookahead <= MAX_LOOKAHEAD):
        raise ValueError(
            f"lookahead must be a whole number of waypoints from 1 to {MAX_LOOKAHEAD}, "
            f"got {lookahead!r}"
        )
    if not (_number(start_jitter) and 0.0 <= start_jitter <= 0.01):
        raise ValueError(f"start_jitter must be from 0 to 0.01 m, got {start_jitter!r}")
    if max_steps is not None and not (_whole(max_steps) and 1 <= max_steps <= MAX_STEPS):
        raise ValueError(
            f"max_steps must be a whole number from 1 to {MAX_STEPS:,} (or None: the "
            f"scenario's), got {max_steps!r}"
        )


def action_array(action: Any) -> tuple[Any, str]:
    """``action`` as a new float64 array of shape (4,), or None and what is wrong with it
    (one sentence from "action"): masked entries, anything but numbers (text, truth values
    and complex numbers, which numpy would read as floats without a word), an object whose
    reading as numbers raises, or another shape (a (2, 2) or (1, 4) array is no action, not
    reshaped). Finiteness is the caller's own check. The one rule of what an action is, for
    the env's step and the rollout's check of a plug-in's action alike."""
    import numpy as np

    if action is None:  # np.asarray(None) is a 0-d array of an object: say what it was
        return None, "action is None (act must return four numbers)"
    if isinstance(action, np.ma.MaskedArray) and np.ma.is_masked(action):
        return None, f"action has masked entries ({action.tolist()})"
    try:
        given = np.asarray(action)
        if given.dtype.kind not in "fiuO":
            return None, f"action is not numeric (it holds {given.dtype} values)"
        if given.dtype.kind == "O" and any(x is None for x in given.ravel().tolist()):
            return None, f"action holds None ({given.tolist()}), not four numbers"
        # a copy even of a float64 array: a caller may keep it, and a controller may write
        # its next action into the array it returned
        arr = np.array(given, dtype=float)
    except Exception as exc:  # whatever an object raises when read as numbers
        return None, (
            f"action is not numeric ({type(action).__name__}: {type(exc).__name__}: {exc})"
        )
    if arr.shape != (4,):
        return None, f"action has shape {arr.shape}, expected (4,)"
    return arr, ""


def action_floats(action: Any) -> list[float]:
    """An action other than a (4,) float32 or float64 array (the env's fast path) as four
    floats, as :func:`action_array` reads it, or a ValueError saying why it is none."""
    arr, problem = action_array(action)
    if arr is None:
        raise ValueError(f"{problem}: an action is four numbers, shape (4,)")
    return arr.tolist()


__all__ = ["MAX_LOOKAHEAD", "MAX_STEPS", "action_array", "action_floats", "check_env_args"]
