"""What the rollout takes of a controller's action: a copy, checked, whatever array the
controller hands back (``rollout._check_action``)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from acord_bench.controllers.base import Controller, InputKind, UserInput
from acord_bench.rollout import EpisodeSeeds, rollout, run_episode
from acord_bench.scenarios.env import PaintingEnv


class _OneBuffer(Controller):
    """Writes each step's action into the one array it returned last time."""

    name = "one-buffer"
    input_kind = InputKind.NONE

    def __init__(self, dtype: Any) -> None:
        super().__init__()
        self.buffer = np.zeros(4, dtype=dtype)
        self.calls = 0

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        self.calls += 1
        self.buffer[2] = -0.1 * self.calls
        return self.buffer


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_a_controller_reusing_its_array_gets_each_step_recorded(dtype: Any) -> None:
    env = PaintingEnv("heart", paint=False)
    try:
        record = rollout(env, _OneBuffer(dtype), seeds=EpisodeSeeds(env=0), max_steps=4)
    finally:
        env.close()
    recorded = record.trace["action"][:, 2].tolist()
    assert recorded == [float(dtype(-0.1 * i)) for i in range(1, 5)]


class _Float32Then(Controller):
    name = "float32-then"
    input_kind = InputKind.NONE

    def __init__(self, value: float) -> None:
        super().__init__()
        self.value, self.calls = value, 0

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        self.calls += 1
        if self.calls < 5:
            return np.array([0.5, 0.0, -0.5, 0.0], dtype=np.float32)
        return np.array([0.0, self.value, 0.0, 0.0], dtype=np.float32)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_a_float32_action_that_is_not_finite_ends_the_episode_as_the_controllers_failure(
    value: float,
) -> None:
    result = run_episode(_Float32Then(value), "heart", "steady", 0, env_kwargs={"max_steps": 20})
    assert result.scores["failure"].startswith("controller_error")
    assert "not finite" in result.scores["failure"]
    assert result.scores["steps"] == 4


