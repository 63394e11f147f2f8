"""The leaderboard: per controller, overall and per scenario, means with 95% CIs over seeds.

For each controller (and scenario) the episodes of one seed are first averaged over the other
factors (scenarios, users); the interval is then Student's t over those per-seed means, so it
says how much the number would move with other seeds, not how many episodes were run.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from acord_bench.metrics import METRICS
from acord_bench.sweep.store import EpisodeRow


@dataclass(frozen=True)
class Cell:
    mean: float
    low: float
    high: float
    n_seeds: int

    def fmt(self, digits: int = 3) -> str:
        if math.isnan(self.mean):
            return "n/a"
        if math.isnan(self.low):
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} ± {(self.high - self.low) / 2:.{digits}f}"


def metric_value(row: EpisodeRow, key: str) -> float:
    if row.status != "ok":
        return 0.0 if key == "success" else math.nan
    value = row.scores.get(key)
    if value is None:
        return math.nan
    return float(value)


def mean_ci(per_seed: Sequence[float], level: float = 0.95) -> Cell:
    values = np.asarray([v for v in per_seed if not math.isnan(v)], dtype=float)
    n = len(values)
    if n == 0:
        return Cell(math.nan, math.nan, math.nan, 0)
    mean = float(values.mean())
    if n == 1:
        return Cell(mean, math.nan, math.nan, 1)
    from scipy import stats

    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * values.std(ddof=1) / math.sqrt(n))
    return Cell(mean, mean - half, mean + half, n)


def summarise(rows: Sequence[EpisodeRow]) -> dict[tuple[str, str], dict[str, Cell | int]]:
    """{(controller, scenario or 'all'): {metric: Cell, 'episodes': n, 'errors': n}}."""
    groups: dict[tuple[str, str], list[EpisodeRow]] = defaultdict(list)
    for row in rows:
        groups[(row.controller, "all")].append(row)
        groups[(row.controller, row.scenario)].append(row)
    table: dict[tuple[str, str], dict[str, Cell | int]] = {}
    for group, members in sorted(groups.items()):
        entry: dict[str, Cell | int] = {
            "episodes": len(members),
            "errors": sum(r.status != "ok" for r in members),
            "task_failures": sum(r.status == "ok" and not r.scores.get("success")
                                 for r in members),
        }
        for key in (m.name for m in METRICS):
            by_seed: dict[int, list[float]] = defaultdict(list)
            for r in members:
                by_seed[r.seed].append(metric_value(r, key))
            entry[key] = mean_ci([float(np.nanmean(v)) if not all(map(math.isnan, v))
                                  else math.nan for v in by_seed.values()])
        table[group] = entry
    return table


def _markdown_table(table: dict, scenario: str) -> list[str]:
    header = "| controller | episodes | " + " | ".join(m.title for m in METRICS) + " |"
    lines = [header, "|---|---|" + "---|" * len(METRICS)]
    controllers = sorted({c for (c, s) in table if s == scenario},
                         key=lambda c: -_sort_key(table[(c, scenario)]))
    for c in controllers:
        entry = table[(c, scenario)]
        cells = [entry[m.name].fmt() for m in METRICS]  # type: ignore[union-attr]
        extra = f" ({entry['errors']} errors)" if entry["errors"] else ""
        lines.append(f"| {c} | {entry['episodes']}{extra} | " + " | ".join(cells) + " |")
    return lines


def _sort_key(entry: dict) -> float:
    value = entry["consistency"].mean
    return -1.0 if math.isnan(value) else value


def write_leaderboard(rows: Sequence[EpisodeRow], out_dir: Path, *, title: str,
                      provenance: list[str]) -> str:
    """Write ``leaderboard.md`` and ``results.csv``; return the markdown."""
    table = summarise(rows)
    scenarios = sorted({s for (_, s) in table if s != "all"})
    lines = [f"# {title}", ""] + provenance + [
        "",
        "Means over seeds with 95% confidence intervals (Student's t over per-seed means; ±",
        "is the half-width). Sorted by consistency. *success*: share of episodes that traced",
        "the whole shape without failure; *intent error*: mean |painted - intended| style in",
        "normalised units (each axis's range = 1), lower is better; *effort*: the user's",
        "input (joystick deflection x time, or slider travel); *style range*: the share of",
        "each style axis the painting actually used.",
        "",
        "## Overall",
        "",
        *_markdown_table(table, "all"),
    ]
    for s in scenarios:
        lines += ["", f"## {s}", "", *_markdown_table(table, s)]
    text = "\n".join(lines) + "\n"
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "leaderboard.md").write_text(text)
    with (out_dir / "results.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["controller", "scenario", "metric", "mean", "ci95_low", "ci95_high",
                         "n_seeds", "episodes", "errors", "task_failures"])
        for (c, s), entry in table.items():
            for key in (m.name for m in METRICS):
                cell = entry[key]
                writer.writerow([c, s, key, _num(cell.mean), _num(cell.low),  # type: ignore
                                 _num(cell.high), cell.n_seeds, entry["episodes"],  # type: ignore
                                 entry["errors"], entry["task_failures"]])
    return text


def _num(x: float) -> str:
    return "" if math.isnan(x) else f"{x:.6g}"
