"""The learned-controller measurements: the x-y motion figures the open-protocol library is
judged by."""

from __future__ import annotations

import numpy as np

from acord_bench.evaluation.learned import _speed_mm_s, _tracer_motion


def test_speed_is_the_brush_path_length_over_the_episode_time() -> None:
    # 10 steps of 2 mm along a diagonal at 20 Hz: 40 mm/s, whatever the direction.
    steps = np.arange(11) * 0.002 / np.sqrt(2)
    result = {"tip_x": steps, "tip_y": -steps, "dt": 0.05}
    assert np.isclose(_speed_mm_s(result), 40.0)
    assert np.isnan(_speed_mm_s({"tip_x": steps[:1], "tip_y": steps[:1], "dt": 0.05}))


def test_the_tracer_reference_traces_every_waypoint_at_the_protocol_speed() -> None:
    # The open-protocol library's reference: the scripted tracer on the same episodes.
    reference = _tracer_motion(1, 4000, "open")
    assert reference["episodes"] == 2 and reference["completion"] == 1.0
    assert abs(reference["path_ratio"] - 1.0) <= 0.1
    assert 30.0 <= reference["speed_mm_s"] <= 42.0
    assert reference["chatter"] < 1.0
