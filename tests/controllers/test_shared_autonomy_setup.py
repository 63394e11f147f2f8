"""Shared autonomy's reset reads its task's constants once per task (issue 38: a sweep makes
its controller afresh every episode): a controller of another task or switch rate gets that
task's own, the shared arrays cannot be written, and a compiled step made before is copied as
it was made, so a controller after another acts as the first one did, to the bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from acord_bench.controllers.base import TaskInfo
from acord_bench.controllers.shared_autonomy import SharedAutonomyController
from acord_bench.controllers.shared_autonomy_task import transition_matrix
from acord_bench.scenarios.env import ActionScale, observation_layout
from acord_bench.scenarios.styles import load_styles

STYLES = load_styles()


def _task(control_dt: float = 0.05, lookahead: int = 2) -> TaskInfo:
    waypoints = np.array([[0.6, 0.0], [0.65, 0.02], [0.7, 0.0]])
    return TaskInfo("toy", waypoints, ActionScale(), control_dt, lookahead, STYLES)


def _obs(step: int, lookahead: int = 2) -> np.ndarray:
    layout = observation_layout(lookahead)
    obs = np.zeros(layout["progress"].stop)
    obs[layout["tip_position"]] = [0.65, 0.0, -0.002 - 0.0001 * (step % 7)]
    obs[layout["pitch"]] = 0.05 * (step % 5)
    obs[layout["waypoints"]] = np.tile([0.01, 0.004], lookahead)
    return obs


def _episode(controller: SharedAutonomyController, task: TaskInfo) -> bytes:
    controller.reset(task, seed=0)
    out = []
    for i in range(40):
        joystick = np.array([np.sin(0.3 * i), np.cos(0.2 * i)])
        out.append(controller.act(_obs(i, task.lookahead), joystick))
    return np.array(out).tobytes() + controller.belief.tobytes()


def test_each_task_and_switch_rate_gets_its_own_constants() -> None:
    a, b = SharedAutonomyController(), SharedAutonomyController(switch_rate=0.3)
    a.reset(_task(), seed=0)
    b.reset(_task(), seed=0)
    assert np.array_equal(a._transition, transition_matrix(6, 0.1 * 0.05))
    assert np.array_equal(b._transition, transition_matrix(6, 0.3 * 0.05))
    a.reset(_task(control_dt=0.1), seed=0)
    assert a._dt == 0.1
    assert np.array_equal(a._transition, transition_matrix(6, 0.1 * 0.1))
    a.reset(_task(lookahead=3), seed=0)
    assert a._pitch_at == observation_layout(3)["pitch"].start
    with pytest.raises(ValueError, match="read-only"):
        a._goals[0, 0] = 1.0
    rates = np.array([ActionScale().height_rate, ActionScale().pitch_rate])
    press, pitch = STYLES.press_range, STYLES.pitch_range
    spans = np.array([press[1] - press[0], pitch[1] - pitch[0]])
    assert a._unit_rate.tobytes() == (rates / spans).tobytes()


@pytest.mark.parametrize("alpha", [0.5, 0.0, -0.0, 1.0])
def test_a_controller_after_another_acts_as_the_first_to_the_bit(alpha: float) -> None:
    pytest.importorskip("acord_bench.controllers.shared_autonomy_kernels")
    task = _task()
    first = _episode(SharedAutonomyController(alpha=alpha), task)
    other = SharedAutonomyController(alpha=alpha)
    _episode(other, dataclasses.replace(task, control_dt=0.05))  # the same constants
    again = SharedAutonomyController(alpha=alpha)
    assert _episode(again, task) == first
    # two living controllers never share their state
    if other._step is not None and again._step is not None:
        assert other._step.state is not again._step.state
