"""CI regression on consistency: a committed baseline and a check that re-runs its matrix.

The baseline file's model, its tolerances and reading it are :mod:`acord_bench.sweep.baseline`
(its names are importable from here too); this module runs a matrix, writes a baseline and
checks a fresh run against one.

``acord-bench baseline --out results/baseline.json`` runs a small fixed matrix (every given
controller x heart, house x two users x three seeds) and writes, per controller and scenario,
the mean of every guarded score (:data:`acord_bench.metrics.REGRESSION_TOLERANCE`), its
per-seed means and its tolerance. ``acord-bench check --baseline FILE`` re-runs that matrix
and exits 1 with a table of what got worse where a score fell below its baseline by more than
that cell's tolerance.

Tolerances come from the baseline's own run: for each controller x scenario x metric,
:data:`STANDARD_ERRORS` standard errors of its per-seed means (each seed's mean over the
cell's users; the spread another set of seeds would show), and never less than the metric's
floor (the file's top-level ``tolerance``, by default the metric's ``regression_tolerance``).
A fixed tolerance wider than the gaps between controllers lets a regression that reorders the
leaderboard pass; one that follows the measured spread does not, and a score that varies
from seed to seed is not failed for that variation. A baseline with one seed measures no
spread, and its cells get the floor. A baseline without per-seed means (an older one, or one
written by hand) is checked against the floor alone.

A baseline is data, read through one model (:class:`Baseline`): strict types, no unknown
keys, finite numbers in each metric's range, a recorded protocol, a score for every
controller x scenario its matrix runs (each the mean of that cell's users x seeds), and each
recorded tolerance the one its per-seed means give. Its matrix names registered controllers
only: reading a baseline never imports anything it names; a plug-in under test comes in from
the command line, ``--substitute NAME=SPEC``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from acord_bench import tomlfile
from acord_bench.errors import (
    AcordBenchError,
    BadArgumentError,
    ConfigFileError,
    StoreError,
    SweepInterrupted,
)
from acord_bench.metrics import BY_NAME, Metric
from acord_bench.outputs import write_text_atomic
from acord_bench.provenance import Provenance, capture_provenance
from acord_bench.sweep.baseline import (
    BASELINE_KIND,
    CHECKED,
    DEFAULT_SEEDS,
    DEFAULT_TOLERANCE,
    DEFAULT_USERS,
    STANDARD_ERRORS,
    Baseline,
    Matrix,
    Tolerance,
    _worst,
    load_baseline,
    metric_bounds,
    score_of,
    spread_tolerance,
    tolerance_of,
)

if TYPE_CHECKING:
    from acord_bench.store import EpisodeRow
    from acord_bench.sweep.job import Job
    from acord_bench.sweep.plan import Plan, Plans

#: What callers import from here: the check, and the baseline's model and reading.
__all__ = [
    "BASELINE_KIND",
    "DEFAULT_SEEDS",
    "DEFAULT_TOLERANCE",
    "DEFAULT_USERS",
    "STANDARD_ERRORS",
    "Baseline",
    "CellRun",
    "check",
    "compare",
    "load_baseline",
    "make_baseline",
    "metric_bounds",
    "score_of",
    "spread_tolerance",
    "tolerance_of",
]


@dataclass
class CellRun:
    """One controller x scenario of a fresh run."""

    #: per metric, the sum over the rows (an episode that did not finish counts its worst)
    sums: dict[str, float] = field(default_factory=lambda: dict.fromkeys(CHECKED, 0.0))
    rows: int = 0
    finished: int = 0
    #: episodes that ran but did not succeed, and episodes that did not run (status not ok)
    failures: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    #: per seed: per metric, the values of that seed's episodes
    by_seed: dict[int, dict[str, list[float]]] = field(default_factory=dict)

    def add(self, row: EpisodeRow) -> None:
        self.rows += 1
        ok = row.status == "ok"
        self.finished += ok
        seed = self.by_seed.setdefault(row.seed, {m: [] for m in CHECKED})
        for metric in CHECKED:
            value = row.scores.get(metric) if ok else None
            counted = _worst(BY_NAME[metric])
            if (
                isinstance(value, (int, float))
                and not isinstance(value, bool)
                and math.isfinite(value)
            ):
                counted = float(value)
            self.sums[metric] += counted
            seed[metric].append(counted)
        what = f"{row.user}/seed {row.seed}: {row.failure}"
        if not ok:
            self.errors.append(what)
        if not ok or not row.scores.get("success"):
            self.failures.append(what)

    def mean(self, metric: str) -> float:
        return self.sums[metric] / self.rows if self.rows else math.nan

    def seed_means(self, metric: str, seeds: Sequence[int]) -> list[float]:
        """The mean of ``metric`` over each seed's episodes, in the order of ``seeds``."""
        return [math.fsum(self.by_seed[s][metric]) / len(self.by_seed[s][metric]) for s in seeds]


