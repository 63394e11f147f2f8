"""Sweeps: every controller x scenario x user x seed, in parallel, resumable, on one engine.

A sweep is a (lazy) plan of :class:`Job` (:mod:`acord_bench.sweep.plan`). Each job has a key
that names the content of everything that decides its result (:mod:`acord_bench.sweep.job`).
Jobs whose key already has a result in the store are skipped, so re-running a finished sweep
costs nothing and a killed one picks up where it stopped; rows of harness errors are run
again. Episodes run in worker processes (:mod:`acord_bench.sweep.worker`; the local backend,
with one worker too) or on Ray (``backend="ray"``, :mod:`acord_bench.sweep.ray_backend`),
each under a wall-clock limit; a plug-in shares a worker with no other controller
(:mod:`acord_bench.sweep.plugins`). The parent alone writes to the store, one committed row
per finished episode, in its main thread; a thread of its own tends the local workers, so a
commit never keeps a worker waiting for its next job.

Where a sweep's time goes, measured here (``simulate-study`` episodes, 2 workers, 2 cores): a
worker's start-up (its first episode takes 2-4 s more than the next: torch for a learned
controller, numba's cached kernels, the simulated user's and the policies' loading), then
its wait for the next job after it sent a row: 3.6 ms a job on average (p90 8.6 ms, up to
0.1 s) while the thread that gave out the jobs also wrote the rows (a commit waits on the
disk, 1-25 ms), 1.6 ms (p90 4.6 ms) since (medians of 4 runs of 120 episodes each, back to
back, on a loaded host). The parent's own work is about 0.4 ms of CPU a row (its write; the
row, 4-6 kB, unpickles in 0.03 ms). A worker told to stop ends at once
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
from acord_bench.sweep.job import Job, Pending, content_digest
from acord_bench.sweep.plan import MAX_PLANNED, Plan, plan
from acord_bench.sweep.plugins import PLUGIN_METADATA_TIMEOUT_S, _tenant, plugin_metadata
from acord_bench.sweep.worker import (
    READY,
    _one_thread_per_worker,
    _timeout_why,
    _worker_main,
    death_row,
    failed_row,
    run_job,
    start_failure,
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

    Where numba's cache lacks the compiled kernels (a fresh install), the local backend with
    more than one worker first compiles each of them once, split between ``workers``
    processes (:func:`~acord_bench.sweep.warmup.warm_before_sweep`), so the workers load
    them rather than each compiling all of them at once.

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

    bar: Any = None  # made once the kernels are compiled (a first run's warm-up)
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
        if backend == "local" and pool_size > 1:  # one worker never compiles a kernel twice
            from acord_bench.sweep.warmup import warm_before_sweep

            warm_before_sweep(pool_size, progress=progress)
        bar = tqdm(total=missing, desc="episodes", disable=not progress, unit="ep")
        if backend == "ray":
            from acord_bench.sweep.ray_backend import run_ray

            run_ray(todo, record, address, episode_timeout, versions)
        elif backend == "local":
            _run_local(todo, record, pool_size, episode_timeout, versions)
        else:
            raise AcordBenchError(f"unknown backend {backend!r}; use 'local' or 'ray'")
    except KeyboardInterrupt as exc:  # Ctrl-C, or on_term's SIGTERM
        raise SweepInterrupted.of(str(exc) == "SIGTERM", counts["ran"], store.path) from None
    finally:
        store.release()
        if in_main:
            signal.signal(signal.SIGTERM, previous)
        if bar is not None:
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
        #: whether its loop began (it sent READY): one that ends before is not a result
        self.ready = False

    def take(self) -> EpisodeRow | None:
        """The row it has sent, if one came (its READY read on the way); None if none yet.
        Raises EOFError or OSError where its end of the pipe is closed."""
        import time

        while self.conn.poll():
            message: Any = self.conn.recv()  # READY, then rows (EpisodeRow)
            if not isinstance(message, str):
                return message
            if message == READY and not self.ready:  # its episode's clock starts now
                self.ready, self.started = True, time.monotonic()
        return None

    def start_failed(self) -> bool:
        """Whether it ended before its loop began: no READY among what it sent (read now,
        for a READY sent since the last :meth:`take`)."""
        with contextlib.suppress(EOFError, OSError):
            self.take()
        return not self.ready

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


def _run_local(
    todo: Iterable[Job],
    record: Callable[[EpisodeRow, int], None],
    workers: int,
    timeout: float | None,
    versions: Mapping[str, str],
) -> None:
    """The local backend: ``workers`` worker processes, tended by a thread of their own
    (:func:`_tend`), which gives a finished worker its next job the moment its row comes and
    hands the row over; this thread, the store's, writes the rows in the order they came. A
    row's commit waits on the disk (10-25 ms here, against 100-450 ms an episode): when the
    thread that tends the workers also wrote the rows, a worker that finished during another
    worker's commit idled until that commit was done (up to 40 ms, 2 ms a job in the median,
    measured with 2 workers). Ctrl-C, SIGTERM or a failing write stops the tending thread
    (and with it the workers); the rows it had handed over are written first."""
    import queue
    import threading
    from multiprocessing.connection import Pipe

    came: queue.SimpleQueue[tuple[EpisodeRow, int] | BaseException | None] = queue.SimpleQueue()
    wake, woken = Pipe(duplex=False)  # (read end, write end): stopping wakes the thread
    stopping = threading.Event()

    def tend() -> None:
        try:
            _tend(
                todo,
                lambda row, slot: came.put((row, slot)),
                workers,
                timeout,
                versions,
                stopping,
                wake,
            )
        except BaseException as exc:  # the store's thread raises it
            came.put(exc)
        else:
            came.put(None)

    thread = threading.Thread(target=tend, name="acord-bench-workers", daemon=True)
    thread.start()
    finished = False
    with _signals_queued(came):
        try:
            while True:
                item = came.get()
                if item is None:
                    finished = True
                    return
                if isinstance(item, KeyboardInterrupt):  # a signal (_signals_queued)
                    raise item
                if isinstance(item, BaseException):
                    finished = True  # the tending thread has stopped, and its workers
                    raise item
                record(*item)
        except KeyboardInterrupt:
            _stop_tending(thread, stopping, woken)
            # the episodes that finished before the interruption are results: kept
            while not came.empty():
                item = came.get()
                if isinstance(item, tuple):
                    record(*item)
            raise
        finally:
            if not finished:
                _stop_tending(thread, stopping, woken)


@contextlib.contextmanager
def _signals_queued(came: Any) -> Iterator[None]:
    """SIGTERM and Ctrl-C, while rows are written, as a KeyboardInterrupt put on ``came`` (read
    between rows), not raised wherever this thread is (inside ``record``, a row could be stored
    and neither counted nor reported). A Ctrl-C this process ignores or another handler takes
    is left as it is."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield  # signals are the main thread's
        return

    def queue_it(signum: int, frame: Any) -> None:
        came.put(KeyboardInterrupt("SIGTERM" if signum == signal.SIGTERM else "Ctrl-C"))

    taken = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        taken.append(signal.SIGINT)
    previous = {s: signal.signal(s, queue_it) for s in taken}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _stop_tending(thread: Any, stopping: Any, woken: Any) -> None:
    """Tell the tending thread to stop (it stops the workers) and wait until it has."""
    stopping.set()
    with contextlib.suppress(OSError):
        woken.send(None)
    thread.join()


