"""A study's design and what it gives each participant: the conditions, scenarios, practice,
protocol, seed, intent and questionnaire (:class:`StudyDesign`), and per registration index the
condition order and the trials with their seeds (:func:`plan_trials`). Kept in the study
folder by :mod:`acord_bench.human.registry`.

**Ids.** A participant id is a safe folder name (:func:`check_participant`).

**Orders.** The condition order is a row of a balanced Latin square (Williams design; for 3
conditions its 6 rows are all the permutations, so the paper's "fully counterbalanced") picked
by the registration index, not by anything in the id: any ids, numbered or not, get balanced
orders (after 6k registrations every order has been used k times).

**Seeds.** Every trial and practice run has its own seed, derived from the study seed, the
participant's index and the trial (:func:`trial_seed`), so no two people or trials share the
env's noise by accident, and the same study folder always gives the same seeds.
"""

from __future__ import annotations

import string
import unicodedata
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.errors import BadArgumentError
from acord_bench.outputs import safe_stem

#: The stream of the study seed that trial seeds come from (see :func:`trial_seed`).
STUDY_STREAM = 0x5354
#: The longest participant id (it is a folder name).
PARTICIPANT_MAX = 64
_ID_CHARS = frozenset(string.ascii_letters + string.digits + "._-")
PARTICIPANT_RULE = (
    f"1 to {PARTICIPANT_MAX} of the letters A-Z and a-z, the digits 0-9, '-', "
    "'_' and '.', starting with a letter or a digit (it names the "
    "participant's folder), e.g. P07"
)


#: The design's fields and the switch that sets each (a resume must repeat them).
DESIGN_SWITCHES = {
    "conditions": "--controllers",
    "scenarios": "--scenarios",
    "practice_scenarios": "--practice-scenarios",
    "practice_conditions": "--no-practice",
    "protocol": "--protocol",
    "seed": "--seed",
    "intent": "--intent",
    "questionnaire_digest": "--questionnaire",
}


def participant_problem(participant: object) -> str:
    """What keeps ``participant`` from being an id ("" if nothing; see :data:`PARTICIPANT_RULE`)."""
    if not isinstance(participant, str):
        return f"it must be text, got {type(participant).__name__}"
    if not participant:
        return "it is empty"
    if len(participant) > PARTICIPANT_MAX:
        return f"it is {len(participant)} characters long"
    bad = next((ch for ch in participant if ch not in _ID_CHARS), None)
    if bad is not None:
        name = unicodedata.name(bad, "")
        return f"it holds {bad!r} (U+{ord(bad):04X}{' ' + name if name else ''})"
    if participant[0] in "._-":  # ".", "..", hidden folders, and ids that read as options
        return f"it starts with {participant[0]!r}"
    return ""


def check_participant(participant: str) -> str:
    """``participant`` if it is a safe id, else a :class:`BadArgumentError` saying what is."""
    problem = participant_problem(participant)
    if problem:
        shown = repr(participant)
        shown = shown if len(shown) <= 80 else shown[:77] + "..."
        raise BadArgumentError(
            f"participant id {shown} is not allowed: {problem}; an id is {PARTICIPANT_RULE}"
        )
    return participant


def williams_rows(n: int) -> list[list[int]]:
    """A balanced Latin square over ``n`` conditions (Williams 1949): every condition is in
    every position equally often and follows every other equally often; an odd ``n`` takes
    the square and its mirror (2n rows)."""
    if n < 1:
        raise BadArgumentError("a study needs at least one condition (--controllers)")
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


def condition_order(conditions: Sequence[str], index: int) -> list[str]:
    """The conditions in the order of the ``index``-th registered participant (0-based)."""
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise BadArgumentError(
            f"an order is picked by the registration index (0, 1, 2, ...), "
            f"not by an id: got {index!r}"
        )
    rows = williams_rows(len(conditions))
    return [conditions[i] for i in rows[index % len(rows)]]


def trial_seed(study_seed: int, index: int, n: int, *, practice: bool = False) -> int:
    """The env seed of participant ``index``'s trial ``n`` (practice runs: ``n`` counts them
    apart): NumPy's ``SeedSequence`` over (study seed, :data:`STUDY_STREAM`, index, kind,
    n), below 2**31."""
    entropy = [int(study_seed), STUDY_STREAM, int(index), 1 if practice else 0, int(n)]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0]) & 0x7FFFFFFF