def _plan(matrix: Matrix, actual: Mapping[str, str], source: str | Path) -> Plan | Plans:
    """The matrix's jobs, every name resolved before anything runs (a scenario, user or
    protocol the matrix names that does not resolve is the baseline's field)."""
    from acord_bench.errors import UnknownNameError
    from acord_bench.sweep.engine import MAX_PLANNED, plan

    n = len(actual) * len(matrix.scenarios) * matrix.episodes_per_cell
    if n > MAX_PLANNED:  # plan's own refusal would point at a --yes the check does not have
        raise ConfigFileError(
            source,
            "matrix",
            f"runs {n:,} episodes, more than {MAX_PLANNED:,}; a baseline's matrix is small",
        )
    try:
        return plan(
            list(dict.fromkeys(actual.values())),
            matrix.scenarios,
            matrix.users,
            matrix.seeds,
            protocols=[matrix.protocol],
        )
    except UnknownNameError as exc:
        where = {
            "scenario": "matrix.scenarios",
            "user": "matrix.users",
            "protocol": "matrix.protocol",
        }.get(exc.kind)
        if where is None:
            raise
        raise ConfigFileError(source, where, str(exc)) from None


def _run_matrix(
    matrix: Matrix,
    workers: int,
    substitute: Mapping[str, str] | None = None,
    source: str | Path = "the baseline",
    provenance: Provenance | None = None,
    episode_timeout: float | None = None,
) -> dict[tuple[str, str], CellRun]:
    """Every (controller, scenario) of the matrix -> its fresh run. A controller the
    substitutes replace is run as its substitute and reported under its own name. The rows
    record ``provenance``'s versions (the run's start; by default the sweep's own)."""
    from acord_bench.store import ResultsStore
    from acord_bench.sweep.engine import DEFAULT_EPISODE_TIMEOUT_S, run_sweep, select_rows

    actual = {c: dict(substitute or {}).get(c, c) for c in matrix.controllers}
    jobs = _plan(matrix, actual, source)
    with tempfile.TemporaryDirectory() as tmp, ResultsStore(Path(tmp) / "check.sqlite") as st:
        try:
            run_sweep(
                jobs,
                st,
                workers=workers,
                progress=False,
                provenance=provenance,
                episode_timeout=DEFAULT_EPISODE_TIMEOUT_S
                if episode_timeout is None
                else episode_timeout,
            )
        except SweepInterrupted as stop:  # its store is a temporary one, gone with it
            raise SweepInterrupted(
                f"{str(stop).split(':')[0]}: check keeps no episodes (it runs them in a "
                "temporary store, removed now); run it again to check from the start",
                signal_number=stop.exit_code - 128,
            ) from None
        rows = {r.key: r for r in select_rows(st, jobs)}
    cells = {(c, s): CellRun() for c in matrix.controllers for s in matrix.scenarios}
    for job, row in _jobs_with_rows(jobs, rows):
        # Rows are keyed by content, so two matrix entries may share one (a controller and
        # its substitute): each entry of the job's controller gets the row.
        for controller, spec in actual.items():
            if spec == job.controller:
                cells[(controller, job.scenario)].add(row)
    return cells


def _jobs_with_rows(
    jobs: Iterable[Job], rows: Mapping[str, EpisodeRow]
) -> Iterable[tuple[Job, EpisodeRow]]:
    for job in jobs:
        row = rows.get(job.key)
        if row is not None:
            yield job, row


