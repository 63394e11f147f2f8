"""What shared autonomy's reset reads of its task, made once per task: the goals, the style
axes, the joystick's rates and the goal transition matrix
(:class:`~acord_bench.controllers.shared_autonomy.SharedAutonomyController` keeps them)."""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from acord_bench.scenarios.env import ActionScale, observation_layout
from acord_bench.scenarios.styles import StyleSpace

__all__ = ["TaskConstants", "task_constants", "transition_matrix"]


def transition_matrix(n: int, leave: float) -> np.ndarray:
    """Row-stochastic goal transitions: stay with ``1 - leave``, spread the rest evenly."""
    if n == 1:
        return np.ones((1, 1))
    # Beyond (n-1)/n leaving would make staying less likely than any single switch.
    leave = min(max(leave, 0.0), (n - 1) / n)
    t = np.full((n, n), leave / (n - 1))
    np.fill_diagonal(t, 1.0 - leave)
    return t


class TaskConstants(NamedTuple):
    """What a reset reads of its task (and the controller's switch rate), as it reads it:
    the goals (normalised presets) and their pairs, the style axes' low ends and spans, the
    action's x-y units, the control step, the joystick's unit rates, the transition matrix
    and its transpose, and where the observation holds the tip height and the pitch."""

    goals: np.ndarray
    goal_pairs: tuple[tuple[float, float], ...]
    low: tuple[float, float]
    span: tuple[float, float]
    xy_scale: tuple[float, float]
    dt: float
    unit_rate: np.ndarray
    rate_pair: tuple[float, float]
    transition: np.ndarray
    transition_t: np.ndarray
    z_at: int
    pitch_at: int


@lru_cache(maxsize=16)
def task_constants(
    styles: StyleSpace, action_scale: ActionScale, lookahead: int, dt: float, switch_rate: float
) -> TaskConstants:
    """:class:`TaskConstants` of a task, made once per task (styles, action scale,
    lookahead, control step: all frozen, compared by value) and switch rate; the arrays
    read-only, as every controller of that task shares them."""
    goals = styles.normalise(styles.preset_array())
    low = (float(styles.press_range[0]), float(styles.pitch_range[0]))
    span = (float(styles.press_range[1]) - low[0], float(styles.pitch_range[1]) - low[1])
    scale = action_scale.as_array()
    spans = np.array(
        [
            styles.press_range[1] - styles.press_range[0],
            styles.pitch_range[1] - styles.pitch_range[0],
        ]
    )
    unit_rate = np.array([action_scale.height_rate, action_scale.pitch_rate]) / spans
    transition = transition_matrix(len(goals), switch_rate * dt)
    for array in (goals, unit_rate, transition):
        array.flags.writeable = False
    layout = observation_layout(lookahead)
    return TaskConstants(
        goals,
        tuple((float(g[0]), float(g[1])) for g in goals),
        low,
        span,
        (float(scale[0]), float(scale[1])),
        dt,
        unit_rate,
        (float(unit_rate[0]), float(unit_rate[1])),
        transition,
        transition.T,  # the same view as .T, made once
        layout["tip_position"].start + 2,
        layout["pitch"].start,
    )
