from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from acord_bench.errors import ConfigFileError, UnknownNameError
from acord_bench.scenarios.paper_checks import check_on_paper
from acord_bench.scenarios.shapes import builtin_scenarios, load_scenario, parse_scenario

PAPER = ((0.55, 0.0), (0.26, 0.26))

GOOD = """
[scenario]
name = "triangle"
[shape]
closed = true
points_mm = [[0, 40], [35, -20], [-35, -20]]
[placement]
center_mm = [10, 0]
rotation_deg = 90
scale = 1.5
"""


def test_builtins_are_heart_and_house():
    assert {"heart", "house"} <= set(builtin_scenarios())
    for name in ("heart", "house"):
        s = load_scenario(name)
        assert s.name == name
        check_on_paper(s, *PAPER)


def test_waypoints_follow_the_template_path_and_keep_corners():
    house = load_scenario("house")
    path = house.path_xy(PAPER[0])
    wps = house.waypoints_xy(PAPER[0])
    steps = np.linalg.norm(np.diff(wps, axis=0), axis=1)
    assert steps.max() <= house.waypoint_spacing_mm / 1000 + 1e-9
    for corner in path:  # every corner of the polyline is itself a waypoint
        assert np.min(np.linalg.norm(wps - corner, axis=1)) < 1e-9


def test_closed_shape_returns_to_start():
    heart = load_scenario("heart")
    path = heart.path_xy(PAPER[0])
    np.testing.assert_allclose(path[0], path[-1])


def test_user_file_with_placement(tmp_path: Path):
    f = tmp_path / "triangle.toml"
    f.write_text(GOOD, encoding="utf-8")
    s = load_scenario(str(f))
    assert s.name == "triangle" and s.closed
    path = s.path_xy(PAPER[0])
    # rotated 90 deg counter-clockwise: the apex (0, 40)*1.5 + centre moves to u = -60 + 10
    apex_u = -(path[0, 1] - PAPER[0][1]) * 1000
    apex_v = (path[0, 0] - PAPER[0][0]) * 1000
    assert apex_u == pytest.approx(-50.0) and apex_v == pytest.approx(0.0, abs=1e-9)


def test_unknown_name_suggests_close_match():
    with pytest.raises(UnknownNameError, match="heart"):
        load_scenario("haert")


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (GOOD.replace("closed = true", "closed = 3"), "shape.closed"),
        (GOOD.replace("[[0, 40], [35, -20], [-35, -20]]", "[[0, 40]]"), "shape.points_mm"),
        (GOOD.replace("[35, -20]", "[35, 'x']"), "shape.points_mm[1]"),
        (GOOD.replace('name = "triangle"', ""), "scenario.name"),
        (GOOD.replace("scale = 1.5", "scale = -1"), "placement.scale"),
        (GOOD.replace("scale = 1.5", "scael = 1.5"), "placement.scael"),
        (GOOD + "\n[extra]\n", "extra"),
        # a tolerance no painting policy can meet, and one that makes reaching meaningless
        (GOOD + "[task]\nreach_tolerance_mm = 0.6\n", "task.reach_tolerance_mm"),
        (GOOD + "[task]\nreach_tolerance_mm = 200.0\n", "task.reach_tolerance_mm"),
        # an episode that may run for weeks: a controller that never finishes holds a worker
        (GOOD + "[task]\nmax_steps = 1000000000\n", "task.max_steps"),
        # a red line wider than any stroke the brush paints: no painting could cover it
        (GOOD + "[task]\ntemplate_width_mm = 16.0\n", "task.template_width_mm"),
        # every point within the tolerance of the start: done before the brush moves
        (
            GOOD.replace("[[0, 40], [35, -20], [-35, -20]]", "[[0, 0], [7, 0], [7, 3]]")
            + "[task]\nreach_tolerance_mm = 12.0\n",
            "task.reach_tolerance_mm",
        ),
        # no shape to paint: all points the same, a shape smaller than one dab of the brush
        (GOOD.replace("[[0, 40], [35, -20], [-35, -20]]", "[[5, 5], [5, 5]]"), "shape.points_mm"),
        (GOOD.replace("scale = 1.5", "scale = 0.05"), "shape.points_mm"),
        # coordinates that overflow once scaled
        (
            GOOD.replace("[35, -20]", "[1e300, -20]").replace("scale = 1.5", "scale = 1e10"),
            "shape.points_mm",
        ),
    ],
)
def test_malformed_file_names_file_and_field(tmp_path: Path, text: str, field: str):
    f = tmp_path / "bad.toml"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigFileError) as err:
        load_scenario(str(f))
    assert err.value.field == field
    assert str(f) in str(err.value) and field in str(err.value)


