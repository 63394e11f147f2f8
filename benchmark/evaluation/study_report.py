"""The files of a simulated study: ``study.md`` (short), ``findings.csv``, ``studies.csv``,
``participants.csv``, ``verdicts.png`` and ``effects.png``, written from its
:class:`~acord_bench.evaluation.study.FindingSummary` list."""

from __future__ import annotations

import csv
import io
import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from acord_bench.evaluation.findings import PAPER_N, Finding
from acord_bench.evaluation.study import (
    STUDY_CONTROLLERS,
    STUDY_SCENARIOS,
    FindingSummary,
    ParticipantScores,
    StudyDesign,
)
from acord_bench.outputs import csv_text, md_code, md_text, write_text_atomic
from acord_bench.provenance import Provenance
from acord_bench.stats import PairedComparison, implied_dz

VERDICTS = ("reproduced", "reversed", "inconclusive")


def paper_effect(f: Finding) -> str:
    """The paper's BF and the d_z it implies at the paper's n (a bound where it gave one)."""
    if f.paper_bf is None:
        return "no statistic"
    dz = implied_dz(f.paper_bf, PAPER_N) if f.direction else math.nan
    bound = ">= " if f.paper_bf >= 10000 else ""
    bf = "> 10000" if f.paper_bf >= 10000 else f"{f.paper_bf:g}"
    if not math.isfinite(dz):
        return f"BF {bf}"
    return f"BF {bf} (d_z {bound}{dz:.2f})"


def _needed(s: FindingSummary) -> str:
    if not s.spread:  # resampling cannot help: every study would have the same zero spread
        return f"n/a ({NO_SPREAD})"
    if s.finding.direction == 0:
        word = "a difference"
    else:
        word = (
            "the paper's direction"
            if s.needed_direction == s.finding.direction
            else "the opposite direction"
        )
    if s.needed is None:
        return f"> 500 ({word})"
    return f"{s.needed} ({word})"


#: ``findings.csv``'s columns (:func:`findings_rows`' keys), the header of a study that
#: tests no finding too.
FINDINGS_COLUMNS: tuple[str, ...] = (
    "finding",
    "measured_as",
    "paper",
    "studies",
    *VERDICTS,
    "median_bf10",
    "dz_median",
    "dz_p2.5",
    "dz_p97.5",
    "pooled_dz",
    "pooled_dz_low",
    "pooled_dz_high",
    "pooled_participants",
    "participants_for_80pct_bf3",
    "needed_direction",
    "no_statistic",
)


def findings_rows(summaries: Sequence[FindingSummary]) -> list[dict[str, object]]:
    rows = []
    for s in summaries:
        med, lo, hi = s.dz_spread()
        rows.append(
            {
                "finding": s.finding.claim,
                "measured_as": s.finding.label,
                "paper": paper_effect(s.finding),
                "studies": len(s.studies),
                **{v: round(s.share(v), 4) for v in VERDICTS},
                "median_bf10": s.median_bf(),
                "dz_median": med,
                "dz_p2.5": lo,
                "dz_p97.5": hi,
                "pooled_dz": s.pooled.dz,
                "pooled_dz_low": s.pooled.low,
                "pooled_dz_high": s.pooled.high,
                "pooled_participants": s.pooled.n,
                "participants_for_80pct_bf3": s.needed if s.needed is not None else "",
                "needed_direction": s.needed_direction,
                # why the numbers above are NaN where they are (empty: they are not)
                "no_statistic": "" if s.spread else NO_SPREAD,
            }
        )
    return rows


#: Why a study or a finding has no Bayes factor or d_z: nothing varies to test.
NO_SPREAD = "every participant has the same difference"


def no_statistic(c: PairedComparison) -> str:
    """Why the paired comparison ``c`` has no Bayes factor (empty: it has one)."""
    if math.isfinite(c.bf10):
        return ""
    if c.n < 2:
        return f"{c.n} participant{'s' if c.n != 1 else ''} with a score (a test needs 2)"
    return NO_SPREAD


