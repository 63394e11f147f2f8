"""The Ray backend of :func:`~acord_bench.sweep.engine.run_sweep`: built-in episodes a few to
a Ray task, a plug-in's one to a task in a Ray worker process of its own, no more tasks in
flight than the cluster has CPUs, each under the sweep's wall-clock limit (per episode); and
the check that an address answers before Ray is asked to join it."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

from acord_bench.errors import AcordBenchError
from acord_bench.store import EpisodeRow
from acord_bench.sweep.job import Job, Pending
from acord_bench.sweep.plugins import _tenant
from acord_bench.sweep.worker import _run_in_worker, _timeout_why, error_row, failed_row

#: Built-in episodes one Ray task runs in a row. A task costs Ray a round trip (submission,
#: scheduling, the rows sent back) on top of its episodes of tens of milliseconds, and the
#: CPU it ran on idles while the next is sent: a few episodes a task spread that cost. A
#: run killed mid-way loses at most this many finished-but-unsent episodes a CPU.
RAY_BATCH = 4


def _ray_job(job: Job, versions: dict[str, str]) -> EpisodeRow:
    """``run_job`` on a Ray worker; a plug-in's sys.exit becomes a failed row."""
    try:
        return _run_in_worker(job, versions)
    except SystemExit as exc:
        why = f"crashed: the controller called sys.exit({exc.code!r})"
        return failed_row(job, why, versions)


def _ray_jobs(jobs: list[Job], versions: dict[str, str]) -> list[EpisodeRow]:
    """One Ray task: its episodes one after another, a row each."""
    return [_ray_job(job, versions) for job in jobs]


def _next_task(pending: Pending) -> list[Job]:
    """The next task's episodes: a plug-in's one alone (its process runs nothing else), or
    up to :data:`RAY_BATCH` built-in ones in the plan's order."""
    batch = [pending.popleft()]
    if _tenant(batch[0]) == "built-in":
        while pending and len(batch) < RAY_BATCH and _tenant(pending.peek()) == "built-in":
            batch.append(pending.popleft())
    return batch


def run_ray(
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
            check_reachable(address)
        ray.init(
            address=address, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True
        )
    try:
        remote = ray.remote(max_retries=0)(_ray_jobs)
        # A plug-in's episode gets a Ray worker process of its own (it exits after the
        # task), so its code never shares a process with another controller's episode.
        isolated = ray.remote(max_retries=0, max_calls=1)(_ray_jobs)
        # Keep no more in flight than the cluster has CPUs, so a task's submission time is
        # about its start time and the wall-clock limit can be kept from here.
        slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
        stamp = ray.put(dict(versions))  # sent to the cluster once, not with every task
        pending = Pending(todo)
        refs: dict[Any, tuple[list[Job], float]] = {}

        def submit() -> None:
            while pending and len(refs) < slots:
                jobs = _next_task(pending)
                task = remote if _tenant(jobs[0]) == "built-in" else isolated
                refs[task.remote(jobs, stamp)] = (jobs, time.monotonic())

        while pending or refs:
            submit()
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=1.0)
            done: list[EpisodeRow] = []
            for ref in ready:
                jobs, _start = refs.pop(ref)
                try:
                    done.extend(ray.get(ref))
                except Exception as exc:  # a lost worker: record it, keep the rest
                    why = f"crashed: ray task failed: {type(exc).__name__}: {exc}"
                    # a built-in's lost worker is Ray's or the machine's, no result: an
                    # error row, run again next time; a plug-in's is its own (see death_row)
                    done.extend(
                        error_row(job, f"{why}; the next run retries it", versions)
                        if _tenant(job) == "built-in"
                        else failed_row(job, why, versions)
                        for job in jobs
                    )
            try:  # the freed slots get their next tasks before the rows are written
                submit()
            finally:
                for row in done:
                    record(row, -1)
            if timeout is not None:
                now = time.monotonic()
                for ref, (jobs, start) in list(refs.items()):
                    if now - start > timeout * len(jobs):  # the limit is an episode's
                        ray.cancel(ref, force=True)
                        refs.pop(ref)
                        for job in jobs:
                            record(failed_row(job, _timeout_why(timeout), versions), -1)
    finally:
        if started_here:
            ray.shutdown()


def check_reachable(address: str, timeout: float = 5.0) -> None:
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
