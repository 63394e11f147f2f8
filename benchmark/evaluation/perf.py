"""``acord-bench perf``: each part's speed as a ratio to the limit it rides on, measured in one
process, in one run.

- an env step over its own PyBullet work: every PyBullet call the steps of a real episode
  make, recorded with their arguments and replayed bare from the same start (two IK passes,
  the joint resets, forward kinematics, the contact queries; on the dynamic arm also the
  servo's physics steps): target >= 0.5 on the kinematic arm and on the dynamic arm;
- env steps/s with painting, over a minimal PyBullet loop on the same URDF (one IK to the
  tip, joint reset, forward kinematics, a contact query; less than a step's own PyBullet
  work, kept as the figure the first measurements used): target >= 0.5;
- an episode in the sweep (``run_job``: env set-up, controller, user, scoring, packing), over
  the env alone on the same steps: target <= 1.5;
- consistency, ms per painting: target <= 5;
- ACORD training steps/s over plain SB3 SAC on the same env and nets: target >= 0.9;
- 2 workers over 1 worker on the same matrix: target >= 1.9; Ray over the local pool on the
  same cores: target >= 0.9;
- a sweep episode on the dynamic arm (``paper-dynamic``) over the same episode on the
  kinematic arm (``paper``): target <= 3.

Timings are medians of repeats; nothing here is asserted in tests.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

TARGETS = {
    "env_over_physics": (">=", 0.5),
    "dynamic_env_over_physics": (">=", 0.5),
    "env_over_raw": (">=", 0.5),
    "episode_over_env": ("<=", 1.5),
    "consistency_ms": ("<=", 5.0),
    "acord_over_sac": (">=", 0.9),
    "two_workers_speedup": (">=", 1.9),
    "ray_over_local": (">=", 0.9),
    "dynamic_over_kinematic": ("<=", 3.0),
}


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
        world.reset(np.array([0.47, 0.0]), 0.004, 0.0)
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
    timed(env.brush, "step", "paint deposit")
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
    worker's reused world) over the env alone replaying that episode's actions (the same
    steps, the same painting), and the time of each part of the episode."""
    from acord_bench.protocol import load_protocol
    from acord_bench.rollout import EpisodeSeeds, rollout, run_episode
    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scenarios.world import PaintingWorld
    from acord_bench.sweep.engine import plan, run_job

    out: dict[str, Any] = {}
    with PaintingWorld() as world:
        for controller in controllers:
            job = next(iter(plan([controller], [scenario], [user], [seed])))
            run_job(job, world)  # warm: imports, policy loading
            times, parts = [], []
            for _ in range(repeats):
                timings: dict[str, float] = {}
                start = time.perf_counter()
                run_job(job, world, timings)
                times.append(time.perf_counter() - start)
                parts.append(timings)
            record = run_episode(controller, scenario, user, seed, world=world)
            actions = np.asarray(record.trace["action"])
            env = PaintingEnv(scenario, world=world, **load_protocol("paper").env_kwargs())
            replay = _replay(actions)
            env_times = []
            try:
                for _ in range(repeats):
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
                "ratio": episode / alone,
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

    out: dict[str, Any] = {}
    with PaintingWorld() as world:
        for controller in controllers:
            medians = {}
            for protocol in ("paper", "paper-dynamic"):
                job = next(
                    iter(plan([controller], [scenario], [user], [seed], protocols=[protocol]))
                )
                run_job(job, world)  # warm
                times = []
                for _ in range(repeats):
                    start = time.perf_counter()
                    run_job(job, world)
                    times.append(time.perf_counter() - start)
                medians[protocol] = float(np.median(times))
            out[controller] = {
                "kinematic_ms": 1000 * medians["paper"],
                "dynamic_ms": 1000 * medians["paper-dynamic"],
                "ratio": medians["paper-dynamic"] / medians["paper"],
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


def sweep_scaling(out_root: Path, *, ray: bool = True) -> dict[str, Any]:
    """The default leaderboard (``acord-bench run``'s matrix) with 1 and 2 workers, and on
    Ray, each into a fresh store; Ray's start-up (``ray.init`` and its first task) is also
    timed on its own, since a user with a running cluster (``--address``) does not pay it."""
    from acord_bench.sweep.leaderboard_run import run_leaderboard

    times: dict[str, Any] = {}
    episodes = 0
    for name, kwargs in (
        ("1 worker", {"workers": 1}),
        ("2 workers", {"workers": 2}),
        ("ray", {"workers": 2, "backend": "ray"}),
    ):
        if name == "ray" and not ray:
            continue
        start = time.perf_counter()
        try:
            result = run_leaderboard(
                out=out_root / name.replace(" ", "_"),
                report=False,
                progress=False,
                quiet=True,
                **kwargs,
            )
        except Exception as exc:  # Ray missing: say so in the table
            times[name] = math.nan
            times[f"{name} error"] = str(exc)
            continue
        times[name] = time.perf_counter() - start
        episodes = result["counts"]["ran"]
    if ray and times.get("ray") == times.get("ray"):
        times["ray_startup_s"] = _ray_startup()
    out: dict[str, Any] = {
        "episodes": episodes,
        **times,
        "two_workers_speedup": times["1 worker"] / times["2 workers"],
    }
    ray_s = times.get("ray", math.nan)
    out["ray_over_local"] = times["2 workers"] / ray_s if ray_s == ray_s else math.nan
    if "ray_startup_s" in times:
        out["ray_over_local_started"] = times["2 workers"] / (ray_s - times["ray_startup_s"])
    return out


_CEILING_SCRIPT = """
import sys, time
from acord_bench.sweep.engine import _one_thread_per_worker, plan, run_job
from acord_bench.scenarios.world import PaintingWorld
_one_thread_per_worker()
jobs = list(plan([sys.argv[1]], ["heart", "house"], ["steps"], list(range(int(sys.argv[2])))))
with PaintingWorld() as world:
    run_job(jobs[0], world)
    start = time.perf_counter()
    for job in jobs:
        run_job(job, world)
    print(time.perf_counter() - start)
"""


def parallel_ceiling(controller: str = "acord", seeds: int = 6) -> dict[str, float]:
    """What two workers can gain on this machine at best: the same episodes in one process,
    then in two independent processes side by side (no sweep, no parent, no start-up in the
    timing). Two vCPUs that share caches, memory bandwidth or a host core scale less than 2x."""
    import subprocess
    import sys

    def launch() -> subprocess.Popen[str]:
        return subprocess.Popen(
            [sys.executable, "-c", _CEILING_SCRIPT, controller, str(seeds)],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )

    def seconds(proc: subprocess.Popen[str]) -> float:
        out, _ = proc.communicate(timeout=600)
        return float(out.strip().splitlines()[-1])

    alone = seconds(launch())
    pair = [launch(), launch()]
    together = [seconds(p) for p in pair]
    return {"alone_s": alone, "side_by_side_s": together, "speedup": 2 * alone / max(together)}


def _ray_startup() -> float:
    """Seconds from ``ray.init`` on this machine to the answer of one trivial task."""
    import ray

    start = time.perf_counter()
    ray.init(include_dashboard=False, log_to_driver=False)
    try:
        ray.get(ray.remote(lambda: 0).remote())
        return time.perf_counter() - start
    finally:
        ray.shutdown()


def measure(out_root: Path, *, training: bool = True, ray: bool = True) -> dict[str, Any]:
    """Every figure of the module docstring, in one process."""
    from acord_bench.provenance import code_versions, describe_machine

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    report: dict[str, Any] = {"machine": describe_machine(), "git": code_versions()["git_commit"]}
    report["raw_steps_per_s"] = raw_pybullet_rate()
    actions = _recorded_actions()
    report["physics"] = {
        arm: step_physics(protocol, actions=actions)
        for arm, protocol in (("kinematic", "paper"), ("dynamic", "paper-dynamic"))
    }
    report["env_over_physics"] = report["physics"]["kinematic"]["ratio"]
    report["dynamic_env_over_physics"] = report["physics"]["dynamic"]["ratio"]
    report["env_steps_per_s_paint"] = env_rate(paint=True, actions=actions)
    report["env_steps_per_s_no_paint"] = env_rate(paint=False, actions=actions)
    report["env_over_raw"] = report["env_steps_per_s_paint"] / report["raw_steps_per_s"]
    report["env_step_us"] = env_step_parts(actions=actions)
    report["episodes"] = episode_overhead(["tracer", "shared_autonomy", "acord", "library"])
    report["episode_over_env"] = max(v["ratio"] for v in report["episodes"].values())
    report["arms"] = arm_cost(["tracer", "shared_autonomy", "acord", "library"])
    report["dynamic_over_kinematic"] = max(v["ratio"] for v in report["arms"].values())
    report.update(scoring_ms())
    if training:
        from acord_bench.evaluation.learned import painting_throughput

        report["training"] = painting_throughput(
            measured_steps=1000, learning_starts=300, repeats=1
        )
        report["acord_over_sac"] = report["training"]["acord_over_sac"]
    report["sweep"] = sweep_scaling(out_root, ray=ray)
    report["parallel_ceiling"] = parallel_ceiling()
    report["two_workers_speedup"] = report["sweep"]["two_workers_speedup"]
    report["ray_over_local"] = report["sweep"]["ray_over_local"]
    return report


def table(report: dict[str, Any]) -> list[str]:
    def verdict(key: str) -> str:
        op, target = TARGETS[key]
        value = report.get(key, math.nan)
        if not isinstance(value, (int, float)) or math.isnan(value):
            return "not measured"
        ok = {">=": value >= target, "<=": value <= target, "<": value < target}[op]
        return "met" if ok else "missed"

    def physics(arm: str) -> str:
        ph = report.get("physics", {}).get(arm)
        if not ph:
            return ""
        return (
            f"{ph['physics_us']:.0f} us of PyBullet ({ph['calls_per_step']:.0f} calls) in "
            f"a {ph['env_us']:.0f} us step, {ph['protocol']}"
        )

    rows = [
        (
            "env step / its own PyBullet calls, kinematic arm",
            "env_over_physics",
            physics("kinematic"),
        ),
        (
            "env step / its own PyBullet calls, dynamic arm",
            "dynamic_env_over_physics",
            physics("dynamic"),
        ),
        (
            "env steps/s with paint (rollout) / minimal PyBullet loop",
            "env_over_raw",
            f"{report['env_steps_per_s_paint']:.0f} / {report['raw_steps_per_s']:.0f} (one IK "
            "pass, one reset, FK, one contact query: less than a step's own PyBullet work)",
        ),
        (
            "worst sweep episode / env alone (same steps)",
            "episode_over_env",
            ", ".join(f"{c} {v['ratio']:.2f}" for c, v in report["episodes"].items()),
        ),
        (
            "worst sweep episode, dynamic arm / kinematic arm",
            "dynamic_over_kinematic",
            ", ".join(
                f"{c} {v['ratio']:.2f} ({v['dynamic_ms']:.0f} / {v['kinematic_ms']:.0f} ms)"
                for c, v in report.get("arms", {}).items()
            ),
        ),
        (
            "consistency, ms per painting",
            "consistency_ms",
            f"coverage {report['coverage_ms']:.2f} ms",
        ),
        (
            "ACORD training / plain SAC steps/s",
            "acord_over_sac",
            ""
            if "training" not in report
            else f"{np.mean(report['training']['acord_steps_per_s']):.0f} / "
            f"{np.mean(report['training']['sac_steps_per_s']):.0f}",
        ),
        (
            "2 workers / 1 worker (speed-up)",
            "two_workers_speedup",
            f"{report['sweep']['1 worker']:.1f} s / {report['sweep']['2 workers']:.1f} s, "
            f"the default leaderboard ({report['sweep']['episodes']} episodes); this machine's "
            "ceiling (two independent episode loops side by side): "
            f"{report.get('parallel_ceiling', {}).get('speedup', math.nan):.2f}",
        ),
        (
            "Ray / local pool (speed)",
            "ray_over_local",
            f"Ray {report['sweep'].get('ray', math.nan):.1f} s, of which "
            f"{report['sweep'].get('ray_startup_s', math.nan):.1f} s start-up; "
            f"{report['sweep'].get('ray_over_local_started', math.nan):.2f} on a started cluster",
        ),
    ]
    lines = ["| figure | value | target | verdict | detail |", "|---|---|---|---|---|"]
    for title, key, detail in rows:
        op, target = TARGETS[key]
        value = report.get(key, math.nan)
        shown = f"{value:.2f}" if isinstance(value, (int, float)) else str(value)
        lines.append(f"| {title} | {shown} | {op} {target} | {verdict(key)} | {detail} |")
    rs = report.get("research_scale")
    if rs:
        reports_s = rs["leaderboard_s"] + rs["report_s"]
        lines.append(
            f"| {rs['episodes']} stored episodes: leaderboard + report (s) | "
            f"{reports_s:.1f} | < 30 | {'met' if reports_s < 30 else 'missed'} | "
            f"load {rs['load_s']:.1f} s, leaderboard {rs['leaderboard_s']:.1f} s, "
            f"report {rs['report_s']:.1f} s |"
        )
        lines.append(
            f"| {rs['episodes']} stored episodes: peak memory (MB) | "
            f"{rs['peak_rss_mb']:.0f} | < 2048 | "
            f"{'met' if rs['peak_rss_mb'] < 2048 else 'missed'} | store "
            f"{rs['store_mb']:.0f} MB |"
        )
    return lines


def parts_tables(report: dict[str, Any]) -> list[str]:
    """Where the time goes: an env step by part (us), and a sweep episode by part (ms)."""
    lines = ["| env step part | us per step | share |", "|---|---|---|"]
    step = report["env_step_us"]
    for part, us in step.items():
        if part != "total":
            lines.append(f"| {part} | {us:.1f} | {us / step['total']:.0%} |")
    lines += [
        f"| **total** (raw PyBullet loop: {1e6 / report['raw_steps_per_s']:.1f}) | "
        f"{step['total']:.1f} | |",
        "",
    ]
    episodes = report["episodes"]
    parts = list(next(iter(episodes.values()))["parts_ms"])
    lines += [
        "| controller | steps | episode ms | env alone ms | " + " | ".join(parts) + " |",
        "|---|---|---|---|" + "---|" * len(parts),
    ]
    for name, e in episodes.items():
        lines.append(
            f"| {name} | {e['steps']} | {e['episode_ms']:.1f} | {e['env_ms']:.1f} | "
            + " | ".join(f"{e['parts_ms'][p]:.1f}" for p in parts)
            + " |"
        )
    return lines


def write_json(report: dict[str, Any], path: Path) -> None:
    from acord_bench.jsonable import to_jsonable

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_jsonable(report), indent=2) + "\n")


