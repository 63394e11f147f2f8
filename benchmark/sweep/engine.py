"""Sweeps: every controller x scenario x user x seed, in parallel, resumable, on one engine.

A sweep is a list of :class:`Job`. Each job has a key that names everything that decides its
result (controller and its version, scenario, user, seed, the env and controller kwargs);
jobs whose key is already in the store are skipped, so re-running a finished sweep costs
nothing and a killed one picks up where it stopped. Episodes run in worker processes (the
local backend) or on Ray (``backend="ray"``); the parent alone writes to the store, one
committed row per finished episode.
"""

from __future__ import annotations

import hashlib
import json
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

from acord_bench.errors import AcordBenchError
from acord_bench.provenance import code_versions
from acord_bench.sweep.store import EpisodeRow, ResultsStore, StoredTemplate, pack_raster


@dataclass(frozen=True)
class Job:
    controller: str
    scenario: str
    user: str
    seed: int
    env_kwargs: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    controller_kwargs: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    controller_version: str = "1"
    protocol: str = "paper"
    #: the resolved protocol (its fields), so an edited protocol file never reuses a row
    protocol_definition: dict[str, Any] = field(default_factory=dict, hash=False,
                                                compare=False)

    @property
    def key(self) -> str:
        settings = json.dumps({"env": self.env_kwargs, "controller": self.controller_kwargs,
                               "controller_version": self.controller_version,
                               "protocol": self.protocol_definition}, sort_keys=True)
        digest = hashlib.sha256(settings.encode()).hexdigest()[:12]
        name = self.protocol_definition.get("name", self.protocol)
        return (f"{name}|{self.controller}|{self.scenario}|{self.user}|{self.seed}|"
                f"{digest}")


def plan(controllers: Sequence[str], scenarios: Sequence[str], users: Sequence[str],
         seeds: Sequence[int], *, protocols: Sequence[str] = ("paper",),
         env_kwargs: dict[str, Any] | None = None) -> list[Job]:
    """The job list, after checking every name (unknown names fail before anything runs)."""
    from acord_bench.controllers.registry import controller_class
    from acord_bench.protocol import load_protocol
    from acord_bench.scenarios.shapes import load_scenario
    from acord_bench.scenarios.users import load_user

    versions = {c: str(getattr(controller_class(c), "version", "1")) for c in controllers}
    for s in scenarios:
        load_scenario(s)  # validates names and files, with the file and field on error
    for u in users:
        load_user(u)
    resolved = {p: load_protocol(p) for p in protocols}
    return [Job(c, s, u, int(seed), dict(env_kwargs or {}), {}, versions[c],
                p, resolved[p].as_dict())
            for p in protocols for c in controllers for s in scenarios for u in users
            for seed in seeds]


def run_job(job: Job) -> EpisodeRow:
    """Run one job to a store row. Never raises: a harness error becomes an 'error' row."""
    from acord_bench.rollout import run_episode

    config = {"env_kwargs": job.env_kwargs, "controller_kwargs": job.controller_kwargs,
              "protocol": job.protocol_definition.get("name", job.protocol)}
    try:
        result = run_episode(job.controller, job.scenario, job.user, job.seed,
                             protocol=job.protocol, env_kwargs=job.env_kwargs or None,
                             controller_kwargs=job.controller_kwargs or None)
    except Exception as exc:  # the sweep goes on; the row says why this one did not run
        reason = f"{type(exc).__name__}: {exc}"
        return EpisodeRow(job.key, job.controller, job.scenario, job.user, job.seed, "error",
                          reason, {}, {**config, "traceback": traceback.format_exc()},
                          code_versions(), job.controller_version, None)
    assert result.paint is not None and result.template is not None
    template = StoredTemplate.make(result.scenario, result.scenario_definition or {},
                                   result.template, float(result.resolution or 0.0))
    config.update(result.config)
    config["paint_shape"] = list(result.paint.shape)
    config["template_digest"] = template.digest
    scores = dict(result.scores)
    return EpisodeRow(job.key, job.controller, result.scenario, job.user, job.seed, "ok",
                      scores.get("failure"), scores, config, code_versions(),
                      job.controller_version, pack_raster(result.paint), template)


