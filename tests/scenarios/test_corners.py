"""The corner rule the scripted tracer and the learned painting policies share."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.scenarios.corners import CORNER_PRECISION, CornerMemory

CORNER = np.array([0.0, 0.0])
AFTER_SHARP = np.array([-0.01, 0.004])  # the path turns back by about 158 deg at CORNER
AFTER_GENTLE = np.array([0.03, 0.005])  # a turn of about 9 deg


def _approach(memory: CornerMemory, after: np.ndarray) -> np.ndarray:
    """Head for CORNER from 1 cm out; the env moves on to ``after`` 4 mm before it."""
    memory.aim(np.array([-0.010, 0.0]), CORNER)
    return memory.aim(np.array([-0.004, 0.0]), after)


def test_a_sharp_corner_the_env_moved_past_is_aimed_at_until_the_tip_reaches_it() -> None:
    memory = CornerMemory()
    assert np.allclose(_approach(memory, AFTER_SHARP), CORNER) and memory.holding
    assert np.allclose(memory.aim(np.array([-0.002, 0.0]), AFTER_SHARP), CORNER)
    # Within the precision it is let go, and the env's next waypoint is the aim again.
    reached = np.array([-0.3 * CORNER_PRECISION, 0.0])
    assert np.allclose(memory.aim(reached, AFTER_SHARP), AFTER_SHARP)
    assert not memory.holding
    memory.reset()
    assert np.allclose(memory.aim(np.array([-0.004, 0.0]), AFTER_SHARP), AFTER_SHARP)


def test_a_gentle_turn_or_a_reached_waypoint_is_not_remembered() -> None:
    memory = CornerMemory()
    assert np.allclose(_approach(memory, AFTER_GENTLE), AFTER_GENTLE)
    assert not memory.holding
    memory = CornerMemory()
    memory.aim(np.array([-0.010, 0.0]), CORNER)
    # The env moved on with the tip already on the corner: nothing is left to reach.
    assert np.allclose(memory.aim(np.array([-0.0001, 0.0]), AFTER_SHARP), AFTER_SHARP)


def test_release_on_pass_lets_a_corner_go_once_the_tip_is_past_it() -> None:
    # The tip overshoots 1 mm beside the corner: the tracer's rule turns back for it, a
    # policy's (release_on_pass) does not.
    beside = np.array([0.0005, 0.001])
    strict, lenient = CornerMemory(), CornerMemory(release_on_pass=True)
    for memory in (strict, lenient):
        _approach(memory, AFTER_SHARP)
    assert np.allclose(strict.aim(beside, AFTER_SHARP), CORNER)
    assert np.allclose(lenient.aim(beside, AFTER_SHARP), AFTER_SHARP)


@pytest.mark.parametrize("bad", [{"corner_deg": 0.0}, {"corner_deg": 180.0}, {"precision": 0.0}])
def test_out_of_range_settings_are_refused(bad: dict[str, Any]) -> None:
    with pytest.raises(ValueError, match=next(iter(bad))):
        CornerMemory(**bad)


def test_path_turns_judge_the_paths_own_bend_not_the_tips_heading() -> None:
    # The path runs along x and bends by 9 deg at the origin; the tip runs 0.6 mm beside it
    # and the env moves on 0.8 mm short of the waypoint. From there the tip's heading to the
    # waypoint is some 37 deg off the path, so the tip rule sees a corner and sends the tip
    # sideways; the path rule sees the 9 deg bend and goes on. At a real corner both hold.
    tip_rule, path_rule = CornerMemory(), CornerMemory(path_turns=True)
    before, beside = np.array([-0.02, 0.0]), np.array([-0.0008, 0.0006])
    for memory in (tip_rule, path_rule):
        memory.aim(np.array([-0.03, 0.0006]), before)
        memory.aim(np.array([-0.0201, 0.0003]), CORNER)  # the env moved on to CORNER
        memory.aim(beside, CORNER)
    assert np.allclose(tip_rule.aim(beside, AFTER_GENTLE), CORNER)
    assert np.allclose(path_rule.aim(beside, AFTER_GENTLE), AFTER_GENTLE)
    sharp = CornerMemory(path_turns=True)
    sharp.aim(np.array([-0.03, 0.0]), before)
    sharp.aim(np.array([-0.0201, 0.0]), CORNER)
    assert np.allclose(sharp.aim(np.array([-0.004, 0.0]), AFTER_SHARP), CORNER)


class _NumpyCornerMemory:
    """The corner rule as it was on numpy arrays (before issue 38), the reference for the
    float code: the same aims, to the bit."""

    def __init__(self, release_on_pass: bool, path_turns: bool) -> None:
        import math

        self.corner_cos = math.cos(math.radians(25.0))
        self.precision, self.release_on_pass, self.path_turns = 0.0005, release_on_pass, path_turns
        self.previous: np.ndarray | None = None
        self.heading: np.ndarray | None = None
        self.corner: np.ndarray | None = None
        self.came: np.ndarray | None = None

    @staticmethod
    def _cos(a: np.ndarray, b: np.ndarray) -> float:
        na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
        return 1.0 if na < 1e-12 or nb < 1e-12 else float(a @ b) / (na * nb)

    def aim(self, tip: np.ndarray, target: np.ndarray) -> np.ndarray:
        tip, target = np.asarray(tip, dtype=float), np.asarray(target, dtype=float)
        if (
            self.heading is not None
            and self.corner is None
            and not np.allclose(target, self.heading)
        ):
            old_dir = self.heading - tip
            came = (
                old_dir
                if not self.path_turns or self.previous is None
                else self.heading - self.previous
            )
            if (
                np.linalg.norm(old_dir) > self.precision
                and self._cos(came, target - self.heading) < self.corner_cos
            ):
                self.corner, self.came = self.heading, came
            self.previous = self.heading
        if self.corner is not None:
            passed = (
                self.release_on_pass
                and self.came is not None
                and float((tip - self.corner) @ self.came) >= 0.0
            )
            if np.linalg.norm(self.corner - tip) > self.precision and not passed:
                return self.corner.copy()
            self.corner = self.came = None
        self.heading = target
        return target.copy()


_step = st.tuples(
    st.floats(-0.004, 0.004), st.floats(-0.004, 0.004), st.integers(0, 3), st.floats(-0.02, 0.02)
)


@settings(max_examples=200, deadline=None)
@given(
    steps=st.lists(_step, min_size=1, max_size=60),
    release_on_pass=st.booleans(),
    path_turns=st.booleans(),
)
def test_the_float_rule_aims_as_the_numpy_rule_did(
    steps: list[tuple[float, float, int, float]], release_on_pass: bool, path_turns: bool
) -> None:
    new = CornerMemory(release_on_pass=release_on_pass, path_turns=path_turns)
    old = _NumpyCornerMemory(release_on_pass, path_turns)
    tip, target = np.array([0.0, 0.0]), np.array([0.01, 0.0])
    for dx, dy, jump, turn in steps:
        tip = tip + np.array([dx, dy])
        if jump == 0:  # the env moves on: a waypoint somewhere ahead, sharp turns included
            target = target + np.array([turn, 0.01 - abs(turn)])
        got, want = new.aim(tip, target), old.aim(tip, target)
        assert got.tobytes() == want.tobytes() and new.holding == (old.corner is not None)


@settings(max_examples=200, deadline=None)
@given(v=st.lists(st.floats(-1.0, 1.0).map(lambda v: v * 10.0**-3), min_size=4, max_size=4))
def test_a_norm_and_a_dot_on_floats_are_numpys(
    v: list[float], numpy_adds_a_dot_plainly: None
) -> None:
    # the float rule's norms and products are numpy's dot of two 2-vectors, to the bit
    from acord_bench.scenarios.corners import _cos, _norm

    a, b = np.array(v[:2]), np.array(v[2:])
    assert _norm(*v[:2]) == float(np.linalg.norm(a))
    assert _cos(*v) == _NumpyCornerMemory._cos(a, b)


def test_a_point_that_is_no_xy_pair_is_refused() -> None:
    with pytest.raises(ValueError, match="x-y"):
        CornerMemory().aim(np.zeros(3), np.zeros(2))
