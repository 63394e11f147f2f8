"""The study registry: a reused id is refused (resume is explicit), orders are balanced by
registration count for any ids, every trial has its own seed, every answer is written whole
at once, and a study folder keeps one design."""

from __future__ import annotations

import itertools
import json
import threading
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from acord_bench.errors import BadArgumentError, ConfigFileError
from acord_bench.human.questionnaire import AnswerError
from acord_bench.human.registry import (
    PARTICIPANT,
    REGISTRY,
    Registry,
    StudyDesign,
    plan_trials,
    williams_rows,
)

CONDITIONS = ("acord", "shared_autonomy", "library")
DESIGN = StudyDesign(CONDITIONS, ("house", "heart"), ("wave",), CONDITIONS, "paper", 0, "return")
CONSENT = {"consent": "I agree to take part"}
BACKGROUND = {
    "gender": "Male",
    "gender_described": None,  # optional, not given
    "age_range": "18-24",
    "programming": 2,
    "robot_experience": "Some",
}


def test_a_reused_id_is_refused_and_resume_is_explicit(tmp_path: Path) -> None:
    reg = Registry(tmp_path / "s", DESIGN)
    first = reg.register("P1")
    reg.record_consent("P1", CONSENT)
    before = (first.folder / PARTICIPANT).read_text(encoding="utf-8")
    with pytest.raises(BadArgumentError, match="registered .* already.*never replaced.*--resume"):
        reg.register("P1")
    assert (first.folder / PARTICIPANT).read_text(encoding="utf-8") == before
    again = reg.resume("P1")
    assert again.index == first.index and again.order == first.order
    assert again.consent is not None and again.consent["given"] is True
    assert [s["resumed"] for s in again.record["sessions"]] == [False, True]
    with pytest.raises(BadArgumentError, match="no study .* to resume"):
        reg.resume("P2")
    assert reg.participants() == ["P1"]


CONSENT_ONLY = """
name = "consent-only"
description = "a consent form, nothing else"

[[sections]]
id = "consent"
title = "Consent"
when = "consent"

[[sections.items]]
id = "consent"
text = "I agree."
kind = "choice"
options = ["I agree to take part", "I do not agree"]
agree = "I agree to take part"
"""


def test_resuming_a_finished_study_is_refused(tmp_path: Path) -> None:
    """Nothing left to do: --resume says so (and adds no session), marking the person
    finished where the last answer or session was written but the study stopped before."""
    from acord_bench.human.questionnaire import questionnaire_from_text

    reg = Registry(tmp_path / "s", DESIGN, questionnaire_from_text(CONSENT_ONLY, "c.toml"))
    person = reg.register("P1")
    reg.record_consent("P1", CONSENT)
    for trial in person.trials[:-1]:  # every session but the last recorded
        (person.folder / trial.folder).mkdir()
        (person.folder / trial.folder / "recording.json").write_text("{}", encoding="utf-8")
    assert len(reg.resume("P1").record["sessions"]) == 2  # one session left: resumed
    last = person.trials[-1]
    (person.folder / last.folder).mkdir()
    (person.folder / last.folder / "recording.json").write_text("{}", encoding="utf-8")
    with pytest.raises(BadArgumentError, match="finished.*nothing to resume"):
        reg.resume("P1")
    record = reg.participant("P1").record
    assert record["finished"] is True and len(record["sessions"]) == 2


@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.lists(
        st.text(alphabet="abcdefghijklmnopqrstuvwxyz", min_size=1, max_size=8),
        min_size=12,
        max_size=12,
        unique=True,
    )
)
def test_orders_are_balanced_for_any_ids(
    tmp_path_factory: pytest.TempPathFactory, ids: list[str]
) -> None:
    """Ids without a number: after 6k registrations every order of 3 conditions has been
    given k times, whatever the ids."""
    reg = Registry(tmp_path_factory.mktemp("s") / "s", DESIGN)
    orders = [tuple(reg.register(pid).order) for pid in ids]
    counts = Counter(orders)
    assert set(counts) == set(itertools.permutations(CONDITIONS))
    assert set(counts.values()) == {2}
    assert [reg.participant(pid).index for pid in ids] == list(range(12))


