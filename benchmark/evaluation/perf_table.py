"""``acord-bench perf``'s tables: every figure beside its target (:data:`TARGETS`, issue 38's and
the earlier ones), with a verdict, and where the time of an env step and of a sweep episode
goes. A figure that was not measured (a part skipped, Ray missing) reads "not measured"."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

#: Each figure's target: (comparison, bound).
TARGETS: dict[str, tuple[str, float]] = {
    "env_over_physics": (">=", 0.5),
    "dynamic_env_over_physics": (">=", 0.5),
    "env_over_raw": (">=", 0.5),
    "episode_over_env": ("<=", 1.3),
    "dynamic_over_kinematic": ("<=", 3.0),
    "consistency_ms": ("<=", 5.0),
    "acord_over_sac": (">=", 0.9),
    "two_workers_of_ceiling": (">=", 0.95),
    "ray_over_local": (">=", 0.9),
    "study_minutes": ("<=", 15.0),
}


def _number(value: Any) -> float:
    return float(value) if isinstance(value, (int, float)) else math.nan


def verdict(key: str, value: Any) -> str:
    """``met``, ``missed`` or ``not measured`` for ``value`` against ``TARGETS[key]``."""
    op, target = TARGETS[key]
    number = _number(value)
    if not math.isfinite(number):
        return "not measured"
    ok = {">=": number >= target, "<=": number <= target}[op]
    return "met" if ok else "missed"


def _physics(report: dict[str, Any], arm: str) -> str:
    ph = report.get("physics", {}).get(arm)
    if not ph:
        return ""
    return (
        f"{ph['physics_us']:.0f} us of PyBullet ({ph['calls_per_step']:.0f} calls) in "
        f"a {ph['env_us']:.0f} us step, {ph['protocol']}"
    )


def _study(report: dict[str, Any]) -> dict[str, Any]:
    return report.get("study") or {}


def _workers_detail(report: dict[str, Any]) -> str:
    st = _study(report)
    if not st:
        return ""
    one, two = st["runs"]["1 worker"], st["runs"]["2 workers"]
    ceiling = st["ceiling"]
    if "steady_episodes_per_s" in two:  # the steady rates (reports from before: whole runs)
        how = (
            f"steady {two['steady_episodes_per_s']:.2f} / {one['steady_episodes_per_s']:.2f} "
            f"episodes/s; whole runs {st['two_workers_whole_run_speedup']:.2f} = "
            f"{one['sweep_s']:.1f} s / {two['sweep_s']:.1f} s, {two['fixed_s']:.1f} s of it "
            "fixed"
        )
    else:
        how = f"{one['sweep_s']:.1f} s / {two['sweep_s']:.1f} s"
    return (
        f"speed-up {st['two_workers_speedup']:.2f} ({how}, the episodes of simulate-study "
        f"{st['participants']} x "
        f"{st['replications']}, {st['episodes']} episodes); ceiling {ceiling['speedup']:.2f} "
        f"(two episode loops side by side vs one, {ceiling['episodes']} of its episodes, "
        f"median of {len(ceiling['alone_s'])})"
    )


def _ray_detail(report: dict[str, Any]) -> str:
    ray = _study(report).get("runs", {}).get("ray", {})
    if "error" in ray:
        return f"not run: {ray['error']}"
    if "total_s" not in ray:
        return ""
    return (
        f"Ray {ray['total_s']:.1f} s + {ray['startup_s']:.1f} s start-up; "
        f"{_study(report).get('ray_over_local_started', math.nan):.2f} on a started cluster"
    )


def _study_detail(report: dict[str, Any]) -> str:
    st = _study(report)
    if not st:
        return ""
    pr, two = st["projection"], st["runs"]["2 workers"]
    if "steady_episodes_per_s" in pr:
        return (
            f"a projection: {pr['sweep_fixed_s']:.0f} s fixed + {pr['episodes']} episodes at "
            f"{pr['steady_episodes_per_s']:.2f} episodes/s (the steady rate measured, "
            f"{st['replications']} replications, 2 workers) = {pr['episodes_s'] / 60:.1f} min, "
            f"plan {pr['plan_s']:.1f} s and analysis {pr['analysis_s']:.1f} s (measured at "
            f"{pr['replications']})"
        )
    return (
        f"a projection: {pr['episodes']} episodes at {two['episodes_per_s']:.2f} episodes/s "
        f"(measured, {st['replications']} replications, 2 workers) = "
        f"{pr['episodes_s'] / 60:.1f} min, plan {pr['plan_s']:.1f} s and analysis "
        f"{pr['analysis_s']:.1f} s (measured at {pr['replications']})"
    )


def rows(report: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(figure, key of its value and target, detail) for every row of :func:`table`."""
    episodes = report.get("episodes", {})
    training = report.get("training")
    return [
        (
            "env step / its own PyBullet calls, kinematic arm",
            "env_over_physics",
            _physics(report, "kinematic"),
        ),
        (
            "env step / its own PyBullet calls, dynamic arm",
            "dynamic_env_over_physics",
            _physics(report, "dynamic"),
        ),
        (
            "env steps/s with paint / minimal PyBullet loop",
            "env_over_raw",
            f"{_number(report.get('env_steps_per_s_paint')):.0f} / "
            f"{_number(report.get('raw_steps_per_s')):.0f} steps/s (one IK pass, FK, one "
            "contact query: less than a step's own PyBullet work)",
        ),
        (
            "worst sweep episode / env alone (same steps)",
            "episode_over_env",
            ", ".join(f"{c} {v['ratio']:.2f}" for c, v in episodes.items()),
        ),
        (
            "worst sweep episode, dynamic arm / kinematic arm",
            "dynamic_over_kinematic",
            ", ".join(f"{c} {v['ratio']:.2f}" for c, v in report.get("arms", {}).items()),
        ),
        (
            "consistency, ms per painting",
            "consistency_ms",
            f"coverage {_number(report.get('coverage_ms')):.2f} ms",
        ),
        (
            "ACORD training / plain SAC steps/s",
            "acord_over_sac",
            ""
            if not training
            else f"{sum(training['acord_steps_per_s']) / len(training['acord_steps_per_s']):.0f}"
            f" / {sum(training['sac_steps_per_s']) / len(training['sac_steps_per_s']):.0f}",
        ),
        (
            "2 workers' speed-up / the parallel ceiling",
            "two_workers_of_ceiling",
            _workers_detail(report),
        ),
        ("Ray / local pool (speed, start-up included)", "ray_over_local", _ray_detail(report)),
        (_study_title(report), "study_minutes", _study_detail(report)),
    ]


