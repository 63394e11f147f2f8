"""``acord-bench speed``: how fast the scene runs, measured, never asserted in tests."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from acord_bench.provenance import describe_machine


def _run_steps(env: Any, steps: int, seed: int) -> float:
    """Control steps per second of ``env`` driven by the scripted tracer (resets included)."""
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.rollout import EpisodeSeeds, rollout

    tracer = TracerController(press=0.004, pitch=0.0)
    done, episode = 0, 0
    start = time.perf_counter()
    while done < steps:
        record = rollout(env, tracer, seeds=EpisodeSeeds(env=seed + episode),
                         max_steps=steps - done, record=False)
        done += record.steps
        episode += 1
    return steps / (time.perf_counter() - start)


def measure_scene_speed(scenario: str = "heart", *, steps: int = 2000,
                        repeats: int = 3) -> dict[str, Any]:
    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scoring import consistency

    report: dict[str, Any] = {
        "machine": describe_machine(),
        "scenario": scenario,
        "steps": steps,
    }
    for paint in (True, False):
        env = PaintingEnv(scenario, paint=paint)
        try:
            rates = [_run_steps(env, steps, seed) for seed in range(repeats)]
        finally:
            env.close()
        key = "steps_per_s_painting" if paint else "steps_per_s_no_paint"
        report[key] = float(np.median(rates))

    # A realistic painting to score: one full trace of the scenario.
    env = PaintingEnv(scenario)
    try:
        painted = _painted_canvas(env)
        times = []
        for _ in range(20):
            start = time.perf_counter()
            consistency(painted, env.template, resolution=env.canvas.resolution)
            times.append(time.perf_counter() - start)
        report["ms_per_consistency"] = 1000 * float(np.median(times))
        report["canvas_px"] = list(env.template.shape)
    finally:
        env.close()
    report["ms_per_step_painting"] = 1000 / report["steps_per_s_painting"]
    report["ms_per_step_no_paint"] = 1000 / report["steps_per_s_no_paint"]
    return report


def _painted_canvas(env: Any) -> np.ndarray:
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.rollout import EpisodeSeeds, rollout

    record = rollout(env, TracerController(press=0.006, pitch=0.0), seeds=EpisodeSeeds(env=0))
    assert record.paint is not None
    return record.paint
