"""Replays a recorded tip path: what another controller's x-y motion paints at a style of
one's choosing (``acord-bench unseen-report`` splits a consistency gap with it).

Not in the registry: it takes no user input and needs a recorded path to exist.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from acord_bench.controllers.base import Controller, InputKind, TaskInfo, UserInput
from acord_bench.controllers.tracer import ScriptedTracer


class PathReplayController(Controller):
    """Drives the tip through ``xy[i]`` (m) at step i, at ``style[i]`` (press m, pitch rad),
    as fast as the env's rates allow; after the recording ends it holds its last entries.

    Under the ``paper`` protocol the env moves x-y and only the style is replayed.
    """

    name = "path-replay"
    input_kind = InputKind.NONE

    def __init__(self, xy: npt.ArrayLike, style: npt.ArrayLike) -> None:
        super().__init__()
        self.xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        self.style = np.asarray(style, dtype=float).reshape(-1, 2)
        if len(self.xy) == 0 or len(self.xy) != len(self.style):
            raise ValueError(
                f"xy and style need the same, non-zero number of steps, got "
                f"{len(self.xy)} and {len(self.style)}"
            )
        self._step = 0
        self._tracer: ScriptedTracer | None = None

    def reset(self, task: TaskInfo, seed: int, choice: int | None = None) -> None:
        super().reset(task, seed, choice)
        self._step = 0
        # A gain of 1 / dt asks for each step's recorded style within that one step, so the
        # replay repeats the recording's wobble instead of smoothing it.
        self._tracer = ScriptedTracer(
            action_scale=task.action_scale,
            lookahead=task.lookahead,
            control_dt=task.control_dt,
            style_gain=1.0 / task.control_dt,
        )

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        assert self._tracer is not None and self.task is not None, "reset() before act()"
        i = min(self._step, len(self.xy) - 1)
        self._step += 1
        tip = obs[self.task.layout["tip_position"]][:2].astype(float)
        xy = (self.xy[i] - tip) / self.task.control_dt if self.task.controls_xy else np.zeros(2)
        press, pitch = self.style[i]
        velocity = np.concatenate([xy, self._tracer.style_velocity(obs, press, pitch)])
        return np.clip(velocity / self.task.action_scale.as_array(), -1.0, 1.0).astype(np.float32)
