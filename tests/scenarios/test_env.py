from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

import acord_bench.scenarios  # noqa: F401  (registers the env id)
from acord_bench.controllers.tracer import ScriptedTracer
from acord_bench.errors import ConfigFileError
from acord_bench.scenarios import ENV_ID
from acord_bench.scenarios.env import FAILURE_REWARD, PaintingEnv, pass_normals
from acord_bench.scenarios.shapes import load_scenario
from acord_bench.scenarios.waypoints import WaypointTracker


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


def test_a_world_is_lent_to_one_open_env_at_a_time() -> None:
    """Two open envs on one world would share one arm (each step of one moving the other's
    brush): the second is refused while the first is open, taken once it is closed, and a
    second close of the first leaves the new env's template line where it is."""
    from acord_bench.errors import AcordBenchError
    from acord_bench.scenarios.world import PaintingWorld

    with PaintingWorld() as world:
        first = PaintingEnv("heart", world=world)
        with pytest.raises(AcordBenchError, match="lent to another env that is still open"):
            PaintingEnv("house", world=world)
        first.reset(seed=0)
        first.step(np.zeros(4, dtype=np.float32))  # the refused env left it working
        first.close()
        second = PaintingEnv("house", world=world)
        line = list(world.template_bodies)
        first.close()  # again: no longer its world to tidy
        assert world.template_bodies == line and world.holder is second
        second.close()
        assert world.holder is None
        dropped = PaintingEnv("heart", world=world)
        del dropped  # an env dropped without close() frees the world
        PaintingEnv("heart", world=world).close()


def test_each_env_has_its_own_spaces_and_they_can_be_replaced() -> None:
    """The spaces are made when first read (a sweep never reads them), each env's own: one
    env's action space seeded does not move another's samples; an assigned space stays."""
    from gymnasium import spaces

    from acord_bench.scenarios.world import PaintingWorld

    with PaintingWorld() as world, PaintingWorld() as other:
        a, b = (PaintingEnv("heart", world=w, lookahead=n) for w, n in ((world, 2), (other, 3)))
        try:
            for env in (a, b):
                obs, act = env.observation_space, env.action_space
                assert isinstance(obs, spaces.Box) and isinstance(act, spaces.Box)
                assert obs.shape == (env.layout["progress"].stop,) and obs.dtype == np.float32
                assert np.all(obs.low == -10.0) and np.all(obs.high == 10.0)
                assert act.shape == (4,) and act.dtype == np.float32
                assert np.all(act.low == -1.0) and np.all(act.high == 1.0)
                assert env.observation_space is obs and env.action_space is act
            assert a.observation_space.shape != b.observation_space.shape
            assert a.action_space is not b.action_space
            a.action_space.seed(5)
            first = a.action_space.sample()
            a.action_space.seed(5)
            b.action_space.seed(6)
            b.action_space.sample()
            assert np.array_equal(a.action_space.sample(), first)
            wider = spaces.Box(-2.0, 2.0, shape=(4,), dtype=np.float32)
            a.action_space = wider
            assert a.action_space is wider and b.action_space is not wider
        finally:
            a.close()
            b.close()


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
        terminated = truncated = False
        reward, info = 0.0, {}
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
        terminated = truncated = False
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


def _index_after(rule: str, waypoints: np.ndarray, tip_offset: tuple[float, float]) -> int:
    """The next waypoint once a tip at ``tip_offset`` (m) from the second of ``waypoints``,
    heading for it, is seen under ``rule`` (the heart's tolerance, the benchmark's factor)."""
    tracker = WaypointTracker(waypoints, load_scenario("heart").reach_tolerance_mm / 1000.0, rule)
    tracker.start()
    tip = waypoints[1] + np.array(tip_offset)
    tracker.advance(float(tip[0]), float(tip[1]))
    return tracker.index


def _corner(turn_deg: float) -> np.ndarray:
    """Three waypoints: 30 mm along +x, then 30 mm turned by ``turn_deg`` to the left."""
    t = np.radians(turn_deg)
    return np.array([[-0.03, 0.0], [0.0, 0.0], [0.03 * np.cos(t), 0.03 * np.sin(t)]])