def test_repeated_points_are_left_out_of_the_path(tmp_path: Path):
    """Exported outlines repeat points (and a closed one its first point at the end): such a
    file is taken, and lays out the path and waypoints of the file without the repeats; no
    waypoint repeats, so no segment's direction is undefined."""
    plain = load_scenario(_written(tmp_path / "plain.toml", GOOD))
    repeats = GOOD.replace(
        "[[0, 40], [35, -20], [-35, -20]]",
        "[[0, 40], [0, 40], [35, -20], [35, -20], [35, -20], [-35, -20], [0, 40]]",
    )
    repeated = load_scenario(_written(tmp_path / "repeated.toml", repeats))
    for closed in (True, False):
        a, b = (dataclasses.replace(s, closed=closed) for s in (plain, repeated))
        if not closed:  # open, the last point [0, 40] is a point of the path
            want = np.vstack([plain.points_mm, plain.points_mm[:1]])
            a = dataclasses.replace(plain, points_mm=want, closed=False)
        assert np.array_equal(a.path_xy(PAPER[0]), b.path_xy(PAPER[0]))
        waypoints = b.waypoints_xy(PAPER[0])
        assert np.array_equal(a.waypoints_xy(PAPER[0]), waypoints)
        assert (np.linalg.norm(np.diff(waypoints, axis=0), axis=1) > 0).all()


def test_a_path_that_overflowed_does_not_fit_the_paper():
    """A NaN is neither below nor above the paper's edges: the check asks whether each point
    is inside, so a path of NaNs (an overflowed placement) is refused, not passed."""
    triangle = parse_scenario(GOOD, source="t.toml")
    for bad in (np.nan, np.inf):
        path = triangle.path_xy(PAPER[0])
        path[1, 0] = bad
        with pytest.raises(ConfigFileError, match="does not fit") as err:
            check_on_paper(triangle, *PAPER, path=path)
        assert "t.toml" in str(err.value)


