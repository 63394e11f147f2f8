"""An acord-bench controller from outside the repository: style by joystick, no assistance.

The x-y tracing is autonomous; the user's joystick drives the brush's height and pitch
directly (shared autonomy with alpha = 1, i.e. plain teleoperation of the style). It is the
"no assistance" reference to compare shared autonomy's assistance against.
"""

from __future__ import annotations

import numpy as np

from acord_bench.controllers.base import Controller, InputKind, TaskInfo, UserInput
from acord_bench.controllers.tracer import ScriptedTracer


class DirectJoystick(Controller):
    name = "direct_joystick"
    input_kind = InputKind.JOYSTICK
    version = "1"

    def __init__(self, speed: float = 0.04) -> None:
        super().__init__()
        self.speed = speed

    def reset(self, task: TaskInfo, seed: int, choice: int | None = None) -> None:
        super().reset(task, seed, choice)
        self.tracer = ScriptedTracer(
            speed=self.speed, action_scale=task.action_scale, lookahead=task.lookahead
        )
        self.xy_scale = task.action_scale.as_array()[:2]

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        stick = np.zeros(2) if user_input is None else np.clip(user_input, -1.0, 1.0)
        xy = self.tracer.xy_velocity(obs) / self.xy_scale
        # joystick axis 0 presses in (+), which lowers the tip (-z)
        return np.clip(np.array([xy[0], xy[1], -stick[0], stick[1]]), -1.0, 1.0)
