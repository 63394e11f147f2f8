"""A record's scenario definition: the scenario's fields as JSON, whether made afresh or from
the process's cache of the few scenarios a worker runs, to the bit and the type."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.jsonable import to_jsonable
from acord_bench.rollout_definition import DEFINITIONS_KEPT, definition
from acord_bench.scenarios.shapes import Scenario, load_scenario

_CHANGES = st.fixed_dictionaries(
    {},
    optional={
        "name": st.sampled_from(["heart", "heart2", ""]),
        "closed": st.booleans(),
        "scale": st.sampled_from([1, 1.0, 0.5, 2, 2.0]),  # 1 is not 1.0 (-0.0 in the centre)
        "center_mm": st.sampled_from([(0.0, 0.0), (-0.0, 0.0), (0, 0), (1.5, -2.0)]),
        "rotation_deg": st.floats(-180, 180),
        "max_steps": st.integers(1, 3000),
        "description": st.text(max_size=8),
        "points_mm": st.sampled_from(["same", "moved", "negzero", "int"]),
    },
)


def _exact(value: Any) -> str:
    """A definition as text that tells 1 from 1.0 and -0.0 from 0.0."""
    return repr(value)


@settings(max_examples=80, deadline=None)
@given(changes=st.lists(_CHANGES, min_size=1, max_size=6))
def test_the_definition_is_the_scenarios_fields_whatever_came_before(changes) -> None:
    heart = load_scenario("heart")
    for change in changes:
        change = dict(change)
        points = change.pop("points_mm", "same")
        if points == "moved":
            change["points_mm"] = heart.points_mm + 1.0
        elif points == "negzero":
            change["points_mm"] = np.where(heart.points_mm == 0.0, -0.0, heart.points_mm)
        elif points == "int":
            change["points_mm"] = np.round(heart.points_mm).astype(int)
        scenario = dataclasses.replace(heart, **change)
        want = to_jsonable(dataclasses.asdict(scenario))
        got = definition(scenario)
        assert _exact(got) == _exact(want)
        got["name"] = "changed by its reader"  # each call's dict is its own
        got["points_mm"][0][0] = 1e9  # and each of its points, and its centre
        got["center_mm"][0] = 7.0
        assert _exact(definition(scenario)) == _exact(want)


def test_a_scenario_whose_points_change_in_place_is_defined_anew() -> None:
    scenario = load_scenario("heart")
    before = definition(scenario)
    scenario.points_mm[0, 0] += 1.0  # the array is the scenario's own, and writable
    after = definition(scenario)
    assert after != before and after == to_jsonable(dataclasses.asdict(scenario))


def test_a_subclass_and_many_scenarios() -> None:
    @dataclasses.dataclass(frozen=True)
    class Tilted(Scenario):
        tilt: float = 0.25

    tilted = Tilted(name="t", points_mm=np.zeros((2, 2)), closed=False)
    assert definition(tilted) == to_jsonable(dataclasses.asdict(tilted))
    heart = load_scenario("heart")
    for i in range(DEFINITIONS_KEPT + 5):  # more than the cache keeps: all still right
        scenario = dataclasses.replace(heart, max_steps=100 + i)
        assert definition(scenario)["max_steps"] == 100 + i
