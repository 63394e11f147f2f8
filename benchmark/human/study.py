"""``acord-bench study``: one participant through every condition in a counterbalanced order.

The order of the conditions (controllers) is a row of a balanced Latin square (Williams
design: every condition comes first equally often and follows every other equally often;
an odd number of conditions takes two squares, 2n rows) chosen by the participant's number;
the scenarios' order rotates with it. Each condition starts with a practice run (its first
scenario, not scored in the report), then one trial per scenario, then the questionnaire
(optional). Everything goes in ``DIR/<participant>/``: ``practice-<controller>/``,
``<NN>-<controller>-<scenario>/`` (a session's files and ``recording.json``, the
questionnaire's answers in each of that condition's recordings) and ``study.json``.
"""

from __future__ import annotations

import json
import re
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from acord_bench.human.session import ask_questions, play
from acord_bench.human.sources import InputSource


def participant_number(participant: str) -> int:
    """The number in a participant id (``P07`` -> 7), or a stable hash of it."""
    digits = re.findall(r"\d+", participant)
    return int(digits[-1]) if digits else zlib.crc32(participant.encode())


def williams_rows(n: int) -> list[list[int]]:
    """A balanced Latin square over ``n`` conditions (2n rows when n is odd)."""
    first = [0]
    lo, hi = 1, n - 1
    while len(first) < n:
        first.append(lo)
        lo += 1
        if len(first) < n:
            first.append(hi)
            hi -= 1
    rows = [[(c + r) % n for c in first] for r in range(n)]
    if n % 2:
        rows += [list(reversed(row)) for row in rows]
    return rows


def condition_order(conditions: Sequence[str], participant: str) -> list[str]:
    rows = williams_rows(len(conditions))
    row = rows[participant_number(participant) % len(rows)]
    return [conditions[i] for i in row]


def scenario_order(scenarios: Sequence[str], participant: str) -> list[str]:
    k = participant_number(participant) % max(1, len(scenarios))
    return list(scenarios[k:]) + list(scenarios[:k])


def run_study(participant: str, controllers: Sequence[str], scenarios: Sequence[str], *,
              out: str | Path, make_source: Callable[[str], InputSource | None],
              protocol: str = "paper", seed: int = 0, intent: str | None = "return",
              gui: bool = True, speed: float = 1.0, questions: bool = True,
              practice: bool = True, stdin: TextIO | None = None,
              announce: Callable[[str], None] = print) -> Path:
    """Run one participant's study; returns their folder."""
    folder = Path(out) / participant
    folder.mkdir(parents=True, exist_ok=True)
    order = condition_order(list(controllers), participant)
    shapes = scenario_order(list(scenarios), participant)
    log: dict[str, Any] = {"participant": participant, "order": order, "scenarios": shapes,
                           "protocol": protocol, "seed": seed, "intent": intent,
                           "trials": [], "questionnaire": {}}
    announce(f"participant {participant}: conditions {', '.join(order)}; "
             f"scenarios {', '.join(shapes)}")
    n = 0
    for controller in order:
        if practice:
            announce(f"practice: {controller} on {shapes[0]}")
            play(controller, shapes[0], out=folder / f"practice-{controller}",
                 source=make_source(controller), protocol=protocol, seed=seed + 1000,
                 intent=intent, gui=gui, speed=speed, questions=False,
                 participant=participant, announce=announce)
        trial_dirs = []
        for scenario in shapes:
            n += 1
            where = folder / f"{n:02d}-{controller}-{Path(scenario).stem}"
            announce(f"trial {n}: {controller} on {scenario}")
            play(controller, scenario, out=where, source=make_source(controller),
                 protocol=protocol, seed=seed, intent=intent, gui=gui, speed=speed,
                 questions=False, participant=participant, announce=announce)
            trial_dirs.append(where)
            log["trials"].append({"n": n, "controller": controller, "scenario": scenario,
                                  "folder": where.name})
        answers = ask_questions(stdin) if questions else {}
        log["questionnaire"][controller] = answers
        for where in trial_dirs:
            path = where / "recording.json"
            raw = json.loads(path.read_text())
            raw["questionnaire"] = answers
            path.write_text(json.dumps(raw, indent=1) + "\n")
    (folder / "study.json").write_text(json.dumps(log, indent=2) + "\n")
    return folder


__all__ = ["condition_order", "participant_number", "run_study", "scenario_order",
           "williams_rows"]