def _check_out(path: Path) -> None:
    """Refuse, before the matrix runs, an ``--out`` that cannot be written or that would
    overwrite something that is not a baseline."""
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        raise BadArgumentError(
            f"--out {path}: {folder} is not a folder this user can write in; give another --out"
        )
    if path.exists() and not path.is_file():
        raise BadArgumentError(
            f"--out {path} is not a file; give the baseline's file name "
            "(e.g. results/baseline.json)"
        )
    if path.is_file():
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError, RecursionError):
            data = None
        if not (isinstance(data, dict) and data.get("kind") == BASELINE_KIND):
            raise BadArgumentError(
                f"--out {path} exists and is not a consistency baseline; "
                "refusing to overwrite it (remove it or give another "
                "--out)"
            )


def _matrix(
    controllers: Sequence[str],
    scenarios: Sequence[str],
    users: Sequence[str],
    seeds: Sequence[int],
    protocol: str,
    tol: Mapping[str, float],
) -> Matrix:
    """The command line's matrix, checked by the reader's own rules before anything runs."""
    data = {
        "protocol": protocol,
        "controllers": list(controllers),
        "scenarios": list(scenarios),
        "users": list(users),
        "seeds": list(seeds),
    }
    try:
        tomlfile.validate(Tolerance, dict(tol), "acord-bench baseline", at=("tolerance",))
        return tomlfile.validate(Matrix, data, "acord-bench baseline", at=("matrix",))
    except ConfigFileError as exc:
        # the two entries the command line gives are named by their options
        option = {"matrix.controllers": "--controllers", "matrix.protocol": "--protocol"}.get(
            str(exc.field).split("[")[0], exc.field
        )
        raise BadArgumentError(f"acord-bench baseline {option}: {exc.problem}") from None


def make_baseline(
    path: Path,
    *,
    controllers: Sequence[str],
    scenarios: Sequence[str] = ("heart", "house"),
    users: Sequence[str] = DEFAULT_USERS,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    tolerance: Mapping[str, float] = DEFAULT_TOLERANCE,
    workers: int = 2,
    protocol: str = "paper",
) -> dict[str, Any]:
    """Run the matrix and write its baseline (checked by :func:`load_baseline`'s model)."""
    path = Path(path)
    _check_out(path)
    matrix = _matrix(controllers, scenarios, users, seeds, protocol, tolerance)
    provenance = capture_provenance()  # the baseline's: the code of its run's start
    cells = _run_matrix(matrix, workers, source="acord-bench baseline", provenance=provenance)
    errors = [f"{c} on {s}, {e}" for (c, s), cell in cells.items() for e in cell.errors]
    if errors:
        raise AcordBenchError(
            f"{len(errors)} episode(s) of the baseline's matrix did not run "
            f"({'; '.join(errors[:3])}); a baseline records controllers "
            f"that work, so {path} was not written"
        )
    scores: dict[str, dict[str, dict[str, Any]]] = {}
    for (c, s), cell in cells.items():
        means = {m: cell.seed_means(m, matrix.seeds) for m in CHECKED}
        scores.setdefault(c, {})[s] = {
            # the mean the check computes (the mean of the per-seed means too: every seed
            # runs the same users)
            **{m: cell.mean(m) for m in CHECKED},
            "episodes": cell.rows,
            "failures": cell.failures,
            "seed_means": means,
            "tolerance": {m: spread_tolerance(means[m], tolerance[m]) for m in CHECKED},
        }
    baseline = {
        "kind": BASELINE_KIND,
        "matrix": matrix.model_dump(),
        "tolerance": dict(tolerance),
        "standard_errors": STANDARD_ERRORS,
        "scores": scores,
        "provenance": {
            "machine": provenance.machine,
            "versions": dict(provenance.versions),
            "command": f"acord-bench baseline --out {path}",
        },
    }
    try:  # what the check will read, by the check's own reader
        tomlfile.validate(Baseline, baseline, path)
    except ConfigFileError as exc:
        raise AcordBenchError(
            f"the matrix's run cannot be a baseline ({exc.field}: "
            f"{exc.problem}); {path} was not written"
        ) from None
    _write(path, json.dumps(baseline, indent=2, allow_nan=False) + "\n")
    return baseline


def _write(path: Path, text: str) -> None:
    """Write through a temporary file, so an interrupted write leaves the old baseline."""
    try:
        write_text_atomic(path, text)
    except OSError as exc:
        raise StoreError(f"cannot write the baseline {path} ({exc})") from None


