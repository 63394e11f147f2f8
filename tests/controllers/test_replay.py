from __future__ import annotations

import numpy as np
import pytest

from acord_bench.controllers.replay import PathReplayController
from acord_bench.controllers.tracer import TracerController
from acord_bench.protocol import load_protocol
from acord_bench.rollout import EpisodeSeeds, rollout, score
from acord_bench.scenarios.env import PaintingEnv
from acord_bench.scenarios.shapes import load_scenario


def _paint(controller: object) -> tuple[dict, dict]:
    env = PaintingEnv(load_scenario("house"), **load_protocol("open").env_kwargs())
    try:
        record = rollout(env, controller, seeds=EpisodeSeeds(env=3, controller=3))  # type: ignore[arg-type]
        return record.trace, score(record, env)
    finally:
        env.close()


def test_replaying_a_recorded_path_and_style_repeats_the_painting() -> None:
    trace, scores = _paint(TracerController(press=0.004, pitch=0.3))
    xy = np.stack([trace["tip_x"], trace["tip_y"]], axis=1)
    style = np.stack([trace["press"], trace["pitch"]], axis=1)
    again, replayed = _paint(PathReplayController(xy, style))
    n = min(len(xy), len(again["tip_x"]))
    gap = np.hypot(again["tip_x"][:n] - xy[:n, 0], again["tip_y"][:n] - xy[:n, 1])
    assert np.percentile(gap, 95) < 0.0005  # within half a millimetre step for step
    assert abs(replayed["consistency"] - scores["consistency"]) < 0.01


def test_a_replay_needs_a_path_and_a_style_of_the_same_length() -> None:
    with pytest.raises(ValueError, match="same, non-zero number of steps"):
        PathReplayController(np.zeros((5, 2)), np.zeros((4, 2)))
