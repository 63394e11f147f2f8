"""The leaderboard: per protocol and controller, overall and per scenario, means with 95% CIs
over seeds, and paired comparisons between controllers.

For each controller (and scenario) the episodes of one seed are first averaged over the other
factors (scenarios, users); the interval is then Student's t over those per-seed means, so it
says how much the number would move with other seeds, not how many episodes were run.

What it ranks: not one score. Controllers are ordered by Pareto layer on control (intent
error, lower is better) against task reliability (consistency, higher is better, and the
centre-line error, lower is better): layer 1 is the front, the controllers no other one
matches or beats on all three; layer 2 the front of the rest, and so on (then by name). A
controller that takes no input (input kind ``none``, read from its episodes, e.g. the
scripted tracer) has no control to compare: it is a reference row, shown and never ranked.
A metric every controller scores the same in every group (to the table's three decimals;
measured from the rows, e.g. success 1.000 everywhere, or what a protocol fixes for all) is
neither a column nor charted; one line under the tables names it.

Rows of different protocols are never averaged together: each protocol gets its own section.
The paired comparisons follow the paper's statistics, paired by user (the participant): for
each pair of controllers and each metric, each user's mean difference over the seeds and
scenarios both ran, the mean over users with its 95% interval, the Bayes factor of a Bayesian
paired t-test (JZS, r = 1/sqrt(2)) and the effect size d_z.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
from collections import defaultdict
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.errors import CONTROLLER_ERROR
from acord_bench.metrics import BY_NAME, COMPARED, METRICS, SHOWN, Metric
from acord_bench.outputs import csv_text, md_code, md_text, safe_stem, write_text_atomic
from acord_bench.reports.ranking import (
    CONTROL,
    OVERALL,
    RELIABILITY,
    Cell,
    GroupSummary,
    Ranking,
    pareto_layers,
)
from acord_bench.reports.ranking import SummaryTable as SummaryTable  # importable from here
from acord_bench.stable_float import left_sum
from acord_bench.stats import PairedComparison, paired_comparison
from acord_bench.store import EpisodeRow


def metric_value(row: EpisodeRow, key: str) -> float:
    """``row``'s ``key`` score for the tables: NaN (left out of every mean) for a harness
    error, which is not a result (the next run runs it again); a success of 0 for an episode
    its controller ended ('failed': a crash, a timeout), which is."""
    if row.status == "error":
        return math.nan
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


def summarise(rows: Sequence[EpisodeRow]) -> SummaryTable:
    """{(controller, scenario or 'all'): its :class:`GroupSummary`}, in sorted order."""
    groups: dict[tuple[str, str], list[EpisodeRow]] = defaultdict(list)
    for row in rows:
        groups[(row.controller, OVERALL)].append(row)
        groups[(row.controller, row.scenario)].append(row)
    table: SummaryTable = {}
    for group, members in sorted(groups.items()):
        cells: dict[str, Cell] = {}
        for key in (m.name for m in METRICS):
            by_seed: dict[int, list[float]] = defaultdict(list)
            for r in members:
                by_seed[r.seed].append(metric_value(r, key))
            cells[key] = mean_ci(
                [
                    float(np.nanmean(v)) if not all(map(math.isnan, v)) else math.nan
                    for v in by_seed.values()
                ]
            )
        table[group] = GroupSummary(
            episodes=len(members),
            # could not run (the harness's: no result); failed the task, the controller's
            # own end of its episode ('failed': a crash, a timeout) among them
            errors=sum(r.status == "error" for r in members),
            task_failures=sum(
                r.status == "failed" or (r.status == "ok" and not r.scores.get("success"))
                for r in members
            ),
            cells=cells,
        )
    return table


def by_protocol(rows: Sequence[EpisodeRow]) -> dict[str, list[EpisodeRow]]:
    """The rows of each protocol, ``paper`` first."""
    groups: dict[str, list[EpisodeRow]] = defaultdict(list)
    for row in rows:
        groups[row.protocol].append(row)
    return dict(sorted(groups.items(), key=lambda kv: (kv[0] != "paper", kv[0])))


def paired(
    rows: Sequence[EpisodeRow], metrics: Sequence[str] | None = None
) -> list[PairedComparison]:
    """Every pair of controllers on every compared metric, paired by **user** (rows of one
    protocol): each user's score is their mean over the seeds and the scenarios both
    controllers ran for them, so n is the number of users (the participants), never
    seeds x users: repeated seeds of one user are not independent subjects."""
    cells: dict[str, dict[tuple[str, str, int], EpisodeRow]] = defaultdict(dict)
    for row in rows:
        cells[row.controller][(row.scenario, row.user, row.seed)] = row
    names = sorted(cells)
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            common = sorted(set(cells[a]) & set(cells[b]))
            for key in metrics or [m.name for m in COMPARED]:
                per_user: dict[str, list[float]] = defaultdict(list)
                for c in common:
                    d = metric_value(cells[a][c], key) - metric_value(cells[b][c], key)
                    if math.isfinite(d):
                        per_user[c[1]].append(d)
                # each user's mean, added left to right (3.11's sum: the same bits on every
                # Python; the built-in compensates from 3.12 on)
                diffs = [left_sum(v) / len(v) for _, v in sorted(per_user.items())]
                out.append(paired_comparison(a, b, key, diffs))
    return out


def reference_controllers(rows: Sequence[EpisodeRow]) -> set[str]:
    """Controllers that take no input: every episode that ran has input kind ``none``
    (the tracer). They are shown as references and never ranked."""
    kinds: dict[str, set[str]] = defaultdict(set)
    for row in rows:
        # an episode its controller ended at once (an input kind that is none of the kinds)
        # says nothing of the input it takes
        if row.status == "ok" and not str(row.failure or "").startswith(CONTROLLER_ERROR):
            kinds[row.controller].add(str(row.config.get("input_kind", "")))
    return {c for c, k in kinds.items() if k == {"none"}}


def equal_for_all(table: SummaryTable, metrics: Sequence[Metric] = SHOWN) -> dict[str, str]:
    """The metrics every controller scores the same in every group (overall and each
    scenario), to the table's three decimals: {metric: the shared value, as shown}. Nothing
    with fewer than two controllers (there is no one to be equal to)."""
    controllers = {c for (c, _) in table}
    if len(controllers) < 2:
        return {}
    groups: dict[str, list[tuple[str, str]]] = defaultdict(list)
    for c, g in table:
        groups[g].append((c, g))
    out = {}
    for m in metrics:
        shown = {
            g: {_value_text(table[k].cells[m.name]) for k in keys} for g, keys in groups.items()
        }
        if all(len(v) == 1 for v in shown.values()):
            out[m.name] = next(iter(shown[OVERALL])) if OVERALL in shown else ""
    return out


def _value_text(cell: Cell) -> str:
    return "n/a" if math.isnan(cell.mean) else f"{cell.mean:.3f}"


def ranking(table: SummaryTable, rows: Sequence[EpisodeRow], scenario: str = OVERALL) -> Ranking:
    """The order of ``scenario``'s table (:data:`OVERALL`: overall); see the module
    docstring."""
    references = reference_controllers(rows)
    controllers = sorted({c for (c, s) in table if s == scenario})
    objectives = (CONTROL, *RELIABILITY)
    higher = [BY_NAME[k].higher_is_better for k in objectives]
    points = {
        c: [table[(c, scenario)].cells[k].mean for k in objectives]
        for c in controllers
        if c not in references
    }
    layers = pareto_layers(points, higher)
    ranked = sorted(points, key=lambda c: (layers.get(c, math.inf), c))
    order = ranked + [c for c in controllers if c in references]
    return Ranking(order, layers, references & set(controllers), equal_for_all(table))


def equal_line(ranking_: Ranking) -> str:
    """The line under the tables naming what they leave out as equal for all."""
    if not ranking_.equal:
        return ""
    names = ", ".join(
        f"{BY_NAME[k].title} ({v})" if v else BY_NAME[k].title for k, v in ranking_.equal.items()
    )
    return (
        f"Not shown, charted or ranked: {names}: every controller scores the same in "
        "every group of this sweep (to three decimals), so they tell no controllers apart."
    )


def _markdown_table(table: SummaryTable, scenario: str, rows: Sequence[EpisodeRow]) -> list[str]:
    order = ranking(table, rows, scenario)
    shown = order.metrics
    # cells joined, so that a table with no metric to show (every one equal for all) is
    # still as many cells a row as its header
    header = ["controller", "episodes", "Pareto layer", *(m.title for m in shown)]
    lines = [_row_text(header), "|" + "---|" * len(header)]
    for c in order.order:
        entry = table[(c, scenario)]
        extra = f" ({entry.errors} could not run)" if entry.errors else ""
        name = md_text(c) if c not in order.references else f"*{md_text(c)}*"
        cells = [entry.cells[m.name].fmt() for m in shown]
        lines.append(_row_text([name, f"{entry.episodes}{extra}", order.layer_text(c), *cells]))
    return lines


def _row_text(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _equal_length_line(rows: Sequence[EpisodeRow]) -> str:
    """Whether every controller painted for as long on each scenario x user x seed."""
    steps: dict[tuple[str, str, int], set[int]] = defaultdict(set)
    for r in rows:
        if r.status == "ok" and r.failure in (None, "missed_waypoints"):
            steps[(r.scenario, r.user, r.seed)].add(int(r.scores.get("steps", -1)))
    equal = sum(len(v) == 1 for v in steps.values())
    return (
        f"Painting length (steps) equal across controllers for {equal} of {len(steps)} "
        "scenario x user x seed cells (episodes that failed early excluded)."
    )


def _paired_markdown(comparisons: Sequence[PairedComparison]) -> list[str]:
    lines = [
        "| a | b | metric | n users | mean a - b | 95% CI | BF10 | d_z [95% CI] | evidence |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in comparisons:
        ci = "n/a" if math.isnan(c.ci_low) else f"[{c.ci_low:.3f}, {c.ci_high:.3f}]"
        bf = "n/a" if math.isnan(c.bf10) else (f"{c.bf10:.3g}" if c.bf10 < 1e4 else "> 10000")
        dz = "n/a" if math.isnan(c.dz) else f"{c.dz:+.2f} [{c.dz_low:+.2f}, {c.dz_high:+.2f}]"
        lines.append(
            f"| {md_text(c.a)} | {md_text(c.b)} | {BY_NAME[c.metric].title} | {c.n} | "
            f"{c.mean_difference:.3f} | {ci} | {bf} | {dz} | {c.evidence} |"
        )
    return lines


#: A protocol's tables (:func:`protocol_tables`); a summary table is
#: :data:`~acord_bench.reports.ranking.SummaryTable` (:func:`summarise`).
ProtocolTables = dict[str, tuple[SummaryTable, list[PairedComparison]]]


def protocol_tables(rows: Sequence[EpisodeRow]) -> ProtocolTables:
    """Per protocol: its summary table (:func:`summarise`) and its paired comparisons, made
    once for the leaderboard and the HTML report (at 100,000 episodes each takes seconds)."""
    out: ProtocolTables = {}
    for protocol, members in by_protocol(rows).items():
        table = summarise(members)
        equal = equal_for_all(table)  # a metric equal for all has nothing to compare
        out[protocol] = (table, paired(members, [m.name for m in COMPARED if m.name not in equal]))
    return out


#: How the tables are ordered, in words (the leaderboard and the report say it).
ORDER_TEXT = (
    "Not sorted by any one score: controllers are listed by Pareto layer on control (intent "
    "error, lower is better) against task reliability (consistency, higher is better; "
    "centre-line error, lower is better). Layer 1 is the front, the controllers that no other "
    "matches or beats on all three; layer 2 the front of the rest; and so on, then by name. A "
    "controller that takes no input (input kind none, e.g. the scripted tracer) is a "
    "reference row in italics, never ranked."
)


def console_summary(rows: Sequence[EpisodeRow], tables: ProtocolTables) -> str:
    """What ``run`` prints: each protocol's overall table and the line of what it leaves
    out (the per-scenario tables, the paired comparisons and the pictures are in the files)."""
    out = []
    for protocol, members in by_protocol(rows).items():
        table = tables[protocol][0]
        order = ranking(table, members)
        out += [
            f"Protocol {protocol}, overall: listed by Pareto layer on control (intent "
            "error) against task reliability (consistency, centre-line error), layer 1 "
            "the front; references (no input) in italics, not ranked.",
            "",
            *_markdown_table(table, OVERALL, members),
        ]
        if equal_line(order):
            out += ["", equal_line(order)]
        out.append("")
    return "\n".join(out)


def pareto_figure(
    table: SummaryTable, order: Ranking, path: Path, *, title: str, dpi: int = 100
) -> tuple[int, int]:
    """Draw the two-axis figure (:func:`acord_bench.reports.html_pictures.pareto_plot`)."""
    from acord_bench.reports.html_pictures import pareto_plot

    return pareto_plot(table, order, path, title=title, dpi=dpi)


def write_leaderboard(
    rows: Sequence[EpisodeRow],
    out_dir: Path,
    *,
    title: str,
    provenance: list[str],
    tables: ProtocolTables | None = None,
) -> str:
    """Write ``leaderboard.md``, ``results.csv`` and ``paired.csv``; return the markdown.
    ``tables``: :func:`protocol_tables` of ``rows``, when already made."""
    glossary = " ".join(f"*{m.title}*: {m.description} ({m.better})." for m in SHOWN)
    lines = (
        [f"# {title}", ""]
        + provenance
        + [
            "",
            "Means over seeds with 95% confidence intervals (Student's t over per-seed means; ±",
            "is the half-width). " + ORDER_TEXT + " " + glossary,
        ]
    )
    csv_rows, paired_rows = [], []
    tables = protocol_tables(rows) if tables is None else tables
    out_dir.mkdir(parents=True, exist_ok=True)
    for protocol, members in by_protocol(rows).items():
        table, comparisons = tables[protocol]
        scenarios = sorted({s for (_, s) in table if s != OVERALL})
        order = ranking(table, members)
        figure = f"pareto_{safe_stem(protocol)}.png"
        pareto_figure(table, order, out_dir / figure, title=f"protocol {protocol}")
        lines += [
            "",
            f"## Protocol `{md_code(protocol)}`",
            "",
            _equal_length_line(members),
            "",
            f"![control against task reliability, protocol {md_text(protocol)}]({figure})",
            "",
            "### Overall",
            "",
            *_markdown_table(table, OVERALL, members),
        ]
        for s in scenarios:
            lines += ["", f"### {md_text(s)}", "", *_markdown_table(table, s, members)]
        if equal_line(order):
            lines += ["", equal_line(order)]
        if comparisons:
            lines += [
                "",
                f"### Paired comparisons (`{md_code(protocol)}`)",
                "",
                "Each pair of controllers paired by user (each user's mean over the "
                "seeds and scenarios both ran: n is the number of users, never seeds x "
                "users): the mean difference a - b, its 95% interval, the Bayes factor "
                "BF10 of a Bayesian paired t-test (JZS prior, r = 0.707; the paper's "
                "reading: 3-10 moderate, 10-30 strong, > 30 very strong evidence; below "
                "1/3 evidence for no difference) and the effect size d_z. For studies of "
                "many participants, `acord-bench simulate-study`.",
                "",
                *_paired_markdown(comparisons),
            ]
        for (c, s), entry in table.items():
            for m in METRICS:
                cell = entry.cells[m.name]
                csv_rows.append(
                    [
                        csv_text(protocol),
                        csv_text(c),
                        csv_text(s),
                        m.name,
                        _num(cell.mean),
                        _num(cell.low),
                        _num(cell.high),
                        cell.n_seeds,
                        entry.episodes,
                        entry.errors,
                        entry.task_failures,
                    ]
                )
        for cmp in comparisons:
            paired_rows.append(
                [
                    csv_text(protocol),
                    csv_text(cmp.a),
                    csv_text(cmp.b),
                    cmp.metric,
                    cmp.n,
                    _num(cmp.mean_difference),
                    _num(cmp.ci_low),
                    _num(cmp.ci_high),
                    _num(cmp.t),
                    _num(cmp.bf10),
                    _num(cmp.dz),
                    _num(cmp.dz_low),
                    _num(cmp.dz_high),
                ]
            )
    text = "\n".join(lines) + "\n"
    # each file whole or not at all: a run killed while writing them leaves the last ones
    write_text_atomic(out_dir / "leaderboard.md", text)
    with _atomic_csv(out_dir / "results.csv") as writer:
        writer.writerow(
            [
                "protocol",
                "controller",
                "scenario",
                "metric",
                "mean",
                "ci95_low",
                "ci95_high",
                "n_seeds",
                "episodes",
                "errors",
                "task_failures",
            ]
        )
        writer.writerows(csv_rows)
    with _atomic_csv(out_dir / "paired.csv") as writer:
        writer.writerow(
            [
                "protocol",
                "a",
                "b",
                "metric",
                "n",
                "mean_difference",
                "ci95_low",
                "ci95_high",
                "t",
                "bf10",
                "dz",
                "dz_ci95_low",
                "dz_ci95_high",
            ]
        )
        writer.writerows(paired_rows)
    return text


@contextlib.contextmanager
def _atomic_csv(path: Path) -> Iterator[Any]:
    """A csv writer whose rows become ``path`` at once when the block ends (the same bytes
    as a csv writer on a file opened with ``newline=""``); nothing if the block raises."""
    buf = io.StringIO(newline="")
    yield csv.writer(buf)
    write_text_atomic(path, buf.getvalue())


def _num(x: float) -> str:
    return "" if math.isnan(x) else f"{x:.6g}"