def synthetic_store(path: Path, n: int, source: Path) -> int:
    """A store of ``n`` episodes: the rows of ``source`` repeated under new seeds (their
    paintings, scores and templates as they are), for measuring reports at scale."""
    from dataclasses import replace

    from acord_bench.sweep.store import ResultsStore

    with ResultsStore(source) as src:
        rows = [r for r in src.rows() if r.status == "ok"]
        templates = src.templates()
    if not rows:
        raise ValueError(f"{source} holds no episodes to copy")
    with ResultsStore(path) as dst:
        batch = []
        for i in range(n):
            r = rows[i % len(rows)]
            copy = replace(
                r,
                key=f"{r.key}|copy{i}",
                seed=r.seed + 1000 * (i // len(rows)),
                template=templates.get(r.template_digest or ""),
            )
            batch.append(copy)
            if len(batch) == 5000:
                dst.add_many(batch)
                batch = []
        dst.add_many(batch)
        return dst.count()


def build_reports(store: Path, out: Path) -> dict[str, float]:
    """The leaderboard, results.csv and the HTML report from ``store``; their wall times."""
    from acord_bench.outputs import safe_stem
    from acord_bench.reports.html import write_report
    from acord_bench.reports.leaderboard import by_protocol, protocol_tables, write_leaderboard
    from acord_bench.sweep.store import ResultsStore

    start = time.perf_counter()
    with ResultsStore(store) as st:
        rows = list(st.rows())
        templates = st.templates()
    loaded = time.perf_counter()
    summaries = protocol_tables(rows)
    write_leaderboard(rows, out, title="research scale", provenance=[], tables=summaries)
    tables = time.perf_counter()
    for protocol, members in by_protocol(rows).items():
        write_report(
            members,
            out,
            title=f"research scale: {protocol}",
            provenance=[],
            templates=templates,
            folder=f"report/{safe_stem(protocol)}",
            paired=summaries[protocol][1],
            table=summaries[protocol][0],
        )
    done = time.perf_counter()
    return {
        "rows": len(rows),
        "load_s": loaded - start,
        "leaderboard_s": tables - loaded,
        "report_s": done - tables,
        "total_s": done - start,
    }


def research_scale(n: int, source: Path, work: Path) -> dict[str, Any]:
    """Build a synthetic store of ``n`` episodes, then its reports in a fresh process, with
    that process's wall time and peak memory."""
    import resource
    import subprocess
    import sys

    store = work / "synthetic.sqlite"
    start = time.perf_counter()
    count = synthetic_store(store, n, source)
    built = time.perf_counter() - start
    code = (
        "import json, sys; from pathlib import Path; "
        "from acord_bench.evaluation.perf import build_reports; "
        "print(json.dumps(build_reports(Path(sys.argv[1]), Path(sys.argv[2]))))"
    )
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    proc = subprocess.run(
        [sys.executable, "-c", code, str(store), str(work / "out")],
        capture_output=True,
        text=True,
        check=True,
    )
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    times = json.loads(proc.stdout.strip().splitlines()[-1])
    return {
        "episodes": count,
        "store_build_s": built,
        **times,
        "peak_rss_mb": max(peak_kb, before) / 1024,
        "store_mb": store.stat().st_size / 2**20,
    }