def _one_thread_per_worker() -> None:
    """Episodes are small: one BLAS/torch thread each, so N workers use N cores, not N^2."""
    import os

    os.environ["OMP_NUM_THREADS"] = "1"
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return
    torch.set_num_threads(1)


def run_sweep(jobs: Sequence[Job], store: ResultsStore, *, workers: int = 2,
              backend: str = "local", address: str | None = None, progress: bool = True,
              on_row: Callable[[EpisodeRow], None] | None = None) -> dict[str, int]:
    """Run the jobs missing from ``store``; returns counts (planned, skipped, ran, errors)."""
    done = store.keys()
    todo = [j for j in jobs if j.key not in done]
    counts = {"planned": len(jobs), "skipped": len(jobs) - len(todo), "ran": 0, "errors": 0}
    if not todo:
        return counts
    from tqdm.auto import tqdm

    bar = tqdm(total=len(todo), desc="episodes", disable=not progress, unit="ep")

    def record(row: EpisodeRow) -> None:
        store.add(row)
        counts["ran"] += 1
        counts["errors"] += row.status == "error"
        bar.update(1)
        if on_row is not None:
            on_row(row)

    try:
        if backend == "ray":
            _run_ray(todo, record, address)
        elif backend == "local":
            if workers <= 1:
                _one_thread_per_worker()
                for job in todo:
                    record(run_job(job))
            else:
                _run_pool(todo, record, workers)
        else:
            raise AcordBenchError(f"unknown backend {backend!r}; use 'local' or 'ray'")
    finally:
        bar.close()
    return counts


def _run_pool(todo: Sequence[Job], record: Callable[[EpisodeRow], None],
              workers: int) -> None:
    import multiprocessing as mp

    context = mp.get_context("spawn")  # no inherited PyBullet clients or torch threads
    pending = list(todo)
    while pending:
        crashed: list[Job] = []
        with ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                 initializer=_one_thread_per_worker) as pool:
            futures: dict[Future, Job] = {pool.submit(run_job, j): j
                                          for j in pending}
            pending = []
            waiting = set(futures)
            while waiting:
                finished, waiting = wait(waiting, return_when=FIRST_COMPLETED)
                for fut in finished:
                    try:
                        record(fut.result())
                    except BrokenProcessPool:
                        crashed.append(futures[fut])
        # A worker died (a segfault, the OOM killer). Run each job it may have held alone,
        # so the one that kills its process is recorded as an error and the rest still run.
        for job in crashed:
            with ProcessPoolExecutor(max_workers=1, mp_context=context,
                                     initializer=_one_thread_per_worker) as solo:
                try:
                    record(solo.submit(run_job, job).result())
                except BrokenProcessPool:
                    record(_crash_row(job))


def _crash_row(job: Job, why: str = "worker process crashed") -> EpisodeRow:
    return EpisodeRow(job.key, job.controller, job.scenario, job.user, job.seed, "error", why,
                      {}, {}, code_versions(), job.controller_version, None)


def _run_ray(todo: Sequence[Job], record: Callable[[EpisodeRow], None],
             address: str | None) -> None:
    try:
        import ray
    except ImportError as exc:
        raise AcordBenchError("the ray backend needs Ray: pip install 'acord-bench[ray]' "
                              "(or pip install ray)") from exc
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 ignore_reinit_error=True)
    try:
        remote = ray.remote(max_retries=1)(run_job)
        refs = {remote.remote(j): j for j in todo}
        waiting = list(refs)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1)
            for ref in ready:
                try:
                    record(ray.get(ref))
                except Exception as exc:  # a lost worker: record it, keep the rest
                    record(_crash_row(refs[ref],
                                      f"ray task failed: {type(exc).__name__}: {exc}"))
    finally:
        if started_here:
            ray.shutdown()


def select_rows(store: ResultsStore, jobs: Iterable[Job]) -> list[EpisodeRow]:
    """The store's rows for exactly these jobs (a store may hold more than one sweep)."""
    return list(store.rows(j.key for j in jobs))