def test_a_float32_action_reaches_a_wrapper_as_its_float64_copy(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A scored trace keeps no action: the painting env itself takes a float32 action as it
    is (it reads the same floats of it as of its float64 copy), a wrapper, which may compute
    with the array, its float64 copy, as a full trace gives every env; the same episode."""
    import gymnasium as gym

    from acord_bench.rollout_trace import SCORED

    env = PaintingEnv("heart", max_steps=30)
    given: list[str] = []
    step = env.step

    def spied(action: np.ndarray) -> Any:
        given.append(str(action.dtype))
        return step(action)

    monkeypatch.setattr(env, "step", spied)  # the instance's: type(env).step stays
    wrapped = gym.Wrapper(env)
    seeds = EpisodeSeeds(env=0)
    try:
        records = {}
        for record, target in ((SCORED, env), ("full", env), (SCORED, wrapped)):
            given.clear()
            done = rollout(target, _Float32Then(0.0), seeds=seeds, trace=record)
            records[record, target is env] = done
            assert set(given) == (
                {"float32"} if record == SCORED and target is env else {"float64"}
            )
    finally:
        env.close()
    plain, through = records[SCORED, True], records[SCORED, False]
    for key, column in plain.trace.items():
        assert column.tobytes() == through.trace[key].tobytes(), key
        assert column.tobytes() == records["full", True].trace[key].tobytes(), key
    assert plain.paint is not None and through.paint is not None
    assert np.array_equal(plain.paint, through.paint)


class _Unreadable:
    """An action whose conversion to numbers raises what numpy does not expect."""

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        raise RuntimeError("array conversion exploded")


class _Misbehaving(Controller):
    """A plug-in that gets one part of the controller API wrong (``fault``)."""

    name = "misbehaving"
    input_kind = InputKind.NONE

    def __init__(self, fault: str) -> None:
        super().__init__()
        self.fault = fault

    def menu(self) -> list[Any]:
        if self.fault == "menu raises":
            raise RuntimeError("menu broke")
        return [] if self.fault == "empty menu" else ["a", "b"]

    def act(self, obs: np.ndarray, user_input: UserInput) -> Any:
        return _Unreadable()


@pytest.mark.parametrize(
    ("fault", "says"),
    [
        ("action", "array conversion exploded"),
        ("kind", "input_kind 'telepathy' is not one of"),
        ("menu raises", "menu raised RuntimeError: menu broke"),
        ("empty menu", "its menu cannot be chosen from"),
        ("menu of strings", "its menu cannot be chosen from"),
    ],
)
def test_a_plug_in_that_gets_the_api_wrong_fails_its_episode_not_the_sweep(
    fault: str, says: str
) -> None:
    """Whatever a plug-in's action, input kind or menu raises, its episode ends as the
    controller's failure with the reason (a sweep records it once), never as a harness error
    that every later run tries again."""
    kind = "telepathy" if fault == "kind" else InputKind.MENU if "menu" in fault else "none"
    plug_in = type("Misbehaving", (_Misbehaving,), {"input_kind": kind})(fault)
    result = run_episode(plug_in, "heart", "steady", 0, env_kwargs={"max_steps": 20})
    failure = result.scores["failure"]
    assert failure.startswith("controller_error") and says in failure, failure
    assert result.scores["steps"] == 0


class _Diagnosing(Controller):
    """A plug-in whose diagnostics are one of a person's mistakes (``kind``)."""

    name = "diagnosing"
    input_kind = InputKind.NONE

    def __init__(self, kind: str) -> None:
        super().__init__()
        self.kind, self.calls = kind, 0

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        return np.zeros(4)

    def diagnostics(self) -> Any:
        self.calls += 1
        if self.kind == "raises":
            raise RuntimeError("diag broke")
        if self.kind == "a list":
            return [1.0, 2.0]
        return {"x": [0.0] * (self.calls % 3)}  # ragged: a different length each step


@pytest.mark.parametrize(
    ("kind", "says"),
    [
        ("raises", "diagnostics raised RuntimeError: diag broke"),
        ("a list", "diagnostics returned list, not a mapping"),
    ],
)
def test_a_plug_ins_broken_diagnostics_end_its_episode_with_the_reason(
    kind: str, says: str
) -> None:
    record = run_episode(_Diagnosing(kind), "heart", "steady", 0, env_kwargs={"max_steps": 20})
    assert record.failure is not None and says in record.failure, record.failure
    assert record.scores["failure"] == record.failure


def test_ragged_diagnostics_are_kept_as_they_came() -> None:
    """A diagnostic of a different length each step is kept, one entry a step, not a crash
    when the trace's columns are made."""
    record = run_episode(_Diagnosing("ragged"), "heart", "steady", 0, env_kwargs={"max_steps": 6})
    assert record.failure in (None, "timeout")
    assert [len(x) for x in record.trace["x"]] == [1, 2, 0, 1, 2, 0]


class _Gives(Controller):
    name = "gives"
    input_kind = InputKind.NONE

    def __init__(self, action: Any) -> None:
        super().__init__()
        self.action = action

    def act(self, obs: np.ndarray, user_input: UserInput) -> Any:
        return self.action


@pytest.mark.parametrize(
    ("action", "says"),
    [
        (["1", "0", "0", "0"], "not numeric (it holds <U1 values)"),
        (np.array([1j, 0, 0, 0]), "not numeric (it holds complex128 values)"),
        (np.array([True, False, True, False]), "not numeric (it holds bool values)"),
        (
            np.ma.masked_array([0.0, 0.0, 0.0, 0.0], [True, False, False, False]),
            "has masked entries",
        ),
        # not "shape ()" nor "not finite (nan)": what act returned
        (None, "action is None"),
        ([0.0, 0.0, None, 0.0], "action holds None"),
    ],
)
def test_an_action_that_only_reads_as_numbers_is_the_controllers_failure(
    action: Any, says: str
) -> None:
    """Text, truth values, complex numbers (their imaginary part dropped) and masked entries
    are not an action: numpy would read them as floats without a word."""
    record = run_episode(_Gives(action), "heart", "steady", 0, env_kwargs={"max_steps": 5})
    assert record.failure is not None and says in record.failure, record.failure
    assert record.steps == 0


@pytest.mark.parametrize(
    "action", [[0, 0, 0, 0], (0.1, 0.0, 0.0, 0.0), np.zeros(4, np.float16), np.zeros(4, int)]
)
def test_numbers_of_any_numeric_kind_are_an_action(action: Any) -> None:
    record = run_episode(_Gives(action), "heart", "steady", 0, env_kwargs={"max_steps": 5})
    assert record.failure == "timeout" and record.steps == 5