def now() -> str:
    """The time now, as ISO 8601 in UTC to the second (``2026-05-04T13:02:11+00:00``)."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


@dataclass(frozen=True)
class StudyDesign:
    """What decides every participant's trials (a study folder keeps one)."""

    conditions: tuple[str, ...]
    scenarios: tuple[str, ...]
    #: the scenarios practice runs paint (never a trial's); one per practised condition,
    #: taken in turn
    practice_scenarios: tuple[str, ...] = ()
    #: the conditions that get a practice run before their trials
    practice_conditions: tuple[str, ...] = ()
    protocol: str = "paper"
    seed: int = 0
    intent: str | None = None

    def __post_init__(self) -> None:
        for what, names in (
            ("--controllers", self.conditions),
            ("--scenarios", self.scenarios),
            ("--practice-scenarios", self.practice_scenarios),
        ):
            twice = sorted({n for n in names if list(names).count(n) > 1})
            if twice:
                raise BadArgumentError(f"{what} names {twice[0]!r} twice; give each once")
        if not self.conditions:
            raise BadArgumentError("--controllers names none; a study needs at least one")
        if not self.scenarios:
            raise BadArgumentError("--scenarios names none; a study needs at least one")
        stems: dict[str, str] = {}
        for scenario in (*self.scenarios, *self.practice_scenarios):
            stem = Path(scenario).stem
            if stem in stems:
                raise BadArgumentError(
                    f"scenarios {stems[stem]!r} and {scenario!r} share the name {stem!r}, "
                    "which the trials' folders and the report tell them apart by (a practice "
                    "shape is never a trial's shape): rename one file or pick another"
                )
            stems[stem] = scenario
        extra = [c for c in self.practice_conditions if c not in self.conditions]
        if extra:
            raise BadArgumentError(
                f"practice condition {extra[0]!r} is not one of the "
                f"study's conditions {list(self.conditions)}"
            )
        if self.practice_conditions and not self.practice_scenarios:
            raise BadArgumentError(
                "practice runs need a practice scenario "
                "(--practice-scenarios), or give --no-practice"
            )
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise BadArgumentError(f"--seed must be a whole number, 0 or more, got {seed!r}")

    def as_dict(self) -> dict[str, Any]:
        return {
            "conditions": list(self.conditions),
            "scenarios": list(self.scenarios),
            "practice_scenarios": list(self.practice_scenarios),
            "practice_conditions": list(self.practice_conditions),
            "protocol": self.protocol,
            "seed": self.seed,
            "intent": self.intent,
        }


@dataclass(frozen=True)
class Trial:
    """One session of a participant's plan."""

    #: 1, 2, ... over the scored trials; 0 for a practice run
    n: int
    condition: str
    scenario: str
    seed: int
    practice: bool
    #: the session's folder, relative to the participant's
    folder: str

    def as_dict(self) -> dict[str, Any]:
        return {
            "n": self.n,
            "condition": self.condition,
            "scenario": self.scenario,
            "seed": self.seed,
            "practice": self.practice,
            "folder": self.folder,
        }


def practice_folder(condition: str) -> str:
    return f"practice-{safe_stem(condition)}"


def trial_folder(n: int, condition: str, scenario: str) -> str:
    return f"{n:02d}-{safe_stem(condition)}-{safe_stem(Path(scenario).stem)}"


def plan_trials(design: StudyDesign, index: int) -> list[Trial]:
    """Participant ``index``'s sessions in the order they are run: per condition (in their
    counterbalanced order) a practice run if the condition is practised, then one trial per
    scenario in the order given (the paper: house, then heart)."""
    out: list[Trial] = []
    n = practised = 0
    for condition in condition_order(design.conditions, index):
        if condition in design.practice_conditions:
            shape = design.practice_scenarios[practised % len(design.practice_scenarios)]
            practised += 1
            out.append(
                Trial(
                    0,
                    condition,
                    shape,
                    trial_seed(design.seed, index, practised, practice=True),
                    True,
                    practice_folder(condition),
                )
            )
        for scenario in design.scenarios:
            n += 1
            out.append(
                Trial(
                    n,
                    condition,
                    scenario,
                    trial_seed(design.seed, index, n),
                    False,
                    trial_folder(n, condition, scenario),
                )
            )
    return out
