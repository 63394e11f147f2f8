"""The per-process layout cache: a scenario's path, waypoints, template raster and waypoint
tables are the same bits a fresh computation gives, and every env gets its own copies."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.errors import ConfigFileError
from acord_bench.scenarios.canvas import Canvas
from acord_bench.scenarios.env_layout import scenario_layout
from acord_bench.scenarios.raster import stroke_polyline
from acord_bench.scenarios.shapes import Scenario, builtin_scenarios, load_scenario, random_scenario
from acord_bench.scenarios.waypoints import PASS_RULES, WaypointTracker, pass_normals

PAPER = (0.47, 0.0)


def _fresh(scenario: Scenario, canvas: Canvas) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the env computed for every episode before the cache."""
    path = scenario.path_xy(PAPER)
    template = np.zeros_like(canvas.paint)
    stroke_polyline(
        template,
        canvas.world_to_pixel(path),
        scenario.template_width_mm / 2000.0 / canvas.resolution,
        closed=False,
    )
    return path, scenario.waypoints_xy(PAPER), template


def _assert_same_bits(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype == b.dtype and a.shape == b.shape
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("name", builtin_scenarios())
def test_builtin_layout_is_the_fresh_computation(name: str) -> None:
    scenario = load_scenario(name)
    canvas = Canvas(center_xy=PAPER, size_m=(0.28, 0.36))
    for _ in range(2):  # the first computes, the second reads the cache
        layout = scenario_layout(scenario, PAPER, canvas)
        for got, want in zip(
            (layout.path, layout.waypoints, layout.template), _fresh(scenario, canvas)
        ):
            _assert_same_bits(got, want)


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    resolution=st.sampled_from([0.0005, 0.001, 0.00073]),
    width_mm=st.floats(0.5, 4.0),
)
def test_random_layout_is_the_fresh_computation(seed: int, resolution: float, width_mm: float):
    scenario = dataclasses.replace(
        random_scenario(np.random.default_rng(seed)), template_width_mm=width_mm
    )
    canvas = Canvas(center_xy=PAPER, size_m=(0.3, 0.4), resolution=resolution)
    for _ in range(2):
        layout = scenario_layout(scenario, PAPER, canvas)
        for got, want in zip(
            (layout.path, layout.waypoints, layout.template), _fresh(scenario, canvas)
        ):
            _assert_same_bits(got, want)


def test_each_layout_is_its_own_copy() -> None:
    scenario = load_scenario("heart")
    canvas = Canvas(center_xy=PAPER, size_m=(0.28, 0.36))
    first = scenario_layout(scenario, PAPER, canvas)
    for array in (first.path, first.waypoints, first.template):
        assert array.flags.writeable
    first.path[:] = 0.0
    first.waypoints[:] = 0.0
    first.template[:] = True
    second = scenario_layout(scenario, PAPER, canvas)
    for got, want in zip(
        (second.path, second.waypoints, second.template), _fresh(scenario, canvas)
    ):
        _assert_same_bits(got, want)


def test_a_changed_scenario_gets_its_own_layout() -> None:
    heart = load_scenario("heart")
    canvas = Canvas(center_xy=PAPER, size_m=(0.28, 0.36))
    moved = dataclasses.replace(heart, center_mm=(heart.center_mm[0] + 5.0, heart.center_mm[1]))
    wider = dataclasses.replace(heart, template_width_mm=3.0)
    for scenario in (heart, moved, wider, heart):
        layout = scenario_layout(scenario, PAPER, canvas)
        for got, want in zip(
            (layout.path, layout.waypoints, layout.template), _fresh(scenario, canvas)
        ):
            _assert_same_bits(got, want)


def test_a_scenario_subclass_is_laid_out_its_own_way() -> None:
    class Shifted(Scenario):
        def path_xy(self, paper_center: tuple[float, float]) -> np.ndarray:
            return super().path_xy(paper_center) + 0.001

    heart = load_scenario("heart")
    shifted = Shifted(**{f.name: getattr(heart, f.name) for f in dataclasses.fields(heart)})
    canvas = Canvas(center_xy=PAPER, size_m=(0.28, 0.36))
    scenario_layout(heart, PAPER, canvas)
    layout = scenario_layout(shifted, PAPER, canvas)
    _assert_same_bits(layout.path, heart.path_xy(PAPER) + 0.001)