def _nearest_on_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(distance from p to segment ab, where along it: 0 at a, 1 at b)."""
    u = float(np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + u * (b - a)))), u


@given(turn=st.floats(0.0, 179.0), r=st.floats(0.0, 0.01), angle=st.floats(-np.pi, np.pi))
def test_bisector_rule_passes_a_corner_only_once_the_tip_is_nearer_the_next_segment(
    turn: float, r: float, angle: float
) -> None:
    # A tip within the pass radius of a corner, whatever its angle, counts as past it only
    # when the outgoing segment is nearer than the incoming one: never while the tip is
    # still closest to a point of the incoming segment short of the corner.
    waypoints = _corner(turn)
    tip = waypoints[1] + r * np.array([np.cos(angle), np.sin(angle)])
    d_in, u_in = _nearest_on_segment(tip, waypoints[0], waypoints[1])
    d_out, u_out = _nearest_on_segment(tip, waypoints[1], waypoints[2])
    passed = float((tip - waypoints[1]) @ pass_normals(waypoints, "bisector")[1]) > 0.0
    if d_in < d_out - 1e-9 and u_in < 1.0:
        assert not passed
    if d_out < d_in - 1e-9 and u_out > 0.0:
        assert passed


def test_next_segment_rule_passes_sharp_corners_early_and_the_bisector_rule_does_not() -> None:
    # The v0 rule: at a 90 deg (or sharper) corner a tip 9 mm short of it and 2 mm inside the
    # incoming segment counts as past it; v1 keeps the corner as the target.
    def index_after(rule: str, turn: float) -> int:
        return _index_after(rule, _corner(turn), (-0.009, 0.002))

    for turn in (90.0, 120.0):
        assert index_after("next-segment", turn) == 2
        assert index_after("bisector", turn) == 1
    # Once the tip is past the bisector (on the outgoing segment, 6 mm on) both move on.
    assert _index_after("bisector", _corner(90.0), (0.0, 0.006)) == 2


def test_reversal_falls_back_to_the_incoming_direction() -> None:
    for rule in ("capped-bisector", "bisector"):
        normals = pass_normals(_corner(180.0), rule)
        assert np.allclose(normals[1], [1.0, 0.0])  # the tip must overshoot the turning point


@given(turn=st.floats(0.0, 180.0), r=st.floats(0.0005, 0.01), off=st.floats(-44.9, 44.9))
def test_capped_rule_never_passes_a_tip_within_45_deg_of_the_incoming_segment(
    turn: float, r: float, off: float
) -> None:
    # Seen from the waypoint, a tip short of it and within 45 deg of the incoming segment
    # is still coming in, whatever the turn: at a hairpin too, where the bisector's line
    # lies within a degree of that segment.
    waypoints = _corner(turn)
    tip = waypoints[1] + r * np.array([-np.cos(np.radians(off)), np.sin(np.radians(off))])
    assert float((tip - waypoints[1]) @ pass_normals(waypoints, "capped-bisector")[1]) <= 0.0


@given(turn=st.floats(0.0, 90.0))
def test_capped_rule_is_the_bisector_up_to_a_right_angle(turn: float) -> None:
    waypoints = _corner(turn)
    capped, plain = (pass_normals(waypoints, rule)[1] for rule in ("capped-bisector", "bisector"))
    assert np.allclose(capped / np.linalg.norm(capped), plain / np.linalg.norm(plain))


def test_hairpin_apex_stays_the_target_until_the_tip_gets_there() -> None:
    # A 178 deg hairpin: a tip 8 mm short of the apex on the incoming segment, 0.3 mm to the
    # outgoing side, counted as past it under v1 (the plain bisector); v2 keeps the apex. Once
    # the tip has gone beyond the apex and out toward the return leg, both move on.
    def index_after(rule: str, tip_offset: tuple[float, float]) -> int:
        return _index_after(rule, _corner(178.0), tip_offset)

    assert index_after("bisector", (-0.008, 0.0003)) == 2
    assert index_after("capped-bisector", (-0.008, 0.0003)) == 1
    assert index_after("capped-bisector", (0.002, 0.005)) == 2


def test_older_ids_keep_their_pass_rules_and_bad_rules_are_rejected() -> None:
    from acord_bench.scenarios import ENV_ID_V0, ENV_ID_V1

    assert ENV_ID == "acord_bench/Painting-v2"
    for env_id, rule in (
        (ENV_ID, "capped-bisector"),
        (ENV_ID_V1, "bisector"),
        (ENV_ID_V0, "next-segment"),
    ):
        if env_id != ENV_ID:  # gymnasium tells whoever makes an old version of the newer
            with pytest.warns(DeprecationWarning, match="out of date"):
                env = gym.make(env_id, paint=False)
        else:
            env = gym.make(env_id, paint=False)
        try:
            base = env.unwrapped
            assert isinstance(base, PaintingEnv) and base.pass_rule == rule
        finally:
            env.close()
    with pytest.raises(ValueError, match="pass_rule must be one of"):
        PaintingEnv("heart", paint=False, pass_rule="nearest")


# ---- the waypoint bookkeeping in Python floats, against the numpy code it replaced ---------

_COORD = st.floats(-0.2, 0.2, allow_nan=False)


@given(
    points=st.lists(st.tuples(_COORD, _COORD), min_size=2, max_size=40),
    tips=st.lists(st.tuples(_COORD, _COORD), min_size=1, max_size=10),
    tol_mm=st.floats(0.5, 30.0),
    snap=st.booleans(),
)
def test_the_reached_waypoints_are_the_numpy_distance_tests(
    points: list[tuple[float, float]], tips: list[tuple[float, float]], tol_mm: float, snap: bool
) -> None:
    waypoints = np.array(points)
    tol = tol_mm / 1000.0
    if snap:  # tips exactly a tolerance from a waypoint, on the edge of the test
        tips = [(points[i % len(points)][0] + tol, points[i % len(points)][1]) for i in range(3)]
    tracker = WaypointTracker(waypoints, tol, "capped-bisector")
    tracker.start()
    want = np.zeros(len(points), dtype=bool)
    want[0] = True
    for tx, ty in tips:
        tracker.mark_reached(tx, ty)
        dx, dy = waypoints[:, 0] - tx, waypoints[:, 1] - ty
        want |= dx * dx + dy * dy <= tol**2
        assert np.array_equal(tracker.reached, want)
        assert tracker.n_reached == int(want.sum())


def _numpy_advance(
    waypoints: np.ndarray, index: int, tip: np.ndarray, tol: float, rule: str
) -> int:
    """The env's waypoint advance before issue 38, in numpy."""
    normals = pass_normals(waypoints, rule)
    while index < len(waypoints):
        offset = tip - waypoints[index]
        dist = float(np.linalg.norm(offset))
        if dist <= tol or (
            index + 1 < len(waypoints)
            and dist <= 2.5 * tol
            and float(offset @ normals[index]) > 0.0
        ):
            index += 1
            continue
        break
    return index


