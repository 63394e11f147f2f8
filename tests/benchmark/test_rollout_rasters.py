"""The painting and the template an episode record keeps: copies by default (the env's canvas
is cleared by its next reset), the env's own arrays for a caller that drops the env after
(``copy_rasters=False``: ``run_episode``'s, whose env is its own)."""

from __future__ import annotations

import numpy as np

from acord_bench.controllers.tracer import TracerController
from acord_bench.protocol import load_protocol
from acord_bench.rollout import EpisodeSeeds, rollout, run_episode
from acord_bench.scenarios.env import PaintingEnv
from acord_bench.scenarios.world import PaintingWorld


def test_a_record_keeps_copies_unless_told_the_env_is_dropped() -> None:
    env = PaintingEnv("heart", **load_protocol("paper").env_kwargs())
    try:
        seeds = EpisodeSeeds.derive(0)
        kept = rollout(env, TracerController(), seeds=seeds, max_steps=40)
        assert kept.paint is not None and kept.template is not None and kept.paint.any()
        assert not np.shares_memory(kept.paint, env.canvas.paint)
        assert not np.shares_memory(kept.template, env.template)
        painted = kept.paint.copy()
        handed = rollout(env, TracerController(), seeds=seeds, max_steps=40, copy_rasters=False)
        assert handed.paint is env.canvas.paint and handed.template is env.template
        assert handed.paint is not None and np.array_equal(
            handed.paint, painted
        )  # the same episode, the same painting
        env.reset(seed=1)  # clears the canvas: the copy keeps its episode's painting
        assert np.array_equal(kept.paint, painted) and not handed.paint.any()
    finally:
        env.close()


def test_run_episode_records_are_their_own_on_a_shared_world() -> None:
    """A worker's episodes share one world: each record keeps its own painting and template,
    untouched by the episodes after it."""
    with PaintingWorld() as world:
        first = run_episode("tracer", "heart", "steady", 3, world=world)
        assert first.paint is not None and first.template is not None
        painted, line = first.paint.copy(), first.template.copy()
        second = run_episode("tracer", "house", "steady", 4, world=world)
        assert second.paint is not None and second.template is not None
        assert not np.shares_memory(first.paint, second.paint)
        assert np.array_equal(first.paint, painted) and np.array_equal(first.template, line)
        assert not np.array_equal(second.template, line)
        again = run_episode("tracer", "heart", "steady", 3, world=world)
        assert again.paint is not None and np.array_equal(again.paint, painted)
