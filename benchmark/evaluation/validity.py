"""``acord-bench validity-report``: the paper's findings beside simulated replications of its
study.

Under each protocol, ``--replications`` studies of ``--participants`` people drawn from a
population (:mod:`acord_bench.evaluation.study`; each study in its own right, analysed by
participant as the paper was) and, for every finding the paper reports that a simulation can
speak to, the paper's BF with the d_z it implies at n = 23 beside the share of simulated
studies that reproduce it, reverse it or are inconclusive, the median BF, the effect size and
the number of participants 80 % of studies would need. The studies' stores are resumable
(``--store DIR``, one folder per protocol).

The verdicts are computed, never chosen; ``results/validity/notes.md`` explains from the
model each finding that is not reproduced in most studies, and is included as it is.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from acord_bench.evaluation.findings import (
    CONDITION,
    FINDINGS,
    NOT_MEASURABLE,
    PAPER_N,
    PAPER_SHAPES,
    Finding,
    verdict,
)
from acord_bench.evaluation.study import FindingSummary, StudyDesign

__all__ = [
    "CONDITION",
    "FINDINGS",
    "NOT_MEASURABLE",
    "PAPER_SHAPES",
    "Finding",
    "protocol_section",
    "verdict",
    "write_validity",
]


def protocol_section(
    protocol: str, design: StudyDesign, summaries: Sequence[FindingSummary], picture: str
) -> list[str]:
    from acord_bench.evaluation.study_report import VERDICTS, findings_table, verdict_counts

    counts = verdict_counts(summaries)
    return [
        f"## Protocol `{protocol}`",
        "",
        f"{design.replications} studies of {design.participants} participants each.",
        "",
        *findings_table(summaries),
        "",
        "Most common verdict over the studies: "
        + ", ".join(f"{v} {counts[v]}" for v in VERDICTS)
        + ".",
        "",
        f"![{protocol}]({picture})",
        "",
    ]


def write_validity(
    out_md: Path,
    *,
    store: Path,
    population: str = "paper",
    participants: int = PAPER_N,
    replications: int | Sequence[int] = 100,
    workers: int = 2,
    command: str = "acord-bench validity-report",
    progress: bool = True,
    protocols: Sequence[str] = ("paper", "open"),
) -> Path:
    from acord_bench.evaluation.study import run_study, summarise
    from acord_bench.evaluation.study_report import plot_verdicts
    from acord_bench.outputs import claim_folder, safe_stem
    from acord_bench.protocol import load_protocol
    from acord_bench.provenance import capture_provenance
    from acord_bench.scenarios.population import load_population

    pop = load_population(population)
    names = [load_protocol(p).name for p in protocols]  # bad names fail before anything
    counts = (
        [replications] * len(protocols) if isinstance(replications, int) else list(replications)
    )
    if len(counts) == 1:
        counts *= len(protocols)
    if len(counts) != len(protocols):
        from acord_bench.errors import BadArgumentError

        raise BadArgumentError(
            f"--replications gives {len(counts)} counts for "
            f"{len(protocols)} protocols; give one, or one per protocol"
        )
    claim_folder(
        store, what="--store", ours_if=("results.sqlite", "*/results.sqlite"), can_force=False
    )
    provenance = capture_provenance()  # the code this report runs is the code of its start
    pictures = out_md.parent / "validity"
    pictures.mkdir(parents=True, exist_ok=True)
    sections: list[str] = []
    for protocol, name, count in zip(protocols, names, counts):
        design = StudyDesign(
            population=population, participants=participants, replications=count, protocol=protocol
        )
        folder = store / safe_stem(name)
        folder.mkdir(parents=True, exist_ok=True)
        table = run_study(design, folder / "results.sqlite", workers=workers, progress=progress)
        summaries = summarise(table)
        picture = pictures / f"{safe_stem(name)}-verdicts.png"
        plot_verdicts(
            summaries,
            picture,
            f"{count} simulated studies of {participants} participants under {name!r}",
        )
        sections += protocol_section(name, design, summaries, f"validity/{picture.name}")
    out = [
        "# Validity: the paper's findings beside simulated replications of its study",
        "",
        f"Made by `{command}` on {provenance.machine}; git {provenance.git_commit}.",
        "",
        f"Each protocol: {' and '.join(sorted({str(c) for c in counts}))} independent "
        "simulated studies (its section says how many), each of "
        f"{participants} participants drawn from the population `{pop.name}` "
        f"({pop.source}): persona parameters from published ranges, a painting plan drawn "
        "from declared kinds and rates. Every participant paints the heart and the house "
        "under RL (the style library), SA (shared autonomy) and ACORD, as in the paper's "
        "within-subject design. Each finding is tested in each study as the paper tested it, "
        "a Bayesian paired t-test (JZS, r = 0.707) over that study's participants (per shape, "
        "or the normalised sum over both shapes). *reproduced*: the paper's direction with "
        "BF10 > 3; *reversed*: the opposite with BF10 > 3; *inconclusive*: neither. 'The "
        "paper' gives its BF and the d_z a paired t-test over 23 people would need for it "
        "(the Likert findings were tested otherwise, so there it is only a yardstick). The "
        "last column resamples studies of each size from every simulated participant.",
        "",
        *sections,
        "## What a simulation cannot speak to",
        "",
        *[f"- {item}" for item in NOT_MEASURABLE],
        "",
    ]
    notes = pictures / "notes.md"
    if notes.is_file():
        out += [notes.read_text(encoding="utf-8").rstrip(), ""]
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.write_text("\n".join(out), encoding="utf-8")
    return out_md
