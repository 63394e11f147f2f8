"""The scripted tracer: follows the waypoints at a fixed style (press depth and pitch).

It is the autonomous x-y policy that shared autonomy builds on, and the reference for what a
perfect style-holding controller paints.
"""

from __future__ import annotations

import math
from functools import lru_cache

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
        self.layout = dict(_layout(lookahead))  # its own (the slices are immutable)
        self._tip = self.layout["tip_position"].start  # x, y, z of the tip
        self._pitch = self.layout["pitch"].start
        # the first and the last waypoint offsets' x entries
        waypoints = self.layout["waypoints"]
        self._first, self._last = waypoints.start, waypoints.stop - 2
        # act's: the scale's four factors as floats, with the scale array they were read from
        self._factors = (self.scale, tuple(self.scale.tolist()))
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
        return np.array(self.xy_values(obs))

    def xy_values(self, obs: np.ndarray) -> tuple[float, float]:
        """:meth:`xy_velocity` as two floats (the same values; no array made). The entries
        are read as Python floats (their values exactly, as ``astype(float)`` reads them)
        and each step is the array code's IEEE operations in its order."""
        t, w = self._tip, self._first
        if type(obs) is not np.ndarray:
            obs = np.asarray(obs)  # read entry by entry below, as item reads them
        item = obs.item
        tx, ty = float(item(t)), float(item(t + 1))
        r0, r1 = float(item(w)), float(item(w + 1))
        corners = self.corners
        if corners.steer(tx, ty, tx + r0, ty + r1):  # corners.aim's, without its array
            ax, ay = corners.aimed()
            return self._toward(ax - tx, ay - ty, self.speed)
        # Slow down only when the next waypoint is the last one (identical lookahead points).
        last = self._last
        if not allclose2((r0, r1), (float(item(last)), float(item(last + 1)))):
            return self._toward(r0, r1, self.speed)
        return self._toward(r0, r1, min(self.speed, 4.0 * _norm(r0, r1)))

    def _toward(self, r0: float, r1: float, speed: float) -> tuple[float, float]:
        dist = _norm(r0, r1)
        if dist < 1e-9:
            return 0.0, 0.0
        # never overshoot the point within one control step
        step = min(speed, dist / self.control_dt)
        return r0 / dist * step, r1 / dist * step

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
        if type(obs) is np.ndarray:  # its entries as floats (float() of each, as item reads)
            z, cur_pitch = obs.item(self._tip + 2), obs.item(self._pitch)
        else:
            z, cur_pitch = float(obs[self._tip + 2]), float(obs[self._pitch])
        press, pitch, gain = self.press, self.pitch, self.style_gain
        v2, v3 = gain * (-press - z), gain * (pitch - cur_pitch)  # _style_velocity's
        if not self._settled:
            self._settled = abs(-press - z) < 5e-4 and abs(pitch - cur_pitch) < 0.02
        v0, v1 = self.xy_values(obs) if self._settled and move_xy else (0.0, 0.0)
        scale, factors = self._factors
        if scale is not self.scale:  # a scale set since
            factors = tuple(self.scale.tolist())
            self._factors = (self.scale, factors)
        s0, s1, s2, s3 = factors
        r0, r1, r2, r3 = v0 / s0, v1 / s1, v2 / s2, v3 / s3
        # each v / s clipped as min(max(r, -1.0), 1.0) clips it (NaN and -0.0 pass)
        return np.array(
            [
                -1.0 if r0 < -1.0 else 1.0 if r0 > 1.0 else r0,
                -1.0 if r1 < -1.0 else 1.0 if r1 > 1.0 else r1,
                -1.0 if r2 < -1.0 else 1.0 if r2 > 1.0 else r2,
                -1.0 if r3 < -1.0 else 1.0 if r3 > 1.0 else r3,
            ],
            dtype=np.float32,
        )


@lru_cache(maxsize=8)
def _layout(lookahead: int) -> dict[str, slice]:
    """:func:`observation_layout`, made once per lookahead (a controller of a sweep is made,
    and makes its tracer, afresh every episode); never handed out, only copied."""
    return observation_layout(lookahead)


def _norm(x: float, y: float) -> float:
    """``np.linalg.norm`` of a 2-vector: the square root of its dot product with itself
    (numpy's dot of two 2-vectors to the bit, as :mod:`~acord_bench.scenarios.corners`
    holds it)."""
    return math.sqrt(x * x + y * y)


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
        self._move_xy = True  # the task's controls_xy, read at reset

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
        self._move_xy = bool(task.controls_xy)

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        tracer = self._tracer
        assert tracer is not None, "reset() before act()"
        return tracer.act(obs, self._move_xy)