def _written(path: Path, text: str) -> str:
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_a_built_in_name_is_the_built_in_whatever_the_working_folder_holds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    """``--out heart`` leaves a folder named heart: ``--scenario heart`` is still the
    built-in (it was read as that folder: "no such scenario file"); a file of another name
    without .toml is still read as a file, and ``./heart`` is the path."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "heart").mkdir()
    (tmp_path / "house").write_text(GOOD, encoding="utf-8")
    assert load_scenario("heart").source.endswith("(built-in)")
    assert load_scenario("house").source.endswith("(built-in)")
    (tmp_path / "mine").write_text(GOOD, encoding="utf-8")
    assert load_scenario("mine").name == "triangle"
    assert load_scenario("./house").name == "triangle"
    with pytest.raises(ConfigFileError, match="is a folder, not a scenario file"):
        load_scenario("./heart")


def test_invalid_toml_and_missing_file(tmp_path: Path):
    f = tmp_path / "broken.toml"
    f.write_text("[shape\n", encoding="utf-8")
    with pytest.raises(ConfigFileError, match="not valid TOML"):
        load_scenario(str(f))
    with pytest.raises(ConfigFileError, match="no such scenario file"):
        load_scenario(str(tmp_path / "missing.toml"))


def test_a_path_that_is_no_regular_file_is_named_as_such(tmp_path: Path):
    """A device or a pipe is not a missing file: it is there and is not a file (read from,
    a pipe would wait for a writer)."""
    import os

    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    for path in (str(fifo), "/dev/null"):
        with pytest.raises(ConfigFileError, match="is not a regular file"):
            load_scenario(path)


def test_a_file_too_large_or_a_shape_of_too_many_points_is_refused(tmp_path: Path):
    """Checked before the points are read one by one: a million took 33 s and 3 GB."""
    from acord_bench.scenarios.shapes import MAX_POINTS
    from acord_bench.tomlfile import MAX_TOML_BYTES

    many = tmp_path / "many.toml"
    points = ", ".join(f"[{i % 100}.0, {i // 100 % 100}.0]" for i in range(MAX_POINTS + 1))
    many.write_text(f'[scenario]\nname = "many"\n[shape]\nclosed = false\npoints_mm = [{points}]\n')
    with pytest.raises(ConfigFileError, match=r"'shape.points_mm'.*more than the 100,000"):
        load_scenario(str(many))
    big = tmp_path / "big.toml"
    big.write_text(GOOD + "#" * MAX_TOML_BYTES, encoding="utf-8")
    with pytest.raises(ConfigFileError, match="bytes, more than the"):
        load_scenario(str(big))


def test_shape_too_big_for_paper(tmp_path: Path):
    f = tmp_path / "big.toml"
    f.write_text(GOOD.replace("scale = 1.5", "scale = 5"), encoding="utf-8")
    with pytest.raises(ConfigFileError, match="does not fit"):
        check_on_paper(load_scenario(str(f)), *PAPER)


def test_random_shapes_fit_the_paper_are_seeded_and_are_not_the_builtins():
    from acord_bench.scenarios.shapes import random_scenario

    heart = load_scenario("heart").waypoints_xy(PAPER[0])
    kinds = set()
    for seed in range(30):
        s = random_scenario(np.random.default_rng(seed))
        check_on_paper(s, *PAPER)
        kinds.add(s.closed)
        wps = s.waypoints_xy(PAPER[0])
        assert len(wps) > 10
        if len(wps) == len(heart):
            assert not np.allclose(wps, heart)
    assert kinds == {True, False}
    a = random_scenario(np.random.default_rng(5)).points_mm
    b = random_scenario(np.random.default_rng(5)).points_mm
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    ("change", "says"),
    [
        ({"waypoint_spacing_mm": 1e-6}, "waypoint_spacing_mm must be between 1 and 50"),
        ({"waypoint_spacing_mm": 0}, "waypoint_spacing_mm"),
        ({"reach_tolerance_mm": -1}, "reach_tolerance_mm"),
        ({"template_width_mm": float("nan")}, "template_width_mm"),
        ({"max_steps": 0}, "max_steps"),
        ({"scale": 0.0}, "scale"),
        ({"rotation_deg": float("inf")}, "rotation_deg"),
        ({"rotation_deg": 1e300}, "rotation_deg must be between -360 and 360"),
        ({"rotation_deg": 10**400}, r"rotation_deg must be a finite number, got 1000.*\(401 char"),
    ],
)
def test_a_scenario_made_in_code_gets_its_files_ranges(change: dict, says: str):
    """A spacing of 1e-6 mm cut the path into millions of waypoints (a MemoryError after 40 s);
    0 divided by zero."""
    with pytest.raises(ValueError, match=says):
        dataclasses.replace(load_scenario("house"), **change)


def test_a_scenario_files_rotation_is_within_one_turn(tmp_path: Path):
    """Past one turn an angle says nothing new, and 1e300 degrees is any angle at all (the
    spacing of floats there is far more than a turn)."""
    text = GOOD.replace("rotation_deg = 90", "rotation_deg = 1e300")
    path = tmp_path / "far.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigFileError, match=r"placement\.rotation_deg.*between -360 and 360"):
        load_scenario(str(path))
    path.write_text(GOOD.replace("rotation_deg = 90", "rotation_deg = -360"), "utf-8")
    assert load_scenario(str(path)).rotation_deg == -360


@pytest.mark.parametrize(
    ("kind", "says"),
    [
        ("users/steady.toml", "this is a user file, not a scenario file"),
        ("intents/steps.toml", "this is an intent file, not a scenario file"),
        ("populations/paper.toml", "this is a population file, not a scenario file"),
    ],
)
def test_another_kind_of_file_given_as_a_scenario_is_named_as_that_kind(kind: str, says: str):
    # a user file given as --scenario said only "unknown table 'user'"
    path = Path(__file__).parents[2] / "scenarios" / "data" / kind
    with pytest.raises(ConfigFileError, match=says) as err:
        load_scenario(path)
    assert err.value.path == str(path)