def _tend(
    todo: Iterable[Job],
    handover: Callable[[EpisodeRow, int], None],
    workers: int,
    timeout: float | None,
    versions: Mapping[str, str],
    stopping: Any,
    wake: Any,
) -> None:
    """Give out ``todo`` to ``workers`` worker processes until every job has its row or
    ``stopping`` is set (``wake`` then has something to read); each row, a finished
    episode's or one this makes for an episode that could not finish, goes to
    ``handover`` (row, worker slot). The workers are stopped when it returns."""
    import multiprocessing as mp
    import time
    from multiprocessing.connection import wait as wait_ready

    context = mp.get_context("spawn")  # no inherited PyBullet clients or torch threads
    pending = Pending(todo)
    pool: list[_Worker] = []
    try:
        pool = [_Worker(context, versions) for _ in range(workers)]

        def dispatch() -> None:
            for i, w in enumerate(pool):
                while w.job is None and pending and not stopping.is_set():
                    job = pending.popleft()
                    if w.tenant is not None and w.tenant != _tenant(job):
                        # Another controller's code ran here: a fresh process for this one.
                        w.stop()
                        pool[i] = w = _Worker(context, versions)
                    if not w.give(job):  # it died idle: start another, give it there
                        w.stop(kill=True)
                        pool[i] = w = _Worker(context, versions)
                        if not w.give(job):  # a fresh worker that never read a job
                            w.proc.join(1.0)
                            raise start_failure(w.proc.exitcode)

        while (pending or any(w.job is not None for w in pool)) and not stopping.is_set():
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
            wait_ready([w.conn for w in busy] + [w.proc.sentinel for w in busy] + [wake], wait_s)
            # A finished worker gets its next job before its row is handed over.
            done: list[tuple[EpisodeRow, int]] = []
            for i, w in enumerate(pool):
                if w.job is None:
                    continue
                job = w.job
                row, gone = None, False
                try:
                    row = w.take()
                except (EOFError, OSError):  # its end of the pipe closed: it is gone
                    gone = True
                if row is not None:
                    w.job = None
                    done.append((row, i))
                elif gone or not w.proc.is_alive():
                    w.proc.join(1.0)
                    if w.start_failed():  # the harness's fault: no row, the sweep stops
                        raise start_failure(w.proc.exitcode)
                    died = death_row(job, w.proc.exitcode, versions)
                    w.stop(kill=True)
                    pool[i] = _Worker(context, versions) if pending else w
                    if pool[i] is w:
                        w.job = None
                    handover(died, i)
                elif timeout is not None and time.monotonic() - w.started > timeout:
                    if w.start_failed():  # it never began: the harness's, not the episode's
                        raise start_failure(None, waited_s=timeout)
                    w.stop(kill=True)
                    pool[i] = _Worker(context, versions) if pending else w
                    if pool[i] is w:
                        w.job = None
                    handover(failed_row(job, _timeout_why(timeout), versions), i)
            try:
                dispatch()
            finally:
                for row, i in done:
                    handover(row, i)
    finally:
        for w in pool:  # every idle worker told to exit first, so they wind down together
            if w.job is None:
                with contextlib.suppress(OSError, EOFError):
                    w.conn.send(None)
        for w in pool:
            w.stop(kill=not w.proc.is_alive() or w.job is not None)


def select_rows(store: ResultsStore, jobs: Iterable[Job]) -> list[EpisodeRow]:
    """The store's rows for exactly these jobs (a store may hold more than one sweep)."""
    return list(store.rows(j.key for j in jobs))
