"""The questionnaire after one ``play`` session: the questionnaire file's after-condition
sections (:mod:`acord_bench.human.questionnaire`; the paper's NASA-TLX, UTAUT and its own
items by default), asked on the terminal (:func:`ask_questions`) or as the page's forms
(:func:`acord_bench.human.web.flow.ask_forms`), about the session just recorded.

The answers go in the session's ``recording.json`` (its ``survey``: the questionnaire's
name, source and sha256, each section's answers, and whether every section was answered),
each checked against the file and written the moment it is given (:class:`SurveyKeeper`),
so a session stopped in the middle of its questionnaire keeps what was answered. A study's
questions are the registry's (:mod:`acord_bench.human.registry`), not these.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

from acord_bench.errors import BadArgumentError
from acord_bench.human.questionnaire import Questionnaire, load_questionnaire
from acord_bench.scenarios.recorded_user import Recording


def resolve_questionnaire(questionnaire: str | Path | Questionnaire) -> Questionnaire:
    """A loaded questionnaire, from itself, a shipped name (``paper``) or a file's path;
    refused if it has no after-condition section (there would be nothing to ask after a
    session)."""
    q = (
        questionnaire
        if isinstance(questionnaire, Questionnaire)
        else load_questionnaire(questionnaire)
    )
    if not q.sections_when("after_condition"):
        raise BadArgumentError(
            f"questionnaire {q.source!r} has no section with when = "
            "'after_condition', which is what a session asks afterwards: "
            "add one, or pass --no-questions"
        )
    return q


class SurveyKeeper:
    """Keeps a session's questionnaire answers in its recording (``survey``), writing the
    recording to ``path`` after every answer (``complete`` stays false until
    :meth:`finish` finds every section answered)."""

    def __init__(
        self, recording: Recording, path: str | Path, questionnaire: Questionnaire
    ) -> None:
        self.recording, self.path, self.questionnaire = recording, Path(path), questionnaire
        q = questionnaire
        self.answers: dict[str, dict[str, Any]] = {}
        recording.survey = {
            "questionnaire": q.name,
            "source": q.source,
            "digest": q.digest,
            "complete": False,
            "answers": self.answers,
        }
        self.sections = q.sections_when("after_condition")

    def keep(self, section_id: str, answers: Mapping[str, Any], *, partial: bool = False) -> None:
        """Add a section's answers (``partial``: some of its items), checked against the
        questionnaire (:meth:`Questionnaire.check_answers`), and write the recording."""
        checked = self.questionnaire.check_answers(
            section_id, answers, [self.recording.controller], partial=partial
        )
        self.answers.setdefault(section_id, {}).update(checked)
        self.recording.save(self.path)

    def finish(self) -> bool:
        """Mark the survey complete if every section was answered in full, write the
        recording, and say whether it is."""
        complete = all(len(self.answers.get(s.id, {})) == len(s.items) for s in self.sections)
        assert self.recording.survey is not None
        self.recording.survey["complete"] = complete
        self.recording.save(self.path)
        return complete


def ask_questions(
    recording: Recording,
    path: str | Path,
    questionnaire: str | Path | Questionnaire = "paper",
    *,
    stdin: TextIO | None = None,
    stdout: TextIO | None = None,
) -> bool:
    """The questionnaire's after-condition sections on the terminal, item by item, about the
    session ``recording`` (written at ``path``); every answer is checked (asked again if
    wrong) and kept as it is given. The input ending (Ctrl-D) stops the questionnaire,
    keeping what was answered. Returns whether it was completed."""
    from acord_bench.human.terminal_forms import MECHANISMS, InputEnded, ask_section

    q = resolve_questionnaire(questionnaire)
    keeper = SurveyKeeper(recording, path, q)
    controller = recording.controller
    label = MECHANISMS.get(recording.input_kind, controller)
    fout = stdout or sys.stdout
    print(
        f"\nQuestionnaire ({q.name}), about {label}: Ctrl-D stops it (what you answered is kept)",
        file=fout,
    )
    try:
        for section in keeper.sections:

            def save(one: dict[str, Any], section_id: str = section.id) -> None:
                keeper.keep(section_id, one, partial=True)

            answers = ask_section(
                section,
                [controller],
                {controller: label},
                given={},
                save=save,
                stdin=stdin,
                stdout=stdout,
                about=label,
            )
            keeper.keep(section.id, answers)
    except InputEnded:
        print("  the questionnaire stopped: the answers given are kept", file=fout)
    return keeper.finish()


__all__ = ["SurveyKeeper", "ask_questions", "resolve_questionnaire"]
