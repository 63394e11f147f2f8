"""``acord-bench validity-report``: the paper's findings beside the benchmark's.

Runs every built-in controller on the paper's shapes and on shapes it never used (sharp
corners, open strokes, a spiral) with every default simulated user, under the ``paper`` and
the ``open`` protocols (a resumable store in ``--store``), and writes ``results/validity.md``:

- per protocol, each of the paper's findings that a simulation can speak to, the benchmark's
  paired statistic for it and a verdict: *reproduced* (same direction, BF10 > 3), *reversed*
  (the opposite direction, BF10 > 3), or *inconclusive*; findings about what people felt or
  preferred are listed as not measurable here;
- each controller's consistency and coverage on every shape.

The verdicts are computed, never chosen; the notes that explain each reversal from the code are
``results/validity/notes.md``, included as they are.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from acord_bench.reports.leaderboard import by_protocol, mean_ci, metric_value, paired
from acord_bench.stats import PairedComparison
from acord_bench.sweep.store import EpisodeRow

PAPER_SHAPES = ("heart", "house")
NEW_SHAPES = ("star", "zigzag", "spiral", "wave", "triangle")
CONTROLLERS = ("library", "shared_autonomy", "acord", "tracer")
#: The paper's names for the conditions.
CONDITION = {"library": "RL", "shared_autonomy": "SA", "acord": "ACORD"}


@dataclass(frozen=True)
class Finding:
    """One of the paper's findings, as a paired comparison the benchmark can make."""

    claim: str  # the paper's words
    source: str  # where in the paper, with its statistic
    a: str
    b: str
    metric: str
    #: +1: the paper found a above b on the metric; -1: below
    direction: int
    scenarios: tuple[str, ...]  # the shapes it is about
    note: str = ""  # how the benchmark's measure relates to the paper's


FINDINGS: tuple[Finding, ...] = (
    Finding("Control: ACORD (82 %) and SA (73 %) gave users control, RL (30 %) far less",
            "Likert 'I felt in control', n = 23", "acord", "library", "intent_error", -1,
            PAPER_SHAPES, "proxy: how closely the painted style follows the request"),
    Finding("Control: SA far above RL", "Likert 'I felt in control', n = 23",
            "shared_autonomy", "library", "intent_error", -1, PAPER_SHAPES,
            "proxy: intent error"),
    Finding("Control: ACORD about equal to SA", "Likert, 82 % vs 73 %", "acord",
            "shared_autonomy", "intent_error", 0, PAPER_SHAPES,
            "proxy: intent error; 'about equal' is read as BF10 < 3"),
    Finding("Coverage: ACORD above RL", "Bayesian paired t-test, BF > 10000", "acord",
            "library", "coverage", +1, PAPER_SHAPES),
    Finding("Coverage: SA above RL", "Bayesian paired t-test, BF = 1095", "shared_autonomy",
            "library", "coverage", +1, PAPER_SHAPES),
    Finding("Consistency: RL above ACORD (heart)", "Figure 5, both shapes", "library", "acord",
            "consistency", +1, ("heart",)),
    Finding("Consistency: RL above ACORD (house)", "Figure 5, both shapes", "library", "acord",
            "consistency", +1, ("house",)),
    Finding("Consistency: RL above SA (heart)", "Figure 5, both shapes", "library",
            "shared_autonomy", "consistency", +1, ("heart",)),
    Finding("Consistency: RL above SA (house)", "Figure 5, both shapes", "library",
            "shared_autonomy", "consistency", +1, ("house",)),
    Finding("Consistency: ACORD above SA on the heart", "Bayesian paired t-test", "acord",
            "shared_autonomy", "consistency", +1, ("heart",)),
    Finding("Consistency: ACORD above SA overall", "Bayesian paired t-test, BF = 11.67",
            "acord", "shared_autonomy", "consistency", +1, PAPER_SHAPES),
    Finding("Consistency: SA above ACORD on the house", "Bayesian paired t-test, BF = 1884",
            "shared_autonomy", "acord", "consistency", +1, ("house",)),
    Finding("RL the least demanding (vs ACORD)", "NASA-TLX mental demand; SA 'mentally "
            "demanding', 'too sensitive'", "library", "acord", "input_activity", -1,
            PAPER_SHAPES, "proxy: share of the episode with the hand on a moving input; a "
            "menu pick is none, so this holds by construction"),
    Finding("SA more demanding than ACORD", "SA described as 'mentally demanding' and 'too "
            "sensitive'", "shared_autonomy", "acord", "corrections", +1, PAPER_SHAPES,
            "proxy: the number of distinct input movements"),
)

#: What a simulation cannot speak to.
NOT_MEASURABLE = (
    "83 % preferred ACORD over RL (a preference of people)",
    "Felt control, ease of use, mental demand as people rate them (Likert items): the "
    "benchmark reports behavioural proxies only (intent error, input activity, corrections)",
)


def _verdict(finding: Finding, cmp: PairedComparison) -> str:
    if math.isnan(cmp.bf10):
        return "inconclusive"
    if finding.direction == 0:
        return "reproduced" if cmp.bf10 < 3 else "reversed"
    if cmp.bf10 <= 3:
        return "inconclusive"
    same = (cmp.mean_difference > 0) == (finding.direction > 0)
    return "reproduced" if same else "reversed"