@given(
    points=st.lists(st.tuples(_COORD, _COORD), min_size=2, max_size=12),
    tip=st.tuples(_COORD, _COORD),
    tol_mm=st.floats(0.5, 80.0),
    rule=st.sampled_from(["capped-bisector", "bisector", "next-segment"]),
    start=st.integers(0, 11),
)
def test_the_advance_and_the_progress_are_the_numpy_codes(
    points: list[tuple[float, float]],
    tip: tuple[float, float],
    tol_mm: float,
    rule: str,
    start: int,
    numpy_adds_a_dot_plainly: None,
) -> None:
    waypoints, tol = np.array(points), tol_mm / 1000.0
    tracker = WaypointTracker(waypoints, tol, rule)
    tracker.index = start % len(points)
    want = _numpy_advance(waypoints, tracker.index, np.array(tip), tol, rule)
    tracker.advance(*tip)
    assert tracker.index == want
    # the projected progress: the tip's closest point on the segment into the next waypoint
    i = min(max(tracker.index, 1), len(points) - 1)
    a, b = waypoints[i - 1], waypoints[i]
    ab = b - a
    u = float(np.clip((np.array(tip) - a) @ ab / max(float(ab @ ab), 1e-18), 0.0, 1.0))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])
    total = arc[-1]
    expected = float((arc[i - 1] + u * (arc[i] - arc[i - 1])) / total) if total > 0 else 1.0
    assert tracker.projected_progress(*tip) == expected


