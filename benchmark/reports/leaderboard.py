"""The leaderboard: per protocol and controller, overall and per scenario, means with 95% CIs
over seeds, and paired comparisons between controllers.

For each controller (and scenario) the episodes of one seed are first averaged over the other
factors (scenarios, users); the interval is then Student's t over those per-seed means, so it
says how much the number would move with other seeds, not how many episodes were run.

Rows of different protocols are never averaged together: each protocol gets its own section.
The paired comparisons follow the paper's statistics: for each pair of controllers and each
metric, the mean difference over the episodes both ran (same scenario, user and seed), its 95%
interval, and the Bayes factor of a Bayesian paired t-test (JZS, r = 1/sqrt(2)).
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from acord_bench.metrics import BY_NAME, COMPARED, METRICS, SHOWN
from acord_bench.outputs import csv_text, md_text
from acord_bench.stats import PairedComparison, paired_comparison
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


def by_protocol(rows: Sequence[EpisodeRow]) -> dict[str, list[EpisodeRow]]:
    """The rows of each protocol, ``paper`` first."""
    groups: dict[str, list[EpisodeRow]] = defaultdict(list)
    for row in rows:
        groups[row.protocol].append(row)
    return dict(sorted(groups.items(), key=lambda kv: (kv[0] != "paper", kv[0])))


def paired(rows: Sequence[EpisodeRow], metrics: Sequence[str] | None = None
           ) -> list[PairedComparison]:
    """Every pair of controllers on every shown metric, paired over scenario x user x seed
    (rows of one protocol)."""
    cells: dict[str, dict[tuple[str, str, int], EpisodeRow]] = defaultdict(dict)
    for row in rows:
        cells[row.controller][(row.scenario, row.user, row.seed)] = row
    names = sorted(cells)
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            common = sorted(set(cells[a]) & set(cells[b]))
            for key in metrics or [m.name for m in COMPARED]:
                diffs = [metric_value(cells[a][c], key) - metric_value(cells[b][c], key)
                         for c in common]
                out.append(paired_comparison(a, b, key, diffs))
    return out


def _markdown_table(table: dict, scenario: str) -> list[str]:
    header = "| controller | episodes | " + " | ".join(m.title for m in SHOWN) + " |"
    lines = [header, "|---|---|" + "---|" * len(SHOWN)]
    controllers = sorted({c for (c, s) in table if s == scenario},
                         key=lambda c: -_sort_key(table[(c, scenario)]))
    for c in controllers:
        entry = table[(c, scenario)]
        cells = [entry[m.name].fmt() for m in SHOWN]  # type: ignore[union-attr]
        extra = f" ({entry['errors']} errors)" if entry["errors"] else ""
        lines.append(f"| {md_text(c)} | {entry['episodes']}{extra} | " + " | ".join(cells)
                     + " |")
    return lines


def _sort_key(entry: dict) -> float:
    value = entry["consistency"].mean
    return -1.0 if math.isnan(value) else value


def _equal_length_line(rows: Sequence[EpisodeRow]) -> str:
    """Whether every controller painted for as long on each scenario x user x seed."""
    steps: dict[tuple[str, str, int], set[int]] = defaultdict(set)
    for r in rows:
        if r.status == "ok" and r.failure in (None, "missed_waypoints"):
            steps[(r.scenario, r.user, r.seed)].add(int(r.scores.get("steps", -1)))
    equal = sum(len(v) == 1 for v in steps.values())
    return (f"Painting length (steps) equal across controllers for {equal} of {len(steps)} "
            "scenario x user x seed cells (episodes that failed early excluded).")


def _paired_markdown(comparisons: Sequence[PairedComparison]) -> list[str]:
    lines = ["| a | b | metric | n | mean a - b | 95% CI | BF10 | evidence |",
             "|---|---|---|---|---|---|---|---|"]
    for c in comparisons:
        ci = "n/a" if math.isnan(c.ci_low) else f"[{c.ci_low:.3f}, {c.ci_high:.3f}]"
        bf = "n/a" if math.isnan(c.bf10) else (f"{c.bf10:.3g}" if c.bf10 < 1e4 else "> 10000")
        lines.append(f"| {md_text(c.a)} | {md_text(c.b)} | {BY_NAME[c.metric].title} | {c.n} | "
                     f"{c.mean_difference:.3f} | {ci} | {bf} | {c.evidence} |")
    return lines


#: A summary table (:func:`summarise`) and a protocol's tables (:func:`protocol_tables`).
SummaryTable = dict[tuple[str, str], dict[str, Cell | int]]
ProtocolTables = dict[str, tuple[SummaryTable, list[PairedComparison]]]


def protocol_tables(rows: Sequence[EpisodeRow]) -> ProtocolTables:
    """Per protocol: its summary table (:func:`summarise`) and its paired comparisons, made
    once for the leaderboard and the HTML report (at 100,000 episodes each takes seconds)."""
    return {protocol: (summarise(members), paired(members))
            for protocol, members in by_protocol(rows).items()}


def write_leaderboard(rows: Sequence[EpisodeRow], out_dir: Path, *, title: str,
                      provenance: list[str], tables: ProtocolTables | None = None) -> str:
    """Write ``leaderboard.md``, ``results.csv`` and ``paired.csv``; return the markdown.
    ``tables``: :func:`protocol_tables` of ``rows``, when already made."""
    glossary = " ".join(
        f"*{m.title}*: {m.description} ({'higher' if m.higher_is_better else 'lower'} is "
        "better)." for m in SHOWN)
    lines = [f"# {title}", ""] + provenance + [
        "",
        "Means over seeds with 95% confidence intervals (Student's t over per-seed means; ±",
        "is the half-width). Sorted by consistency. " + glossary,
    ]
    csv_rows, paired_rows = [], []
    tables = protocol_tables(rows) if tables is None else tables
    for protocol, members in by_protocol(rows).items():
        table, comparisons = tables[protocol]
        scenarios = sorted({s for (_, s) in table if s != "all"})
        lines += ["", f"## Protocol `{md_text(protocol)}`", "", _equal_length_line(members),
                  "", "### Overall", "", *_markdown_table(table, "all")]
        for s in scenarios:
            lines += ["", f"### {md_text(s)}", "", *_markdown_table(table, s)]
        if comparisons:
            lines += ["", f"### Paired comparisons (`{md_text(protocol)}`)", "",
                      "Each pair of controllers on the episodes both ran (same scenario, user "
                      "and seed): the mean difference a - b, its 95% interval, and the Bayes "
                      "factor BF10 of a Bayesian paired t-test (JZS prior, r = 0.707; the "
                      "paper's reading: 3-10 moderate, 10-30 strong, > 30 very strong evidence;"
                      " below 1/3 evidence for no difference).", "",
                      *_paired_markdown(comparisons)]
        for (c, s), entry in table.items():
            for m in METRICS:
                cell = entry[m.name]
                csv_rows.append([csv_text(protocol), csv_text(c), csv_text(s), m.name,
                                 _num(cell.mean), _num(cell.low),
                                 _num(cell.high), cell.n_seeds, entry["episodes"],
                                 entry["errors"], entry["task_failures"]])
        for cmp in comparisons:
            paired_rows.append([csv_text(protocol), csv_text(cmp.a), csv_text(cmp.b),
                                cmp.metric, cmp.n,
                                _num(cmp.mean_difference), _num(cmp.ci_low),
                                _num(cmp.ci_high), _num(cmp.t), _num(cmp.bf10)])
    text = "\n".join(lines) + "\n"
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "leaderboard.md").write_text(text)
    with (out_dir / "results.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["protocol", "controller", "scenario", "metric", "mean", "ci95_low",
                         "ci95_high", "n_seeds", "episodes", "errors", "task_failures"])
        writer.writerows(csv_rows)
    with (out_dir / "paired.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["protocol", "a", "b", "metric", "n", "mean_difference", "ci95_low",
                         "ci95_high", "t", "bf10"])
        writer.writerows(paired_rows)
    return text


def _num(x: float) -> str:
    return "" if math.isnan(x) else f"{x:.6g}"
