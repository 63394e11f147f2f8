from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest

from acord_bench.errors import AcordBenchError, SimulationError
from acord_bench.scenarios.gen3 import VELOCITY_LIMITS, BrushGeometry
from acord_bench.scenarios.world import (
    HOME_JOINTS,
    PAPER_TOP,
    PaintingWorld,
    brush_axis,
    flange_orientation,
)

DT = 0.01


@pytest.fixture(scope="module")
def world() -> Iterator[PaintingWorld]:
    with PaintingWorld() as w:
        yield w


def _centre(w: PaintingWorld) -> tuple[float, float]:
    return w.paper_center


def test_reset_puts_tip_there(world: PaintingWorld) -> None:
    cx, cy = _centre(world)
    for xy, height, pitch in [((cx, cy), 0.0, 0.0), ((cx + 0.05, cy - 0.07), -0.005, 0.4)]:
        world.reset(xy, height, pitch)
        state = world.tip_state()
        assert state.position == pytest.approx([xy[0], xy[1], height], abs=1e-3)
        assert state.pitch == pytest.approx(pitch, abs=0.01)
        assert state.velocity == pytest.approx([0.0, 0.0, 0.0])
        assert state.pitch_rate == 0.0


def test_flange_follows_the_pitch_convention(world: PaintingWorld) -> None:
    cx, cy = _centre(world)
    pitch = 0.5
    world.reset((cx, cy), 0.01, pitch)
    pos, quat = world.flange_pose()
    tip = np.array([cx, cy, 0.01 + PAPER_TOP])
    axis = brush_axis(pitch)
    assert axis[0] < 0  # a positive pitch leans the handle toward the robot
    assert pos == pytest.approx(tip + world.brush.flange_to_tip * axis, abs=1e-4)
    rot = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    assert rot[:, 2] == pytest.approx(-axis, abs=1e-4)
    expected = np.array(p.getMatrixFromQuaternion(flange_orientation(pitch))).reshape(3, 3)
    assert rot == pytest.approx(expected, abs=1e-4)


def test_constant_velocity_moves_tip_at_that_velocity(world: PaintingWorld) -> None:
    cx, cy = _centre(world)
    world.reset((cx - 0.03, cy - 0.02), 0.005, 0.0)
    start = world.tip_state().position
    v = np.array([0.04, 0.03, -0.01, 0.0])
    steps = 50
    for _ in range(steps):
        assert world.apply(v, DT) is None
    state = world.tip_state()
    moved = (state.position - start) / (steps * DT)
    assert moved == pytest.approx(v[:3], rel=0.05, abs=1e-4)
    assert state.velocity == pytest.approx(v[:3], rel=0.05, abs=1e-4)
    assert abs(state.pitch) < 0.01


def test_pitch_turns_about_the_tip(world: PaintingWorld) -> None:
    cx, cy = _centre(world)
    world.reset((cx, cy), 0.0, 0.0)
    start = world.tip_state().position
    for _ in range(100):
        assert world.apply(np.array([0.0, 0.0, 0.0, 0.4]), DT) is None
        assert np.linalg.norm(world.tip_state().position - start) < 1.5e-3
    state = world.tip_state()
    assert state.pitch == pytest.approx(0.4, abs=0.01)
    assert state.pitch_rate == pytest.approx(0.4, rel=0.05)


def test_leaving_the_paper_is_a_workspace_failure(world: PaintingWorld) -> None:
    cx, cy = _centre(world)
    world.reset((cx, cy), 0.01, 0.0)
    half = 0.5 * world.paper_size[1]
    reason = None
    for _ in range(400):
        reason = world.apply(np.array([0.0, 0.1, 0.0, 0.0]), DT)
        if reason is not None:
            break
    assert reason == "workspace"
    assert world.tip_state().position[1] == pytest.approx(cy + half, abs=2e-3)


