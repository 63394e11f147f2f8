"""A study's participants: who took part, in which order, on which seeds, and what they
answered, kept in the study folder so that nothing a person gave is lost.

A **study folder** holds one study design (conditions, scenarios, practice, protocol, seed,
intent, questionnaire):

- ``registry.json``: the design and every participant registered, in registration order
  (``index`` 0, 1, 2, ...);
  with the text of the questionnaire the study uses (a resume and the report read this
  one, so an edited file elsewhere never changes a running study; kept in the JSON, not as
  a ``.toml`` beside it, which ``run --users DIR`` would take for a user file);
- ``<participant>/participant.json``: that person's record: registration time, the session
  dates, the condition order and every trial with its seed, consent, demographics, the
  answers after each condition, the final rankings and open answers, and whether they
  finished or withdrew;
- ``<participant>/<trial>/``: each session's files (``recording.json`` and the episode's),
  written by :func:`acord_bench.human.session.play`.

**Ids.** A participant id is a safe folder name (:func:`check_participant`). A reused id is
refused (:meth:`Registry.register`): a person's data is never replaced. A person whose session
broke off goes on with :meth:`Registry.resume` (``--resume``): their finished trials and
answers are kept, only what is missing is run or asked.

**Orders.** The condition order is a row of a balanced Latin square (Williams design; for 3
conditions its 6 rows are all the permutations, so the paper's "fully counterbalanced") picked
by the registration index, not by anything in the id: any ids, numbered or not, get balanced
orders (after 6k registrations every order has been used k times).

**Seeds.** Every trial and practice run has its own seed, derived from the study seed, the
participant's index and the trial (:func:`trial_seed`), so no two people or trials share the
env's noise by accident, and the same study folder always gives the same seeds.

**Writes.** Every change is written at once, atomically (a temporary file, flushed to disk,
then renamed over the old one), under a lock file (``.registry.lock``): a session killed at
any point keeps every answer given before it, and two processes (a terminal and a web
server) never register one index twice.

The design, ids, orders and seeds are :mod:`acord_bench.human.study_design` (importable from
here too); the folder as a whole (made, checked, opened, locked) is
:mod:`acord_bench.human.study_folder`; what a participant has still to do is
:mod:`acord_bench.human.study_progress`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import Any

from acord_bench.errors import BadArgumentError, ConfigFileError
from acord_bench.human import study_progress
from acord_bench.human.questionnaire import Questionnaire, load_questionnaire
from acord_bench.human.study_design import (
    DESIGN_SWITCHES,
    PARTICIPANT_MAX,
    PARTICIPANT_RULE,
    StudyDesign,
    Trial,
    check_participant,
    condition_order,
    now,
    participant_problem,
    plan_trials,
    trial_seed,
    williams_rows,
)
from acord_bench.human.study_files import (
    FORMAT_VERSION,
    PARTICIPANT,
    PARTICIPANT_FORMAT,
    REGISTRY,
    REGISTRY_FORMAT,
    SESSION_LOCK,
    Participant,
    _read_json,
    write_json_durable,
)
from acord_bench.human.study_folder import locked, read_folder, setup_folder
from acord_bench.outputs import inside


class Registry:
    """A study folder's participants (see the module's docstring).

    ``Registry(folder, design, questionnaire)`` opens a study folder, making it if new; a
    folder that holds a study already must be opened with the same design and questionnaire
    (the error names the switch that differs); ``create=False`` refuses a folder without a
    study, writing nothing (a ``--resume``). ``Registry.open(folder)`` opens an existing one
    with the design it was made with."""

    def __init__(
        self,
        folder: str | Path,
        design: StudyDesign,
        questionnaire: Questionnaire | None = None,
        *,
        create: bool = True,
    ) -> None:
        self.folder = Path(folder)
        self.design = design
        self.questionnaire = questionnaire if questionnaire is not None else load_questionnaire()
        if not create and not (self.folder / REGISTRY).is_file():
            raise BadArgumentError(
                f"{self.folder} holds no study ({REGISTRY} is missing), so "
                "there is nobody to resume: start the study without "
                "--resume, or give the --out folder it was run in"
            )
        setup_folder(self.folder, self.design, self.questionnaire)

    @classmethod
    def open(cls, folder: str | Path) -> Registry:
        """An existing study folder, with the design and questionnaire it was made with."""
        design, questionnaire = read_folder(Path(folder))
        return cls(folder, design, questionnaire)

    # -- the folder --

    def _locked(self) -> AbstractContextManager[None]:
        return locked(self.folder)

    def _registry(self) -> dict[str, Any]:
        return _read_json(self.folder / REGISTRY, REGISTRY_FORMAT)

    def participants(self) -> list[str]:
        """Every registered id, in registration order."""
        return [p["id"] for p in self._registry()["participants"]]

    def participant_folder(self, participant: str) -> Path:
        return inside(self.folder, check_participant(participant))

    # -- registering --

    def register(self, participant: str) -> Participant:
        """Register a new participant: their index (the registration count so far), order and
        trial seeds, and their record with the session's start date. A reused id is refused
        (a :class:`BadArgumentError` pointing to :meth:`resume`, ``--resume``): a person's
        data is never replaced."""
        check_participant(participant)
        with self._locked():
            reg = self._registry()
            folder = self.participant_folder(participant)
            if (
                participant in [p["id"] for p in reg["participants"]]
                or folder.exists()
                or folder.is_symlink()
            ):
                done = self._count_done(participant) if folder.is_dir() else 0
                raise BadArgumentError(
                    f"participant {participant} is registered in {self.folder} already "
                    f"({done} trial(s) recorded); a person's study data is never replaced: "
                    f"give a new --participant id, or add --resume to go on with "
                    f"{participant}'s unfinished session (what they gave is kept)"
                )
            index = len(reg["participants"])
            stamp = now()
            trials = plan_trials(self.design, index)
            record = {
                "format": PARTICIPANT_FORMAT,
                "format_version": FORMAT_VERSION,
                "id": participant,
                "index": index,
                "registered": stamp,
                "sessions": [{"started": stamp, "resumed": False}],
                "order": condition_order(self.design.conditions, index),
                "trials": [{**t.as_dict(), "recorded": None} for t in trials],
                "consent": None,
                "sections": {},
                "conditions": {},
                "drafts": {},
                "finished": False,
                "withdrawn": False,
            }
            folder.mkdir()
            write_json_durable(folder / PARTICIPANT, record)
            reg["participants"].append({"id": participant, "index": index, "registered": stamp})
            write_json_durable(self.folder / REGISTRY, reg)
        return self.participant(participant)

    def resume(self, participant: str) -> Participant:
        """Go on with a registered participant's session: their record as it was, a new
        session date added. Refused for an id never registered (register it instead), for
        a person who withdrew and for one with nothing left to do."""
        check_participant(participant)
        with self._locked():
            if participant not in self.participants():
                raise BadArgumentError(
                    f"participant {participant} has no study in "
                    f"{self.folder} to resume: start it without --resume"
                )
            path = self.participant_folder(participant) / PARTICIPANT
            record = _read_json(path, PARTICIPANT_FORMAT)
            if record.get("withdrawn"):
                raise BadArgumentError(
                    f"participant {participant} withdrew (no consent, or "
                    "stopped); their session is not resumed"
                )
            # finished: marked so when its run ended (a study run without its questionnaire
            # is finished with its trials, its sections never to be asked), or nothing left
            done = record.get("finished") or (
                self.next_trial(participant) is None and not self.pending(participant)
            )
            if done:
                if not record.get("finished"):  # stopped after its last answer was written
                    record["finished"], record["finished_at"] = True, now()
                    write_json_durable(path, record)
                raise BadArgumentError(
                    f"participant {participant}'s study is finished (every "
                    "session recorded, every question it asked answered): there "
                    "is nothing to resume"
                )
            record["sessions"].append({"started": now(), "resumed": True})
            write_json_durable(path, record)
        return self.participant(participant)

    @contextmanager
    def session(self, participant: str, *, resume: bool = False) -> Iterator[Participant]:
        """:meth:`register` (or, with ``resume``, :meth:`resume`) ``participant`` and hold
        their session's lock (:data:`SESSION_LOCK` in their folder) until the block ends: a
        second session of the same person at once (a ``--resume`` in another terminal or
        browser while the first runs) is refused before it records anything, for both would
        paint and answer the same trials. The lock is the operating system's, so a session
        killed mid-way leaves nothing held."""
        folder = self.participant_folder(participant)
        if resume and folder.is_dir():
            with self._session_lock(participant):
                yield self.resume(participant)
            return
        person = self.resume(participant) if resume else self.register(participant)
        with self._session_lock(participant):
            yield person

    @contextmanager
    def _session_lock(self, participant: str) -> Iterator[None]:
        from filelock import FileLock, Timeout

        path = self.participant_folder(participant) / SESSION_LOCK
        lock = FileLock(str(path), timeout=0)
        try:
            lock.acquire()
        except Timeout:
            raise BadArgumentError(
                f"participant {participant}'s session is running in another process ({path} "
                "is held): let it finish, or stop it, then go on with --resume"
            ) from None
        try:
            yield
        finally:
            lock.release()

    def participant(self, participant: str) -> Participant:
        """A registered participant's record, read now."""
        check_participant(participant)
        folder = self.participant_folder(participant)
        path = folder / PARTICIPANT
        if not path.is_file():
            raise BadArgumentError(f"participant {participant} is not registered in {self.folder}")
        record = _read_json(path, PARTICIPANT_FORMAT)
        try:
            trials = [
                Trial(t["n"], t["condition"], t["scenario"], t["seed"], t["practice"], t["folder"])
                for t in record["trials"]
            ]
            return Participant(
                record["id"], record["index"], folder, list(record["order"]), trials, record
            )
        except (KeyError, TypeError) as exc:
            raise ConfigFileError(path, None, f"is damaged ({exc!r})") from None

    def _count_done(self, participant: str) -> int:
        folder = self.participant_folder(participant)
        return sum(
            1 for p in folder.glob("*/recording.json") if not p.parent.name.startswith("practice-")
        )

    # -- what comes next (:mod:`acord_bench.human.study_progress`) --

    def next_trial(self, participant: str) -> Trial | None:
        """The first session of the plan not recorded yet (practice runs of a condition whose
        trials are all recorded are skipped), or None when every trial is."""
        return study_progress.next_trial(self.participant(participant))

    def condition_trials(self, participant: str, condition: str) -> list[Trial]:
        """A condition's scored trials (practice left out), in plan order."""
        return study_progress.condition_trials(self.participant(participant), condition)

    def pending(self, participant: str) -> list[tuple[str, str | None]]:
        """What this person has still to answer, as (section id, condition or None), in the
        order it is asked: consent and demographics first, each condition's sections once its
        trials are recorded, the final sections once every condition's are answered."""
        return study_progress.pending(self.participant(participant), self.questionnaire)

    # -- recording --

    def record_answers(
        self,
        participant: str,
        section_id: str,
        answers: Mapping[str, Any],
        *,
        condition: str | None = None,
        partial: bool = False,
    ) -> dict[str, Any]:
        """Check and write one section's answers at once (atomically); returns them checked.

        An ``after_condition`` section needs ``condition`` (one of the study's); the others
        take none. ``partial=True`` keeps the answers given so far (each checked, the rest
        missing) as a draft, so a session killed mid-section keeps them; the complete
        section replaces its draft. Answers given before are never replaced: a section
        answered already is an error. Consent not given marks the person withdrawn; no other
        section is recorded before the consent section (where the questionnaire has one)."""
        q = self.questionnaire
        section = q.section(section_id)
        if section.when == "after_condition":
            if condition not in self.design.conditions:
                raise BadArgumentError(
                    f"section {section_id!r} is asked after a condition: "
                    f"give one of {list(self.design.conditions)}, got "
                    f"{condition!r}"
                )
        elif condition is not None:
            raise BadArgumentError(
                f"section {section_id!r} is not asked after a condition "
                f"(it is a {section.when} section); give no condition"
            )
        checked = q.check_answers(
            section_id, answers, conditions=self.design.conditions, partial=partial
        )
        with self._locked():
            path = self.participant_folder(participant) / PARTICIPANT
            if not path.is_file():
                raise BadArgumentError(
                    f"participant {participant} is not registered in {self.folder}"
                )
            record = _read_json(path, PARTICIPANT_FORMAT)
            if record.get("withdrawn"):
                raise BadArgumentError(
                    f"participant {participant} withdrew; nothing more is recorded"
                )
            if (
                section.when != "consent"
                and q.sections_when("consent")
                and record.get("consent") is None
            ):
                raise BadArgumentError(
                    f"participant {participant} has not given consent yet: "
                    "the consent form comes before any other answer"
                )
            done = (
                record["conditions"].get(condition, {})
                if condition is not None
                else record["sections"]
            )
            if section_id in done:
                where = f" after {condition}" if condition else ""
                raise BadArgumentError(
                    f"participant {participant} answered section "
                    f"{section_id!r}{where} already (at "
                    f"{done[section_id]['at']}); given answers are never "
                    "replaced"
                )
            key = f"{condition}/{section_id}" if condition is not None else section_id
            stamp = now()
            if partial:
                draft = record["drafts"].setdefault(key, {"answers": {}})
                draft["answers"].update(checked)
                draft["at"] = stamp
            else:
                entry = {"answers": checked, "at": stamp}
                if section.when == "consent":
                    entry["given"] = q.consent_given(checked)
                    record["consent"] = entry
                    if not entry["given"]:
                        record["withdrawn"] = True
                if condition is not None:
                    record["conditions"].setdefault(condition, {})[section_id] = entry
                else:
                    record["sections"][section_id] = entry
                record["drafts"].pop(key, None)
            write_json_durable(path, record)
        return checked

    def record_consent(self, participant: str, answers: Mapping[str, Any]) -> bool:
        """Record the consent section's answers; returns whether consent was given (if not,
        the person is marked withdrawn and nothing more is recorded for them). A
        questionnaire without a consent section records nothing and returns True."""
        sections = self.questionnaire.sections_when("consent")
        if not sections:
            return True
        checked = self.record_answers(participant, sections[0].id, answers)
        return self.questionnaire.consent_given(checked)

    def record_demographics(self, participant: str, answers: Mapping[str, Any]) -> None:
        """Record the demographics section's answers."""
        for s in self.questionnaire.sections_when("demographics"):
            self.record_answers(participant, s.id, answers)

    def record_condition(
        self, participant: str, condition: str, section_id: str, answers: Mapping[str, Any]
    ) -> dict[str, Any]:
        """Record an after-condition section's answers about ``condition``."""
        return self.record_answers(participant, section_id, answers, condition=condition)

    def record_final(
        self, participant: str, section_id: str, answers: Mapping[str, Any]
    ) -> dict[str, Any]:
        """Record a final section's answers (the rankings, the last open questions); when the
        last pending section is answered the participant is marked finished."""
        checked = self.record_answers(participant, section_id, answers)
        self.finish_if_done(participant)
        return checked

    def record_trial(
        self, participant: str, trial: Trial, *, realtime: Mapping[str, Any] | None = None
    ) -> None:
        """Note in the record that ``trial``'s session was recorded (its ``recording.json``
        must exist), when, and (if given) its real-time figures."""
        with self._locked():
            folder = self.participant_folder(participant)
            if not (folder / trial.folder / "recording.json").is_file():
                raise BadArgumentError(
                    f"{folder / trial.folder} holds no recording.json: the session was not recorded"
                )
            path = folder / PARTICIPANT
            record = _read_json(path, PARTICIPANT_FORMAT)
            for t in record["trials"]:
                if t["folder"] == trial.folder:
                    t["recorded"] = now()
                    if realtime:
                        t["realtime"] = dict(realtime)
                    break
            else:
                raise BadArgumentError(f"{trial.folder} is not a session of {participant}'s plan")
            write_json_durable(path, record)

    def withdraw(self, participant: str, reason: str = "") -> None:
        """Mark a participant withdrawn (what they gave is kept; nothing more is recorded)."""
        with self._locked():
            path = self.participant_folder(participant) / PARTICIPANT
            record = _read_json(path, PARTICIPANT_FORMAT)
            record["withdrawn"] = True
            record["withdrawn_at"] = now()
            record["withdrawn_reason"] = str(reason)[:500]
            write_json_durable(path, record)

    def finish_if_done(self, participant: str, *, questions: bool = True) -> bool:
        """Mark the participant finished if every trial is recorded and every section
        answered (``questions=False``: a study run without the questionnaire, the trials
        only); returns whether they are finished."""
        if self.next_trial(participant) is not None or (questions and self.pending(participant)):
            return False
        with self._locked():
            path = self.participant_folder(participant) / PARTICIPANT
            record = _read_json(path, PARTICIPANT_FORMAT)
            if not record.get("finished"):
                record["finished"] = True
                record["finished_at"] = now()
                write_json_durable(path, record)
        return True


__all__ = [
    "PARTICIPANT_RULE",
    "Participant",
    "Registry",
    "StudyDesign",
    "Trial",
    "check_participant",
    "condition_order",
    "now",
    "participant_problem",
    "plan_trials",
    "trial_seed",
    "williams_rows",
    "write_json_durable",
    "PARTICIPANT_MAX",
    "DESIGN_SWITCHES",
    "PARTICIPANT",
    "REGISTRY",
]
