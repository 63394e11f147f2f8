"""Sweeps: every controller x scenario x user x seed, in parallel, resumable, on one engine.

A sweep is a (lazy) plan of :class:`Job` (:mod:`acord_bench.sweep.plan`). Each job has a key
that names the content of everything that decides its result (:mod:`acord_bench.sweep.job`).
Jobs whose key already has a result in the store are skipped, so re-running a finished sweep
costs nothing and a killed one picks up where it stopped; rows of harness errors are run
again. Episodes run in worker processes (:mod:`acord_bench.sweep.worker`; the local backend,
with one worker too) or on Ray (``backend="ray"``), each under a wall-clock limit; a plug-in
shares a worker with no other controller (:mod:`acord_bench.sweep.plugins`). The parent alone
writes to the store, one committed row per finished episode.

Where a sweep's time goes, measured here (``simulate-study`` episodes, 2 workers, 2 cores): a
worker's start-up (its first episode takes 2.5-5 s more than the next: torch, numba's cached
kernels, the simulated user's and the policies' loading), then 0.2-2 ms idle between its
episodes (a row is 4-6 kB pickled; the next job goes out before the row is written) and the
parent's own work, about 2 ms of CPU an episode. A worker told to stop ends at once
(``worker._exit_now``): the interpreter's teardown took 1.1-1.3 s more (2.4-3.6 s on a
loaded host), which the sweep waited for at its end. ``acord-bench perf`` reads the row
arrivals (:func:`sweep_timeline`) to tell the fixed start-up from the steady rate.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from acord_bench.errors import AcordBenchError
from acord_bench.store import EpisodeRow, ResultsStore
from acord_bench.sweep.job import Job, content_digest
from acord_bench.sweep.plan import MAX_PLANNED, Plan, plan
from acord_bench.sweep.plugins import PLUGIN_METADATA_TIMEOUT_S, _tenant, plugin_metadata
from acord_bench.sweep.worker import (
    _exit_cause,
    _one_thread_per_worker,
    _run_in_worker,
    _timeout_why,
    _worker_main,
    failed_row,
    run_job,
)

if TYPE_CHECKING:
    from acord_bench.provenance import Provenance

#: the names callers import from here (the plan, the job and the worker live beside it)
__all__ = [
    "DEFAULT_EPISODE_TIMEOUT_S",
    "MAX_PLANNED",
    "PLUGIN_METADATA_TIMEOUT_S",
    "Job",
    "Plan",
    "_one_thread_per_worker",
    "content_digest",
    "failed_row",
    "plan",
    "plugin_metadata",
    "run_job",
    "run_sweep",
    "select_rows",
    "SweepTimeline",
    "sweep_timeline",
]


#: The default per-episode wall-clock limit, in seconds (episodes take seconds; a hung plug-in
#: is stopped and recorded as failure ``timeout``).
DEFAULT_EPISODE_TIMEOUT_S = 600.0


@dataclass
class SweepTimeline:
    """When a sweep's rows arrived (for ``acord-bench perf``, which tells a sweep's fixed
    start-up from its steady rate): ``started``, the sweep's start, and each row's arrival,
    ``rows``: (``time.perf_counter()``, the worker slot that ran it, -1 where none did or it
    is not known: Ray, a worker that failed to start), in the order they were recorded."""

    workers: int = 0
    started: float = 0.0
    ended: float = 0.0
    rows: list[tuple[float, int]] = field(default_factory=list)


_TIMELINE: ContextVar[SweepTimeline | None] = ContextVar("acord_bench_timeline", default=None)


@contextlib.contextmanager
def sweep_timeline() -> Iterator[SweepTimeline]:
    """Within the block, the (last) sweep that runs episodes fills the timeline it yields."""
    timeline = SweepTimeline()
    token = _TIMELINE.set(timeline)
    try:
        yield timeline
    finally:
        _TIMELINE.reset(token)


def run_sweep(
    jobs: Iterable[Job],
    store: ResultsStore,
    *,
    workers: int = 2,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    on_row: Callable[[EpisodeRow], None] | None = None,
    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT_S,
    provenance: Provenance | None = None,
) -> dict[str, int]:
    """Run the jobs missing from ``store``; returns counts (planned, skipped, ran, errors,
    retried). Rows with status 'error' (the harness could not run the episode) are not
    results: they are run again and replaced. Every episode runs in a worker process, so a
    plug-in that exits, crashes or hangs (over ``episode_timeout`` seconds) fails only its
    own episode. Ctrl-C or SIGTERM stops the workers and raises :class:`SweepInterrupted`;
    every finished episode is in the store and the next run resumes.

    ``provenance``: the run's, taken when it started (``capture_provenance()``); every row
    this call writes records its versions, whatever the checkout does while the episodes
    run (a commit, an edit). Without one the sweep takes its own as it starts."""
    import signal
    import threading
    import time

    from acord_bench.errors import SweepInterrupted

    timeline = _TIMELINE.get()
    if timeline is not None:
        timeline.started, timeline.rows = time.perf_counter(), []
    finished = store.keys(results_only=True)
    errored = store.keys() - finished
    # A plan is walked twice, to count and then to run, and never held as a list (a
    # plan of millions of episodes is a few small axes); a one-shot iterable is listed.
    if not isinstance(jobs, Sequence):
        jobs = list(jobs)
    planned = missing = retried = 0
    for j in jobs:
        planned += 1
        if j.key not in finished:
            missing += 1
            retried += j.key in errored
    counts = {
        "planned": planned,
        "skipped": planned - missing,
        "ran": 0,
        "errors": 0,
        "retried": retried,
        "failed": 0,
    }
    if not missing:
        return counts
    todo = (j for j in jobs if j.key not in finished)
    if episode_timeout is not None and not episode_timeout > 0:
        raise AcordBenchError(
            f"the episode timeout must be a positive number of seconds, got {episode_timeout!r}"
        )
    if provenance is None:
        from acord_bench.provenance import capture_provenance

        provenance = capture_provenance()
    versions = dict(provenance.versions)
    from tqdm.auto import tqdm

    bar = tqdm(total=missing, desc="episodes", disable=not progress, unit="ep")
    pool_size = min(max(1, int(workers)), missing)
    if timeline is not None:
        timeline.workers = pool_size

    def record(row: EpisodeRow, slot: int) -> None:
        if timeline is not None:
            timeline.rows.append((time.perf_counter(), slot))
        store.add(row)
        counts["ran"] += 1
        counts["errors"] += row.status == "error"
        counts["failed"] += row.status == "failed"
        bar.update(1)
        if on_row is not None:
            on_row(row)

    def on_term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt("SIGTERM")

    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, on_term) if in_main else None
    store.hold()  # no worker (any plug-in's code runs in them) can write to the store
    try:
        if backend == "ray":
            _run_ray(todo, record, address, episode_timeout, versions)
        elif backend == "local":
            _run_local(todo, record, pool_size, episode_timeout, versions)
        else:
            raise AcordBenchError(f"unknown backend {backend!r}; use 'local' or 'ray'")
    except KeyboardInterrupt as exc:
        what = "SIGTERM" if str(exc) == "SIGTERM" else "Ctrl-C"
        raise SweepInterrupted(
            f"interrupted ({what}): the {counts['ran']} episode(s) finished in this run are "
            f"kept in {store.path}; run the same command again to resume"
        ) from None
    finally:
        store.release()
        if in_main:
            signal.signal(signal.SIGTERM, previous)
        bar.close()
        if timeline is not None:
            timeline.ended = time.perf_counter()
    return counts


class _Worker:
    """One worker process and the pipe to it; its rows record ``versions``, the sweep's."""

    def __init__(self, context: Any, versions: Mapping[str, str]) -> None:
        import os

        self.conn, child = context.Pipe()
        self.proc = context.Process(
            target=_worker_main,
            args=(child, os.getpid(), dict(versions)),
            name="acord-bench-worker",
        )
        self.proc.start()
        child.close()
        self.job: Job | None = None
        self.started = 0.0
        #: whose episodes this worker runs (:func:`_tenant`), fixed by its first job
        self.tenant: str | None = None

    def give(self, job: Job) -> bool:
        import time

        try:
            self.conn.send(job)
        except (OSError, EOFError):
            return False
        self.job, self.started = job, time.monotonic()
        self.tenant = _tenant(job)
        return True

    def stop(self, *, kill: bool = False) -> None:
        import os
        import signal

        if self.proc.is_alive() and not kill:
            with contextlib.suppress(OSError, EOFError):
                self.conn.send(None)
            self.proc.join(2.0)
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5.0)
        # Anything a plug-in started in the worker's process group goes with it.
        if self.proc.pid is not None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.proc.pid, signal.SIGKILL)
        self.conn.close()