def test_a_williams_square_is_balanced() -> None:
    for n in (2, 3, 4, 5):
        rows = williams_rows(n)
        assert len(rows) == (n if n % 2 == 0 else 2 * n)
        for pos in range(n):  # every condition in every position equally often
            assert len({[r[pos] for r in rows].count(c) for c in range(n)}) == 1
        pairs = Counter((r[i], r[i + 1]) for r in rows for i in range(n - 1))
        assert len(set(pairs.values())) == 1 and len(pairs) == n * (n - 1)


def test_every_trial_and_practice_run_has_its_own_seed() -> None:
    seeds = []
    for index in range(6):
        trials = plan_trials(DESIGN, index)
        assert [t.practice for t in trials] == [True, False, False] * 3
        assert {t.scenario for t in trials if t.practice} == {"wave"}
        assert [t.scenario for t in trials if not t.practice] == ["house", "heart"] * 3
        assert [t.n for t in trials if not t.practice] == [1, 2, 3, 4, 5, 6]
        seeds += [t.seed for t in trials]
    assert len(set(seeds)) == len(seeds) and 0 not in seeds
    assert plan_trials(DESIGN, 3) == plan_trials(DESIGN, 3)  # the same study, the same seeds
    other = StudyDesign(
        *[
            getattr(DESIGN, f)
            for f in (
                "conditions",
                "scenarios",
                "practice_scenarios",
                "practice_conditions",
                "protocol",
            )
        ],
        seed=1,
        intent="return",
    )
    assert {t.seed for t in plan_trials(other, 0)}.isdisjoint(seeds)


def test_a_study_folder_keeps_one_design(tmp_path: Path) -> None:
    Registry(tmp_path / "s", DESIGN).register("P1")
    for change, switch in (
        ({"seed": 3}, "--seed"),
        ({"scenarios": ("heart",)}, "--scenarios"),
        ({"intent": None}, "--intent"),
    ):
        fields = {**DESIGN.__dict__, **change}
        with pytest.raises(BadArgumentError, match=f"give the {switch} it was set up with"):
            Registry(tmp_path / "s", StudyDesign(**fields))
    from acord_bench.human.questionnaire import questionnaire_from_text

    stored = json.loads((tmp_path / "s" / REGISTRY).read_text(encoding="utf-8"))["questionnaire"][
        "text"
    ]
    other = questionnaire_from_text(stored + "\n# edited\n", "edited.toml")
    with pytest.raises(BadArgumentError, match="--questionnaire"):
        Registry(tmp_path / "s", DESIGN, other)
    opened = Registry.open(tmp_path / "s")
    assert opened.design == DESIGN and opened.participants() == ["P1"]
    # a folder of someone else's files is not made a study
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "notes.txt").write_text("mine", encoding="utf-8")
    with pytest.raises(BadArgumentError, match="holds files but no study"):
        Registry(theirs, DESIGN)
    assert sorted(p.name for p in theirs.iterdir()) == ["notes.txt"]


def test_a_design_refuses_what_cannot_be_run() -> None:
    base = DESIGN.__dict__
    for change, words in (
        ({"conditions": ()}, "names none"),
        ({"conditions": ("acord", "acord")}, "twice"),
        ({"practice_scenarios": ("house",)}, "share the name"),
        ({"practice_scenarios": ()}, "need a practice scenario"),
        ({"practice_conditions": ("nope",)}, "not one of the study's"),
        ({"seed": -1}, "0 or more"),
    ):
        with pytest.raises(BadArgumentError, match=words):
            StudyDesign(**{**base, **change})


def test_answers_are_written_as_given_and_never_replaced(tmp_path: Path) -> None:
    reg = Registry(tmp_path / "s", DESIGN)
    reg.register("P1")
    assert reg.pending("P1") == [("consent", None), ("background", None)]
    with pytest.raises(BadArgumentError, match="consent form comes before"):
        reg.record_demographics("P1", BACKGROUND)
    assert reg.record_consent("P1", CONSENT)
    reg.record_answers("P1", "background", {"gender": "Male"}, partial=True)
    # another process (a new registry on the folder) sees the draft at once
    fresh = Registry.open(tmp_path / "s")
    assert fresh.participant("P1").draft("background") == {"gender": "Male"}
    reg.record_demographics("P1", BACKGROUND)
    assert fresh.participant("P1").answers("background") == BACKGROUND
    assert fresh.participant("P1").draft("background") == {}
    with pytest.raises(BadArgumentError, match="answered section 'background' already"):
        reg.record_demographics("P1", {**BACKGROUND, "gender": "Female"})
    answers = fresh.participant("P1").answers("background")
    assert answers is not None and answers["gender"] == "Male"
    with pytest.raises(AnswerError, match="tlx.tlx_mental: is required"):
        reg.record_condition("P1", "acord", "tlx", {})
    with pytest.raises(BadArgumentError, match="give one of"):
        reg.record_answers("P1", "tlx", {"tlx_mental": 3}, partial=True)  # which condition?
    # nothing asked after a condition before its trials are recorded; the first trial next
    assert reg.pending("P1") == []
    trial = reg.next_trial("P1")
    assert (
        trial is not None and trial.practice and trial.condition == reg.participant("P1").order[0]
    )


