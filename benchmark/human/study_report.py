"""``acord-bench study-report``: a study folder's paper-style outputs, as Markdown with PNGs.

- consistency heatmaps per condition and scenario (every participant's painting moved by its
  best alignment and stacked: :func:`acord_bench.reports.html_pictures.aligned_density`);
- coverage and consistency per condition, and paired comparisons between conditions over
  participant x scenario (:func:`acord_bench.stats.paired_comparison`);
- the participants (registered, consented, withdrawn, finished) and their background; each
  after-condition questionnaire item per condition with its Bayesian repeated-measures
  ANOVA, and the rankings' pairwise Bayesian signed-rank tests, as the paper analysed them
  (:mod:`acord_bench.human.study_stats`);
- simulated vs human: each recorded trial beside the simulated user closest to it (the same
  intent; the persona's delay, crossover and motor noise fitted by a small grid search on
  the replayed input traces), and how far apart their scores are.

Its parts: the trials (:mod:`acord_bench.human.study_trials`), the answers
(:mod:`acord_bench.human.study_answers`) and the CSV exports
(:mod:`acord_bench.human.study_exports`); the names of ``__all__`` are importable from here.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.errors import AcordBenchError, BadArgumentError
from acord_bench.human.study_answers import StudyAnswers, load_answers, questionnaire
from acord_bench.human.study_exports import EXPORTS, export_study
from acord_bench.human.study_trials import Trial, _fmt, check_study, load_trials
from acord_bench.outputs import (
    claim_folder,
    is_claimed,
    md_code,
    md_text,
    safe_stem,
    write_text_atomic,
)

#: The persona fields fitted, with the grid each takes ("quick" and "full").
FIT_GRIDS: dict[str, dict[str, Sequence[float]]] = {
    "none": {},
    "quick": {"effective_delay": (0.2, 0.35), "crossover": (3.0, 5.0)},
    "full": {
        "effective_delay": (0.2, 0.3, 0.4),
        "crossover": (2.0, 4.0, 6.0),
        "motor_noise": (0.02, 0.15),
    },
}


#: A study report's first line: a file that starts otherwise is not one (and is not replaced).
REPORT_HEAD = "# Study report"


def heatmaps(trials: list[Trial], img_dir: Path) -> list[str]:
    from acord_bench.reports.html_pictures import _heat_image, _heat_lut, aligned_density
    from acord_bench.scenarios.render import save_png

    lines = [
        "## Consistency heatmaps",
        "",
        "Every participant's painting moved by its best alignment onto the template and "
        "stacked: the colour is the share of paintings covering each pixel.",
        "",
    ]
    img_dir.mkdir(parents=True, exist_ok=True)
    lut = _heat_lut()
    groups: dict[tuple[str, str], list[Trial]] = {}
    for t in trials:
        groups.setdefault((t.scenario, t.controller), []).append(t)
    for (scenario, controller), group in sorted(groups.items()):
        res = float(group[0].recording.extra.get("resolution", 0.0005))
        density, _ = aligned_density([t.paint for t in group], group[0].template, resolution=res)
        name = f"heat-{safe_stem(scenario)}-{safe_stem(controller)}.png"
        save_png(_heat_image(density, group[0].template, lut), img_dir / name)
        what = f"{md_text(controller)} on {md_text(scenario)}"
        lines.append(f"![{what}]({img_dir.name}/{name}) {what} (n = {len(group)})")
        lines.append("")
    return lines


def score_tables(trials: list[Trial]) -> list[str]:
    from acord_bench.stats import paired_comparison

    conditions = sorted({t.controller for t in trials})
    lines = [
        "## Coverage and consistency per condition",
        "",
        "| condition | n | coverage | consistency |",
        "|---|---|---|---|",
    ]
    for c in conditions:
        cov = [t.scores["coverage"] for t in trials if t.controller == c]
        con = [t.scores["consistency"] for t in trials if t.controller == c]
        lines.append(
            f"| {md_text(c)} | {len(cov)} | {_fmt(float(np.mean(cov)))} +- "
            f"{_fmt(float(np.std(cov)))} | {_fmt(float(np.mean(con)))} +- "
            f"{_fmt(float(np.std(con)))} |"
        )
    lines += [
        "",
        "Paired over participant x scenario (mean of a - b, 95 % interval, Bayes "
        "factor of the Bayesian paired t-test):",
        "",
        "| a | b | metric | n | mean a - b | 95 % CI | BF10 | evidence |",
        "|---|---|---|---|---|---|---|---|",
    ]
    index = {(t.participant, t.scenario, t.controller): t for t in trials}
    for a, b in itertools.combinations(conditions, 2):
        keys = sorted(
            {(p, s) for p, s, c in index if c == a} & {(p, s) for p, s, c in index if c == b}
        )
        for metric in ("coverage", "consistency"):
            diffs = [
                index[(p, s, a)].scores[metric] - index[(p, s, b)].scores[metric] for p, s in keys
            ]
            pc = paired_comparison(a, b, metric, diffs)
            lines.append(
                f"| {md_text(a)} | {md_text(b)} | {metric} | {pc.n} | "
                f"{_fmt(pc.mean_difference)} | "
                f"[{_fmt(pc.ci_low)}, {_fmt(pc.ci_high)}] | {_fmt(pc.bf10, 2)} | "
                f"{pc.evidence} |"
            )
    lines.append("")
    return lines


def _input_distance(sim: np.ndarray, person: np.ndarray, kind: str) -> float:
    n = min(len(sim), len(person))
    if n == 0:
        return math.nan
    span = 2.0 if kind == "joystick" else 1.0
    return float(np.nanmean(np.abs(sim[:n] - person[:n])) / span)


def fit_simulated(
    trial: Trial, grid: dict[str, Sequence[float]], base_persona: str = "careful"
) -> dict[str, Any] | None:
    """The simulated user closest to ``trial``'s person: the same intent, the persona fields
    of ``grid`` searched, distance = mean |input difference| per step (normalised).

    Only a registered controller (built-in or an installed plug-in's entry point) is run: a
    ``module:Class`` written in a recording would import code a study folder names."""
    from acord_bench.controllers.registry import available
    from acord_bench.rollout import run_episode
    from acord_bench.scenarios.users import UserSpec, load_intent, load_persona

    rec = trial.recording
    if not rec.intent:
        return None
    if rec.controller not in available():
        raise BadArgumentError(
            f"its controller {rec.controller!r} is not a registered name; "
            "study-report runs no code a recording names (register the "
            "plug-in as an entry point, docs/controllers.md)"
        )
    person = rec.input_array()
    intent = load_intent(rec.intent)
    base = load_persona(base_persona)
    keys = list(grid)
    best: dict[str, Any] | None = None
    for values in itertools.product(*(grid[k] for k in keys)) if keys else [()]:
        changes = dict(zip(keys, values))
        if "effective_delay" in changes:
            changes["effective_delay"] = max(changes["effective_delay"], base.perception_delay)
        persona = dataclasses.replace(base, name="fitted", **changes)
        spec = UserSpec("fitted", "", persona, intent)
        record = run_episode(rec.controller, rec.scenario, spec, rec.seed, protocol=rec.protocol)
        if rec.input_kind == "menu":
            dist = float(record.config.get("menu_choice") != rec.menu_choice)
        else:
            dist = _input_distance(
                np.asarray(record.trace["input"], dtype=float), person, rec.input_kind
            )
        if best is None or dist < best["distance"]:
            best = {"params": changes, "distance": dist, "scores": record.scores}
    return best


def simulated_vs_human(trials: list[Trial], grid: str) -> list[str]:
    lines = ["## Simulated vs human", ""]
    fields = FIT_GRIDS[grid]
    if grid == "none":
        return [*lines, "Not fitted (--fit none).", ""]
    lines += [
        f"Each person beside the simulated user closest to them: the intent they were "
        f"asked for, the `careful` persona with {', '.join(fields)} fitted on a grid "
        f"({grid}: "
        + "; ".join(f"{k} in {list(v)}" for k, v in fields.items())
        + ") to the replayed input trace (distance: mean |input difference| per step, "
        "in device ranges).",
        "",
        "| participant | condition | scenario | fitted persona | input distance | "
        "coverage person / sim | consistency person / sim | gap (consistency) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    gaps = []
    for t in trials:
        who = f"| {md_text(t.participant)} | {md_text(t.controller)} | {md_text(t.scenario)} |"
        try:
            best = fit_simulated(t, fields)
        except AcordBenchError as exc:  # this trial cannot be fitted here; the row says why
            lines.append(f"{who} not fitted: {md_text(exc)} | | | | |")
            continue
        if best is None:
            lines.append(f"{who} no intent | | | | |")
            continue
        params = ", ".join(f"{k} {v:g}" for k, v in best["params"].items()) or "careful"
        sim = best["scores"]
        gap = t.scores["consistency"] - sim["consistency"]
        gaps.append(abs(gap))
        lines.append(
            f"{who} {params} | "
            f"{_fmt(best['distance'])} | {_fmt(t.scores['coverage'])} / "
            f"{_fmt(sim['coverage'])} | {_fmt(t.scores['consistency'])} / "
            f"{_fmt(sim['consistency'])} | {gap:+.3f} |"
        )
    if gaps:
        lines += [
            "",
            f"Mean |consistency gap| between a person and their closest simulated "
            f"user: {np.mean(gaps):.3f} (n = {len(gaps)}).",
        ]
    lines.append("")
    return lines


def _claim_report(out: Path, img_dir: Path, force: bool = False) -> None:
    """Refuse to write over a file or a picture folder this command did not make (unless
    ``force``). Stricter than :func:`acord_bench.outputs.claim_report`: only a study report
    is replaced by one, not any file acord-bench wrote (a leaderboard, say)."""
    if out.is_dir():
        raise BadArgumentError(f"--out {out} is a folder; give the report's file name (FILE.md)")
    if out.exists() and not force:
        try:
            head = out.read_text(encoding="utf-8", errors="replace")[: len(REPORT_HEAD)]
        except OSError as exc:
            raise BadArgumentError(
                f"--out {out} cannot be read ({exc}); choose another file"
            ) from None
        if head != REPORT_HEAD:
            raise BadArgumentError(
                f"--out {out} exists and is not a study report; choose "
                "another file, or pass --force to replace it"
            )
    if img_dir.exists() and not is_claimed(img_dir) and not force:
        # a picture folder from before the marker existed holds this command's heatmaps only
        foreign = (
            [
                p.name
                for p in img_dir.iterdir()
                if not (p.name.startswith("heat-") and p.name.endswith(".png"))
            ]
            if img_dir.is_dir()
            else [img_dir.name]
        )
        if foreign:
            raise BadArgumentError(
                f"{img_dir} (the report's pictures) already holds files "
                f"this command did not make ({', '.join(sorted(foreign)[:4])}"
                "); choose another --out, or pass --force"
            )
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        claim_folder(img_dir, force=True, what="the report's picture folder")
    except OSError as exc:
        raise BadArgumentError(f"cannot write beside --out {out}: {exc}") from None


def study_report(
    study_dir: str | Path,
    out: str | Path,
    *,
    fit: str = "quick",
    force: bool = False,
    export: str | Path | None = None,
) -> Path:
    """Write the report (Markdown, pictures beside it in ``<stem>_img/``). A folder with no
    trial is an error (a report of nothing would pass for a study's result); ``out`` and its
    picture folder are written over only if this command made them, or with ``force``."""
    if fit not in FIT_GRIDS:
        raise BadArgumentError(f"--fit must be one of {', '.join(FIT_GRIDS)}, got {fit!r}")
    out = Path(out)
    trials = check_study(study_dir)
    img_dir = out.parent / f"{out.stem}_img"
    _claim_report(out, img_dir, force)
    participants = sorted({t.participant for t in trials})
    lines = [
        REPORT_HEAD,
        "",
        f"Made by `acord-bench study-report {md_code(study_dir)} --out {md_code(out)}` "
        f"from {len(trials)} trials of {len(participants)} participants "
        f"({', '.join(md_text(p) for p in participants)}); practice runs left out.",
        "",
    ]
    lines += heatmaps(trials, img_dir)
    lines += score_tables(trials)
    lines += questionnaire(load_answers(study_dir))
    lines += simulated_vs_human(trials, fit)
    write_text_atomic(out, "\n".join(lines) + "\n")
    if export is not None:
        export_study(study_dir, export, force=force)
    return out


__all__ = [
    "EXPORTS",
    "FIT_GRIDS",
    "StudyAnswers",
    "check_study",
    "export_study",
    "fit_simulated",
    "load_answers",
    "load_trials",
    "study_report",
]
