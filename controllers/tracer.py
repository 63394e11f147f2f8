"""The scripted tracer: follows the waypoints at a fixed style (press depth and pitch).

It is the autonomous x-y policy that shared autonomy builds on, and the reference for what a
perfect style-holding controller paints.
"""

from __future__ import annotations

import math

import numpy as np

from acord_bench.controllers.base import Controller, InputKind, TaskInfo, UserInput
from acord_bench.scenarios.corners import CORNER_DEG, CORNER_PRECISION, CornerMemory, allclose2
from acord_bench.scenarios.env import ActionScale, observation_layout


class ScriptedTracer:
    """Proportional tracing of the next waypoint at ``speed``, holding ``press`` and ``pitch``.

    ``press`` is how far the bristle tip is pushed into the paper (m; negative holds the brush
    above it), ``pitch`` the brush tilt about its tip (rad). Before moving off it first settles
    onto the paper at the asked style, so the stroke does not start thin.
    """

    def __init__(
        self,
        press: float = 0.004,
        pitch: float = 0.0,
        *,
        speed: float = 0.04,
        style_gain: float = 8.0,
        action_scale: ActionScale = ActionScale(),
        lookahead: int = 2,
        control_dt: float = 0.05,
        corner_deg: float = CORNER_DEG,
        corner_precision: float = CORNER_PRECISION,
    ) -> None:
        self.press, self.pitch, self.speed = press, pitch, speed
        self.style_gain = style_gain
        self.scale = action_scale.as_array()
        self.layout = observation_layout(lookahead)
        self._tip = self.layout["tip_position"].start  # x, y, z of the tip
        self._pitch = self.layout["pitch"].start
        self.control_dt = control_dt
        self.corners = CornerMemory(corner_deg, corner_precision)
        self._settled = False

    def reset(self) -> None:
        self._settled = False
        self.corners.reset()

    def xy_velocity(self, obs: np.ndarray) -> np.ndarray:
        """The tracing velocity (m/s) toward the next waypoint.

        The task counts a waypoint reached a few mm before the tip is on it; at a sharp
        corner (a turn of more than ``corner_deg``) the tracer still goes all the way into
        the corner before turning, so the stroke keeps the corner instead of cutting it.
        """
        tip = obs[self._tip : self._tip + 2].astype(float)
        wps = obs[self.layout["waypoints"]].astype(float).reshape(-1, 2)
        aim = self.corners.aim(tip, tip + wps[0])
        if self.corners.holding:
            return self._toward(aim - tip, self.speed)
        rel = wps[0]
        # Slow down only when the next waypoint is the last one (identical lookahead points).
        last = allclose2(wps[0], wps[-1])
        if not last:
            return self._toward(rel, self.speed)
        return self._toward(rel, min(self.speed, 4.0 * _norm(rel)))

    def _toward(self, rel: np.ndarray, speed: float) -> np.ndarray:
        dist = _norm(rel)
        if dist < 1e-9:
            return np.zeros(2)
        # never overshoot the point within one control step
        step = min(speed, dist / self.control_dt)
        return np.array([float(rel[0]) / dist * step, float(rel[1]) / dist * step])

    def style_velocity(self, obs: np.ndarray, press: float, pitch: float) -> np.ndarray:
        """Height and pitch rates (m/s, rad/s) that bring the brush to ``press``/``pitch``."""
        return np.array(self._style_velocity(obs, press, pitch))

    def _style_velocity(self, obs: np.ndarray, press: float, pitch: float) -> tuple[float, float]:
        z = float(obs[self._tip + 2])
        cur_pitch = float(obs[self._pitch])
        return self.style_gain * (-press - z), self.style_gain * (pitch - cur_pitch)

    def act(self, obs: np.ndarray, move_xy: bool = True) -> np.ndarray:
        """The action; ``move_xy=False`` (the ``paper`` protocol, where the env moves x-y)
        leaves x and y at zero and skips the tracing."""
        style = self._style_velocity(obs, self.press, self.pitch)
        if not self._settled:
            z = float(obs[self._tip + 2])
            cur_pitch = float(obs[self._pitch])
            self._settled = abs(-self.press - z) < 5e-4 and abs(self.pitch - cur_pitch) < 0.02
        x, y = self.xy_velocity(obs).tolist() if self._settled and move_xy else (0.0, 0.0)
        scale = self.scale.tolist()
        # each v / s clipped as min(max(r, -1.0), 1.0) clips it (NaN and -0.0 pass)
        return np.array(
            [
                -1.0 if r < -1.0 else 1.0 if r > 1.0 else r
                for r in [v / s for v, s in zip((x, y, *style), scale, strict=True)]
            ],
            dtype=np.float32,
        )


def _norm(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a 1-D vector (the same dot product and square root)."""
    return math.sqrt(v.dot(v))


class TracerController(Controller):
    """The autonomous reference: traces at one fixed style and takes no user input."""

    name = "tracer"
    input_kind = InputKind.NONE
    version = "1"

    def __init__(
        self,
        style: str = "medium-upright",
        speed: float = 0.04,
        *,
        press: float | None = None,
        pitch: float | None = None,
    ) -> None:
        """Hold the preset ``style``, or the given ``press`` (m) and ``pitch`` (rad)."""
        super().__init__()
        self.style_name, self.speed = style, speed
        self.press, self.pitch = press, pitch
        self._tracer: ScriptedTracer | None = None

    def reset(self, task: TaskInfo, seed: int, choice: int | None = None) -> None:
        super().reset(task, seed, choice)
        style = task.styles.get(self.style_name)
        press = style.press if self.press is None else self.press
        pitch = style.pitch if self.pitch is None else self.pitch
        self._tracer = ScriptedTracer(
            press=press,
            pitch=pitch,
            speed=self.speed,
            action_scale=task.action_scale,
            lookahead=task.lookahead,
            control_dt=task.control_dt,
        )

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        assert self._tracer is not None and self.task is not None, "reset() before act()"
        return self._tracer.act(obs, move_xy=self.task.controls_xy)
