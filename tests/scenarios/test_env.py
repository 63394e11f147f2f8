from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import acord_bench.scenarios  # noqa: F401  (registers the env id)
from acord_bench.controllers.tracer import ScriptedTracer
from acord_bench.scenarios import ENV_ID
from acord_bench.scenarios.env import FAILURE_REWARD, PaintingEnv


def _trace(env: PaintingEnv, seed: int, press: float = 0.004, steps: int | None = None):
    tracer = ScriptedTracer(press=press, action_scale=env.action_scale, lookahead=env.lookahead)
    obs, info = env.reset(seed=seed)
    n = 0
    done = False
    while not done and (steps is None or n < steps):
        obs, reward, terminated, truncated, info = env.step(tracer.act(obs))
        done = terminated or truncated
        n += 1
    return info, n


def test_check_env_passes():
    env = gym.make(ENV_ID, scenario="heart")
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_observation_layout_covers_observation():
    env = PaintingEnv("house")
    try:
        obs, _ = env.reset(seed=1)
        assert obs.shape == env.observation_space.shape
        assert env.layout["progress"].stop == obs.shape[0]
        # the first waypoint ahead is the second of the path, a few mm from the start
        rel = obs[env.layout["waypoints"]][:2]
        assert 0 < np.linalg.norm(rel) < 0.02
    finally:
        env.close()


def test_same_seed_same_canvas_and_different_seed_differs():
    env_a, env_b = PaintingEnv("heart"), PaintingEnv("heart")
    try:
        _trace(env_a, seed=3, steps=120)
        _trace(env_b, seed=3, steps=120)
        assert env_a.canvas.paint.any()
        assert np.array_equal(env_a.canvas.paint, env_b.canvas.paint)
        _trace(env_b, seed=4, steps=120)
        assert not np.array_equal(env_a.canvas.paint, env_b.canvas.paint)
    finally:
        env_a.close()
        env_b.close()


def test_tracer_completes_the_house_and_terminates_with_success():
    env = PaintingEnv("house")
    try:
        info, n = _trace(env, seed=0)
        assert info["success"] and info["failure"] is None
        assert n < env.max_steps
    finally:
        env.close()


def test_failure_terminates_with_its_reward():
    env = PaintingEnv("heart")
    try:
        env.reset(seed=0)
        # push the brush straight down: it leaves the workspace (pressed too deep)
        for _ in range(200):
            _, reward, terminated, truncated, info = env.step(np.array([0, 0, -1, 0], np.float32))
            if terminated:
                break
        assert terminated and not truncated
        assert info["failure"] is not None and reward == FAILURE_REWARD[info["failure"]]
    finally:
        env.close()


def test_truncation_is_not_termination():
    env = PaintingEnv("heart", max_steps=5)
    try:
        env.reset(seed=0)
        for _ in range(5):
            _, _, terminated, truncated, _ = env.step(np.zeros(4, np.float32))
        assert truncated and not terminated
    finally:
        env.close()


def test_lifted_brush_paints_nothing():
    env = PaintingEnv("heart")
    try:
        info, _ = _trace(env, seed=0, press=-0.003, steps=100)
        assert not env.canvas.paint.any()
    finally:
        env.close()


def test_non_finite_action_is_rejected():
    env = PaintingEnv("heart")
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array([np.nan, 0, 0, 0]))
    finally:
        env.close()


def test_random_scenario_changes_shape_each_reset_deterministically():
    env = PaintingEnv("random", paint=False)
    try:
        env.reset(seed=11)
        first = env.waypoints.copy()
        env.reset()
        assert not np.array_equal(first, env.waypoints)
        env.reset(seed=11)
        np.testing.assert_array_equal(first, env.waypoints)
        env.reset(options={"scenario": "house"})
        assert env.scenario.name == "house"
    finally:
        env.close()