def findings_table(summaries: Sequence[FindingSummary]) -> list[str]:
    """The Markdown table: one finding a row."""
    lines = [
        "| the paper's finding | the paper | reproduced / reversed / inconclusive | "
        "median BF10 | d_z over studies (median, 95 % of studies) | d_z, every "
        "participant [95 % CI] | participants for 80 % of studies at BF10 > 3 |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        med, lo, hi = s.dz_spread()
        shares = " / ".join(f"{100 * s.share(v):.0f} %" for v in VERDICTS)
        bf = s.median_bf()
        bf_text = "n/a" if not math.isfinite(bf) else (f"{bf:.3g}" if bf < 1e4 else "> 10000")
        dz = "n/a" if not math.isfinite(med) else f"{med:+.2f} ({lo:+.2f} to {hi:+.2f})"
        lines.append(
            f"| {md_text(s.finding.claim)} ({s.finding.label}) | "
            f"{paper_effect(s.finding)} | {shares} | {bf_text} | {dz} | "
            f"{s.pooled.fmt()} (n = {s.pooled.n}) | {_needed(s)} |"
        )
    return lines


def verdict_counts(summaries: Sequence[FindingSummary]) -> Counter[str]:
    """How many findings each verdict is the most common one for."""
    out: Counter[str] = Counter()
    for s in summaries:
        out[max(VERDICTS, key=s.share)] += 1
    return out


def plot_verdicts(summaries: Sequence[FindingSummary], path: Path, title: str) -> None:
    """A stacked bar per finding: the share of studies reproducing, reversing, inconclusive,
    with the paper's implied d_z beside the simulation's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from acord_bench.outputs import plot_text

    n = len(summaries)
    fig, (ax, bx) = plt.subplots(
        1, 2, figsize=(13, 0.45 * n + 1.6), sharey=True, gridspec_kw={"width_ratios": [3, 2]}
    )
    colours = {"reproduced": "#2b8a3e", "reversed": "#c92a2a", "inconclusive": "#adb5bd"}
    labels = [plot_text(s.finding.claim) for s in summaries]
    ys = list(range(n))[::-1]
    left = [0.0] * n
    for v in VERDICTS:
        widths = [100 * s.share(v) for s in summaries]
        ax.barh(ys, widths, left=left, color=colours[v], label=v, height=0.7)
        left = [a + b for a, b in zip(left, widths)]
    ax.set_yticks(ys, labels, fontsize=8)
    ax.set_xlim(0, 100)
    ax.set_xlabel("share of simulated studies (%)")
    ax.legend(loc="lower right", fontsize=8, ncols=3, bbox_to_anchor=(1.0, 1.0))
    edge = 3.0  # d_z beyond this is drawn at the edge with its value: no axis of +-40
    for y, s in zip(ys, summaries):
        med, lo, hi = (v * (s.finding.direction or 1) for v in s.dz_spread())
        lo, hi = min(lo, hi), max(lo, hi)
        if math.isfinite(med):
            c_med, c_lo, c_hi = (max(-edge, min(edge, v)) for v in (med, lo, hi))
            bx.errorbar(
                [c_med],
                [y],
                xerr=[[c_med - c_lo], [c_hi - c_med]],
                fmt="o",
                color="#1c7ed6",
                ms=4,
                capsize=2,
            )
            if abs(med) > edge:
                bx.annotate(
                    f"{med:+.1f}",
                    (c_med, y),
                    xytext=(-26 if med > 0 else 4, 4),
                    textcoords="offset points",
                    fontsize=7,
                    color="#1c7ed6",
                )
        if s.finding.paper_bf is not None and s.finding.direction:
            bx.plot(
                [implied_dz(s.finding.paper_bf, PAPER_N)],
                [y],
                marker="D",
                color="#e8590c",
                ms=5,
                ls="none",
            )
    bx.axvline(0, color="black", lw=0.8)
    bx.set_xlabel(
        "d_z, the paper's direction > 0\nblue: simulated (median, 95 %)\n"
        "orange: the paper's BF at n = 23",
        fontsize=8,
    )
    bx.set_xlim(-edge, edge)
    fig.suptitle(plot_text(title), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_study(
    out: Path,
    design: StudyDesign,
    summaries: Sequence[FindingSummary],
    table: ParticipantScores,
    *,
    command: str,
    provenance: Provenance,
    title: str | None = None,
    untested: Sequence[Finding] = (),
) -> Path:
    """Write the study's files into ``out`` (already claimed); returns ``study.md``.
    ``provenance``: the study's, taken when it started. ``untested``: the paper's findings
    the design has not the controllers or shapes for (listed as not tested)."""
    from acord_bench.scenarios.population import load_population

    pop = load_population(design.population)
    title = title or (
        f"Simulated study: {design.replications} x {design.participants} "
        f"participants of {pop.name!r} under {design.protocol!r}"
    )
    if summaries:
        plot_verdicts(summaries, out / "verdicts.png", title)
    # each file whole or not at all: a study killed while writing them leaves the last ones
    findings = io.StringIO(newline="")
    w = csv.DictWriter(findings, fieldnames=list(FINDINGS_COLUMNS))
    w.writeheader()
    for r in findings_rows(summaries):
        w.writerow({k: csv_text(v) if isinstance(v, str) else v for k, v in r.items()})
    write_text_atomic(out / "findings.csv", findings.getvalue())
    buf = io.StringIO()
    w2 = csv.writer(buf)
    w2.writerow(
        [
            "finding",
            "replication",
            "participants",
            "mean_difference",
            "ci_low",
            "ci_high",
            "bf10",
            "dz",
            "dz_low",
            "dz_high",
            "verdict",
            "no_statistic",
        ]
    )
    for s in summaries:
        for st in s.studies:
            c, e = st.comparison, st.effect
            w2.writerow(
                [
                    csv_text(s.finding.claim),
                    st.replication,
                    c.n,
                    c.mean_difference,
                    c.ci_low,
                    c.ci_high,
                    c.bf10,
                    e.dz,
                    e.low,
                    e.high,
                    st.verdict,
                    no_statistic(c),
                ]
            )
    write_text_atomic(out / "studies.csv", buf.getvalue())
    buf = io.StringIO()
    w3 = csv.writer(buf)
    w3.writerow(["replication", "participant", "plan", "traits"])
    for r, i in sorted(table.values):
        w3.writerow([r, i, table.plans.get((r, i), ""), ";".join(table.traits.get((r, i), ()))])
    write_text_atomic(out / "participants.csv", buf.getvalue())
    plans = Counter(table.plans.values())
    counts = verdict_counts(summaries)
    lines = [
        f"# {md_text(title)}",
        "",
        f"Made by `{command}` on {provenance.machine}; git {provenance.git_commit}.",
        "",
        (
            f"{design.replications} independent studies, each"
            if design.replications != 1
            else "One study"
        )
        + f" of {design.participants} "
        f"participants drawn from the population `{md_code(pop.name)}` "
        f"({md_text(pop.source)}); every participant painted "
        f"{', '.join(design.scenarios)} under {', '.join(design.controllers)} (within "
        f"subject). {table.failed} episodes did not run. Plans drawn: "
        + ", ".join(f"{k} {v}" for k, v in plans.most_common())
        + ".",
        "",
        "Each finding is tested in each study as the paper tested it: a Bayesian paired "
        "t-test (JZS, r = 0.707) over the study's participants, on the finding's shape or "
        "on the normalised sum over both shapes. *reproduced*: the paper's direction with "
        "BF10 > 3; *reversed*: the opposite with BF10 > 3; *inconclusive*: neither. d_z is "
        "the mean paired difference over its standard deviation. The last column resamples "
        "studies of each size from every simulated participant.",
        "",
        *(
            findings_table(summaries)
            if summaries
            else [
                "**No finding of the paper's is tested here**: each compares two of "
                f"{', '.join(STUDY_CONTROLLERS)} on {' and '.join(STUDY_SCENARIOS)} or one of "
                "them. The episodes are in `results.sqlite` for an analysis of your own."
            ]
        ),
        "",
        *(
            [
                "Not tested (the design lacks their controllers or shapes):",
                "",
                *(
                    f"- {md_text(f.claim)} ({f.a} vs {f.b} on {', '.join(f.scenarios)})"
                    for f in untested
                ),
                "",
            ]
            if untested
            else []
        ),
        "Most common verdict: " + ", ".join(f"{k} {counts[k]}" for k in VERDICTS) + ".",
        "",
        *(["![verdicts](verdicts.png)", ""] if summaries else []),
        "Files: `findings.csv` (this table), `studies.csv` (every study's statistic), "
        "`participants.csv` (every participant's plan and traits), `results.sqlite` (every "
        "episode, resumable), `config.json`.",
        "",
    ]
    path = out / "study.md"
    write_text_atomic(path, "\n".join(lines))
    return path


__all__ = [
    "VERDICTS",
    "findings_rows",
    "findings_table",
    "paper_effect",
    "plot_verdicts",
    "verdict_counts",
    "write_study",
]


def simulate_study(
    design: StudyDesign,
    out: Path,
    *,
    workers: int = 2,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    command: str = "acord-bench simulate-study",
    force: bool = False,
    timings: dict[str, float] | None = None,
) -> Path:
    """Run (or resume) a replicated simulated study into ``out`` and write its files, their
    provenance (machine, versions, git commit) the one taken as it starts.

    ``timings``: as for :func:`~acord_bench.evaluation.study.run_study`, plus
    ``analysis_s`` (every finding over every study) and ``files_s`` (the files written)."""
    import json
    import time

    from acord_bench.evaluation.study import run_study, summarise
    from acord_bench.jsonable import to_jsonable
    from acord_bench.outputs import adopt_folder, claim_folder
    from acord_bench.protocol import load_protocol
    from acord_bench.provenance import capture_provenance
    from acord_bench.scenarios.population import load_population
    from acord_bench.store import ResultsStore

    pop = load_population(design.population)  # a bad name or file fails before anything
    proto = load_protocol(design.protocol)
    tested, untested = design.tested_findings()
    claim_folder(out, force=force, ours_if=("results.sqlite",), kind="simulate-study")
    if (out / "results.sqlite").is_file():  # a store of its own, from before markers
        with ResultsStore(out / "results.sqlite"):
            adopt_folder(out, "simulate-study")  # a study's folder from now
    provenance = capture_provenance()  # the code this study runs is the code of its start
    laps = {} if timings is None else timings
    table = run_study(
        design,
        out / "results.sqlite",
        workers=workers,
        backend=backend,
        address=address,
        progress=progress,
        timings=laps,
        provenance=provenance,
    )
    start = time.perf_counter()
    summaries = summarise(table, tested)
    analysed = time.perf_counter()
    config = {
        "command": command,
        "design": {
            "population": pop.name,
            "population_source": pop.source,
            "participants": design.participants,
            "replications": design.replications,
            "protocol": proto.as_dict(),
            "controllers": list(design.controllers),
            "scenarios": list(design.scenarios),
            "controller_kwargs": design.controller_kwargs,
        },
        "population_definition": pop.definition.model_dump(mode="json"),
        "versions": dict(provenance.versions),
        "machine": provenance.machine,
    }
    write_text_atomic(out / "config.json", json.dumps(to_jsonable(config), indent=2))
    path = write_study(
        out, design, summaries, table, command=command, provenance=provenance, untested=untested
    )
    laps.update(analysis_s=analysed - start, files_s=time.perf_counter() - analysed)
    return path