class _Pending:
    """The jobs still to give out, drawn from an iterator one at a time."""

    def __init__(self, jobs: Iterable[Job]) -> None:
        self._jobs = iter(jobs)
        self._next: Job | None = next(self._jobs, None)

    def __bool__(self) -> bool:
        return self._next is not None

    def popleft(self) -> Job:
        job = self._next
        assert job is not None
        self._next = next(self._jobs, None)
        return job


def _run_local(
    todo: Iterable[Job],
    record: Callable[[EpisodeRow, int], None],
    workers: int,
    timeout: float | None,
    versions: Mapping[str, str],
) -> None:
    import multiprocessing as mp
    import time
    from multiprocessing.connection import wait as wait_ready

    context = mp.get_context("spawn")  # no inherited PyBullet clients or torch threads
    pending = _Pending(todo)
    pool: list[_Worker] = []
    try:
        pool = [_Worker(context, versions) for _ in range(workers)]

        def dispatch() -> None:
            for i, w in enumerate(pool):
                while w.job is None and pending:
                    job = pending.popleft()
                    if w.tenant is not None and w.tenant != _tenant(job):
                        # Another controller's code ran here: a fresh process for this one.
                        w.stop()
                        pool[i] = w = _Worker(context, versions)
                    if not w.give(job):  # it died idle: start another, give it there
                        w.stop(kill=True)
                        pool[i] = w = _Worker(context, versions)
                        if not w.give(job):
                            record(failed_row(job, _exit_cause(w.proc.exitcode), versions), -1)

        while pending or any(w.job is not None for w in pool):
            dispatch()
            busy = [w for w in pool if w.job is not None]
            if not busy:
                continue
            now = time.monotonic()
            wait_s = (
                1.0
                if timeout is None
                else max(0.0, min(min(w.started + timeout for w in busy) - now, 1.0))
            )
            wait_ready([w.conn for w in busy] + [w.proc.sentinel for w in busy], wait_s)
            # A finished worker gets its next job before its row is written (the row's
            # commit waits on the disk), so no worker idles on the parent's store writes.
            done: list[tuple[EpisodeRow, int]] = []
            for i, w in enumerate(pool):
                if w.job is None:
                    continue
                job = w.job
                row, gone = None, False
                try:
                    if w.conn.poll():
                        row = w.conn.recv()
                except (EOFError, OSError):  # its end of the pipe closed: it is gone
                    gone = True
                if row is not None:
                    w.job = None
                    done.append((row, i))
                elif gone or not w.proc.is_alive():
                    w.proc.join(1.0)
                    cause = _exit_cause(w.proc.exitcode)
                    w.stop(kill=True)
                    pool[i] = _Worker(context, versions) if pending else w
                    if pool[i] is w:
                        w.job = None
                    record(failed_row(job, cause, versions), i)
                elif timeout is not None and time.monotonic() - w.started > timeout:
                    w.stop(kill=True)
                    pool[i] = _Worker(context, versions) if pending else w
                    if pool[i] is w:
                        w.job = None
                    record(failed_row(job, _timeout_why(timeout), versions), i)
            try:
                dispatch()
            finally:
                for row, i in done:
                    record(row, i)
    finally:
        for w in pool:  # every idle worker told to exit first, so they wind down together
            if w.job is None:
                with contextlib.suppress(OSError, EOFError):
                    w.conn.send(None)
        for w in pool:
            w.stop(kill=not w.proc.is_alive() or w.job is not None)