def test_pressing_through_the_paper_fails_at_the_height_floor(world: PaintingWorld) -> None:
    cx, cy = _centre(world)
    world.reset((cx, cy), 0.02, 0.0)
    reason = None
    for _ in range(400):
        reason = world.apply(np.array([0.0, 0.0, -0.1, 0.0]), DT)
        if reason is not None:
            break
    assert reason == "workspace"
    assert world.tip_state().position[2] == pytest.approx(-0.012, abs=1.5e-3)


def test_too_fast_a_command_is_an_ik_failure(world: PaintingWorld) -> None:
    cx, cy = _centre(world)
    world.reset((cx, cy), 0.01, 0.0)
    reasons = [world.apply(np.array([0.0, 0.0, 0.0, 3.0]), DT) for _ in range(5)]
    assert "ik" in reasons
    q = world.joint_positions()
    world.apply(np.zeros(4), DT)
    # Even then no joint moved faster than its limit.
    limits = np.array(VELOCITY_LIMITS) * DT + 1e-9
    assert np.all(np.abs(world.joint_positions() - q) <= limits)


def test_collision_detection() -> None:
    with PaintingWorld() as w:
        assert w.collision() is None
        lean = list(HOME_JOINTS)
        lean[1] = 2.0  # shoulder pitched down into the table
        w.set_joint_positions(lean)
        assert w.collision() == "table_collision"
        # Elbow and wrist folded back: the wrist meets the upper arm.
        w.set_joint_positions([0.0, 0.0, 0.0, 2.5, 0.0, 2.2, 0.0])
        assert w.collision() == "self_collision"
    # A brush with a fat ferrule, tilted hard and pressed in, hits the table with it.
    fat = BrushGeometry(ferrule_radius=0.02)
    with PaintingWorld(brush=fat) as w:
        cx, cy = w.paper_center
        w.reset((cx, cy), -0.011, 0.75)
        assert w.apply(np.zeros(4), DT) == "table_collision"


def test_heart_region_is_reachable(world: PaintingWorld) -> None:
    cx, cy = _centre(world)
    offsets = (-0.09, -0.045, 0.0, 0.045, 0.09)
    heights = (-0.0119, 0.004, 0.02)
    pitches = (-0.6, -0.3, 0.0, 0.3, 0.6)
    bad = []
    for dx, dy, h, th in itertools.product(offsets, offsets, heights, pitches):
        world.reset((cx + dx, cy + dy), h, th)
        reason = world.apply(np.zeros(4), DT)
        if reason is not None:
            bad.append((dx, dy, h, th, reason))
    assert bad == []


def test_continuous_sweep_over_the_heart_region(world: PaintingWorld) -> None:
    """Raster the region at a painting speed while height and pitch swing through their range."""
    cx, cy = _centre(world)
    world.reset((cx - 0.09, cy - 0.09), 0.004, 0.0)
    dt, speed = 0.02, 0.08
    t = 0.0
    for row in range(5):
        direction = 1.0 if row % 2 == 0 else -1.0
        legs = [(np.array([0.0, direction * speed]), 0.18 / speed)]
        if row < 4:
            legs.append((np.array([speed, 0.0]), 0.045 / speed))
        for vxy, duration in legs:
            for _ in range(round(duration / dt)):
                # Height within -0.0115..0.0195, pitch within ±0.6: rates are their derivatives.
                vz = 0.0155 * 0.9 * math.cos(0.9 * t)
                vpitch = 0.6 * 0.35 * math.cos(0.35 * t)
                reason = world.apply(np.array([vxy[0], vxy[1], vz, vpitch]), dt)
                assert reason is None, (row, t, reason, world.tip_state())
                t += dt
    assert world.tip_state().position[:2] == pytest.approx([cx + 0.09, cy + 0.09], abs=2e-3)


def test_runs_are_deterministic() -> None:
    rng = np.random.default_rng(7)
    commands = rng.uniform(-1, 1, size=(60, 4)) * np.array([0.05, 0.05, 0.01, 0.3])
    finals = []
    for _ in range(2):
        with PaintingWorld() as w:
            cx, cy = w.paper_center
            w.reset((cx, cy), 0.005, 0.1)
            for v in commands:
                w.apply(v, DT)
            finals.append(w.joint_positions())
    assert np.array_equal(finals[0], finals[1])


