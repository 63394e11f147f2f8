"""Real time in a live session: the summary of a session's wall-clock stamps (its real-time
factor, worst step, late steps and whether it fell behind), and the pacing wrapper that keeps
the control rate, warns while the person is there and counts what it lost. The clock here is
a fake one, so nothing depends on this machine's speed."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from acord_bench.human.session import REAL_TIME, RealTime, RealTimeRule, real_time

DT = 0.05


def test_a_session_on_time_kept_real_time() -> None:
    stamps = [i * DT for i in range(200)]
    got = real_time(stamps, DT, 1.0)
    assert got.factor == pytest.approx(1.0)
    assert got.worst_step_s == pytest.approx(DT) and got.median_step_s == pytest.approx(DT)
    assert got.late_steps == 0 and not got.behind
    assert "kept real time" in got.line()


def test_one_step_over_twice_the_period_marks_the_session() -> None:
    stamps = [i * DT for i in range(200)]
    stamps[100:] = [t + 0.07 for t in stamps[100:]]  # one step of 120 ms
    got = real_time(stamps, DT, 1.0)
    assert got.factor is not None and got.factor > REAL_TIME.min_factor  # nearly real time...
    assert got.late_steps == 1 and got.behind  # ...but a person saw it stall
    assert got.worst_step_s == pytest.approx(0.12)
    assert "BEHIND" in got.line()


def test_a_session_slow_throughout_is_behind() -> None:
    got = real_time([i * 0.06 for i in range(100)], DT, 1.0)  # 60 ms a 50 ms step
    assert got.factor == pytest.approx(DT / 0.06)
    assert got.late_steps == 0 and got.behind


def test_speed_two_is_judged_against_its_own_period() -> None:
    half = [i * DT / 2 for i in range(100)]
    assert not real_time(half, DT, 2.0).behind
    assert real_time(half, DT, 2.0).factor == pytest.approx(2.0)
    assert real_time([i * DT for i in range(100)], DT, 2.0).behind  # 1x when 2x was asked


def test_an_unpaced_session_is_never_behind() -> None:
    got = real_time([0.0, 0.5, 0.6, 3.0], DT, math.inf)
    assert got.speed is None and not got.behind and got.late_steps == 0
    assert got.as_dict()["speed"] is None


def test_one_step_has_no_factor() -> None:
    got = real_time([1.0], DT, 1.0)
    assert got.factor is None and not got.behind and "n/a" in got.line()


@given(st.lists(st.floats(0.0, 0.099), min_size=1, max_size=300))
def test_steps_under_twice_the_period_are_never_late(gaps: list[float]) -> None:
    stamps = np.concatenate([[0.0], np.cumsum(gaps)])
    got = real_time(stamps.tolist(), DT, 1.0)
    assert got.late_steps == 0
    assert got.worst_step_s == pytest.approx(max(gaps))
    span = float(sum(gaps))
    if span > 0:
        assert got.factor is not None
        assert got.factor == pytest.approx(len(gaps) * DT / span)
        assert got.behind == (got.factor < REAL_TIME.min_factor)


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        assert s > 0
        self.now += s


class CostlyEnv(gym.Env):
    """An env whose step costs ``costs[i]`` seconds of the fake clock."""

    observation_space = gym.spaces.Box(-1, 1, (1,))
    action_space = gym.spaces.Box(-1, 1, (1,))
    control_dt = DT

    def __init__(self, clock: FakeClock, costs: list[float]) -> None:
        self.clock, self.costs, self.i = clock, costs, 0

    def reset(self, *, seed: int | None = None, options: Any = None):
        self.i = 0
        return np.zeros(1, np.float32), {}

    def step(self, action: Any):
        self.clock.now += self.costs[self.i]
        self.i += 1
        return np.zeros(1, np.float32), 0.0, self.i >= len(self.costs), False, {}


class Shown(gym.Wrapper):
    """A view: keeps what the pacing shows it."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.warnings: list[str] = []
        self.clocks: list[str] = []

    def warn(self, text: str) -> None:
        self.warnings.append(text)

    def clock(self, text: str) -> None:
        self.clocks.append(text)


def _run(
    costs: list[float], speed: float = 1.0, rule: RealTimeRule = REAL_TIME
) -> tuple[RealTime, Shown, list[str], FakeClock]:
    clock = FakeClock()
    view = Shown(CostlyEnv(clock, costs))
    console: list[str] = []
    paced = RealTime(
        view, speed=speed, rule=rule, warn=console.append, clock=clock, sleep=clock.sleep
    )
    paced.reset()
    done = False
    while not done:
        _, _, done, _, _ = paced.step(np.zeros(1))
    return paced, view, console, clock


def test_pacing_holds_each_step_to_the_control_period() -> None:
    paced, view, console, clock = _run([0.01] * 60)
    gaps = np.diff(paced.stamps)
    assert np.allclose(gaps, DT)  # the work took 10 ms, the wait the rest
    assert console == [] and paced.warnings == [] and not any(view.warnings)
    assert view.clocks and view.clocks[-1].startswith("t =")


def test_falling_behind_warns_once_on_the_console_and_in_the_window() -> None:
    costs = [0.01] * 40 + [0.15] * 5 + [0.01] * 60  # a stall of five 150 ms steps
    paced, view, console, _ = _run(costs)
    assert len(console) == 1 and "behind real time at t = " in console[0]
    assert paced.warnings == [pytest.approx(41 * DT)]  # when it happened, in session time
    assert view.warnings[0].startswith("BEHIND REAL TIME")
    assert view.warnings[-1] == ""  # cleared once it kept time again
    # no sprint to catch up: after the stall, the steps are one period apart again
    assert np.allclose(np.diff(paced.stamps)[50:], DT)


def test_unpaced_never_waits_nor_warns() -> None:
    paced, view, console, _ = _run([0.2] * 30, speed=math.inf)
    assert np.allclose(np.diff(paced.stamps), 0.2)
    assert console == [] and view.warnings == []
