"""One episode in a worker process: :func:`run_job` (a job to a store row, never raising), the
worker's reused PaintingWorld, and the local worker process's main loop (its own process
group, ended with the sweep that started it, one BLAS thread).

A row records the code that made it (``versions``): the sweep's, the provenance its run took
when it started (:func:`~acord_bench.provenance.capture_provenance`), which the sweep hands
its workers when it starts them; a worker reads no git and no package metadata of its own
(:func:`run_job` alone, outside a sweep, records its process's :func:`code_versions`)."""

from __future__ import annotations

import contextlib
import traceback
from collections.abc import Mapping
from typing import Any, NoReturn

import numpy as np

from acord_bench.errors import WorkerStartError
from acord_bench.provenance import code_versions
from acord_bench.quiet import import_pybullet_quietly
from acord_bench.store import EpisodeRow, StoredTemplate, pack_painting
from acord_bench.sweep.job import Job


def _config(job: Job) -> dict[str, Any]:
    return {
        "env_kwargs": job.env_kwargs,
        "controller_kwargs": job.controller_kwargs,
        "protocol": job.protocol_name,
    }


def _versions(versions: Mapping[str, str] | None) -> dict[str, str]:
    """What a row records of the code: ``versions`` (the sweep's), else this process's."""
    return code_versions() if versions is None else dict(versions)


def run_job(
    job: Job,
    world: Any = None,
    timings: dict[str, float] | None = None,
    versions: Mapping[str, str] | None = None,
) -> EpisodeRow:
    """Run one job to a store row. Never raises: a harness error becomes an 'error' row.

    ``world``: an open PaintingWorld to reuse (a worker's; see :func:`_worker_world`).
    ``timings``: seconds per part, as for :func:`~acord_bench.rollout.run_episode`, plus
    ``packing`` (the row's painting and template). ``versions``: the code the row records,
    the sweep's start provenance's (by default this process's :func:`code_versions`)."""
    import time

    from acord_bench.rollout import run_episode

    config = _config(job)
    if job.env_kwargs.get("world_kwargs") or job.env_kwargs.get("render_mode"):
        world = None  # a world of its own make
    try:
        result = run_episode(
            job.controller,
            job.scenario,
            job.user,
            job.seed,
            protocol=job.protocol,
            env_kwargs=job.env_kwargs or None,
            controller_kwargs=job.controller_kwargs or None,
            world=world,
            timings=timings,
            trace="scored",  # a row keeps the scores, not the trace: no diagnostics asked
        )
    except Exception as exc:  # the sweep goes on; the row says why this one did not run
        reason = f"{type(exc).__name__}: {exc}"
        return error_row(job, reason, versions, traceback=traceback.format_exc())
    assert result.paint is not None and result.template is not None
    packing = time.perf_counter()
    template = _stored_template(
        result.scenario,
        result.scenario_definition or {},
        result.template,
        float(result.resolution or 0.0),
    )
    wrong = unscored(result.scores)
    if wrong is not None:
        from acord_bench.sweep.plugins import _tenant

        why = f"its scores are not the scoring's ({wrong}): something in its process changed it"
        if _tenant(job) == "built-in":  # a harness fault: retried, never a result
            return error_row(job, why, versions)
        # a plug-in patched the scoring in its own process (its tenancy kept it out of every
        # other controller's): its result, kept as a failure, never its numbers
        return failed_row(job, why, versions)
    config.update(result.config)
    config["protocol"] = job.protocol_name  # as the key names it (a clashing file's label)
    config["paint_shape"] = list(result.paint.shape)
    config["template_digest"] = template.digest
    scores = dict(result.scores)
    row = EpisodeRow(
        job.key,
        job.controller,
        job.scenario_label or result.scenario,
        job.user_label or job.user,
        job.seed,
        "ok",
        scores.get("failure"),
        scores,
        config,
        _versions(versions),
        job.controller_version,
        pack_painting(result.paint),
        template,
    )
    if timings is not None:
        timings["packing"] = timings.get("packing", 0.0) + time.perf_counter() - packing
    return row


def unscored(scores: Mapping[str, Any]) -> str | None:
    """What is wrong with an episode's ``scores`` as a result row (None: nothing): a metric
    missing, one that is not a number (None is: a metric an episode ended early cannot have),
    or a share outside [0, 1]. Scoring always gives every metric; what does not came from
    code that replaced it (a plug-in patching ``acord_bench``), and is stored as no result."""
    from acord_bench.metrics import METRICS

    missing = [m.name for m in METRICS if m.name not in scores]
    if missing:
        return f"no {', '.join(missing)}"
    for m in METRICS:
        value = scores[m.name]
        if value is None:
            continue
        if isinstance(value, bool) and m.name == "success":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{m.name} = {value!r}, not a number"
        if m.share and not (0.0 <= value <= 1.0 or value != value):
            return f"{m.name} = {value!r}, outside [0, 1]"
    return None