def _study_title(report: dict[str, Any]) -> str:
    st = _study(report)
    participants = st.get("participants", 23)
    replications = st.get("projection", {}).get("replications", 100)
    return (
        f"simulate-study --participants {participants} --replications {replications}, "
        "minutes (2 workers)"
    )


def table(report: dict[str, Any]) -> list[str]:
    """Every figure of ``report`` beside its target, with its verdict (Markdown)."""
    lines = ["| figure | value | target | verdict | detail |", "|---|---|---|---|---|"]
    for title, key, detail in rows(report):
        op, target = TARGETS[key]
        value = report.get(key, math.nan)
        number = _number(value)
        shown = f"{number:.2f}" if math.isfinite(number) else "n/a"
        lines.append(f"| {title} | {shown} | {op} {target:g} | {verdict(key, value)} | {detail} |")
    rs = report.get("research_scale")
    if rs:
        reports_s = rs["leaderboard_s"] + rs["report_s"]
        lines.append(
            f"| {rs['episodes']} stored episodes: leaderboard + report (s) | "
            f"{reports_s:.1f} | <= 30 | {'met' if reports_s <= 30 else 'missed'} | "
            f"load {rs['load_s']:.1f} s, leaderboard {rs['leaderboard_s']:.1f} s, "
            f"report {rs['report_s']:.1f} s |"
        )
        lines.append(
            f"| {rs['episodes']} stored episodes: peak memory (MB) | "
            f"{rs['peak_rss_mb']:.0f} | <= 2048 | "
            f"{'met' if rs['peak_rss_mb'] <= 2048 else 'missed'} | store "
            f"{rs['store_mb']:.0f} MB |"
        )
    return lines


def parts_tables(report: dict[str, Any]) -> list[str]:
    """Where the time goes: an env step by part (us), and a sweep episode by part (ms)."""
    lines: list[str] = []
    step = report.get("env_step_us")
    if step:
        lines += ["| env step part | us per step | share |", "|---|---|---|"]
        for part, us in step.items():
            if part != "total":
                lines.append(f"| {part} | {us:.1f} | {us / step['total']:.0%} |")
        raw = _number(report.get("raw_steps_per_s"))
        lines += [
            f"| **total** (minimal PyBullet loop: {1e6 / raw:.1f}) | {step['total']:.1f} | |",
            "",
        ]
    episodes = report.get("episodes")
    if episodes:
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
    path.write_text(json.dumps(to_jsonable(report), indent=2) + "\n", encoding="utf-8")


def read_json(path: Path) -> dict[str, Any]:
    """A report written by :func:`write_json`, refused in one line if it is not one."""
    from acord_bench.errors import BadArgumentError

    try:
        report = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise BadArgumentError(
            f"--from {path} cannot be read as JSON ({exc}); give the file "
            "`acord-bench perf --json FILE` wrote"
        ) from None
    if not isinstance(report, dict) or "machine" not in report:
        raise BadArgumentError(
            f"--from {path} is not a perf report (no 'machine' field); give the file "
            "`acord-bench perf --json FILE` wrote"
        )
    return report
