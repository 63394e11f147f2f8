"""``acord-bench perf``'s study figures: ``simulate-study`` of the paper's three controllers under
``paper``, run with 1 worker, 2 workers and on Ray, each into a fresh folder and timed by part
(:func:`study_cost`), and from those runs:

- the speed-up of 2 workers over 1 over this machine's ceiling for two processes on the same
  episodes (:func:`~acord_bench.evaluation.perf_parallel.parallel_ceiling`). Both count the
  same things: the ceiling times its loops after their start-up (imports, the world, the
  policies, the first episode of each kind), so the speed-up is that of the sweeps' *steady*
  rates (:func:`steady_rate`: the episodes finished once every worker has finished its
  first, over the time from then to the last), not of their whole runs, which add the same
  fixed start-up (seconds: torch and numba's caches loading in every worker) to both; the
  whole runs' speed-up is reported beside it;
- Ray over the local pool on the same cores;
- the cost of a study of ``target_replications`` (100 by default): a *projection*, the plan
  and the analysis measured at that size (the plan drawn, the analysis run over the measured
  participants copied to that many studies), the episodes as the 2-worker run's fixed part
  (its sweep less its episodes at the steady rate: the workers' start-up and end, paid once
  whatever the study's size) plus the target's episodes at its steady rate;
- the parent's own work per episode (the row's commit, the row's transfer, the plan's share):
  what bounds a cluster of many workers, whose episodes are independent.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from acord_bench.sweep.engine import SweepTimeline

#: The backends :func:`study_cost` runs, by name: (backend, workers).
RUNS = {"1 worker": ("local", 1), "2 workers": ("local", 2), "ray": ("ray", 2)}


def steady_rate(timeline: SweepTimeline) -> dict[str, float]:
    """A sweep's steady rate and its start-up, from when its rows arrived: ``first_s``,
    the seconds from the sweep's start until every worker had finished an episode (where
    the rows do not say which worker ran them, Ray's: until as many rows as workers had
    come), and ``episodes_per_s``, the rows that came after that moment over the seconds
    from it to the last row (the workers' last episodes, one finishing while the other
    idles, included). NaN where no row came after it."""
    rows = timeline.rows
    nan = {"first_s": math.nan, "episodes_per_s": math.nan}
    if not rows or timeline.workers < 1:
        return nan
    first: dict[int, float] = {}
    for at, slot in rows:
        first.setdefault(slot, at)
    if -1 not in first and len(first) == timeline.workers:
        since = max(first.values())
    elif len(rows) >= timeline.workers:
        since = rows[timeline.workers - 1][0]
    else:
        return nan
    after = sum(at > since for at, _ in rows)
    span = rows[-1][0] - since
    if not after or span <= 0:
        return nan
    return {"first_s": since - timeline.started, "episodes_per_s": after / span}


def timed_study(design: Any, out: Path, *, backend: str = "local", workers: int = 2) -> dict:
    """One ``simulate-study`` into ``out`` (a fresh folder), its seconds by part (see
    :func:`~acord_bench.evaluation.study_report.simulate_study`), ``total_s`` and
    ``episodes_per_s`` (the episodes over their part); ``steady_episodes_per_s`` and
    ``first_s`` (:func:`steady_rate`) and ``fixed_s``, the sweep's part that is not its
    episodes at the steady rate (the workers' start-up and end). On Ray a local cluster of
    ``workers`` CPUs is started first and stopped after: its start-up is ``startup_s``,
    apart from the rest (a user with a running cluster, ``--address``, does not pay it)."""
    from acord_bench.evaluation.study_report import simulate_study
    from acord_bench.sweep.engine import sweep_timeline

    timings: dict[str, float] = {}
    startup = 0.0
    if backend == "ray":
        import ray

        start = time.perf_counter()
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        ray.get(ray.remote(lambda: 0).remote())
        startup = time.perf_counter() - start
    try:
        start = time.perf_counter()
        with sweep_timeline() as timeline:
            simulate_study(
                design,
                out,
                workers=workers,
                backend=backend,
                progress=False,
                command="acord-bench perf",
                timings=timings,
            )
        total = time.perf_counter() - start
    finally:
        if backend == "ray":
            import ray

            ray.shutdown()
    steady = steady_rate(timeline)
    rate = steady["episodes_per_s"]
    return {
        "backend": backend,
        "workers": workers,
        **timings,
        "startup_s": startup,
        "total_s": total,
        "episodes_per_s": timings["ran"] / timings["sweep_s"] if timings["sweep_s"] else math.nan,
        "steady_episodes_per_s": rate,
        "first_s": steady["first_s"],
        "fixed_s": timings["sweep_s"] - timings["ran"] / rate if math.isfinite(rate) else math.nan,
    }


def copied_table(table: Any, replications: int) -> Any:
    """A participant table of ``replications`` studies made of ``table``'s participants copied
    under new replication numbers (the same participants again: for the analysis's cost at
    that size, not its result)."""
    from acord_bench.evaluation.study import ParticipantScores

    measured = sorted(table.values)
    if not measured:
        raise ValueError("the study holds no participant to copy")
    per = 1 + max(r for r, _ in measured)
    big = ParticipantScores()
    for k in range(math.ceil(replications / per)):
        for r, i in measured:
            if k * per + r < replications:
                big.values[(k * per + r, i)] = table.values[(r, i)]
    return big


def analysis_seconds(table: Any, replications: int) -> float:
    """Seconds of the analysis (every finding over every study) of ``replications`` studies
    of ``table``'s participants (:func:`copied_table`)."""
    from acord_bench.evaluation.study import summarise

    big = copied_table(table, replications)
    start = time.perf_counter()
    summarise(big)
    return time.perf_counter() - start


def parent_cost(store_path: Path, work: Path, *, rows: int = 200) -> dict[str, float]:
    """The parent's work per episode, in ms: writing a row as the sweep does (one insert with
    its template and one commit, the store held), and a row's transfer from a worker (a
    pickle round trip, what the pipe does). Up to ``rows`` of the store at ``store_path`` are
    written again into a fresh store in ``work``."""
    import pickle

    import numpy as np

    from acord_bench.store import ResultsStore

    with ResultsStore(store_path) as src:
        templates = src.templates()
        stored = [r for _, r in zip(range(rows), src.rows())]
    if not stored:
        raise ValueError(f"{store_path} holds no rows to write again")
    stored = [replace(r, template=templates.get(r.template_digest or "")) for r in stored]
    path = work / "parent-cost.sqlite"
    path.unlink(missing_ok=True)
    write, transfer = [], []
    with ResultsStore(path) as dst:
        dst.hold()
        try:
            for row in stored:
                start = time.perf_counter()
                pickle.loads(pickle.dumps(row))
                middle = time.perf_counter()
                dst.add(row)
                transfer.append(middle - start)
                write.append(time.perf_counter() - middle)
        finally:
            dst.release()
    return {
        "rows": float(len(stored)),
        "write_ms": 1000 * float(np.median(write)),
        "transfer_ms": 1000 * float(np.median(transfer)),
    }


def study_cost(
    out_root: Path,
    *,
    participants: int = 23,
    replications: int = 2,
    target_replications: int = 100,
    ray: bool = True,
    ceiling_jobs: int = 40,
    ceiling_repeats: int = 3,
) -> dict[str, Any]:
    """``simulate-study --participants P --replications R`` (the paper's three controllers,
    ``paper``) with 1 and 2 workers and on Ray, the ceiling for two processes on a sample of
    its episodes, the parent's work per episode and the projected cost of
    ``target_replications`` studies (see the module notes)."""
    from acord_bench.evaluation.study import StudyDesign, participant_scores, plan_study
    from acord_bench.metrics import METRICS
    from acord_bench.store import ResultsStore

    design = StudyDesign(participants=participants, replications=replications)
    runs: dict[str, Any] = {}
    ceiling: dict[str, Any] = {}
    for name, (backend, workers) in RUNS.items():
        if backend == "ray" and not ray:
            continue
        folder = out_root / f"study-{name.replace(' ', '_')}"
        if backend != "ray":
            runs[name] = timed_study(design, folder, backend=backend, workers=workers)
            continue
        # The ceiling right after the local runs it is set against, and before Ray: a Ray
        # instance's processes go on using the CPU for a while after it is shut down (a
        # ceiling measured after it read 1.66 where one before it reads 1.96-2.02).
        ceiling = _ceiling(design, out_root, ceiling_jobs, ceiling_repeats)
        try:
            runs[name] = timed_study(design, folder, backend=backend, workers=workers)
        except Exception as exc:  # Ray missing or failing to start: the table says so
            runs[name] = {"error": f"{type(exc).__name__}: {exc}"}
    if not ceiling:
        ceiling = _ceiling(design, out_root, ceiling_jobs, ceiling_repeats)
    two, one = runs["2 workers"], runs["1 worker"]
    store = out_root / "study-2_workers" / "results.sqlite"
    with ResultsStore(store) as st:
        table = participant_scores(st.rows(), [m.name for m in METRICS])
        if not table.values:
            why = next((r.failure for r in st.rows() if r.status == "error"), "no rows")
            raise RuntimeError(f"the measured study ran no episode ({why}); see {store}")
    target = replace(design, replications=target_replications)
    start = time.perf_counter()
    target_jobs = len(plan_study(target))
    plan_target = time.perf_counter() - start
    analysis_target = analysis_seconds(table, target_replications)
    # The fixed part once, then every episode at the steady rate (see the module notes).
    episodes_target = two["fixed_s"] + target_jobs / two["steady_episodes_per_s"]
    scale = target_replications / replications
    projected = (
        plan_target + episodes_target + two["table_s"] * scale + analysis_target + two["files_s"]
    )
    parent = parent_cost(store, out_root)
    parent["plan_ms"] = 1000 * plan_target / target_jobs
    parent["analysis_ms"] = 1000 * analysis_target / target_jobs
    parent["per_episode_ms"] = parent["write_ms"] + parent["transfer_ms"] + parent["plan_ms"]
    speedup = two["steady_episodes_per_s"] / one["steady_episodes_per_s"]
    out: dict[str, Any] = {
        "participants": participants,
        "replications": replications,
        "controllers": list(design.controllers),
        "protocol": design.protocol,
        "episodes": int(two["planned"]),
        "runs": runs,
        "two_workers_speedup": speedup,
        "two_workers_whole_run_speedup": one["sweep_s"] / two["sweep_s"],
        "ceiling": ceiling,
        "two_workers_of_ceiling": speedup / ceiling["speedup"],
        "parent": parent,
        "projection": {
            "replications": target_replications,
            "episodes": target_jobs,
            "plan_s": plan_target,
            "episodes_s": episodes_target,
            "sweep_fixed_s": two["fixed_s"],
            "steady_episodes_per_s": two["steady_episodes_per_s"],
            "table_s": two["table_s"] * scale,
            "analysis_s": analysis_target,
            "files_s": two["files_s"],
            "total_s": projected,
        },
        "projected_minutes": projected / 60.0,
    }
    ray_run = runs.get("ray", {})
    if "sweep_s" in ray_run:
        out["ray_over_local"] = two["total_s"] / (ray_run["total_s"] + ray_run["startup_s"])
        out["ray_over_local_started"] = two["sweep_s"] / ray_run["sweep_s"]
    else:
        out["ray_over_local"] = math.nan
    return out


def _ceiling(design: Any, out_root: Path, jobs: int, repeats: int) -> dict[str, Any]:
    """:func:`.perf_parallel.parallel_ceiling` on a sample of ``jobs`` of the study's
    episodes."""
    from acord_bench.evaluation.perf_parallel import parallel_ceiling, sample_jobs
    from acord_bench.evaluation.study import plan_study

    sample = sample_jobs(plan_study(design), jobs)
    return parallel_ceiling(sample, out_root / "ceiling", repeats=repeats)