def error_row(
    job: Job, why: str, versions: Mapping[str, str] | None = None, *, traceback: str = ""
) -> EpisodeRow:
    """A row for an episode the harness could not run: not a result (status 'error'; the
    next run of the sweep runs it again). ``versions`` as for :func:`run_job`."""
    config = _config(job)
    if traceback:
        config["traceback"] = traceback
    return EpisodeRow(
        job.key,
        job.controller,
        job.scenario_label or job.scenario,
        job.user_label or job.user,
        job.seed,
        "error",
        why,
        {},
        config,
        _versions(versions),
        job.controller_version,
        None,
    )


def death_row(
    job: Job, exitcode: int | None, versions: Mapping[str, str] | None = None
) -> EpisodeRow:
    """The row of an episode whose worker process died under it. A plug-in's death (a
    crash, ``os._exit``, a SIGKILL, its own or the OOM killer's for its memory) is its
    result, kept (:func:`failed_row`), so that it is not retried at every run. A built-in
    controller's worker does not end itself: its death came from outside (the OOM killer,
    someone's ``kill -9``), no result of the controller's, so an error row, which the next
    run of the sweep runs again (it used to be stored as the controller's failure, for
    good)."""
    from acord_bench.sweep.plugins import _tenant

    cause = _exit_cause(exitcode)
    if _tenant(job) == "built-in":
        return error_row(job, f"{cause}, not by the controller: the next run retries it", versions)
    return failed_row(job, cause, versions)


def failed_row(job: Job, why: str, versions: Mapping[str, str] | None = None) -> EpisodeRow:
    """A row for an episode its controller ended (a timeout, sys.exit, a crash): a result,
    kept, not retried (status 'failed'; success 0 in every table). ``versions`` as for
    :func:`run_job`."""
    return EpisodeRow(
        job.key,
        job.controller,
        job.scenario_label or job.scenario,
        job.user_label or job.user,
        job.seed,
        "failed",
        why,
        {"success": False, "failure": why},
        _config(job),
        _versions(versions),
        job.controller_version,
        None,
    )


#: The templates this worker has stored, by everything :meth:`StoredTemplate.make` reads of
#: its arguments (it is a pure function of them): a sweep's episodes share a few scenarios, and
#: packing a template costs about 0.5 ms an episode (its raster compressed, then hashed).
_TEMPLATES: dict[tuple[Any, ...], StoredTemplate] = {}
#: How many :data:`_TEMPLATES` keeps (the oldest goes first).
TEMPLATES_KEPT = 32


def _stored_template(
    scenario: str, definition: dict[str, Any], raster: np.ndarray, resolution: float
) -> StoredTemplate:
    """``StoredTemplate.make(scenario, definition, raster, resolution)``, made once per
    distinct content in this worker."""
    import json

    try:
        text = json.dumps(definition, sort_keys=True)
    except (TypeError, ValueError):  # not plain JSON: made afresh, as it always was
        return StoredTemplate.make(scenario, definition, raster, resolution)
    bits = np.packbits(np.asarray(raster, dtype=bool).ravel()).tobytes()
    key = (scenario, text, repr(resolution), raster.shape, bits)
    made = _TEMPLATES.get(key)
    if made is None:
        made = StoredTemplate.make(scenario, definition, raster, resolution)
        while len(_TEMPLATES) >= TEMPLATES_KEPT:
            del _TEMPLATES[next(iter(_TEMPLATES))]
        _TEMPLATES[key] = made
    return made


_WORLD: list[Any] = []


def _worker_world() -> Any:
    """This worker process's one PaintingWorld, built at its first episode and lent to
    every episode after (building one costs about as much as 100 env steps). Each
    episode's reset puts the arm back from home, so reuse leaves every score unchanged
    (a test runs the same jobs with and without it)."""
    from acord_bench.scenarios.world import PaintingWorld

    if not _WORLD or _WORLD[0].closed:
        _WORLD[:] = [PaintingWorld()]
    return _WORLD[0]


def _run_in_worker(job: Job, versions: Mapping[str, str] | None = None) -> EpisodeRow:
    try:
        world = _worker_world()
    except Exception:  # the episode builds its own and reports what went wrong
        world = None
    try:
        return run_job(job, world, versions=versions)
    finally:
        freeze_what_is_loaded()


#: ``len(sys.modules)`` when :func:`freeze_what_is_loaded` last froze (0: never).
_FROZEN_WITH: list[int] = [0]