def _fresh_tables(waypoints: np.ndarray, tolerance: float, rule: str) -> dict[str, object]:
    """The tracker's tables as its constructor computed them before the cache."""
    seg = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    normals = pass_normals(waypoints, rule)
    cells: dict[tuple[int, int], list[tuple[int, float, float]]] = {}
    for i, (x, y) in enumerate(waypoints.tolist()):
        key = (math.floor(x / (2.0 * tolerance)), math.floor(y / (2.0 * tolerance)))
        cells.setdefault(key, []).append((i, x, y))
    return {
        "points": [(float(x), float(y)) for x, y in waypoints],
        "arc": np.concatenate([[0.0], np.cumsum(seg)]).tolist(),
        "normals": normals,
        "cells": cells,
    }


@pytest.mark.parametrize("rule", PASS_RULES)
def test_tracker_tables_are_the_fresh_computation(rule: str) -> None:
    waypoints = load_scenario("heart").waypoints_xy(PAPER)
    for _ in range(2):
        tracker = WaypointTracker(waypoints, 0.004, rule)
        want = _fresh_tables(waypoints, 0.004, rule)
        assert tracker.points == want["points"]
        assert tracker.arc == want["arc"]
        _assert_same_bits(tracker.normals, want["normals"])  # type: ignore[arg-type]
        assert {k: list(v) for k, v in tracker._cells.items()} == want["cells"]


def test_trackers_on_one_path_keep_their_own_state() -> None:
    waypoints = load_scenario("house").waypoints_xy(PAPER)
    first = WaypointTracker(waypoints, 0.004, "capped-bisector")
    first.start()
    for x, y in waypoints[:20]:
        first.update(float(x), float(y))
    first.normals[:] = 0.0
    first.points[0] = (9.0, 9.0)
    second = WaypointTracker(waypoints, 0.004, "capped-bisector")
    second.start()
    assert second.index == 1 and second.n_reached == 1
    _assert_same_bits(second.normals, pass_normals(waypoints, "capped-bisector"))
    assert second.points[0] == (float(waypoints[0, 0]), float(waypoints[0, 1]))
    # and the second follows the path as the first did
    for x, y in waypoints[:20]:
        second.update(float(x), float(y))
    assert second.index == first.index and second.n_reached == first.n_reached


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), switch=st.integers(0, 40))
def test_a_tracker_started_again_is_a_new_tracker(seed: int, switch: int) -> None:
    # one tracker through three episodes (a worker's env resets it), marking in Python from
    # ``switch`` on and with the compiled update before it, against a new tracker for each
    waypoints = load_scenario("heart").waypoints_xy(PAPER)
    rng = np.random.default_rng(seed)
    reused = WaypointTracker(waypoints, 0.004, "capped-bisector")
    for _ in range(3):
        walk = waypoints[rng.integers(0, len(waypoints), 60)] + rng.normal(0, 0.003, (60, 2))
        fresh = WaypointTracker(waypoints, 0.004, "capped-bisector")
        for tracker in (reused, fresh):
            tracker.clear()
            tracker.start()
            for i, (x, y) in enumerate(walk.tolist()):
                if i < switch:
                    tracker.update(x, y)
                else:
                    tracker.advance(x, y)
                    tracker.mark_reached(x, y)
        assert reused.index == fresh.index and reused.n_reached == fresh.n_reached
        assert np.array_equal(reused.reached, fresh.reached)
        assert reused.n_reached == int(reused.reached.sum())


@pytest.mark.parametrize("subclass", [False, True])
def test_a_shape_off_the_paper_is_refused_before_it_is_cut_into_waypoints(
    subclass: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A shape placed kilometres wide (a point of 1e9 mm) is told it does not fit on the
    paper, naming its file, before the path is cut into a waypoint every few millimetres
    (which took minutes and gigabytes of memory, or overflowed, before the check)."""

    class Placed(Scenario):
        pass

    kind = Placed if subclass else Scenario
    far = kind(name="far", points_mm=np.array([[0.0, 0.0], [1e9, 0.0]]), closed=False)
    far = dataclasses.replace(far, source="far.toml")

    def cut(*_: object) -> np.ndarray:
        raise AssertionError("the path was cut into waypoints before the paper check")

    monkeypatch.setattr("acord_bench.scenarios.env_layout.waypoints_along", cut)
    monkeypatch.setattr(Scenario, "waypoints_xy", cut)
    canvas = Canvas(center_xy=PAPER, size_m=(0.26, 0.26))
    with pytest.raises(ConfigFileError, match="does not fit") as err:
        scenario_layout(far, PAPER, canvas, paper_size=(0.26, 0.26))
    assert "far.toml" in str(err.value) and err.value.field == "placement"