def test_two_worlds_side_by_side() -> None:
    with PaintingWorld() as a, PaintingWorld() as b:
        assert a.client != b.client
        cx, cy = a.paper_center
        a.reset((cx, cy), 0.01, 0.0)
        b.reset((cx, cy), 0.01, 0.0)
        for _ in range(20):
            a.apply(np.array([0.05, 0.0, 0.0, 0.0]), DT)
        assert a.tip_state().position[0] == pytest.approx(cx + 0.01, abs=1e-3)
        assert b.tip_state().position[0] == pytest.approx(cx, abs=1e-6)


def test_close_is_idempotent_and_a_new_world_works() -> None:
    w = PaintingWorld()
    client = w.client
    w.close()
    w.close()
    assert w.closed
    assert not p.isConnected(physicsClientId=client)
    with PaintingWorld() as again:
        cx, cy = again.paper_center
        again.reset((cx, cy), 0.0, 0.0)
        assert again.apply(np.zeros(4), DT) is None


def test_template_is_visual_only(world: PaintingWorld) -> None:
    cx, cy = _centre(world)
    angles = np.linspace(0, 2 * math.pi, 100, endpoint=False)
    points = np.stack([cx + 0.08 * np.cos(angles), cy + 0.08 * np.sin(angles)], axis=1)
    bodies = world.draw_template(points, closed=True)
    assert len(bodies) == 1
    body = bodies[0]
    cid = world.client
    assert len(p.getVisualShapeData(body, physicsClientId=cid)) == 100  # closed: 100 segments
    for link in range(-1, p.getNumJoints(body, physicsClientId=cid)):
        assert p.getCollisionShapeData(body, link, physicsClientId=cid) == ()
    world.clear_template()
    with pytest.raises(AcordBenchError):
        world.draw_template(np.zeros((1, 2)), closed=False)


def test_a_line_drawn_again_is_the_same_line(world: PaintingWorld) -> None:
    """The line's boxes are laid out once per process: the second drawing of a line (and of
    a copy of its points) gives the same boxes as the first, a different line its own."""
    cx, cy = _centre(world)
    angles = np.linspace(0, 2 * math.pi, 40, endpoint=False)
    points = np.stack([cx + 0.05 * np.cos(angles), cy + 0.03 * np.sin(angles)], axis=1)
    cid = world.client

    def boxes(body: int) -> list[tuple[object, ...]]:
        # (link, geometry type, half extents' box dimensions, position, orientation)
        return [
            (d[1], d[2], d[3], d[5], d[6]) for d in p.getVisualShapeData(body, physicsClientId=cid)
        ]

    first = boxes(world.draw_template(points, closed=True)[0])
    again = boxes(world.draw_template(points.copy(), closed=True)[0])
    open_line = boxes(world.draw_template(points, closed=False)[0])
    wider = boxes(world.draw_template(points, closed=True, width=0.003)[0])
    world.clear_template()
    assert again == first
    assert len(first) == 40 and len(open_line) == 39  # closed: one segment more
    assert [b[2] for b in wider] != [b[2] for b in first]
    assert [b[3] for b in wider] == [b[3] for b in first]  # the same centres


def test_bad_commands_are_refused(world: PaintingWorld) -> None:
    with pytest.raises(AcordBenchError, match="tip_velocity"):
        world.apply(np.zeros(3), DT)
    with pytest.raises(AcordBenchError, match="tip_velocity"):
        world.apply(np.array([np.nan, 0, 0, 0]), DT)
    with pytest.raises(AcordBenchError, match="dt"):
        world.apply(np.zeros(4), 0.0)
    with pytest.raises(SimulationError, match="reach"):
        world.reset((1.5, 0.0), 0.0, 0.0)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="DISPLAY check is Linux-only")
def test_gui_without_display_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(SimulationError, match="display"):
        PaintingWorld(gui=True)