def freeze_what_is_loaded() -> None:
    """After a worker's episode: when it imported something new (its first episode, a first
    learned controller's torch and policies), collect, then freeze what is left out of
    Python's cyclic garbage collector (``gc.freeze``): the modules, the world, the loaded
    policies, the caches, none of them garbage.

    Why: CPython's full collection walks every object it tracks, 140-280 thousand in a worker
    with numba and torch loaded: about 80 ms every 20 or so episodes, 4 ms an episode, as
    much as scoring (measured on the tracer's heart episodes). Frozen objects are not walked.
    An episode's own cyclic garbage is younger than the freeze and still collected; the cost
    is only that a frozen object which later becomes part of a garbage cycle stays in memory,
    and what is frozen lives as long as the worker anyway. Results do not depend on it."""
    import gc
    import sys

    loaded = len(sys.modules)
    if loaded != _FROZEN_WITH[0]:
        gc.collect()
        gc.freeze()
        _FROZEN_WITH[0] = loaded


def _one_thread_per_worker() -> None:
    """Episodes are small: one BLAS/torch thread each, so N workers use N cores, not N^2."""
    import os
    import sys

    # torch reads this when it is first imported, which a worker does only for a learned
    # controller's first episode (a sweep of scripted controllers never loads it).
    os.environ["OMP_NUM_THREADS"] = "1"
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def _die_with_parent(parent_pid: int) -> None:
    """End this worker when the sweep that started it ends, however it ends (SIGKILL too):
    PR_SET_PDEATHSIG on Linux, and everywhere a thread that watches the parent's pid."""
    import os
    import sys
    import threading
    import time

    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except Exception:  # pragma: no cover - the watcher thread still covers it
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="acord-bench-parent-watch", daemon=True).start()


def _worker_main(conn: Any, parent_pid: int, versions: Mapping[str, str] | None = None) -> None:
    """A sweep worker: run each job it is sent; a plug-in's sys.exit becomes a failed row.
    Every row records ``versions``, the sweep's (see the module notes)."""
    import os
    import signal

    # A process group of its own: whatever a plug-in starts here is stopped with the worker.
    with contextlib.suppress(OSError):
        os.setsid()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    import_pybullet_quietly()  # before the watcher thread starts: no banner per worker
    _die_with_parent(parent_pid)
    _one_thread_per_worker()
    try:
        conn.send(READY)  # its loop begins: from here on its end is the episodes'
    except (EOFError, OSError):
        _exit_now()
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            _exit_now()
        if job is None:
            _exit_now()
        try:
            row = _run_in_worker(job, versions)
        except SystemExit as exc:
            why = f"crashed: the controller called sys.exit({exc.code!r})"
            row = failed_row(job, why, versions)
        except BaseException as exc:  # pragma: no cover - anything else run_job lets out
            row = failed_row(job, f"crashed: {type(exc).__name__}: {exc}", versions)
        try:
            conn.send(row)
        except (EOFError, OSError):
            _exit_now()


def _exit_now() -> NoReturn:
    """End a worker that has no episode left: its atexit handlers (a plug-in's too) run and
    its output is flushed, but not the interpreter's teardown, which takes a second or more
    once torch and numba are loaded (1.1 s measured here) and which the sweep would wait
    for at its end and at every change of tenant. The episodes' state is all in memory
    (a DIRECT PyBullet client is in-process): nothing is lost with it."""
    import atexit
    import os
    import sys

    try:
        atexit._run_exitfuncs()
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(0)


def _killer(exitcode: int) -> str:
    """The signal a process's negative ``exitcode`` names ("SIGKILL", or "signal 99")."""
    import signal

    try:
        return signal.Signals(-exitcode).name
    except ValueError:
        return f"signal {-exitcode}"


def _exit_cause(exitcode: int | None) -> str:
    if exitcode is None:
        return "crashed: the worker process stopped"
    if exitcode < 0:
        return f"crashed: the worker process was killed by {_killer(exitcode)}"
    return (
        f"crashed: the worker process exited with status {exitcode} (os._exit or "
        "sys.exit in the controller?)"
    )


#: what a worker sends when its loop begins, before its first job (no plug-in code has run)
READY = "acord-bench-worker-ready"


def start_failure(exitcode: int | None, *, waited_s: float | None = None) -> WorkerStartError:
    """The error of a worker that ended (``exitcode``) before it sent :data:`READY`, or
    that had not sent it after ``waited_s`` (the episode timeout)."""
    if waited_s is not None:
        how = f"it had not begun after {waited_s:g} s"
    elif exitcode is None:
        how = "it stopped"
    elif exitcode < 0:
        how = f"killed by {_killer(exitcode)}"
    else:
        how = f"exit status {exitcode}"
    return WorkerStartError(
        f"a sweep worker process could not start ({how}); no episode ran in it, and its "
        "own error is printed above. Python starts each worker by importing the script "
        "that started the sweep: put a script's sweep under "
        '`if __name__ == "__main__":`, and run it from a file, not from standard input. '
        "The episodes that finished are kept; run the same sweep again to resume"
    )


def _timeout_why(timeout: float) -> str:
    return f"timeout (wall clock: the episode ran longer than {timeout:g} s)"