@settings(max_examples=150, deadline=None)
@given(
    points=st.lists(st.tuples(_COORD, _COORD), min_size=2, max_size=40),
    tips=st.lists(st.tuples(_COORD, _COORD), min_size=1, max_size=12),
    tol_mm=st.floats(0.5, 30.0),
    rule=st.sampled_from(["capped-bisector", "bisector", "next-segment"]),
    switch=st.integers(0, 12),
)
def test_the_compiled_tracker_update_is_the_python_advance_and_marking(
    points: list[tuple[float, float]],
    tips: list[tuple[float, float]],
    tol_mm: float,
    rule: str,
    switch: int,
) -> None:
    """The env's one-call update (compiled where numba is): the same next waypoint, the same
    waypoints reached, step by step, as advance() then mark_reached(); and a tracker that
    goes from the compiled update to the Python one on the way (at ``switch``) agrees too."""
    from acord_bench.scenarios import waypoints as waypoints_module

    if waypoints_module._kernels() is None:
        pytest.skip("numba is not installed: only the Python tracker runs here")
    waypoints, tol = np.array(points), tol_mm / 1000.0
    compiled, python = (WaypointTracker(waypoints, tol, rule) for _ in range(2))
    compiled.start()
    python.start()
    for k, (tx, ty) in enumerate(tips):
        if k >= switch:
            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(waypoints_module, "_kernels", lambda: None)
                compiled.update(tx, ty)
        else:
            compiled.update(tx, ty)
        python.advance(tx, ty)
        python.mark_reached(tx, ty)
        assert compiled.index == python.index
        assert np.array_equal(compiled.reached, python.reached)
        assert compiled.n_reached == python.n_reached == int(python.reached.sum())


@settings(max_examples=100, deadline=None)
@given(
    points=st.lists(st.tuples(_COORD, _COORD), min_size=2, max_size=40),
    tips=st.lists(st.tuples(_COORD, _COORD), min_size=1, max_size=12),
    tol_mm=st.floats(0.5, 30.0),
    rule=st.sampled_from(["capped-bisector", "bisector", "next-segment"]),
    python_tracker=st.booleans(),
)
def test_the_tracker_update_in_the_brush_step_is_the_trackers_own(
    points: list[tuple[float, float]],
    tips: list[tuple[float, float]],
    tol_mm: float,
    rule: str,
    python_tracker: bool,
) -> None:
    """The env's step hands the tracker to the brush, whose compiled call holds the update:
    the same next waypoint and the same waypoints reached, step by step, as the tracker's
    own update (the Python one where the tracker runs in Python), and the brush's step is
    the same as without a tracker."""
    from acord_bench.scenarios import waypoints as waypoints_module
    from acord_bench.scenarios.paint import Brush, Canvas

    # On the canvas (centred at x = 0.55 m), the brush pressed in at every other step.
    waypoints, tol = np.array(points) + (0.55, 0.0), tol_mm / 1000.0
    held, own = (WaypointTracker(waypoints, tol, rule) for _ in range(2))
    held.start()
    own.start()
    brushes, canvases = (Brush(), Brush()), (Canvas(), Canvas())
    with pytest.MonkeyPatch.context() as mp:
        if python_tracker:
            mp.setattr(waypoints_module, "_kernels", lambda: None)
        for k, (x, y) in enumerate(tips):
            args = (x + 0.55, y, -0.003 * (k % 2), 0.1, -1.0, 0.0, 0.05)
            with_tracker = brushes[0].touch_and_look(*args, canvases[0], held)
            alone = brushes[1].touch_and_look(*args, canvases[1])
            own.update(x + 0.55, y)
            assert with_tracker == alone
            assert np.array_equal(canvases[0].paint, canvases[1].paint)
            assert held.index == own.index
            assert np.array_equal(held.reached, own.reached)
            assert held.n_reached == own.n_reached == int(own.reached.sum())


def test_a_tracker_refuses_an_unknown_pass_rule() -> None:
    with pytest.raises(ValueError, match="pass_rule must be one of"):
        WaypointTracker(_corner(90.0), 0.004, "nearest")