def test_a_failed_write_leaves_the_record_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import os

    reg = Registry(tmp_path / "s", DESIGN)
    person = reg.register("P1")
    reg.record_consent("P1", CONSENT)
    before = (person.folder / PARTICIPANT).read_bytes()

    def broken(src: str, dst: str) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError, match="disk full"):
        reg.record_demographics("P1", BACKGROUND)
    monkeypatch.undo()
    assert (person.folder / PARTICIPANT).read_bytes() == before  # the old record, whole
    assert not list(person.folder.glob(".*.tmp"))
    reg.record_demographics("P1", BACKGROUND)  # and the study goes on
    assert reg.participant("P1").answers("background") == BACKGROUND


def test_no_consent_withdraws_and_nothing_more_is_recorded(tmp_path: Path) -> None:
    reg = Registry(tmp_path / "s", DESIGN)
    reg.register("P1")
    assert reg.record_consent("P1", {"consent": "I do not agree"}) is False
    person = reg.participant("P1")
    assert person.withdrawn and person.consent is not None
    assert person.consent == {**person.consent, "given": False}
    with pytest.raises(BadArgumentError, match="withdrew"):
        reg.record_demographics("P1", BACKGROUND)
    with pytest.raises(BadArgumentError, match="withdrew"):
        reg.resume("P1")


def test_concurrent_registrations_get_distinct_indexes(tmp_path: Path) -> None:
    """Two processes (a terminal and a web server) registering at once: the lock file
    keeps every index once."""
    Registry(tmp_path / "s", DESIGN)
    errors: list[BaseException] = []

    def register(pid: str) -> None:
        try:
            Registry(tmp_path / "s", DESIGN).register(pid)
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=register, args=(f"T{i}",)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    data = json.loads((tmp_path / "s" / REGISTRY).read_text(encoding="utf-8"))
    assert sorted(p["index"] for p in data["participants"]) == list(range(8))


def test_a_damaged_record_names_its_file(tmp_path: Path) -> None:
    reg = Registry(tmp_path / "s", DESIGN)
    person = reg.register("P1")
    (person.folder / PARTICIPANT).write_text('{"format": "something else"}', encoding="utf-8")
    with pytest.raises(ConfigFileError, match=f"{PARTICIPANT}: field 'format'"):
        reg.participant("P1")
    (person.folder / PARTICIPANT).write_text("{not json", encoding="utf-8")
    with pytest.raises(ConfigFileError, match="not valid JSON"):
        reg.participant("P1")


def test_a_second_session_of_one_person_at_once_is_refused(tmp_path: Path) -> None:
    """Two sessions of one participant (a --resume in another terminal while the first runs)
    would paint and answer the same trials: the second is refused before it records
    anything, and the first's end frees the person for a resume."""
    with Registry(tmp_path / "s", DESIGN).session("P1") as person:
        before = (person.folder / PARTICIPANT).read_text(encoding="utf-8")
        other = Registry(tmp_path / "s", DESIGN)
        with (
            pytest.raises(BadArgumentError, match="P1's session is running in another process"),
            other.session("P1", resume=True),
        ):
            pass
        assert (person.folder / PARTICIPANT).read_text(encoding="utf-8") == before
        with Registry(tmp_path / "s", DESIGN).session("P2") as someone_else:  # not held
            assert someone_else.index == 1
    with Registry(tmp_path / "s", DESIGN).session("P1", resume=True) as again:
        assert [s["resumed"] for s in again.record["sessions"]] == [False, True]
    with (
        pytest.raises(BadArgumentError, match="no study .* to resume"),
        Registry(tmp_path / "s", DESIGN).session("P3", resume=True),
    ):
        pass
