"""CI regression on consistency: a committed baseline and a check that re-runs its matrix.

``acord-bench baseline --out results/baseline.json`` runs a small fixed matrix (every given
controller x heart, house x two users x two seeds) and writes, per controller and scenario,
the mean consistency and coverage with a tolerance. ``acord-bench check --baseline FILE``
re-runs that matrix and exits 1 with a table of what got worse where a score fell below its
baseline by more than the tolerance.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from acord_bench.errors import AcordBenchError
from acord_bench.metrics import REGRESSION_TOLERANCE
from acord_bench.provenance import code_versions, describe_machine

BASELINE_KIND = "acord-bench/consistency-baseline"
DEFAULT_USERS = ("steps", "noisy-sweep")
DEFAULT_SEEDS = (0, 1)
DEFAULT_TOLERANCE = dict(REGRESSION_TOLERANCE)
CHECKED = tuple(REGRESSION_TOLERANCE)


def _run_matrix(controllers: Sequence[str], scenarios: Sequence[str], users: Sequence[str],
                seeds: Sequence[int], workers: int,
                substitute: Mapping[str, str] | None = None,
                protocol: str = "paper") -> dict[str, dict[str, dict]]:
    """{controller: {scenario: {metric: mean, 'episodes': n, 'failures': [...]}}}."""
    from acord_bench.sweep.engine import plan, run_sweep, select_rows
    from acord_bench.sweep.store import ResultsStore

    substitute = dict(substitute or {})
    actual = [substitute.get(c, c) for c in controllers]
    jobs = plan(actual, scenarios, users, seeds, protocols=[protocol])
    with tempfile.TemporaryDirectory() as tmp, ResultsStore(Path(tmp) / "check.sqlite") as st:
        run_sweep(jobs, st, workers=workers, progress=False)
        rows = select_rows(st, jobs)
    back = {v: k for k, v in substitute.items()}
    sums: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    failures: dict[tuple[str, str], list[str]] = defaultdict(list)
    for r in rows:
        cell = (back.get(r.controller, r.controller), r.scenario)
        for metric in CHECKED:
            value = r.scores.get(metric) if r.status == "ok" else None
            sums[cell][metric].append(0.0 if value is None else float(value))
        if r.status != "ok" or not r.scores.get("success"):
            failures[cell].append(f"{r.user}/seed {r.seed}: {r.failure}")
    out: dict[str, dict[str, dict]] = defaultdict(dict)
    for (c, s), metrics in sums.items():
        out[c][s] = {m: sum(v) / len(v) for m, v in metrics.items()}
        out[c][s]["episodes"] = len(metrics["consistency"])
        out[c][s]["failures"] = failures[(c, s)]
    return dict(out)


def make_baseline(path: Path, *, controllers: Sequence[str],
                  scenarios: Sequence[str] = ("heart", "house"),
                  users: Sequence[str] = DEFAULT_USERS, seeds: Sequence[int] = DEFAULT_SEEDS,
                  tolerance: Mapping[str, float] = DEFAULT_TOLERANCE,
                  workers: int = 2, protocol: str = "paper") -> dict[str, Any]:

    scores = _run_matrix(controllers, scenarios, users, seeds, workers, protocol=protocol)
    baseline = {
        "kind": BASELINE_KIND,
        "matrix": {"protocol": protocol, "controllers": list(controllers),
                   "scenarios": list(scenarios), "users": list(users),
                   "seeds": list(seeds)},
        "tolerance": dict(tolerance),
        "scores": scores,
        "provenance": {"machine": describe_machine(), "versions": code_versions(),
                       "command": f"acord-bench baseline --out {path}"},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(baseline, indent=2) + "\n")
    return baseline


def load_baseline(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise AcordBenchError(f"baseline {path} does not exist; write one with "
                              f"`acord-bench baseline --out {path}`")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise AcordBenchError(f"baseline {path} is not valid JSON ({exc}); regenerate it with "
                              f"`acord-bench baseline --out {path}`") from exc
    if not isinstance(data, dict) or data.get("kind") != BASELINE_KIND:
        raise AcordBenchError(f"{path} is not an acord-bench consistency baseline "
                              f"(expected \"kind\": \"{BASELINE_KIND}\")")
    for field in ("matrix", "tolerance", "scores"):
        if not isinstance(data.get(field), dict):
            raise AcordBenchError(f"baseline {path}: field '{field}' is missing or malformed")
    for field in ("controllers", "scenarios", "users", "seeds"):
        if not isinstance(data["matrix"].get(field), list) or not data["matrix"][field]:
            raise AcordBenchError(f"baseline {path}: field 'matrix.{field}' must be a "
                                  "non-empty list")
    if not data["scores"]:
        raise AcordBenchError(f"baseline {path}: field 'scores' is empty, so a check would pass "
                              f"without comparing anything; regenerate it with "
                              f"`acord-bench baseline --out {path}`")
    for controller, per_scenario in data["scores"].items():
        if not isinstance(per_scenario, dict) or not per_scenario:
            raise AcordBenchError(f"baseline {path}: field 'scores.{controller}' must be a "
                                  "non-empty table of scenarios")
        for scenario, cell in per_scenario.items():
            for metric in CHECKED:
                value = cell.get(metric) if isinstance(cell, dict) else None
                if (isinstance(value, bool) or not isinstance(value, (int, float))
                        or not math.isfinite(value)):
                    raise AcordBenchError(f"baseline {path}: field 'scores.{controller}."
                                          f"{scenario}.{metric}' must be a number")
    for metric, tol in data["tolerance"].items():
        if (isinstance(tol, bool) or not isinstance(tol, (int, float)) or not math.isfinite(tol)
                or tol < 0):
            raise AcordBenchError(f"baseline {path}: field 'tolerance.{metric}' must be a "
                                  f"number 0 or more, got {tol!r}")
    m = data["matrix"]
    for field in ("controllers", "scenarios", "users"):
        if not all(isinstance(v, str) and v for v in m[field]):
            raise AcordBenchError(f"baseline {path}: field 'matrix.{field}' must list names")
    if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in m["seeds"]):
        raise AcordBenchError(f"baseline {path}: field 'matrix.seeds' must list whole numbers "
                              "0 or more")
    missing = sorted(set(data["scores"]) - set(m["controllers"]))
    if missing:
        raise AcordBenchError(f"baseline {path}: 'scores' has controllers the matrix does not "
                              f"run ({', '.join(missing)}); regenerate the baseline")
    return data


def check(path: Path, *, workers: int = 2,
          substitute: Mapping[str, str] | None = None) -> tuple[bool, str]:
    """Re-run the baseline's matrix; (passed, readable table)."""
    baseline = load_baseline(path)
    m = baseline["matrix"]
    for name in substitute or {}:
        if name not in m["controllers"]:
            raise AcordBenchError(f"--substitute {name}=...: the baseline {path} has no "
                                  f"controller {name!r} (it has: "
                                  f"{', '.join(m['controllers'])})")
    from acord_bench.sweep.engine import plan

    # every name resolves, and the matrix runs at least one episode, before anything runs
    actual = [dict(substitute or {}).get(c, c) for c in m["controllers"]]
    if len(plan(actual, m["scenarios"], m["users"], m["seeds"],
                protocols=[str(m.get("protocol", "open"))])) == 0:
        raise AcordBenchError(f"baseline {path}: its matrix runs no episode")
    fresh = _run_matrix(m["controllers"], m["scenarios"], m["users"], m["seeds"], workers,
                        substitute, protocol=str(m.get("protocol", "open")))
    tolerance = {**DEFAULT_TOLERANCE, **baseline["tolerance"]}
    lines = ["| controller | scenario | metric | baseline | now | change | tolerance | status |",
             "|---|---|---|---|---|---|---|---|"]
    passed = True
    for controller, per_scenario in baseline["scores"].items():
        for scenario, cell in per_scenario.items():
            now_cell = fresh.get(controller, {}).get(scenario)
            for metric in CHECKED:
                before = float(cell[metric])
                if now_cell is None:
                    lines.append(f"| {controller} | {scenario} | {metric} | {before:.4f} | "
                                 "missing | | | WORSE |")
                    passed = False
                    continue
                now = float(now_cell[metric])
                delta = now - before
                tol = float(tolerance.get(metric, 0.0))
                status = "WORSE" if delta < -tol else ("better" if delta > tol else "ok")
                passed &= status != "WORSE"
                lines.append(f"| {controller} | {scenario} | {metric} | {before:.4f} | "
                             f"{now:.4f} | {delta:+.4f} | {tol:.4f} | {status} |")
            if now_cell and now_cell.get("failures"):
                lines.append(f"|  | {scenario} | failed episodes | | "
                             f"{'; '.join(now_cell['failures'][:4])} | | | |")
    verdict = ("check passed: no score fell below its baseline by more than its tolerance"
               if passed else "check FAILED: scores fell below the baseline (rows marked WORSE)")
    return passed, "\n".join(lines + ["", verdict])
