"""The red template line on a borrowed world: each env shows its own shape's line and no other,
leaves none in sight when it closes, and a world never gathers bodies however many envs it
lends itself to (the line of the last shape waits out of sight for the next env on it)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest

from acord_bench.scenarios.env import PaintingEnv
from acord_bench.scenarios.env_layout import put_away_template, show_template
from acord_bench.scenarios.world import PaintingWorld


@pytest.fixture(scope="module")
def world() -> Iterator[PaintingWorld]:
    with PaintingWorld() as w:
        yield w


def _line(world: PaintingWorld) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    """Every box of the world's template line where it stands: its world position and
    extents, rounded to a micrometre, sorted."""
    boxes = []
    for body in world.template_bodies:
        base, _ = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
        for shape in p.getVisualShapeData(body, physicsClientId=world.client):
            extents, local = shape[3], shape[5]
            at = tuple(round(b + x, 6) for b, x in zip(base, local, strict=True))
            boxes.append((at, tuple(round(e, 6) for e in extents)))
    return sorted(boxes)


def _fresh_line(scenario: str) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    with PaintingWorld() as fresh:
        env = PaintingEnv(scenario, world=fresh)
        line = _line(fresh)
        env.close()
        return line


def test_each_env_shows_its_own_line_and_leaves_none(world: PaintingWorld) -> None:
    wanted = {name: _fresh_line(name) for name in ("heart", "zigzag")}
    bodies = None
    for name in ("heart", "heart", "zigzag", "heart", "zigzag", "zigzag"):
        env = PaintingEnv(name, world=world)
        assert len(world.template_bodies) == 1
        assert _line(world) == wanted[name], name
        env.close()
        assert world.template_bodies == []
        count = p.getNumBodies(physicsClientId=world.client)
        assert bodies is None or count == bodies  # no line piles up, parked or shown
        bodies = count


def test_a_parked_line_is_out_of_sight(world: PaintingWorld) -> None:
    env = PaintingEnv("heart", world=world)
    (body,) = world.template_bodies
    env.close()
    (x, y, z), _ = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
    assert (x, y) == (0.0, 0.0) and z < -50.0  # far under the floor
    again = PaintingEnv("heart", world=world)
    assert world.template_bodies == [body]  # the same body, back where it was drawn
    assert p.getBasePositionAndOrientation(body, physicsClientId=world.client)[0] == (0, 0, 0)
    again.close()


def test_a_line_changed_behind_its_back_is_drawn_again(world: PaintingWorld) -> None:
    env = PaintingEnv("heart", world=world)
    wanted = _line(world)
    world.clear_template()  # someone else's hands on the world's lines
    world.draw_template(np.array([[0.4, 0.0], [0.5, 0.05]]), closed=False)
    env.close()  # not the line it drew: every line goes, as clear_template does
    assert world.template_bodies == []
    other = PaintingEnv("heart", world=world)
    assert _line(world) == wanted
    other.close()


def test_a_different_width_is_a_different_line(world: PaintingWorld) -> None:
    path = np.array([[0.45, -0.05], [0.5, 0.0], [0.45, 0.05]])
    show_template(world, path, 0.0015)
    put_away_template(world)
    bodies = p.getNumBodies(physicsClientId=world.client)
    show_template(world, path, 0.003)
    (body,) = world.template_bodies
    widths = {round(s[3][1], 6) for s in p.getVisualShapeData(body, physicsClientId=world.client)}
    assert widths == {0.003}  # the new width (a box's full extent): drawn anew, not parked
    assert p.getNumBodies(physicsClientId=world.client) == bodies  # the parked one removed
    wide = _line(world)
    put_away_template(world)
    show_template(world, path + 0.01, 0.003)  # other points: drawn anew (PyBullet may give
    assert _line(world) != wide  # the new body the parked one's id: the line is what counts)
    world.clear_template()


def test_the_line_is_turned_by_libms_atan2_on_every_cpu() -> None:
    # Each box is turned by math.atan2 of its segment (libm's), not numpy's arctan2, which is
    # numpy's own SIMD code on an AVX-512 CPU and differs in the last bit there for some
    # segments: the scene must be the same on every machine.
    import math

    from acord_bench.scenarios.template_line import _boxes

    rng = np.random.default_rng(5)
    points = np.cumsum(rng.normal(0.0, 0.01, (200, 2)), axis=0)
    boxes = _boxes(points.tobytes(), points.shape, False, 0.0015)
    turns = [q for _, _, orientations in boxes for q in orientations]
    steps = np.diff(points, axis=0)
    assert len(turns) == len(steps)
    for (_, _, z, w), (dx, dy) in zip(turns, steps.tolist(), strict=True):
        yaw = math.atan2(dy, dx)
        assert (z, w) == (math.sin(0.5 * yaw), math.cos(0.5 * yaw))
