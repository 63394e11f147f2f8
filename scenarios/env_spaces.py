"""The painting MDP's spaces: what an action of +1 commands, the observation's named slices,
and the reward on each failure (:class:`~acord_bench.scenarios.env.PaintingEnv`; the
controllers and the policies read these without building an env).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "DEFAULT_ACTION_SCALE",
    "FAILURE_REWARD",
    "RANDOM_SCENARIO",
    "ActionScale",
    "observation_layout",
]

#: Scenario name that draws a new generated shape at every reset.
RANDOM_SCENARIO = "random"

#: Reward on each failure, after the paper's training code (-100 / -60 / -20).
FAILURE_REWARD = {
    "workspace": -100.0,
    "table_collision": -100.0,
    "self_collision": -100.0,
    "joint_limit": -60.0,
    "ik": -20.0,
}


@dataclass(frozen=True)
class ActionScale:
    """Physical rates that an action of +1 commands."""

    speed: float = 0.08  # m/s in x and in y
    height_rate: float = 0.02  # m/s
    pitch_rate: float = 0.5  # rad/s (joint 6 limits faster tilts during motion)

    def as_array(self) -> np.ndarray:
        return np.array([self.speed, self.speed, self.height_rate, self.pitch_rate])


#: The env's default scale (frozen: one instance serves every env).
DEFAULT_ACTION_SCALE = ActionScale()


def observation_layout(lookahead: int) -> dict[str, slice]:
    """Named slices of the observation vector, so controllers need no magic indices."""
    sizes = [
        ("tip_position", 3),
        ("pitch", 1),
        ("tip_velocity", 3),
        ("pitch_rate", 1),
        ("flange_position", 3),
        ("flange_quaternion", 4),
        ("waypoints", 2 * lookahead),
        ("previous_action", 4),
        ("progress", 1),
    ]
    out, start = {}, 0
    for name, n in sizes:
        out[name] = slice(start, start + n)
        start += n
    return out
