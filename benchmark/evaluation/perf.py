"""``acord-bench perf``: each part's speed as a ratio to the limit it rides on, measured in one
process, in one run, each figure beside its target (:data:`TARGETS`, issue 38's):

- an env step over its own PyBullet work: every PyBullet call the steps of a real episode
  make, recorded with their arguments and replayed bare from the same start (two IK passes,
  the joint resets, forward kinematics, the contact queries; on the dynamic arm also the
  servo's physics steps): >= 0.5 on the kinematic arm and on the dynamic arm (this module);
- env steps/s with painting over a minimal PyBullet loop on the same URDF (less than a step's
  own PyBullet work; the figure the first measurements used): >= 0.5 (this module);
- a sweep episode (``run_job``: set-up, controller, user, scoring, packing) over the env alone
  on the same steps: <= 1.3; the dynamic arm's episode over the kinematic arm's: <= 3;
  consistency, ms per painting: <= 5 (:mod:`~acord_bench.evaluation.perf_episode`);
- ACORD training steps/s over plain SB3 SAC on the same env and nets: >= 0.9;
- ``simulate-study --participants 23 --replications 2``: 2 workers' speed-up over this
  machine's ceiling for two processes on the same episodes, >= 0.95; Ray over the local
  pool, >= 0.9; and the projected minutes of 100 replications, <= 15
  (:mod:`~acord_bench.evaluation.perf_study`, :mod:`~acord_bench.evaluation.perf_parallel`);
- with ``--research-scale N``, reports over a store of N episodes
  (:mod:`~acord_bench.evaluation.perf_scale`).

The tables are :mod:`~acord_bench.evaluation.perf_table`'s, the page
:mod:`~acord_bench.evaluation.perf_page`'s, the growth curves
:mod:`~acord_bench.evaluation.perf_curves`'. Timings are medians of repeats; nothing here is
asserted in tests.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.evaluation.perf_episode import (
    EPISODE_PARTS,
    _recorded_actions,
    _replay,
    arm_cost,
    episode_overhead,
    scoring_ms,
)
from acord_bench.evaluation.perf_parallel import parallel_ceiling
from acord_bench.evaluation.perf_scale import build_reports, research_scale, synthetic_store
from acord_bench.evaluation.perf_study import study_cost
from acord_bench.evaluation.perf_table import TARGETS, parts_tables, table, write_json
from acord_bench.provenance import Provenance, capture_provenance

__all__ = [
    "EPISODE_PARTS",
    "QUICK",
    "TARGETS",
    "Sizes",
    "arm_cost",
    "build_reports",
    "env_rate",
    "env_step_parts",
    "episode_overhead",
    "measure",
    "parallel_ceiling",
    "parts_tables",
    "raw_pybullet_rate",
    "research_scale",
    "scoring_ms",
    "step_physics",
    "study_cost",
    "synthetic_store",
    "table",
    "write_json",
]


@dataclass(frozen=True)
class Sizes:
    """How much each measurement runs (the defaults are the reported figures' sizes)."""

    steps: int = 2000  #: env steps of the rate and parts measurements
    repeats: int = 3  #: repeats of the rates
    physics_repeats: int = 5
    episode_repeats: int = 5
    arm_repeats: int = 3
    scoring_repeats: int = 20
    training_steps: int = 1000
    learning_starts: int = 300
    #: ACORD and SAC trainings taken in turn: one pair moved by about 5 % between runs
    training_repeats: int = 3
    study_participants: int = 23
    study_replications: int = 2
    target_replications: int = 100
    ceiling_jobs: int = 40
    ceiling_repeats: int = 3


#: Every measurement at a small size: a check that ``perf`` runs end to end (``--quick``),
#: not figures to report.
QUICK = Sizes(
    steps=200,
    repeats=1,
    physics_repeats=1,
    episode_repeats=1,
    arm_repeats=1,
    scoring_repeats=2,
    training_steps=60,
    learning_starts=30,
    training_repeats=1,
    study_participants=3,
    study_replications=1,
    target_replications=4,
    ceiling_jobs=3,
    ceiling_repeats=1,
)


def _median_rate(run: Callable[[], int], repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        steps = run()
        rates.append(steps / (time.perf_counter() - start))
    return float(np.median(rates))


def raw_pybullet_rate(steps: int = 2000, repeats: int = 3) -> float:
    """Control steps/s of the bare PyBullet calls one env step needs, on the project's URDF."""
    import pybullet as p

    from acord_bench.scenarios.world import PaintingWorld, flange_orientation

    world = PaintingWorld()
    try:
        cid, body, tip = world.client, world.robot, world.tip_link
        joints = list(world._joint_ids)
        world.reset((0.47, 0.0), 0.004, 0.0)
        target = world.commanded_tip()

        def loop() -> int:
            for k in range(steps):
                pos = (target[0] + 0.02 * math.sin(k / 50), target[1], target[2])
                q = p.calculateInverseKinematics(
                    body, tip, pos, flange_orientation(0.0), physicsClientId=cid
                )
                p.resetJointStatesMultiDof(body, joints, [[v] for v in q[:7]], physicsClientId=cid)
                p.getLinkState(body, tip, computeForwardKinematics=True, physicsClientId=cid)
                p.performCollisionDetection(physicsClientId=cid)
                p.getContactPoints(bodyA=body, physicsClientId=cid)
            return steps

        return _median_rate(loop, repeats)
    finally:
        world.close()


def env_rate(
    *,
    paint: bool,
    steps: int = 2000,
    repeats: int = 3,
    scenario: str = "heart",
    actions: np.ndarray | None = None,
) -> float:
    """Env steps/s under the paper protocol, replaying a real episode's actions (ACORD on the
    heart by default), so the brush is on the paper and paints as it does in the sweep."""
    from acord_bench.protocol import load_protocol
    from acord_bench.rollout import EpisodeSeeds, rollout
    from acord_bench.scenarios.env import PaintingEnv

    actions = _recorded_actions(scenario=scenario) if actions is None else actions
    env = PaintingEnv(scenario, paint=paint, **load_protocol("paper").env_kwargs())
    replay = _replay(actions)
    try:

        def loop() -> int:
            done = 0
            while done < steps:
                record = rollout(
                    env, replay, seeds=EpisodeSeeds.derive(0), max_steps=steps - done, record=False
                )
                done += record.steps
            return done

        return _median_rate(loop, repeats)
    finally:
        env.close()


def _record_physics(env: Any, actions: np.ndarray, seed: int) -> tuple[list[Any], int]:
    """Every PyBullet call ``env.step`` makes while replaying ``actions`` from
    ``env.reset(seed=seed)``: (function, args, kwargs) in order, and the steps taken."""
    import copy

    import pybullet as p

    calls: list[Any] = []
    stepping = [False]
    originals = {
        name: getattr(p, name)
        for name in dir(p)
        if not name.startswith("_")
        and type(getattr(p, name)).__name__ == "builtin_function_or_method"
    }

    def recorder(fn: Any) -> Any:
        def call(*args: Any, **kwargs: Any) -> Any:
            if stepping[0]:
                calls.append((fn, copy.deepcopy(args), copy.deepcopy(kwargs)))
            return fn(*args, **kwargs)

        return call

    for name, fn in originals.items():
        setattr(p, name, recorder(fn))
    steps = 0
    try:
        env.reset(seed=seed)
        for action in actions:
            stepping[0] = True
            try:
                *_, terminated, truncated, _ = env.step(action)
            finally:
                stepping[0] = False
            steps += 1
            if terminated or truncated:
                break
    finally:
        for name, fn in originals.items():
            setattr(p, name, fn)
    return calls, steps


def step_physics(
    protocol: str = "paper",
    *,
    scenario: str = "heart",
    actions: np.ndarray | None = None,
    repeats: int = 5,
) -> dict[str, Any]:
    """An env step (with painting) against its own PyBullet work, in us per step: the env
    replaying a real episode's actions (ACORD on the heart), and every PyBullet call those
    steps made, with the same arguments, replayed bare from the same reset (less the cost of
    the replay loop itself, measured with a no-op in each call's place). Interleaved
    repeats, medians."""
    from acord_bench.protocol import load_protocol
    from acord_bench.scenarios.env import PaintingEnv

    actions = _recorded_actions(scenario=scenario) if actions is None else actions
    env = PaintingEnv(scenario, **load_protocol(protocol).env_kwargs())
    seed = 0
    try:
        calls, steps = _record_physics(env, actions, seed)

        def env_loop() -> float:
            env.reset(seed=seed)
            start = time.perf_counter()
            for action in actions[:steps]:
                env.step(action)
            return time.perf_counter() - start

        def bare(noop: bool) -> float:
            env.reset(seed=seed)

            def skip(*args: Any, **kwargs: Any) -> None:
                return None

            start = time.perf_counter()
            for fn, args, kwargs in calls:
                (skip if noop else fn)(*args, **kwargs)
            return time.perf_counter() - start

        env_s, bare_s, loop_s = [], [], []
        for _ in range(repeats):
            env_s.append(env_loop())
            bare_s.append(bare(False))
            loop_s.append(bare(True))
    finally:
        env.close()
    env_us = 1e6 * float(np.median(env_s)) / steps
    physics_us = 1e6 * (float(np.median(bare_s)) - float(np.median(loop_s))) / steps
    return {
        "protocol": protocol,
        "steps": steps,
        "calls_per_step": len(calls) / steps,
        "env_us": env_us,
        "physics_us": physics_us,
        "ratio": physics_us / env_us,
    }


def env_step_parts(steps: int = 2000, actions: np.ndarray | None = None) -> dict[str, float]:
    """Microseconds per env step in each part of ``PaintingEnv.step`` (replaying a real
    painting episode under the paper protocol), by wrapping the parts of one env instance
    in timers; ``rest`` is the step's own Python (clipping, the reference policy, reward,
    bookkeeping) and the timers' own cost."""
    from acord_bench.protocol import load_protocol
    from acord_bench.rollout import EpisodeSeeds, rollout
    from acord_bench.scenarios.env import PaintingEnv

    actions = _recorded_actions() if actions is None else actions
    env = PaintingEnv("heart", **load_protocol("paper").env_kwargs())
    spent: dict[str, float] = {}
    inside = [False]  # reset() solves IK too: count a part only inside step()

    def timed(owner: Any, name: str, part: str) -> None:
        inner = getattr(owner, name)

        def wrapper(*args: Any, **kwargs: Any) -> Any:
            outer = part == "step"
            if not (inside[0] or outer):
                return inner(*args, **kwargs)
            inside[0] = True
            start = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                spent[part] = spent.get(part, 0.0) + time.perf_counter() - start
                if outer:
                    inside[0] = False

        setattr(owner, name, wrapper)

    import acord_bench.scenarios.env as env_module

    world = env.world
    window = getattr(env_module, "canvas_window", None)
    if window is not None:  # the user's view of the canvas, made in every step's info
        timed(env_module, "canvas_window", "perception window")
    timed(world, "_solve_ik", "IK (two passes)")
    timed(world, "_measure_tip", "forward kinematics")
    timed(world, "collision", "collision query")
    timed(env.brush, "touch_and_look", "paint deposit")
    timed(env, "_observation", "observation")
    timed(env, "_info", "info")
    timed(env, "step", "step")
    replay = _replay(actions)
    try:
        done = 0
        while done < steps:
            done += rollout(
                env, replay, seeds=EpisodeSeeds.derive(0), max_steps=steps - done, record=False
            ).steps
    finally:
        env.close()
        if window is not None:
            env_module.canvas_window = window  # type: ignore[attr-defined]
    total = spent.pop("step")
    # The window is made inside the info: counted there once, shown apart.
    if "perception window" in spent and "info" in spent:
        spent["info"] -= spent["perception window"]
    out = {k: 1e6 * v / done for k, v in spent.items()}
    out["rest"] = 1e6 * total / done - sum(out.values())
    out["total"] = 1e6 * total / done
    return out


def measure(
    out_root: Path,
    *,
    training: bool = True,
    ray: bool = True,
    sizes: Sizes = Sizes(),
    provenance: Provenance | None = None,
) -> dict[str, Any]:
    """Every figure of the module docstring, in one process. ``provenance``: the run's,
    taken when it started (default: taken as this starts)."""
    provenance = provenance or capture_provenance()

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    n, repeats = sizes.steps, sizes.repeats
    report: dict[str, Any] = {"machine": provenance.machine, "git": provenance.git_commit}
    report["raw_steps_per_s"] = raw_pybullet_rate(steps=n, repeats=repeats)
    actions = _recorded_actions()
    report["physics"] = {
        arm: step_physics(protocol, actions=actions, repeats=sizes.physics_repeats)
        for arm, protocol in (("kinematic", "paper"), ("dynamic", "paper-dynamic"))
    }
    report["env_over_physics"] = report["physics"]["kinematic"]["ratio"]
    report["dynamic_env_over_physics"] = report["physics"]["dynamic"]["ratio"]
    for key, paint in (("env_steps_per_s_paint", True), ("env_steps_per_s_no_paint", False)):
        report[key] = env_rate(paint=paint, actions=actions, steps=n, repeats=repeats)
    report["env_over_raw"] = report["env_steps_per_s_paint"] / report["raw_steps_per_s"]
    report["env_step_us"] = env_step_parts(steps=n, actions=actions)
    controllers = ["tracer", "shared_autonomy", "acord", "library"]
    report["episodes"] = episode_overhead(controllers, repeats=sizes.episode_repeats)
    report["episode_over_env"] = max(v["ratio"] for v in report["episodes"].values())
    report["arms"] = arm_cost(controllers, repeats=sizes.arm_repeats)
    report["dynamic_over_kinematic"] = max(v["ratio"] for v in report["arms"].values())
    report.update(scoring_ms(repeats=sizes.scoring_repeats))
    if training:
        from acord_bench.evaluation.learned import painting_throughput

        report["training"] = painting_throughput(
            measured_steps=sizes.training_steps,
            learning_starts=sizes.learning_starts,
            repeats=sizes.training_repeats,
        )
        report["acord_over_sac"] = report["training"]["acord_over_sac"]
    study = study_cost(
        out_root,
        participants=sizes.study_participants,
        replications=sizes.study_replications,
        target_replications=sizes.target_replications,
        ray=ray,
        ceiling_jobs=sizes.ceiling_jobs,
        ceiling_repeats=sizes.ceiling_repeats,
    )
    report["study"] = study
    report["two_workers_of_ceiling"] = study["two_workers_of_ceiling"]
    report["ray_over_local"] = study.get("ray_over_local", math.nan)
    report["study_minutes"] = study["projected_minutes"]
    report["sizes"] = sizes.__dict__.copy()
    return report
