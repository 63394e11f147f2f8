"""``acord-bench perf``'s parallel figures: what two processes can gain on this machine at best
(:func:`parallel_ceiling`) and Ray's start-up (:func:`ray_startup`); the study's own 1- and
2-worker and Ray runs are :mod:`acord_bench.evaluation.perf_study`'s.

The ceiling runs the same episodes in one process, then in two processes side by side, each
process an independent episode loop (``run_job`` over a job list, with a reused world, as a
sweep worker runs it). Each process does its start-up first (imports, the world, one episode
of every controller and scenario, which loads the policies) and then waits at a barrier; the
timed loops start together on the parent's word, and the time is the parent's, from that word
to the last loop's end. Alone and side by side alternate, and each is the median of its
repeats, so a change of load on a shared host falls on both alike.

The ceiling the first version measured was below the speed-up the sweep reached, which a
ceiling cannot be. Two things were wrong. The sweep's figure was flattered: with one worker,
the parent wrote each row (an SQLite commit, 10-25 ms on this disk, against 100-450 ms an
episode) before it gave the worker its next episode, so the one-worker run idled through every
commit, which two workers mostly hide (the engine now gives out the next episode first,
:mod:`acord_bench.sweep.engine`; it now also writes the rows in a thread other than the one
that tends the workers, so a commit no longer keeps the other worker of two waiting for its
next job: 3.6 ms a job on average before, 1.6 ms after). And the ceiling measured other work
than the sweep (ACORD's episodes alone, against the leaderboard's mix of four controllers),
from one loop alone and one pair, once each, minutes away from the sweep it was compared with,
on a host whose load changes within a minute (two runs of the same loop alone, back to back,
differed by 11 % here); and a loop that failed stopped perf without its reason (its errors went
nowhere). Now the ceiling runs a sample of the measured sweep's own episodes, alternates alone
and side by side with medians, starts the loops together after their start-up, and reports a
loop that fails.

The sweep's speed-up it is set against (:mod:`~acord_bench.evaluation.perf_study`) counted
what the ceiling leaves out: every worker's start-up (seconds: torch, numba's caches, the
policies; 2.5-5 s a worker here) and, until the workers stopped without the interpreter's
teardown, 1-2.5 s at the sweep's end, a fixed part of both runs that pulls their ratio towards
1 (0.90 of the ceiling was measured so). It is now the ratio of the sweeps' steady rates, after
every worker's first episode, as the ceiling's loops are timed after theirs; the whole runs'
ratio is reported beside it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

_LOOP_SCRIPT = r"""
import pickle, sys, time
from acord_bench.quiet import import_pybullet_quietly
import_pybullet_quietly()
from acord_bench.sweep.worker import _one_thread_per_worker, freeze_what_is_loaded, run_job
from acord_bench.scenarios.world import PaintingWorld
_one_thread_per_worker()
with open(sys.argv[1], "rb") as fh:
    jobs = pickle.load(fh)
with PaintingWorld() as world:
    warmed = set()
    for job in jobs:  # imports, policy loads, scenario files: once per kind, not timed
        kind = (job.controller, job.scenario, job.protocol)
        if kind not in warmed:
            warmed.add(kind)
            run_job(job, world)
    freeze_what_is_loaded()  # as a worker does after its episodes
    print("ready", flush=True)
    if sys.stdin.readline().strip() != "go":
        sys.exit(3)
    start = time.perf_counter()
    for job in jobs:
        run_job(job, world)
    print(time.perf_counter() - start, flush=True)
"""


def sample_jobs(jobs: Sequence[Any], n: int) -> list[Any]:
    """``n`` jobs spread evenly over ``jobs`` (every k-th), so the sample keeps the plan's mix
    of controllers, scenarios and users."""
    if n < 1:
        raise ValueError(f"a sample needs 1 job or more, got {n}")
    if n >= len(jobs):
        return list(jobs)
    picks = np.linspace(0, len(jobs) - 1, n).round().astype(int)
    return [jobs[int(i)] for i in picks]


def _side_by_side(jobs_file: Path, processes: int, log: Path) -> dict[str, Any]:
    """``processes`` episode loops over the jobs in ``jobs_file``, started together."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    procs = []
    with log.open("a", encoding="utf-8") as err:
        try:
            for _ in range(processes):
                procs.append(
                    subprocess.Popen(
                        [sys.executable, "-c", _LOOP_SCRIPT, str(jobs_file)],
                        stdin=subprocess.PIPE,
                        stdout=subprocess.PIPE,
                        stderr=err,
                        text=True,
                        env=env,
                    )
                )
            for proc in procs:
                assert proc.stdout is not None and proc.stdin is not None
                if proc.stdout.readline().strip() != "ready":
                    raise RuntimeError(f"an episode loop failed to start; see {log}")
            start = time.perf_counter()
            for proc in procs:
                assert proc.stdin is not None
                proc.stdin.write("go\n")
                proc.stdin.flush()
            own = []
            for proc in procs:
                assert proc.stdout is not None
                line = proc.stdout.readline().strip()
                if not line:
                    raise RuntimeError(f"an episode loop failed; see {log}")
                own.append(float(line))
            wall = time.perf_counter() - start
        finally:
            for proc in procs:
                if proc.poll() is None:
                    try:
                        proc.wait(timeout=60)
                    except subprocess.TimeoutExpired:
                        proc.kill()
                        proc.wait()
    return {"wall_s": wall, "own_s": own}


def parallel_ceiling(
    jobs: Sequence[Any], work: Path, *, processes: int = 2, repeats: int = 3
) -> dict[str, Any]:
    """What ``processes`` workers can gain at best on this machine, on ``jobs``: the wall time
    of one episode loop over them alone, against ``processes`` loops side by side (each over
    all of them, so together they do ``processes`` times the work), alternating, medians of
    ``repeats``. ``speedup`` = processes x alone / side by side."""
    import pickle

    work.mkdir(parents=True, exist_ok=True)
    jobs_file = work / "ceiling-jobs.pkl"
    jobs_file.write_bytes(pickle.dumps(list(jobs)))
    log = work / "ceiling.log"
    alone, together = [], []
    for _ in range(repeats):
        alone.append(_side_by_side(jobs_file, 1, log)["wall_s"])
        together.append(_side_by_side(jobs_file, processes, log)["wall_s"])
    a, t = float(np.median(alone)), float(np.median(together))
    return {
        "episodes": len(jobs),
        "processes": processes,
        "alone_s": alone,
        "side_by_side_s": together,
        "speedup": processes * a / t,
    }


def ray_startup(num_cpus: int | None = None) -> float:
    """Seconds from ``ray.init`` on this machine to the answer of one trivial task."""
    import ray

    start = time.perf_counter()
    ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    try:
        ray.get(ray.remote(lambda: 0).remote())
        return time.perf_counter() - start
    finally:
        ray.shutdown()