def test_a_step_limit_too_short_for_the_path_names_the_file_and_field(tmp_path) -> None:
    """A scenario file whose task.max_steps cannot hold the painting policy's path is the
    file's error, naming it and the field, not an unexpected ValueError."""
    text = (
        '[scenario]\nname = "long"\n[shape]\nclosed = true\n'
        "points_mm = [[-60, -60], [60, -60], [60, 60], [-60, 60]]\n[task]\nmax_steps = 50\n"
    )
    f = tmp_path / "long.toml"
    f.write_text(text, encoding="utf-8")
    env = PaintingEnv(str(f), reference_speed=0.04)
    try:
        with pytest.raises(ConfigFileError) as err:
            env.reset(seed=0)
        assert err.value.field == "task.max_steps" and str(f) in str(err.value)
        assert "raise task.max_steps to at least" in str(err.value)
    finally:
        env.close()


def test_a_reach_tolerance_the_painting_policy_cannot_meet_is_refused() -> None:
    """Under a painting policy moving the tip ``speed x dt`` a step, a waypoint can lie half
    a step from every point the tip is checked at: a tolerance no larger than that fails
    every controller whatever it does, so the env refuses it, naming the field; above it the
    tracer reaches every waypoint."""
    scenario = dataclasses.replace(
        load_scenario("house"), reach_tolerance_mm=1.6, source="house.toml"
    )
    with pytest.raises(ConfigFileError, match="cannot be met") as err:
        PaintingEnv(scenario, reference_speed=0.08, paint=False)  # 4 mm a step
    assert err.value.field == "task.reach_tolerance_mm" and "house.toml" in str(err.value)
    env = PaintingEnv(scenario, reference_speed=0.04, paint=False)  # 2 mm a step
    try:
        info, _ = _trace(env, seed=0)
        assert info["success"]
    finally:
        env.close()


def test_a_refused_scenario_switch_leaves_the_env_on_its_shape() -> None:
    """reset(options={"scenario": ...}) with a shape the env cannot take (its reach tolerance
    under the env's margin) raises, and the env stays on its shape: it used to keep the new
    shape's waypoints against the old one's tracker."""
    import dataclasses

    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scenarios.shapes import load_scenario

    env = PaintingEnv("house", reach_margin_mm=3.0)
    try:
        first, _ = env.reset(seed=0)
        tight = dataclasses.replace(load_scenario("heart"), reach_tolerance_mm=2.0)
        with pytest.raises(ValueError, match="leaves nothing of"):
            env.reset(seed=0, options={"scenario": tight})
        again, _ = env.reset(seed=0)
        assert env.scenario.name == "house"
        assert len(env.waypoints) == len(env.tracker.points)
        np.testing.assert_array_equal(again, first)
    finally:
        env.close()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"lookahead": -1},
        {"lookahead": 2.5},
        {"max_steps": 0},
        {"max_steps": "10"},
        {"start_jitter": -0.01},
        {"start_jitter": float("nan")},
        {"settle_s": float("inf")},
    ],
)
def test_an_env_argument_out_of_its_range_is_named(kwargs: dict) -> None:
    from acord_bench.scenarios.env import PaintingEnv

    (key,) = kwargs
    with pytest.raises(ValueError, match=key):
        PaintingEnv("house", **kwargs)


def test_an_env_that_cannot_be_made_leaves_no_pybullet_client() -> None:
    import pybullet as p

    from acord_bench.scenarios.env import PaintingEnv

    def connected() -> set[int]:
        return {i for i in range(256) if p.getConnectionInfo(i)["isConnected"]}

    before, kept = connected(), []
    bad: list[dict[str, Any]] = [{"canvas_resolution": -1}, {"brush_kwargs": {"foo": 1}}]
    for kwargs in bad:
        try:
            PaintingEnv("house", **kwargs)
        except (TypeError, ValueError) as exc:
            kept.append(exc)  # the traceback holds the half-made env
    assert len(kept) == 2
    assert connected() <= before


@pytest.mark.parametrize(
    "action",
    [
        np.zeros((2, 2)),
        np.zeros((1, 4)),
        np.array([True, False, True, False]),
        np.array([1j, 0, 0, 0]),
    ],
)
def test_a_step_refuses_what_only_numpy_reads_as_an_action(action: np.ndarray) -> None:
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv("house")
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match=r"an action is four numbers, shape \(4,\)"):
            env.step(action)
    finally:
        env.close()


def test_a_closed_env_says_so() -> None:
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv("house")
    env.reset(seed=0)
    env.close()
    with pytest.raises(RuntimeError, match="closed env"):
        env.step(np.zeros(4))
    with pytest.raises(RuntimeError, match="closed env"):
        env.reset(seed=0)