def _check_substitutes(baseline: Baseline, path: Path, substitute: Mapping[str, str]) -> None:
    controllers = baseline.matrix.controllers
    for name in substitute:
        if name not in controllers:
            raise BadArgumentError(
                f"--substitute {name}=...: the baseline {path} has no "
                f"controller {name!r} (it has: {', '.join(controllers)})"
            )


def _judge(
    metric: Metric, before: float, run: CellRun, planned: int, tol: float
) -> tuple[str, str, str]:
    """(now, change, status) of one baseline score against its fresh run."""
    if run.rows < planned:
        return f"ran {run.rows} of {planned} episodes", "", "WORSE"
    if run.finished == 0:
        return "no episode finished", "", "WORSE"
    now = run.mean(metric.name)
    if not math.isfinite(now):
        return f"{now}", "", "WORSE"
    delta = now - before
    gain = delta if metric.higher_is_better else -delta
    status = "WORSE" if gain < -tol else ("better" if gain > tol else "ok")
    return f"{now:.4f}", f"{delta:+.4f}", status


def compare(
    baseline: Baseline,
    fresh: Mapping[tuple[str, str], CellRun],
    substitute: Mapping[str, str] | None = None,
) -> tuple[bool, str]:
    """(passed, readable table) of a fresh run against its baseline; under the table, what
    ran in place of each controller its ``substitute`` replaced (the table's rows keep the
    baseline's names)."""
    m = baseline.matrix
    lines = [
        "| controller | scenario | metric | baseline | now | change | tolerance | status |",
        "|---|---|---|---|---|---|---|---|",
    ]
    passed = True
    for controller in m.controllers:
        for scenario in m.scenarios:
            cell, run = baseline.scores[controller][scenario], fresh[(controller, scenario)]
            for metric in CHECKED:
                tol = tolerance_of(baseline, metric, cell)
                now, change, status = _judge(
                    BY_NAME[metric], score_of(cell, metric), run, m.episodes_per_cell, tol
                )
                passed &= status != "WORSE"
                lines.append(
                    f"| {controller} | {scenario} | {metric} | "
                    f"{score_of(cell, metric):.4f} | {now} | {change} | "
                    f"{tol:.4f} ({_tolerance_source(baseline, cell, metric)}) | "
                    f"{status} |"
                )
            if run.failures:
                lines.append(
                    f"|  | {scenario} | failed episodes | | {'; '.join(run.failures[:4])} | | | |"
                )
    ran_as = [
        f"{name}: ran {spec}, held to {name}'s baseline"
        for name, spec in (substitute or {}).items()
        if name in m.controllers
    ]
    return passed, "\n".join([*lines, "", *ran_as, _verdict(passed, fresh)])


def _tolerance_source(baseline: Baseline, cell: Any, metric: str) -> str:
    """Where a cell's tolerance comes from, for the table."""
    if cell.tolerance is None:
        return "fixed"
    floor = tolerance_of(baseline, metric)
    if tolerance_of(baseline, metric, cell) > floor:
        return f"{baseline.standard_errors:g} SE"
    return "floor"


def _verdict(passed: bool, fresh: Mapping[tuple[str, str], CellRun]) -> str:
    runs = list(fresh.values())
    if not any(run.finished for run in runs):
        ran = sum(run.rows for run in runs)
        why = next((e for run in runs for e in run.errors), "")
        return (
            "check FAILED: the fresh run produced no comparable rows (none of its "
            f"{ran} episode(s) finished{': ' + why if why else ''})"
        )
    if passed:
        return "check passed: no score fell below its baseline by more than its tolerance"
    return "check FAILED: scores fell below the baseline (rows marked WORSE)"


def check(
    path: Path,
    *,
    workers: int = 2,
    substitute: Mapping[str, str] | None = None,
    episode_timeout: float | None = None,
) -> tuple[bool, str]:
    """Re-run the baseline's matrix; (passed, readable table). ``episode_timeout``: the
    wall-clock limit of one episode (the sweep's default where None): a substitute over it
    fails that episode."""
    path = Path(path)
    baseline = load_baseline(path)
    _check_substitutes(baseline, path, dict(substitute or {}))
    fresh = _run_matrix(
        baseline.matrix, workers, substitute, source=path, episode_timeout=episode_timeout
    )
    return compare(baseline, fresh, substitute)
