"""``acord-bench study-report``: a study folder's paper-style outputs, as Markdown with PNGs.

- consistency heatmaps per condition and scenario (every participant's painting moved by its
  best alignment and stacked: :func:`acord_bench.reports.html_pictures.aligned_density`);
- coverage and consistency per condition, and paired comparisons between conditions over
  participant x scenario (:func:`acord_bench.stats.paired_comparison`);
- the questionnaire's agreement shares per condition (answers >= 5 of 7);
- simulated vs human: each recorded trial beside the simulated user closest to it (the same
  intent; the persona's delay, crossover and motor noise fitted by a small grid search on
  the replayed input traces), and how far apart their scores are.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.human.session import AGREE, QUESTIONS

#: The persona fields fitted, with the grid each takes ("quick" and "full").
FIT_GRIDS: dict[str, dict[str, Sequence[float]]] = {
    "none": {},
    "quick": {"effective_delay": (0.2, 0.35), "crossover": (3.0, 5.0)},
    "full": {"effective_delay": (0.2, 0.3, 0.4), "crossover": (2.0, 4.0, 6.0),
             "motor_noise": (0.02, 0.15)},
}
QUESTION_PHRASES = {"in_control": "agree they felt in control with",
                    "easy_to_use": "agree it was easy to use",
                    "mental_demand": "rate it mentally demanding (>= 5)"}


@dataclass
class Trial:
    participant: str
    controller: str
    scenario: str
    folder: Path
    recording: dict[str, Any]
    scores: dict[str, Any]
    paint: np.ndarray
    template: np.ndarray


def load_trials(study_dir: str | Path) -> list[Trial]:
    """Every scored trial (practice runs left out) under ``study_dir``."""
    trials = []
    for rec_path in sorted(Path(study_dir).glob("*/*/recording.json")):
        folder = rec_path.parent
        if folder.name.startswith("practice-"):
            continue
        rec = json.loads(rec_path.read_text())
        scores = json.loads((folder / "scores.json").read_text())
        npz = np.load(folder / "paint.npz")
        trials.append(Trial(rec.get("participant") or folder.parent.name, rec["controller"],
                            Path(rec["scenario"]).stem, folder, rec, scores,
                            npz["paint"].astype(bool), npz["template"].astype(bool)))
    return trials


def _fmt(x: float, digits: int = 3) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def heatmaps(trials: list[Trial], img_dir: Path) -> list[str]:
    from acord_bench.reports.html_pictures import _heat_image, _heat_lut, aligned_density
    from acord_bench.scenarios.render import save_png

    lines = ["## Consistency heatmaps", "",
             "Every participant's painting moved by its best alignment onto the template and "
             "stacked: the colour is the share of paintings covering each pixel.", ""]
    img_dir.mkdir(parents=True, exist_ok=True)
    lut = _heat_lut()
    groups: dict[tuple[str, str], list[Trial]] = {}
    for t in trials:
        groups.setdefault((t.scenario, t.controller), []).append(t)
    for (scenario, controller), group in sorted(groups.items()):
        res = float(group[0].recording.get("extra", {}).get("resolution", 0.0005))
        density, _ = aligned_density([t.paint for t in group], group[0].template,
                                     resolution=res)
        name = f"heat-{scenario}-{controller}.png"
        save_png(_heat_image(density, group[0].template, lut), img_dir / name)
        lines.append(f"![{controller} on {scenario}]({img_dir.name}/{name}) "
                     f"{controller} on {scenario} (n = {len(group)})")
        lines.append("")
    return lines


def score_tables(trials: list[Trial]) -> list[str]:
    from acord_bench.stats import paired_comparison

    conditions = sorted({t.controller for t in trials})
    lines = ["## Coverage and consistency per condition", "",
             "| condition | n | coverage | consistency |", "|---|---|---|---|"]
    for c in conditions:
        cov = [t.scores["coverage"] for t in trials if t.controller == c]
        con = [t.scores["consistency"] for t in trials if t.controller == c]
        lines.append(f"| {c} | {len(cov)} | {_fmt(np.mean(cov))} +- {_fmt(np.std(cov))} | "
                     f"{_fmt(np.mean(con))} +- {_fmt(np.std(con))} |")
    lines += ["", "Paired over participant x scenario (mean of a - b, 95 % interval, Bayes "
              "factor of the Bayesian paired t-test):", "",
              "| a | b | metric | n | mean a - b | 95 % CI | BF10 | evidence |",
              "|---|---|---|---|---|---|---|---|"]
    index = {(t.participant, t.scenario, t.controller): t for t in trials}
    for a, b in itertools.combinations(conditions, 2):
        keys = sorted({(p, s) for p, s, c in index if c == a}
                      & {(p, s) for p, s, c in index if c == b})
        for metric in ("coverage", "consistency"):
            diffs = [index[(p, s, a)].scores[metric] - index[(p, s, b)].scores[metric]
                     for p, s in keys]
            pc = paired_comparison(a, b, metric, diffs)
            lines.append(f"| {a} | {b} | {metric} | {pc.n} | {_fmt(pc.mean_difference)} | "
                         f"[{_fmt(pc.ci_low)}, {_fmt(pc.ci_high)}] | {_fmt(pc.bf10, 2)} | "
                         f"{pc.evidence} |")
    lines.append("")
    return lines


def questionnaire(trials: list[Trial]) -> list[str]:
    answers: dict[tuple[str, str], dict[str, Any]] = {}
    for t in trials:  # one set of answers per participant and condition
        q = t.recording.get("questionnaire") or {}
        if q:
            answers[(t.participant, t.controller)] = q
    lines = ["## Questionnaire", "",
             f"Share of answers >= {AGREE} of 7 per condition (skipped items left out).", "",
             "| condition | " + " | ".join(k for k, _ in QUESTIONS) + " |",
             "|---|" + "---|" * len(QUESTIONS)]
    sentences = []
    for c in sorted({t.controller for t in trials}):
        cells = []
        for key, _ in QUESTIONS:
            vals = [q.get(key) for (_, cc), q in answers.items() if cc == c]
            vals = [v for v in vals if isinstance(v, int)]
            if not vals:
                cells.append("n/a")
                continue
            share = 100.0 * sum(v >= AGREE for v in vals) / len(vals)
            cells.append(f"{share:.0f} % (n = {len(vals)})")
            sentences.append(f"- {share:.0f} % {QUESTION_PHRASES[key]} {c} (n = {len(vals)})")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    lines += ["", *sentences, ""]
    if not answers:
        lines.append("No questionnaire answers in this study.\n")
    return lines


def _input_distance(sim: np.ndarray, person: np.ndarray, kind: str) -> float:
    n = min(len(sim), len(person))
    if n == 0:
        return math.nan
    span = 2.0 if kind == "joystick" else 1.0
    return float(np.nanmean(np.abs(sim[:n] - person[:n])) / span)


def fit_simulated(trial: Trial, grid: dict[str, Sequence[float]],
                  base_persona: str = "careful") -> dict[str, Any] | None:
    """The simulated user closest to ``trial``'s person: the same intent, the persona fields
    of ``grid`` searched, distance = mean |input difference| per step (normalised)."""
    from acord_bench.rollout import run_episode
    from acord_bench.scenarios.recorded_user import load_recording
    from acord_bench.scenarios.users import UserSpec, load_intent, load_persona

    rec = trial.recording
    if not rec.get("intent"):
        return None
    recording = load_recording(trial.folder / "recording.json")
    person = recording.input_array()
    intent = load_intent(rec["intent"])
    base = load_persona(base_persona)
    keys = list(grid)
    best: dict[str, Any] | None = None
    for values in itertools.product(*(grid[k] for k in keys)) if keys else [()]:
        changes = dict(zip(keys, values))
        if "effective_delay" in changes:
            changes["effective_delay"] = max(changes["effective_delay"], base.perception_delay)
        persona = dataclasses.replace(base, name="fitted", **changes)
        spec = UserSpec("fitted", "", persona, intent)
        record = run_episode(rec["controller"], rec["scenario"], spec, int(rec["seed"]),
                             protocol=rec["protocol"])
        if rec["input_kind"] == "menu":
            dist = float(record.config.get("menu_choice") != rec.get("menu_choice"))
        else:
            dist = _input_distance(np.asarray(record.trace["input"], dtype=float), person,
                                   rec["input_kind"])
        if best is None or dist < best["distance"]:
            best = {"params": changes, "distance": dist, "scores": record.scores}
    return best


def simulated_vs_human(trials: list[Trial], grid: str) -> list[str]:
    lines = ["## Simulated vs human", ""]
    fields = FIT_GRIDS[grid]
    if grid == "none":
        return [*lines, "Not fitted (--fit none).", ""]
    lines += [f"Each person beside the simulated user closest to them: the intent they were "
              f"asked for, the `careful` persona with {', '.join(fields)} fitted on a grid "
              f"({grid}: " + "; ".join(f"{k} in {list(v)}" for k, v in fields.items())
              + ") to the replayed input trace (distance: mean |input difference| per step, "
              "in device ranges).", "",
              "| participant | condition | scenario | fitted persona | input distance | "
              "coverage person / sim | consistency person / sim | gap (consistency) |",
              "|---|---|---|---|---|---|---|---|"]
    gaps = []
    for t in trials:
        best = fit_simulated(t, fields)
        if best is None:
            lines.append(f"| {t.participant} | {t.controller} | {t.scenario} | no intent | "
                         "| | | |")
            continue
        params = ", ".join(f"{k} {v:g}" for k, v in best["params"].items()) or "careful"
        sim = best["scores"]
        gap = t.scores["consistency"] - sim["consistency"]
        gaps.append(abs(gap))
        lines.append(f"| {t.participant} | {t.controller} | {t.scenario} | {params} | "
                     f"{_fmt(best['distance'])} | {_fmt(t.scores['coverage'])} / "
                     f"{_fmt(sim['coverage'])} | {_fmt(t.scores['consistency'])} / "
                     f"{_fmt(sim['consistency'])} | {gap:+.3f} |")
    if gaps:
        lines += ["", f"Mean |consistency gap| between a person and their closest simulated "
                      f"user: {np.mean(gaps):.3f} (n = {len(gaps)})."]
    lines.append("")
    return lines


def study_report(study_dir: str | Path, out: str | Path, *, fit: str = "quick") -> Path:
    """Write the report (Markdown, pictures beside it in ``<stem>_img/``)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    trials = load_trials(study_dir)
    participants = sorted({t.participant for t in trials})
    lines = ["# Study report", "",
             f"Made by `acord-bench study-report {study_dir} --out {out}` from "
             f"{len(trials)} trials of {len(participants)} participants "
             f"({', '.join(participants)}); practice runs left out.", ""]
    if trials:
        lines += heatmaps(trials, out.parent / f"{out.stem}_img")
        lines += score_tables(trials)
        lines += questionnaire(trials)
        lines += simulated_vs_human(trials, fit)
    out.write_text("\n".join(lines) + "\n")
    return out


__all__ = ["FIT_GRIDS", "fit_simulated", "load_trials", "study_report"]
