"""The rollout's trace recorder keeps what appending each step's values key by key kept: every
column in step order, the columns in the order their keys first came, a key given twice in a
step twice, whatever keys the steps bring and however they change. A sweep's scored trace is
the full trace's scored columns to the bit, and gives the same scores."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.rollout import run_episode
from acord_bench.rollout_trace import PAINTING_FIELDS, Trace, painting_fields, painting_values

KEYS = st.sampled_from(["t", "reward", "belief", "alpha", "k", "user_noise", "choice"])
GROUP = st.lists(KEYS, max_size=3)
STEP = st.tuples(GROUP, GROUP, GROUP)


def _appended(
    painting: bool, steps: list[tuple[list[str], list[str], list[str]]]
) -> dict[str, list[Any]]:
    """The trace as the rollout kept it before: each value appended to its key's column."""
    rows: dict[str, list[Any]] = {}
    for n, (env_keys, mine, users) in enumerate(steps):
        entries = [("t", n), *((k, (n, "env", k)) for k in env_keys)]
        if painting:
            entries += [("intended_press", n + 0.1), ("intended_pitch", n + 0.2)]
        entries += [("input", (n, "input")), ("action", (n, "action")), ("reward", -n)]
        entries += [(k, (n, "controller", k)) for k in mine]
        entries += [(k, (n, "user", k)) for k in users]
        for key, value in entries:
            rows.setdefault(key, []).append(value)
    return rows


def _recorded(
    painting: bool, steps: list[tuple[list[str], list[str], list[str]]]
) -> dict[str, list[Any]]:
    trace = Trace(painting)
    for n, (env_keys, mine, users) in enumerate(steps):
        values: list[Any] = [n, *((n, "env", k) for k in env_keys)]
        values += [n + 0.1, n + 0.2] if painting else []
        values += [(n, "input"), (n, "action"), -n]
        values += [(n, "controller", k) for k in mine] + [(n, "user", k) for k in users]
        trace.add((tuple(env_keys), tuple(mine), tuple(users)), values)
    return trace.columns()


@given(
    painting=st.booleans(),
    layouts=st.lists(STEP, min_size=1, max_size=3),
    runs=st.lists(st.integers(1, 4), min_size=3, max_size=3),
)
@settings(max_examples=200, deadline=None)
def test_the_recorder_keeps_what_appending_key_by_key_kept(
    painting: bool, layouts: list[Any], runs: list[int]
) -> None:
    # a few runs of steps with the same keys (an episode's usual shape), then a change
    steps = [layout for layout, n in zip(layouts, runs, strict=False) for _ in range(n)]
    want, got = _appended(painting, steps), _recorded(painting, steps)
    assert list(got) == list(want)  # the columns' order too
    assert got == want


def test_no_step_no_column() -> None:
    assert Trace(True).columns() == {}


def test_the_painting_fields_are_named_in_their_order() -> None:
    info = {
        "tip_xy": np.array([0.1, -0.2]),
        "press": 0.3,
        "pitch": 0.4,
        "in_contact": True,
        "waypoint_index": 5,
    }
    assert tuple(painting_fields(info)) == PAINTING_FIELDS
    assert list(painting_fields(info).values()) == [0.1, -0.2, 0.3, 0.4, True, 5]


@pytest.mark.parametrize(
    "tip", [np.array([0.1, -0.2]), np.array([0.1, -0.2], dtype=np.float32), (0.1, -0.2)]
)
def test_a_tip_column_is_the_column_of_the_tips_own_numbers(tip: Any) -> None:
    # the env's float64 tip is read as two Python floats: the same float64 column as
    # numpy's scalars make; any other tip keeps its numbers' own type (float32 stays float32)
    info = {"tip_xy": tip, "press": 0.3, "pitch": 0.4, "in_contact": True, "waypoint_index": 5}
    trace = Trace(True, "scored")
    for _ in range(3):
        trace.add((PAINTING_FIELDS,), [*painting_values(info), 0.0, 0.0, np.zeros(2)])
    columns = {k: np.asarray(v) for k, v in trace.columns().items()}
    for key, i in (("tip_x", 0), ("tip_y", 1)):
        want = np.asarray([tip[i]] * 3)
        assert columns[key].dtype == want.dtype and columns[key].tobytes() == want.tobytes()


def test_timings_hold_every_part_of_the_loop() -> None:
    timings: dict[str, float] = {"setup": 1.0}
    record = run_episode(
        "tracer", "heart", "steps", 0, timings=timings, env_kwargs={"max_steps": 30}
    )
    assert record.steps == 30
    parts = ("setup", "user", "controller", "env", "record", "scoring")
    assert set(timings) == set(parts)
    assert timings["setup"] > 1.0  # added to what was there
    assert all(timings[part] > 0.0 for part in parts)
    assert sum(timings[part] for part in ("user", "controller", "env")) <= record.wall_time_s


def test_a_trace_is_full_or_scored() -> None:
    with pytest.raises(ValueError, match="full, scored; got 'lean'"):
        Trace(True, "lean")


def test_steps_that_give_too_few_values_are_refused() -> None:
    trace = Trace(False)
    trace.add(((), (), ()), [0.0, "input", "action"])  # no reward
    with pytest.raises(ValueError, match="3 values for 4 keys"):
        trace.columns()


@pytest.mark.parametrize(
    ("controller", "scenario", "user"),
    [
        ("acord", "heart", "steps"),
        ("shared_autonomy", "house", "noisy-sweep"),
        # hand-free users: a scored episode forgoes their percepts, a full one reads them
        ("tracer", "heart", "steps"),
        ("library", "house", "noisy-sweep"),
    ],
)
def test_the_scored_trace_is_the_full_traces_scored_columns(
    controller: str, scenario: str, user: str
) -> None:
    kwargs: dict[str, Any] = {"env_kwargs": {"max_steps": 60}}
    full = run_episode(controller, scenario, user, 3, **kwargs)
    scored = run_episode(controller, scenario, user, 3, trace="scored", **kwargs)
    assert list(scored.trace) == [*PAINTING_FIELDS, "intended_press", "intended_pitch", "input"]
    for key, column in scored.trace.items():
        assert column.dtype == full.trace[key].dtype and column.shape == full.trace[key].shape
        assert column.tobytes() == full.trace[key].tobytes(), key
    assert set(full.trace) > set(scored.trace)  # diagnostics, t, action, reward

    def timeless(scores: dict[str, Any]) -> str:
        return repr({k: v for k, v in scores.items() if k != "wall_time_s"})

    assert timeless(scored.scores) == timeless(full.scores)
    assert scored.paint is not None and full.paint is not None
    assert np.array_equal(scored.paint, full.paint)


def test_a_scored_trace_asks_for_no_diagnostics() -> None:
    from acord_bench.controllers.tracer import TracerController

    class Asked(TracerController):
        asked = 0

        def diagnostics(self) -> dict[str, float | list[float]]:
            Asked.asked += 1
            return {"asked": float(Asked.asked)}

    kwargs: dict[str, Any] = {"env_kwargs": {"max_steps": 12}}
    scored = run_episode(Asked(), "heart", "steady", 0, trace="scored", **kwargs)
    assert Asked.asked == 0 and "asked" not in scored.trace
    full = run_episode(Asked(), "heart", "steady", 0, **kwargs)
    assert Asked.asked == full.steps == 12
    assert full.trace["asked"].tolist() == [float(n) for n in range(1, 13)]
