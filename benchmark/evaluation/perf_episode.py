"""``acord-bench perf``'s episode figures: a sweep episode over the env alone on the same steps
(the replay of a real episode's actions), the dynamic arm's episode over the kinematic arm's,
and the cost of scoring one painting. Timings are medians of repeats."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np


def _recorded_actions(
    controller: str = "acord", scenario: str = "heart", user: str = "steps", seed: int = 0
) -> np.ndarray:
    """The actions of one real leaderboard episode (the brush on the paper, painting)."""
    from acord_bench.rollout import run_episode

    return np.asarray(run_episode(controller, scenario, user, seed).trace["action"])


def _replay(actions: np.ndarray) -> Any:
    """A controller that plays ``actions`` back, one per step, from the start each reset."""
    from acord_bench.rollout import PolicyController

    class Replay(PolicyController):
        def reset(self, task: Any, seed: int, choice: int | None = None) -> None:
            super().reset(task, seed, choice)
            self.i = 0

        def act(self, obs: np.ndarray, user_input: Any) -> np.ndarray:
            self.i += 1
            return actions[min(self.i - 1, len(actions) - 1)]

    return Replay(lambda obs: actions[0])


#: The parts of a sweep episode that ``episode_overhead`` times (see ``rollout``).
EPISODE_PARTS = ("setup", "user", "controller", "env", "record", "scoring", "packing")


def episode_overhead(
    controllers: Sequence[str],
    *,
    scenario: str = "heart",
    user: str = "steps",
    seed: int = 0,
    repeats: int = 5,
) -> dict[str, Any]:
    """Per controller: a sweep episode's wall time (``run_job`` as a worker runs it, with the
    worker's reused world, no part timed) over the env alone replaying that episode's actions
    (the same steps, the same painting), the median of ``repeats`` rounds that each time
    both, and the time of each part of the episode (from a run of the same episode with its
    parts timed, beside each timed one)."""
    from acord_bench.protocol import load_protocol
    from acord_bench.rollout import EpisodeSeeds, rollout, run_episode
    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scenarios.world import PaintingWorld
    from acord_bench.sweep.engine import plan, run_job
    from acord_bench.sweep.worker import freeze_what_is_loaded

    out: dict[str, Any] = {}
    env_kwargs = load_protocol("paper").env_kwargs()
    with PaintingWorld() as world:
        for controller in controllers:
            job = next(iter(plan([controller], [scenario], [user], [seed])))
            run_job(job, world)  # warm: imports, policy loading
            record = run_episode(controller, scenario, user, seed, world=world)
            freeze_what_is_loaded()  # as a worker does after its episodes
            replay = _replay(np.asarray(record.trace["action"]))
            times, parts, timed, env_times = [], [], [], []
            for _ in range(repeats):
                # The episode's time untimed (the clock reads of the parts' laps are not a
                # sweep's cost); its parts from the same episode run again beside it; and the
                # env alone on its steps in the same round, so that the host's drifting speed
                # falls on both sides of the ratio alike.
                start = time.perf_counter()
                run_job(job, world)
                times.append(time.perf_counter() - start)
                timings: dict[str, float] = {}
                start = time.perf_counter()
                run_job(job, world, timings)
                timed.append(time.perf_counter() - start)
                parts.append(timings)
                env = PaintingEnv(scenario, world=world, **env_kwargs)
                try:
                    start = time.perf_counter()
                    rollout(env, replay, seeds=EpisodeSeeds.derive(seed), record=False)
                    env_times.append(time.perf_counter() - start)
                finally:
                    env.close()
            episode, alone = float(np.median(times)), float(np.median(env_times))
            out[controller] = {
                "steps": record.steps,
                "episode_ms": 1000 * episode,
                "env_ms": 1000 * alone,
                # each round's episode over its env alone: the host's speed within a round
                "ratio": float(np.median(np.divide(times, env_times))),
                # the run whose parts were timed, whole (its parts are disjoint laps of it)
                "timed_episode_ms": 1000 * float(np.median(timed)),
                "parts_ms": {
                    k: 1000 * float(np.median([p.get(k, 0.0) for p in parts]))
                    for k in EPISODE_PARTS
                },
            }
    return out


def arm_cost(
    controllers: Sequence[str],
    *,
    scenario: str = "heart",
    user: str = "steps",
    seed: int = 0,
    repeats: int = 3,
) -> dict[str, Any]:
    """Per controller: a sweep episode's wall time on the dynamic arm (``paper-dynamic``) over
    the same episode on the kinematic arm (``paper``), in the same worker world."""
    from acord_bench.scenarios.world import PaintingWorld
    from acord_bench.sweep.engine import plan, run_job
    from acord_bench.sweep.worker import freeze_what_is_loaded

    out: dict[str, Any] = {}
    with PaintingWorld() as world:
        for controller in controllers:
            jobs = {
                protocol: next(
                    iter(plan([controller], [scenario], [user], [seed], protocols=[protocol]))
                )
                for protocol in ("paper", "paper-dynamic")
            }
            times: dict[str, list[float]] = {protocol: [] for protocol in jobs}
            for job in jobs.values():
                run_job(job, world)  # warm
            freeze_what_is_loaded()  # as a worker does after its episodes
            for _ in range(repeats):  # both arms in each round: the host's speed drifts
                for protocol, job in jobs.items():
                    start = time.perf_counter()
                    run_job(job, world)
                    times[protocol].append(time.perf_counter() - start)
            kinematic, dynamic = times["paper"], times["paper-dynamic"]
            out[controller] = {
                "kinematic_ms": 1000 * float(np.median(kinematic)),
                "dynamic_ms": 1000 * float(np.median(dynamic)),
                "ratio": float(np.median(np.divide(dynamic, kinematic))),
            }
    return out


def scoring_ms(repeats: int = 20) -> dict[str, Any]:
    """Coverage and consistency of one real painting (the tracer on the heart), ms each."""
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.rollout import EpisodeSeeds, rollout
    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scoring import consistency, coverage

    env = PaintingEnv("heart")
    try:
        record = rollout(env, TracerController(press=0.006, pitch=0.0), seeds=EpisodeSeeds(env=0))
    finally:
        env.close()
    assert record.paint is not None and record.template is not None
    out = {}
    for name, fn in (("coverage_ms", coverage), ("consistency_ms", consistency)):
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn(record.paint, record.template)
            times.append(time.perf_counter() - start)
        out[name] = 1000 * float(np.median(times))
    out["canvas_px"] = list(record.paint.shape)
    return out
