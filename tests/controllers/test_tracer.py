"""The scripted tracer on plain floats (issue 38): its actions and tracing velocities are the
array code's to the bit, on any observation along a walk that remembers, holds and lets go
of corners, under both protocols."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.controllers.tracer import ScriptedTracer
from acord_bench.scenarios.corners import CornerMemory, allclose2
from acord_bench.scenarios.env import ActionScale, observation_layout

LAYOUT = observation_layout(2)
SIZE = LAYOUT["progress"].stop


class _ArrayTracer:
    """ScriptedTracer.act as it was written on arrays (before issue 38)."""

    def __init__(self, press: float, pitch: float, speed: float) -> None:
        self.press, self.pitch, self.speed = press, pitch, speed
        self.style_gain, self.control_dt = 8.0, 0.05
        self.scale = ActionScale().as_array()
        self.corners = CornerMemory()
        self._tip, self._pitch = LAYOUT["tip_position"].start, LAYOUT["pitch"].start
        self._settled = False

    def xy_velocity(self, obs: np.ndarray) -> np.ndarray:
        tip = obs[self._tip : self._tip + 2].astype(float)
        wps = obs[LAYOUT["waypoints"]].astype(float).reshape(-1, 2)
        aim = self.corners.aim(tip, tip + wps[0])
        if self.corners.holding:
            return self._toward(aim - tip, self.speed)
        rel = wps[0]
        if not allclose2(wps[0], wps[-1]):
            return self._toward(rel, self.speed)
        return self._toward(rel, min(self.speed, 4.0 * math.sqrt(rel.dot(rel))))

    def _toward(self, rel: np.ndarray, speed: float) -> np.ndarray:
        dist = math.sqrt(rel.dot(rel))
        if dist < 1e-9:
            return np.zeros(2)
        step = min(speed, dist / self.control_dt)
        return np.array([float(rel[0]) / dist * step, float(rel[1]) / dist * step])

    def act(self, obs: np.ndarray, move_xy: bool) -> np.ndarray:
        z, cur_pitch = float(obs[self._tip + 2]), float(obs[self._pitch])
        style = (self.style_gain * (-self.press - z), self.style_gain * (self.pitch - cur_pitch))
        if not self._settled:
            self._settled = abs(-self.press - z) < 5e-4 and abs(self.pitch - cur_pitch) < 0.02
        x, y = self.xy_velocity(obs).tolist() if self._settled and move_xy else (0.0, 0.0)
        velocity = np.array([x, y, *style]) / self.scale
        return np.clip(velocity, -1.0, 1.0).astype(np.float32)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    move_xy=st.booleans(),
    press=st.sampled_from([0.004, 0.006, -0.002]),
    pitch=st.sampled_from([0.0, 0.3]),
)
def test_the_tracer_on_floats_acts_as_the_array_tracer(
    seed: int, move_xy: bool, press: float, pitch: float, numpy_adds_a_dot_plainly: None
) -> None:
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.uniform(-0.01, 0.01, size=(30, 2)), axis=0)
    path[-3:] = path[-3]  # the last waypoint repeated, as the env shows the end of a path
    tracer, reference = ScriptedTracer(press, pitch), _ArrayTracer(press, pitch, 0.04)
    tip, index, state = np.zeros(3), 0, rng.uniform(-0.01, 0.01, 4)
    for _ in range(150):
        if index < 27 and np.linalg.norm(path[index] - tip[:2]) < rng.uniform(0.0, 0.006):
            index += 1
        obs = rng.normal(0.0, 0.01, SIZE).astype(np.float32)
        obs[LAYOUT["tip_position"]] = tip
        obs[LAYOUT["pitch"]] = state[0]
        obs[LAYOUT["waypoints"]] = (path[index : index + 2] - tip[:2]).reshape(-1)
        if rng.uniform() < 0.05:  # on the waypoint itself
            obs[LAYOUT["waypoints"]] = 0.0
        assert _same(tracer.act(obs, move_xy), reference.act(obs, move_xy))
        assert tracer._settled == reference._settled
        step = tracer.xy_velocity(obs)  # a second look (the corner memory moves on in both)
        assert _same(step, reference.xy_velocity(obs))
        assert tracer.xy_values(obs) == tuple(reference.xy_velocity(obs).tolist())
        tip[:2] += 0.05 * step + rng.normal(0.0, 0.0003, 2)
        tip[2] = rng.choice([-press, -press + 1e-4, 0.003])
        state[0] = rng.choice([pitch, pitch + 0.001, 0.5])
