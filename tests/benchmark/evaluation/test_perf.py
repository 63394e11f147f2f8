"""``acord-bench perf``: what it measures is the thing it says it measures (no timing is
asserted: the machines are noisy)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from acord_bench.evaluation import perf, perf_curves, perf_episode


def test_the_env_reference_replays_a_painting_episode_exactly() -> None:
    """The env-alone reference must do the sweep episode's work: the same steps, the same
    painting (a brush held in the air would paint nothing and flatter the env)."""
    from acord_bench.protocol import load_protocol
    from acord_bench.rollout import EpisodeSeeds, rollout, run_episode
    from acord_bench.scenarios.env import PaintingEnv

    episode = run_episode("acord", "heart", "steps", 0)
    env = PaintingEnv("heart", **load_protocol("paper").env_kwargs())
    try:
        replayed = rollout(
            env,
            perf_episode._replay(np.asarray(episode.trace["action"])),
            seeds=EpisodeSeeds.derive(0),
            record=False,
        )
        assert replayed.steps == episode.steps
        assert episode.paint is not None and episode.paint.sum() > 1000
        assert np.array_equal(env.canvas.paint, episode.paint)
    finally:
        env.close()


def test_episode_parts_and_env_step_parts_add_up() -> None:
    # One repeat: the parts are disjoint laps of the one timed episode, so they add up to at
    # most that run's time whatever the machine's load (the untimed run beside it is
    # another timing, and may be the shorter).
    out = perf.episode_overhead(["tracer"], repeats=1)["tracer"]
    assert set(out["parts_ms"]) == set(perf.EPISODE_PARTS)
    assert all(v >= 0.0 for v in out["parts_ms"].values())
    assert sum(out["parts_ms"].values()) <= out["timed_episode_ms"] + 1e-6
    assert out["episode_ms"] > 0.0
    assert out["env_ms"] > 0.0 and out["steps"] > 100
    assert math.isclose(out["ratio"], out["episode_ms"] / out["env_ms"])
    parts = perf.env_step_parts(steps=300)
    assert parts["paint deposit"] > 0 and parts["IK (two passes)"] > 0
    assert math.isclose(sum(v for k, v in parts.items() if k != "total"), parts["total"])


def test_cost_curves_grow_with_resolution_and_length_and_are_drawn(tmp_path: Path) -> None:
    shapes = [perf_curves.zigzag(n) for n in (1, 3)]
    lengths = [float(np.linalg.norm(np.diff(s.points_mm, axis=0), axis=1).sum()) for s in shapes]
    assert lengths[1] > 2 * lengths[0]
    res = perf_curves.resolution_curve("tracer", resolutions_mm=(1.0, 0.5), repeats=1)
    assert res[1]["canvas_px"] == 4 * res[0]["canvas_px"]
    length = perf_curves.length_curve("tracer", teeth=(1, 3), repeats=1)
    assert length[1]["steps"] > length[0]["steps"]
    curves = {
        "machine": "test",
        "git": "0" * 40,
        "resolution": res,
        "length": length,
        "sweep": [{"seeds": 1, "episodes": 16, "1 worker": 2.0, "2 workers": 3.5}],
    }
    md = perf_curves.write_curves(curves, tmp_path)
    text = md.read_text(encoding="utf-8")
    assert "| 1 | 16 | 2.0 | 3.5 |" in text
    for png in ("cost_vs_resolution.png", "cost_vs_length.png", "sweep_rate.png"):
        assert (tmp_path / png).stat().st_size > 1000
