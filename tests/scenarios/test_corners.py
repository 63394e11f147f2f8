"""The corner rule the scripted tracer and the learned painting policies share."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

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
