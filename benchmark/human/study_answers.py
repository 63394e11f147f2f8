"""A study's questionnaire answers (:class:`StudyAnswers`, read from its registry) and the
report's sections on them: each after-condition item per condition with its Bayesian
repeated-measures ANOVA, the participants' background, and the rankings' pairwise Bayesian
signed-rank tests (:mod:`acord_bench.human.study_stats`)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.human.study_trials import _fmt
from acord_bench.outputs import md_text


@dataclass
class StudyAnswers:
    """What the study's registry holds: the questionnaire and every participant's record
    (those who withdrew left out of the analysis, kept in the exports)."""

    questionnaire: Any
    conditions: tuple[str, ...]
    people: list[Any]

    @property
    def analysed(self) -> list[Any]:
        return [p for p in self.people if not p.withdrawn]


def load_answers(study_dir: str | Path) -> StudyAnswers | None:
    """The registry's questionnaire and participants, or None for a study folder without a
    registry (made before it existed)."""
    from acord_bench.human.registry import REGISTRY, Registry

    if not (Path(study_dir) / REGISTRY).is_file():
        return None
    registry = Registry.open(study_dir)
    people = [registry.participant(pid) for pid in registry.participants()]
    return StudyAnswers(registry.questionnaire, registry.design.conditions, people)


def _numeric_items(q: Any) -> list[tuple[Any, Any]]:
    return [
        (s, it)
        for s in q.sections_when("after_condition")
        for it in s.items
        if it.kind in ("likert", "tlx", "number")
    ]


def _item_table(
    answers: StudyAnswers, section: Any, item: Any, conditions: Sequence[str]
) -> np.ndarray:
    """participants x conditions of one after-condition item (NaN where not answered)."""
    rows = []
    for p in answers.analysed:
        row = []
        for c in conditions:
            got = p.answers(section.id, c)
            v = None if got is None else got.get(item.id)
            row.append(float(v) if isinstance(v, (int, float)) else math.nan)
        rows.append(row)
    return np.array(rows, dtype=float).reshape(-1, len(conditions))


def questionnaire(answers: StudyAnswers | None) -> list[str]:
    """The participants, the after-condition items per condition with their Bayesian
    repeated-measures ANOVA, and the rankings with their Bayesian signed-rank tests."""
    from acord_bench.human.study_stats import rm_anova_bf

    lines = ["## Participants and questionnaire", ""]
    if answers is None:
        return [
            *lines,
            "No registry in this study folder (a study made before the registry "
            "existed): no questionnaire answers to report.",
            "",
        ]
    q = answers.questionnaire
    people = answers.people
    consented = [p for p in people if p.consent and p.consent.get("given")]
    lines += [
        f"Questionnaire {md_text(q.name)} ({md_text(q.source)}). "
        f"{len(people)} registered, {len(consented)} consented, "
        f"{sum(p.withdrawn for p in people)} withdrew, "
        f"{sum(p.finished for p in people)} finished; the analysis leaves out those "
        "who withdrew.",
        "",
    ]
    lines += _demographics(answers)
    conditions = list(answers.conditions)
    items = _numeric_items(q)
    if items:
        lines += [
            "### After each condition",
            "",
            "Mean (sd) per condition; BF10 of the Bayesian repeated-measures ANOVA "
            "(JZS, Rouder et al. 2012: condition + participant against participant; "
            "r = 0.5 fixed, 1 random) over the participants who answered after every "
            "condition, and of each pair of conditions alone.",
            "",
            "| item | instrument | "
            + " | ".join(md_text(c) for c in conditions)
            + " | n | BF10 | pairs (BF10) |",
            "|---|---|" + "---|" * len(conditions) + "---|---|---|",
        ]
        for section, item in items:
            table = _item_table(answers, section, item, conditions)
            complete = table[np.all(np.isfinite(table), axis=1)]
            cells = []
            for j in range(len(conditions)):
                col = table[np.isfinite(table[:, j]), j]
                cells.append(
                    f"{np.mean(col):.2f} ({np.std(col, ddof=1):.2f})"
                    if col.size > 1
                    else (f"{col[0]:.2f}" if col.size else "n/a")
                )
            if complete.shape[0] >= 2 and len(conditions) >= 2:
                bf = _fmt(rm_anova_bf(complete, conditions).bf10, 2)
                pairs = []
                for i, j in itertools.combinations(range(len(conditions)), 2):
                    sub = table[:, [i, j]]
                    sub = sub[np.all(np.isfinite(sub), axis=1)]
                    if sub.shape[0] >= 2:
                        res = rm_anova_bf(sub, (conditions[i], conditions[j]))
                        pairs.append(
                            f"{md_text(conditions[i])}-{md_text(conditions[j])} {_fmt(res.bf10, 2)}"
                        )
                pair_text = "; ".join(pairs)
            else:
                bf, pair_text = "n/a", "too few answers"
            inst = q.instruments.get(item.instrument) if item.instrument else None
            what = md_text(inst.name if inst else "")
            if item.dimension:
                what += f": {md_text(item.dimension)}"
            if item.reverse:
                what += " (reverse-keyed)"
            lines.append(
                f"| {md_text(item.text)} | {what} | "
                + " | ".join(cells)
                + f" | {complete.shape[0]} | {bf} | {pair_text} |"
            )
        lines.append("")
    lines += _rankings(answers)
    return lines


def _demographics(answers: StudyAnswers) -> list[str]:
    sections = answers.questionnaire.sections_when("demographics")
    if not sections:
        return []
    lines = ["### Background", ""]
    people = [p for p in answers.analysed if p.answers(sections[0].id) is not None]
    for item in sections[0].items:
        values = [p.answers(sections[0].id).get(item.id) for p in people]
        values = [v for v in values if v is not None]
        if item.kind == "choice":
            counts = ", ".join(
                f"{md_text(o)} {values.count(o)}" for o in item.options if values.count(o)
            )
            lines.append(f"- {md_text(item.text)}: {counts or 'no answers'}")
        elif item.kind in ("number", "likert", "tlx") and values:
            arr = np.asarray(values, dtype=float)
            sd = f", sd {np.std(arr, ddof=1):.1f}" if arr.size > 1 else ""
            lines.append(f"- {md_text(item.text)}: mean {np.mean(arr):.1f}{sd} (n = {arr.size})")
    return [*lines, ""]


def _rankings(answers: StudyAnswers) -> list[str]:
    from acord_bench.human.study_stats import ranking_differences, signed_rank_bf

    items = [
        (s, it)
        for s in answers.questionnaire.sections_when("final")
        for it in s.items
        if it.kind == "ranking"
    ]
    if not items:
        return []
    lines = [
        "### Rankings",
        "",
        "Each pair of conditions as the paper encoded it (1: the left one ranked better, "
        "-1: the right one, 0: the same rank), with the Bayesian Wilcoxon signed-rank "
        "test (van Doorn et al. 2020; Cauchy prior r = 1/sqrt(2); seeded, Monte Carlo "
        "error a few per cent).",
        "",
        "| ranking | left | right | n | left better | same | right better | BF10 | evidence |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for section, item in items:
        ranked = list(item.options) or list(answers.conditions)
        rankings = [
            p.answers(section.id)[item.id]
            for p in answers.analysed
            if p.answers(section.id) is not None
            and isinstance(p.answers(section.id).get(item.id), dict)
        ]
        for left, right in itertools.combinations(ranked, 2):
            d = ranking_differences(rankings, left, right)
            head = (
                f"| {md_text(item.dimension or item.text)} | {md_text(left)} | "
                f"{md_text(right)} | {len(d)} | {d.count(1)} | {d.count(0)} | {d.count(-1)} |"
            )
            if len(d) < 2:
                lines.append(f"{head} n/a | too few rankings |")
                continue
            if all(v == 0 for v in d):
                lines.append(f"{head} n/a | every ranking ties them |")
                continue
            res = signed_rank_bf(d, seed=0)
            lines.append(f"{head} {_fmt(res.bf10, 2)} | {res.evidence} |")
    return [*lines, ""]