def findings_table(rows: Sequence[EpisodeRow]) -> list[str]:
    lines = ["| the paper's finding | its evidence | benchmark: mean a - b [95% CI], BF10 | "
             "verdict | measured as |", "|---|---|---|---|---|"]
    counts: dict[str, int] = {}
    for f in FINDINGS:
        members = [r for r in rows if r.scenario in f.scenarios]
        cmps = [c for c in paired(members, [f.metric])
                if {c.a, c.b} == {f.a, f.b}]
        if not cmps:
            lines.append(f"| {f.claim} | {f.source} | not run | n/a | {f.note} |")
            continue
        cmp = cmps[0]
        if cmp.a != f.a:  # paired() orders names; flip to a - b as the finding reads
            cmp = PairedComparison(f.a, f.b, cmp.metric, cmp.n, -cmp.mean_difference,
                                   -cmp.ci_high, -cmp.ci_low, -cmp.t, cmp.bf10)
        verdict = _verdict(f, cmp)
        counts[verdict] = counts.get(verdict, 0) + 1
        bf = "n/a" if math.isnan(cmp.bf10) else (f"{cmp.bf10:.3g}" if cmp.bf10 < 1e4
                                                  else "> 10000")
        what = f"{f.metric} ({CONDITION.get(f.a, f.a)} - {CONDITION.get(f.b, f.b)})"
        lines.append(f"| {f.claim} | {f.source} | {cmp.mean_difference:+.3f} "
                     f"[{cmp.ci_low:+.3f}, {cmp.ci_high:+.3f}], {bf} (n = {cmp.n}) | "
                     f"**{verdict}** | {what}{'; ' + f.note if f.note else ''} |")
    lines += ["", "Verdicts: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) + "."]
    return lines


def shapes_table(rows: Sequence[EpisodeRow], shapes: Sequence[str]) -> list[str]:
    controllers = [c for c in CONTROLLERS if any(r.controller == c for r in rows)]
    head = "| controller | " + " | ".join(shapes) + " |"
    lines = [head, "|---|" + "---|" * len(shapes)]
    for metric in ("consistency", "coverage", "success"):
        for c in controllers:
            cells = []
            for s in shapes:
                by_seed: dict[int, list[float]] = {}
                for r in rows:
                    if r.controller == c and r.scenario == s:
                        by_seed.setdefault(r.seed, []).append(metric_value(r, metric))
                per_seed = [sum(v) / len(v) for v in by_seed.values()]
                cells.append(mean_ci(per_seed).fmt())
            lines.append(f"| {c} ({metric}) | " + " | ".join(cells) + " |")
    return lines


def write_validity(out_md: Path, *, store: Path, seeds: Sequence[int] = range(3),
                   users: Sequence[str] | None = None, workers: int = 2,
                   command: str = "acord-bench validity-report", progress: bool = True,
                   protocols: Sequence[str] = ("paper", "open", "paper-dynamic")) -> Path:
    from acord_bench.provenance import code_versions, describe_machine
    from acord_bench.scenarios.users import builtin_users
    from acord_bench.sweep.engine import plan, run_sweep, select_rows
    from acord_bench.sweep.store import ResultsStore

    users = list(users or builtin_users())
    shapes = list(PAPER_SHAPES + NEW_SHAPES)
    from acord_bench.protocol import load_protocol

    names = [load_protocol(p).name for p in protocols]
    jobs = plan(list(CONTROLLERS), shapes, users, list(seeds), protocols=list(protocols))
    with ResultsStore(store) as st:
        run_sweep(jobs, st, workers=workers, progress=progress)
        rows = [r for r in select_rows(st, jobs) if r.status == "ok"]
    out = [
        "# Validity: the paper's findings beside the benchmark's", "",
        f"Made by `{command}` on {describe_machine()}; git {code_versions()['git_commit']}. "
        f"{len(rows)} episodes: controllers {', '.join(CONTROLLERS)}; shapes "
        f"{', '.join(shapes)}; users {', '.join(users)}; seeds "
        f"{', '.join(map(str, seeds))}; protocols {', '.join(names)}.", "",
        "Each finding is tested as the paper tested it: a Bayesian paired t-test (JZS prior, "
        "r = 0.707) over the episodes both controllers ran (same shape, user and seed), on "
        "the paper's two shapes. *reproduced*: the same direction with BF10 > 3; *reversed*: "
        "the opposite direction with BF10 > 3; *inconclusive*: BF10 <= 3. Nothing was tuned "
        "to make a finding appear: the verdicts are computed, and the notes below explain "
        "each reversal from the code.", "",
    ]
    groups = by_protocol(rows)
    for protocol in names:
        members = groups.get(protocol, [])
        out += [f"## Protocol `{protocol}`", "", *findings_table(members), "",
                f"### Every shape (`{protocol}`)", "",
                "Means over seeds with the 95% half-width; the paper's shapes first, then "
                "five it never used.", "", *shapes_table(members, shapes), ""]
    out += ["## What a simulation cannot speak to", "",
            *[f"- {item}" for item in NOT_MEASURABLE], ""]
    notes = out_md.parent / "validity" / "notes.md"
    if notes.is_file():
        out += [notes.read_text().rstrip(), ""]
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.write_text("\n".join(out))
    return out_md