def _ray_job(job: Job, versions: dict[str, str]) -> EpisodeRow:
    """``run_job`` on a Ray worker; a plug-in's sys.exit becomes a failed row."""
    try:
        return _run_in_worker(job, versions)
    except SystemExit as exc:
        why = f"crashed: the controller called sys.exit({exc.code!r})"
        return failed_row(job, why, versions)


def _run_ray(
    todo: Iterable[Job],
    record: Callable[[EpisodeRow, int], None],
    address: str | None,
    timeout: float | None,
    versions: Mapping[str, str],
) -> None:
    import time

    try:
        import ray
    except ImportError as exc:
        raise AcordBenchError(
            "the ray backend needs Ray: pip install 'acord-bench[ray]' (or pip install ray)"
        ) from exc
    started_here = not ray.is_initialized()
    if started_here:
        if address is not None:
            _check_reachable(address)
        ray.init(
            address=address, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True
        )
    try:
        remote = ray.remote(max_retries=0)(_ray_job)
        # A plug-in's episode gets a Ray worker process of its own (it exits after the
        # task), so its code never shares a process with another controller's episode.
        isolated = ray.remote(max_retries=0, max_calls=1)(_ray_job)
        # Keep no more in flight than the cluster has CPUs, so a task's submission time is
        # about its start time and the wall-clock limit can be kept from here.
        slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
        stamp = ray.put(dict(versions))  # sent to the cluster once, not with every task
        pending = _Pending(todo)
        refs: dict[Any, tuple[Job, float]] = {}
        while pending or refs:
            while pending and len(refs) < slots:
                job = pending.popleft()
                task = remote if _tenant(job) == "built-in" else isolated
                refs[task.remote(job, stamp)] = (job, time.monotonic())
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=1.0)
            done: list[EpisodeRow] = []
            for ref in ready:
                job, _start = refs.pop(ref)
                try:
                    done.append(ray.get(ref))
                except Exception as exc:  # a lost worker: record it, keep the rest
                    done.append(
                        failed_row(
                            job, f"crashed: ray task failed: {type(exc).__name__}: {exc}", versions
                        )
                    )
            try:  # the freed slots get their next tasks before the rows are written
                while pending and len(refs) < slots:
                    job = pending.popleft()
                    task = remote if _tenant(job) == "built-in" else isolated
                    refs[task.remote(job, stamp)] = (job, time.monotonic())
            finally:
                for row in done:
                    record(row, -1)
            if timeout is not None:
                now = time.monotonic()
                for ref, (job, start) in list(refs.items()):
                    if now - start > timeout:
                        ray.cancel(ref, force=True)
                        refs.pop(ref)
                        record(failed_row(job, _timeout_why(timeout), versions), -1)
    finally:
        if started_here:
            ray.shutdown()


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Refuse, within ``timeout`` s, a Ray address ``host:port`` (or ``ray://host:port``) that
    nothing answers on: Ray itself would retry for minutes. ``auto`` and ``local`` pass."""
    import socket

    text = address.strip()
    if text in ("auto", "local"):
        return
    hostport = text.split("://", 1)[-1].rstrip("/")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise AcordBenchError(
            f"--address {address!r} is not host:port (or ray://host:port, "
            "auto, local); give the address `ray start --head` printed"
        )
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise AcordBenchError(
            f"nothing answers at the Ray address {address!r} "
            f"({exc.strerror or exc}); start the cluster (`ray start "
            "--head`) or check --address"
        ) from None


def select_rows(store: ResultsStore, jobs: Iterable[Job]) -> list[EpisodeRow]:
    """The store's rows for exactly these jobs (a store may hold more than one sweep)."""
    return list(store.rows(j.key for j in jobs))
