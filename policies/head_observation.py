"""What a painting policy's network sees of the painting observation: its scale, and the
entries the head reads (the command applied last, the way to the next waypoint).

Part of the policy head (:mod:`acord_bench.policies.head`). No torch and no training library
here.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from acord_bench.scenarios.env import observation_layout

__all__ = [
    "LOOKAHEAD",
    "observation_scale",
    "previous_action",
    "layout",
    "scale_observation",
    "unit_xy",
    "waypoint_direction",
]

#: Waypoints ahead in the painting policies' observation.
LOOKAHEAD = 2


@cache
def layout() -> dict[str, slice]:
    """The painting observation's named slices at :data:`LOOKAHEAD` (made once: the head reads
    them every control step). Treat it as read-only."""
    return observation_layout(LOOKAHEAD)


def observation_scale(lookahead: int = LOOKAHEAD) -> np.ndarray:
    """Per-entry factors that bring the painting observation to order-one numbers.

    Tip height and waypoint offsets are millimetres that matter; velocities are a few cm/s.
    """
    named = observation_layout(lookahead)
    scale = np.ones(named["progress"].stop, dtype=np.float32)
    scale[named["tip_position"]] = [1.0, 1.0, 100.0]  # height: 1 cm -> 1
    scale[named["tip_velocity"]] = [10.0, 10.0, 50.0]
    scale[named["waypoints"]] = 50.0  # 2 cm -> 1
    return scale


def scale_observation(obs: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """The network input for a raw :class:`~acord_bench.scenarios.env.PaintingEnv`
    observation."""
    factors = observation_scale() if scale is None else scale
    return (np.asarray(obs, dtype=np.float32) * factors).astype(np.float32)


def previous_action(observation: np.ndarray) -> np.ndarray:
    """The command the env applied last, as the painting observation reports it."""
    return np.asarray(observation, dtype=np.float32)[layout()["previous_action"]]


def waypoint_direction(observation: np.ndarray) -> np.ndarray | None:
    """Unit x-y vector from the brush to the next waypoint, read from a painting observation
    (raw or scaled: only the direction of its first waypoint offset is used); ``None`` on the
    waypoint itself."""
    rel = np.asarray(observation, dtype=np.float64).reshape(-1)[layout()["waypoints"]][:2]
    direction = unit_xy(float(rel[0]), float(rel[1]))
    return None if direction is None else np.array(direction)


def unit_xy(x: float, y: float) -> tuple[float, float] | None:
    """``(x, y) / |(x, y)|`` in float64 (the length by ``np.hypot``, as numpy's own vector
    code; ``math.hypot`` may differ in the last bit); ``None`` shorter than 1e-12."""
    dist = float(np.hypot(x, y))
    return None if dist < 1e-12 else (x / dist, y / dist)
