"""A study's data as long-format CSV files (:data:`EXPORTS`, written by :func:`export_study`):
participants, trials, input traces, questionnaire answers and rankings, one row per value."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from acord_bench.errors import BadArgumentError
from acord_bench.human.study_answers import load_answers
from acord_bench.human.study_trials import load_trials
from acord_bench.outputs import claim_folder, csv_text, write_text_atomic
from acord_bench.scenarios.recorded_user import load_recording

#: The CSV files ``--export`` writes, each long format (one row per observation).
EXPORTS = (
    "participants.csv",
    "trials.csv",
    "inputs.csv",
    "questionnaire.csv",
    "rankings.csv",
    "ranking_pairs.csv",
)


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if not math.isfinite(value) else repr(value)
    if isinstance(value, int):
        return value
    return csv_text(value)


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    import csv
    import io

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([_cell(v) for v in row])
    write_text_atomic(path, buf.getvalue())


def export_study(study_dir: str | Path, out: str | Path, *, force: bool = False) -> Path:
    """Write the study as long-format CSVs to ``out`` (claimed as an output folder: new,
    empty, or one acord-bench made; ``force`` for another): see :data:`EXPORTS` and
    docs/human_in_the_loop.md for their columns. Every text cell is escaped against
    spreadsheet formulas; a missing value is an empty cell."""
    study_dir = Path(study_dir)
    if not study_dir.is_dir():
        raise BadArgumentError(
            f"{study_dir} is not a folder; give the --out folder of acord-bench study"
        )
    answers = load_answers(study_dir)
    trials = load_trials(study_dir)
    if answers is None and not trials:
        raise BadArgumentError(
            f"{study_dir} holds no study (no registry.json and no "
            "trials): give the --out folder of acord-bench study"
        )
    folder = claim_folder(Path(out), force=force, what="--export", ours_if=EXPORTS)
    people = answers.people if answers is not None else []
    q = answers.questionnaire if answers is not None else None
    conditions = list(answers.conditions) if answers is not None else []
    _write_csv(
        folder / "participants.csv",
        [
            "participant",
            "index",
            "registered",
            "sessions",
            "order",
            "consent_given",
            "withdrawn",
            "finished",
        ],
        [
            [
                p.id,
                p.index,
                p.record.get("registered"),
                len(p.record.get("sessions", [])),
                ";".join(p.order),
                None if p.consent is None else bool(p.consent.get("given")),
                p.withdrawn,
                p.finished,
            ]
            for p in people
        ],
    )
    trial_rows, input_rows = [], []
    #: (participant, index, position, condition, scenario, n, practice, seed, folder, rec)
    sessions: list[tuple[Any, ...]] = []
    for p in people:  # every planned session, recorded or not
        for t in p.trials:
            rec_path = p.folder / t.folder / "recording.json"
            rec = load_recording(rec_path) if rec_path.is_file() else None
            sessions.append(
                (
                    p.id,
                    p.index,
                    p.order.index(t.condition) + 1,
                    t.condition,
                    t.scenario,
                    t.n,
                    t.practice,
                    t.seed,
                    t.folder,
                    rec,
                )
            )
    if not people:  # a study folder without a registry: its recorded trials
        for tr in trials:
            sessions.append(
                (
                    tr.participant,
                    None,
                    None,
                    tr.controller,
                    tr.scenario,
                    None,
                    False,
                    tr.recording.seed,
                    tr.folder.name,
                    tr.recording,
                )
            )
    for pid, index, position, condition, scenario, n, practice, seed, folder_name, rec in sessions:
        scores = rec.scores if rec is not None else {}
        realtime = getattr(rec, "realtime", None) or {}
        trial_rows.append(
            [
                pid,
                index,
                position,
                condition,
                Path(scenario).stem,
                n,
                practice,
                seed,
                folder_name,
                rec is not None,
                rec.protocol if rec else None,
                rec.input_kind if rec else None,
                rec.menu_choice if rec else None,
                _num(scores.get("coverage")),
                _num(scores.get("consistency")),
                _num(realtime.get("factor")),
                _num(realtime.get("worst_step_s")),
                realtime.get("behind"),
                getattr(rec, "started_at", None),
            ]
        )
        if rec is not None:
            wall = getattr(rec, "wall_t", None) or []
            for i, (t, prog, u) in enumerate(zip(rec.t, rec.progress, rec.inputs)):
                input_rows.append(
                    [
                        pid,
                        condition,
                        Path(scenario).stem,
                        practice,
                        folder_name,
                        i,
                        t,
                        wall[i] if i < len(wall) else None,
                        prog,
                        None if u is None else u[0],
                        None if u is None else u[1],
                    ]
                )
    _write_csv(
        folder / "trials.csv",
        [
            "participant",
            "index",
            "position",
            "condition",
            "scenario",
            "trial",
            "practice",
            "seed",
            "folder",
            "recorded",
            "protocol",
            "input_kind",
            "menu_choice",
            "coverage",
            "consistency",
            "realtime_factor",
            "worst_step_s",
            "behind",
            "started_at",
        ],
        trial_rows,
    )
    _write_csv(
        folder / "inputs.csv",
        [
            "participant",
            "condition",
            "scenario",
            "practice",
            "folder",
            "step",
            "t",
            "wall_t",
            "progress",
            "input_0",
            "input_1",
        ],
        input_rows,
    )
    q_rows, rank_rows, pair_rows = [], [], []
    from acord_bench.human.study_stats import ranking_differences

    for p in people:
        for section in q.sections if q is not None else ():
            entries: list[tuple[str | None, dict[str, Any], str | None]] = []
            if section.when == "after_condition":
                for c in p.order:
                    entry = p.record.get("conditions", {}).get(c, {}).get(section.id)
                    if entry is not None:
                        entries.append((c, entry["answers"], entry.get("at")))
            else:
                entry = p.record.get("sections", {}).get(section.id)
                if entry is not None:
                    entries.append((None, entry["answers"], entry.get("at")))
            for condition, given, at in entries:
                for item in section.items:
                    value = given.get(item.id)
                    if item.kind == "ranking":
                        if isinstance(value, dict):
                            for c, rank in value.items():
                                rank_rows.append([p.id, item.id, item.dimension, c, rank, at])
                            ranked = list(item.options) or conditions
                            for left, right in itertools.combinations(ranked, 2):
                                for v in ranking_differences([value], left, right):
                                    pair_rows.append([p.id, item.id, left, right, v])
                        continue
                    q_rows.append(
                        [
                            p.id,
                            section.id,
                            section.when,
                            condition,
                            item.id,
                            item.instrument,
                            item.dimension,
                            item.kind,
                            item.reverse,
                            value if not isinstance(value, str) else None,
                            value if isinstance(value, str) else None,
                            at,
                        ]
                    )
    _write_csv(
        folder / "questionnaire.csv",
        [
            "participant",
            "section",
            "when",
            "condition",
            "item",
            "instrument",
            "dimension",
            "kind",
            "reverse",
            "value",
            "text",
            "answered_at",
        ],
        q_rows,
    )
    _write_csv(
        folder / "rankings.csv",
        ["participant", "item", "dimension", "condition", "rank", "answered_at"],
        rank_rows,
    )
    _write_csv(
        folder / "ranking_pairs.csv", ["participant", "item", "left", "right", "value"], pair_rows
    )
    return folder


def _num(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)
