"""``acord-bench perf``'s env-over-physics figure: its bare loop is the env step's own PyBullet
work (the same calls, replayed from the same start, end where the env ends), and its rows
print the targets of issue 38 beside the figures. No timing is asserted."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from acord_bench.evaluation import perf
from acord_bench.protocol import load_protocol
from acord_bench.scenarios.env import PaintingEnv


def _actions(steps: int) -> np.ndarray:
    # A press and a tilt that change over the episode, so the brush paints and the IK works.
    t = np.arange(steps)
    return np.stack(
        [np.zeros(steps), np.zeros(steps), 0.6 * np.sin(t / 9.0) - 0.3, 0.5 * np.cos(t / 13.0)],
        axis=1,
    )


@pytest.mark.parametrize("protocol", ["paper", "paper-dynamic"])
def test_the_bare_loop_is_the_steps_own_pybullet_work(protocol: str) -> None:
    before = {
        name: getattr(p, name)
        for name in ("calculateInverseKinematics", "stepSimulation", "getContactPoints")
    }
    env = PaintingEnv("heart", **load_protocol(protocol).env_kwargs())
    try:
        calls, steps = perf._record_physics(env, _actions(40), seed=0)
        assert steps == 40
        names = [fn.__name__ for fn, _, _ in calls]
        # Two IK passes a step, the collision query, and on the dynamic arm its physics.
        assert names.count("calculateInverseKinematics") == 2 * steps
        assert names.count("performCollisionDetection") == steps
        assert ("stepSimulation" in names) == (protocol == "paper-dynamic")
        joints = [
            s[0]
            for s in p.getJointStates(
                env.world.robot, list(range(7)), physicsClientId=env.world.client
            )
        ]
        # Replayed bare from the same reset, the calls leave the arm where the env left it.
        env.reset(seed=0)
        for fn, args, kwargs in calls:
            fn(*args, **kwargs)
        replayed = [
            s[0]
            for s in p.getJointStates(
                env.world.robot, list(range(7)), physicsClientId=env.world.client
            )
        ]
        assert replayed == joints
    finally:
        env.close()
    # The recorder put PyBullet back as it found it.
    assert all(getattr(p, name) is fn for name, fn in before.items())


def test_step_physics_reports_a_ratio_of_its_own_figures() -> None:
    out = perf.step_physics("paper", actions=_actions(30), repeats=1)
    assert out["steps"] == 30 and out["calls_per_step"] == 8.0
    assert out["env_us"] > 0.0 and out["ratio"] == out["physics_us"] / out["env_us"]


def test_the_table_prints_each_target_beside_its_figure() -> None:
    report = {
        "env_over_physics": 0.41,
        "dynamic_env_over_physics": 0.55,
        "physics": {
            arm: {"physics_us": 80.0, "calls_per_step": 8.0, "env_us": 190.0, "protocol": proto}
            for arm, proto in (("kinematic", "paper"), ("dynamic", "paper-dynamic"))
        },
        "consistency_ms": 3.9,
        "coverage_ms": 0.05,
    }
    lines = perf.table(report)  # a report of a few figures: the others "not measured"
    rows = {line.split(" | ")[0].lstrip("| "): line for line in lines[2:]}
    kinematic = rows["env step / its own PyBullet calls, kinematic arm"]
    assert "| 0.41 | >= 0.5 | missed |" in kinematic
    assert "80 us of PyBullet (8 calls) in a 190 us step, paper" in kinematic
    assert "| 0.55 | >= 0.5 | met |" in rows["env step / its own PyBullet calls, dynamic arm"]
    assert "| 3.90 | <= 5 | met |" in rows["consistency, ms per painting"]
    assert "| n/a | <= 1.3 | not measured |" in rows["worst sweep episode / env alone (same steps)"]
