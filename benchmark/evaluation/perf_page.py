"""``results/performance.md``, written from ``acord-bench perf``'s report (``--page FILE``, from
this run's figures or, with ``--from JSON``, from an earlier run's): the targets' table, the
cost of a 100-replication study, what bounds a study on a cluster, and the growth plots."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from acord_bench.evaluation.perf_table import table

#: Cluster sizes the expected-throughput table shows.
CLUSTER_WORKERS = (1, 2, 8, 32, 128, 512)


def _rel(target: Path, page: Path) -> str:
    return Path(os.path.relpath(target, page.parent)).as_posix()


def study_cost_lines(study: dict[str, Any]) -> list[str]:
    """The 100-replication study's projected cost, part by part."""
    pr, two = study["projection"], study["runs"]["2 workers"]
    n = study["replications"]
    return [
        f"A **projection** from a measured `simulate-study --participants "
        f"{study['participants']} --replications {n}` (the paper's three controllers under "
        f"`{study['protocol']}`, 2 workers, {study['episodes']} episodes, "
        f"{two['total_s']:.0f} s). Measure the real one with `acord-bench simulate-study "
        f"--participants {study['participants']} --replications {pr['replications']} --out DIR`.",
        "",
        "| part | seconds | how |",
        "|---|---|---|",
        f"| plan ({pr['episodes']:,} episodes drawn and keyed) | {pr['plan_s']:.1f} | "
        f"measured at {pr['replications']} replications |",
        (
            f"| episodes | {pr['episodes_s']:.0f} | the sweep's fixed {pr['sweep_fixed_s']:.1f} s "
            f"(workers' start-up and end, measured) + {pr['episodes']:,} at "
            f"{pr['steady_episodes_per_s']:.2f} episodes/s, the steady rate measured over "
            f"{study['episodes']} |"
            if "steady_episodes_per_s" in pr
            else f"| episodes | {pr['episodes_s']:.0f} | {pr['episodes']:,} at "
            f"{two['episodes_per_s']:.2f} episodes/s, the rate measured over "
            f"{study['episodes']} (workers' start-up included) |"
        ),
        f"| rows read back, participants' plans | {pr['table_s']:.1f} | measured at {n}, scaled |",
        f"| analysis (every finding in every study, power) | {pr['analysis_s']:.1f} | measured "
        f"at {pr['replications']} (the measured participants copied) |",
        f"| files | {pr['files_s']:.1f} | measured |",
        f"| **total** | {pr['total_s']:.0f} ({pr['total_s'] / 60:.1f} min) | a projection |",
    ]


def cluster_lines(study: dict[str, Any]) -> list[str]:
    """What bounds a study on many workers, and the throughput expected on n of them."""
    parent, runs = study["parent"], study["runs"]
    one = runs["1 worker"]
    per_worker = one.get("steady_episodes_per_s", one["episodes_per_s"])
    ray_eff = study.get("ray_over_local_started", math.nan)
    ray_eff = min(1.0, ray_eff) if math.isfinite(ray_eff) else 1.0
    bound = 1000.0 / parent["per_episode_ms"]
    pr = study["projection"]
    fixed = pr["plan_s"] + pr["table_s"] + pr["analysis_s"] + pr["files_s"]
    fixed += pr.get("sweep_fixed_s", 0.0)  # the workers' start-up and end, once
    lines = [
        "Episodes are independent, so a study's episodes scale with workers until the parent "
        "binds: it plans, writes each finished episode's row (one SQLite commit, so a killed "
        "run loses only the episodes in flight) and analyses at the end. Measured here, the "
        f"parent's work per episode is {parent['per_episode_ms']:.1f} ms (the row's write "
        f"{parent['write_ms']:.1f} ms, its transfer {parent['transfer_ms']:.2f} ms, the plan's "
        f"share {parent['plan_ms']:.2f} ms): at most **{bound:.0f} episodes/s** whatever the "
        "workers. The analysis "
        f"({parent['analysis_ms']:.2f} ms an episode) runs after the episodes.",
        "",
        f"Expected on n workers: min(n x {per_worker:.2f} x {ray_eff:.2f}, {bound:.0f}) "
        "episodes/s (one worker's rate here, per core; Ray's efficiency on a started cluster "
        f"measured here; the parent's bound), and a {pr['replications']}-replication study "
        f"takes the fixed {fixed:.0f} s plus its {pr['episodes']:,} episodes at that rate. "
        "Computed, not measured beyond 2 workers:",
        "",
        f"| workers | expected episodes/s | {pr['replications']} replications, minutes |",
        "|---|---|---|",
    ]
    for n in CLUSTER_WORKERS:
        rate = min(n * per_worker * ray_eff, bound)
        minutes = (fixed + pr["episodes"] / rate) / 60.0
        lines.append(f"| {n} | {rate:.1f} | {minutes:.1f} |")
    lines += [
        "",
        "The plan for a cluster: `ray start --head` on one machine and `ray start --address "
        "HEAD:6379` on the others (the same acord-bench installed on each), then `acord-bench "
        "simulate-study --backend ray --address HEAD:6379 --out DIR` on the head. The store is "
        "the head's file; a stopped run resumes with the same command, on Ray or locally (an "
        "episode's key does not depend on where it ran). Past the parent's bound, more "
        "workers need the rows written in batches (one commit for many rows).",
    ]
    return lines


def write_page(
    report: dict[str, Any],
    page: Path,
    *,
    command: str,
    json_path: Path | None = None,
    curves_dir: Path | None = None,
) -> Path:
    """The page at ``page``, from ``report`` (and the curves in ``curves_dir``, if written)."""
    made = (
        f"Made by `{command}` on {report['machine']} (git `{str(report['git'])[:7]}`), in one "
        "process. Every figure is a ratio to its own reference measured in the same run; "
        "the host's speed changes from minute to minute, so compare figures of one run."
    )
    if json_path is not None:
        made += f" The raw figures are in [`{json_path.name}`]({_rel(json_path, page)})."
    lines = ["# Performance against its limits", "", made, "", "## Targets", ""]
    lines += table(report)
    study = report.get("study")
    if study:
        n = study["projection"]["replications"]
        lines += ["", f"## A study of {n} replications", ""]
        lines += study_cost_lines(study)
        lines += ["", "## On a cluster", ""]
        lines += cluster_lines(study)
    if curves_dir is not None and (curves_dir / "curves.md").is_file():
        rel = _rel(curves_dir, page)
        lines += [
            "",
            "## How cost grows",
            "",
            f"Made by `--curves`; the tables are in [`{rel}/curves.md`]({rel}/curves.md).",
            "",
        ]
        plots = (
            ("study_scaling.png", "a study's throughput with 1 and 2 workers, local and Ray"),
            ("study_growth.png", "a study's cost with participants, replications and arm"),
            ("sweep_rate.png", "the leaderboard sweep's throughput as its matrix grows"),
            ("cost_vs_resolution.png", "an episode's cost with the canvas resolution"),
            ("cost_vs_length.png", "an episode's cost with the shape's length"),
        )
        for name, what in plots:
            if (curves_dir / name).is_file():
                lines += [f"![{what}]({rel}/{name})", ""]
    if curves_dir is not None and (curves_dir / "notes.md").is_file():
        # what the measurements above cannot say (a full-size run, what changed), written by
        # hand and kept apart, so that re-making the page keeps them
        lines += ["", (curves_dir / "notes.md").read_text(encoding="utf-8").rstrip()]
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    return page
