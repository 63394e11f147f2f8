"""``acord-bench study``: one participant through every condition in a counterbalanced order,
in the terminal and the PyBullet GUI.

The study folder's **registry** (:mod:`acord_bench.human.registry`) holds the design and the
participants: it refuses a reused id (``resume=True``, ``--resume``, goes on with that
person's unfinished session instead, keeping everything they gave), gives each person their
condition order (a balanced Latin square by registration index, so any ids are balanced),
a seed per trial and per practice run, and writes every answer the moment it is given.

A session runs: the consent form (no consent: the person is withdrawn and nothing else
runs) and the background questions, then per condition a practice run (on a practice shape,
never a trial's, with its own seed), one trial per scenario (in the order given: the paper
painted the house, then the heart), and the after-condition questionnaire; at the end the
final rankings and open questions. The questionnaire is a data file
(:mod:`acord_bench.human.questionnaire`, ``--questionnaire``; default the paper's).
Everything goes in ``DIR/``: ``registry.json`` (with the questionnaire's text) and, per
participant, ``<participant>/participant.json`` and one folder per session
(``practice-<controller>/``, ``<NN>-<controller>-<scenario>/``, each with its
``recording.json``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from acord_bench.errors import BadArgumentError
from acord_bench.human.questionnaire import Questionnaire, load_questionnaire
from acord_bench.human.registry import (
    PARTICIPANT,
    PARTICIPANT_RULE,
    Registry,
    StudyDesign,
    Trial,
    check_participant,
    condition_order,
    participant_problem,
    williams_rows,
)
from acord_bench.human.session import check_speed, play
from acord_bench.human.sources import InputSource
from acord_bench.human.terminal_forms import MECHANISMS, InputEnded, ask_section
from acord_bench.outputs import MARKER
from acord_bench.provenance import Provenance, capture_provenance

#: Practice shapes, in the order one is picked when none is given (never a trial's shape).
PRACTICE_SHAPES = ("wave", "zigzag", "triangle")


def check_conditions(
    controllers: Sequence[str],
    scenarios: Sequence[str],
    protocol: str,
    intent: str | None,
    seed: int,
) -> None:
    """Every name resolves, none is given twice, the seed is one: checked before any folder
    is made, so a typo never leaves half a study behind."""
    from acord_bench.controllers.registry import controller_class
    from acord_bench.protocol import load_protocol
    from acord_bench.scenarios.shapes import load_scenario
    from acord_bench.scenarios.users import load_intent

    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise BadArgumentError(f"--seed must be a whole number, 0 or more, got {seed!r}")
    for what, names in (("--controllers", controllers), ("--scenarios", scenarios)):
        if not names:
            raise BadArgumentError(f"{what} names none; a study needs at least one")
        twice = sorted({n for n in names if list(names).count(n) > 1})
        if twice:
            raise BadArgumentError(f"{what} names {twice[0]!r} twice; give each once")
    stems: dict[str, str] = {}
    for scenario in scenarios:
        stem = Path(scenario).stem
        if stem in stems:
            raise BadArgumentError(
                f"--scenarios {stems[stem]!r} and {scenario!r} share the name "
                f"{stem!r}, which the trials' folders and the report tell "
                "them apart by: rename one file"
            )
        stems[stem] = scenario
    for controller in controllers:
        controller_class(controller)
    for scenario in scenarios:
        load_scenario(scenario)
    load_protocol(protocol)
    if intent:
        load_intent(intent)


def study_design(
    controllers: Sequence[str],
    scenarios: Sequence[str],
    practice_scenarios: Sequence[str] | None = None,
    *,
    practice: bool = True,
    protocol: str = "paper",
    seed: int = 0,
    intent: str | None = None,
) -> StudyDesign:
    """The registry's design from the command's switches, every name checked first. Every
    condition gets a practice run unless ``practice`` is off; without ``practice_scenarios``
    practice paints the first of :data:`PRACTICE_SHAPES` that is no trial's shape."""
    shapes = list(practice_scenarios or ())
    if practice and not shapes:
        stems = {Path(s).stem for s in scenarios}
        free = [s for s in PRACTICE_SHAPES if s not in stems]
        if not free:
            raise BadArgumentError(
                "every practice shape is a trial's: give --practice-scenarios, or --no-practice"
            )
        shapes = free[:1]
    trial_stems = {Path(s).stem for s in scenarios}
    for shape in shapes:
        if Path(shape).stem in trial_stems:
            raise BadArgumentError(
                f"practice scenario {shape!r} is a trial's shape; practice "
                "runs on a shape of its own (give another "
                "--practice-scenarios)"
            )
    check_conditions(controllers, [*scenarios, *shapes], protocol, intent, seed)
    return StudyDesign(
        tuple(controllers),
        tuple(scenarios),
        tuple(shapes) if practice else (),
        tuple(controllers) if practice else (),
        protocol,
        seed,
        intent,
    )


def condition_labels(conditions: Sequence[str]) -> dict[str, str]:
    """What a person calls each condition: its input mechanism (with the controller's name
    where two share one)."""
    from acord_bench.controllers.registry import controller_class

    kinds = {}
    for c in conditions:
        kind = getattr(controller_class(c), "input_kind", "none")
        kinds[c] = str(getattr(kind, "value", kind))
    labels = {}
    for c, kind in kinds.items():
        label = MECHANISMS.get(kind, kind)
        labels[c] = label if list(kinds.values()).count(kind) == 1 else f"{label} ({c})"
    return labels


# ---- the study --------------------------------------------------------------------------------


def run_study(
    participant: str,
    controllers: Sequence[str],
    scenarios: Sequence[str],
    *,
    out: str | Path,
    make_source: Callable[[str], InputSource | None],
    protocol: str = "paper",
    seed: int = 0,
    intent: str | None = "return",
    gui: bool = True,
    speed: float = 1.0,
    questions: bool = True,
    practice: bool = True,
    practice_scenarios: Sequence[str] | None = None,
    questionnaire: str | Path | Questionnaire = "paper",
    resume: bool = False,
    stdin: TextIO | None = None,
    stdout: TextIO | None = None,
    announce: Callable[[str], None] = print,
) -> Path:
    """Run one participant's study (``resume``: go on with their unfinished one); returns
    their folder. ``questions=False`` asks nothing (a scripted run; the trials only). Every
    session's recording names the versions taken as this call starts."""
    check_participant(participant)
    check_speed(speed)
    design = study_design(
        controllers,
        scenarios,
        practice_scenarios,
        practice=practice,
        protocol=protocol,
        seed=seed,
        intent=intent,
    )
    q = (
        questionnaire
        if isinstance(questionnaire, Questionnaire)
        else load_questionnaire(questionnaire)
    )
    registry = Registry(out, design, q, create=not resume)
    provenance = capture_provenance()  # the code every session of this run runs
    with registry.session(participant, resume=resume) as person:
        _check_sessions(registry, participant)
        labels = condition_labels(design.conditions)
        conditions = list(design.conditions)
        announce(
            f"participant {participant} (number {person.index + 1} of this study): "
            f"conditions {', '.join(person.order)}; scenarios {', '.join(design.scenarios)}"
        )

        def ask(section_id: str, condition: str | None) -> None:
            section = q.section(section_id)
            p = registry.participant(participant)

            def save(one: dict[str, Any]) -> None:
                registry.record_answers(
                    participant, section_id, one, condition=condition, partial=True
                )

            answers = ask_section(
                section,
                conditions,
                labels,
                given=p.draft(section_id, condition),
                save=save,
                stdin=stdin,
                stdout=stdout,
                about=labels[condition] if condition else "",
            )
            if section.when == "consent":
                registry.record_consent(participant, answers)
            elif section.when == "final":
                registry.record_final(participant, section_id, answers)
            else:
                registry.record_answers(participant, section_id, answers, condition=condition)

        while True:
            if questions:
                pending = registry.pending(participant)
                if pending:
                    ask(*pending[0])
                    if registry.participant(participant).withdrawn:
                        announce(
                            f"participant {participant} did not consent: withdrawn, nothing "
                            "more is run or recorded"
                        )
                        return person.folder
                    continue
            trial = registry.next_trial(participant)
            if trial is None:
                break
            _run_trial(
                registry,
                participant,
                trial,
                make_source,
                gui=gui,
                speed=speed,
                announce=announce,
                provenance=provenance,
            )
        registry.finish_if_done(participant, questions=questions)
        return person.folder


def _run_trial(
    registry: Registry,
    participant: str,
    trial: Trial,
    make_source: Callable[[str], InputSource | None],
    *,
    gui: bool,
    speed: float,
    announce: Callable[[str], None],
    provenance: Provenance,
) -> None:
    design = registry.design
    where = registry.participant_folder(participant) / trial.folder
    what = "practice" if trial.practice else f"trial {trial.n}"
    if (where / "recording.json").is_file():  # recorded, not yet noted in the record
        registry.record_trial(participant, trial)
        return
    announce(f"{what}: {trial.condition} on {trial.scenario} (seed {trial.seed})")
    session = play(
        trial.condition,
        trial.scenario,
        out=where,
        source=make_source(trial.condition),
        protocol=design.protocol,
        seed=trial.seed,
        intent=design.intent,
        gui=gui,
        speed=speed,
        questions=False,
        participant=participant,
        announce=announce,
        provenance=provenance,
    )
    timing = getattr(session.recording, "realtime", None)
    registry.record_trial(
        participant, trial, realtime=timing if isinstance(timing, Mapping) else None
    )


def _check_sessions(registry: Registry, participant: str) -> None:
    """A resumed participant's folder holds only sessions of their plan, each recorded one
    the session its folder's name says (a foreign or copied folder stops the resume)."""
    from acord_bench.scenarios.recorded_user import load_recording

    person = registry.participant(participant)
    planned = {t.folder: t for t in person.trials}
    for entry in sorted(person.folder.iterdir()):
        if entry.name in (PARTICIPANT, MARKER) or entry.name.startswith("."):
            continue
        trial = planned.get(entry.name)
        if trial is None:
            raise BadArgumentError(
                f"{entry} is not a session of {participant}'s plan; it is left as it is: "
                "move it out of the study folder, or give a new --participant id"
            )
        rec_path = entry / "recording.json"
        if not rec_path.is_file():
            continue
        rec = load_recording(rec_path)
        got = (rec.controller, rec.scenario, rec.seed, rec.protocol, rec.participant)
        want = (trial.condition, trial.scenario, trial.seed, registry.design.protocol, participant)
        if got != want:
            raise BadArgumentError(
                f"{rec_path} is {rec.participant or 'someone'}'s {rec.controller} on "
                f"{rec.scenario} (seed {rec.seed}, protocol {rec.protocol}), not the session "
                f"{participant}'s plan puts there; it is left as it is: move it out, or give "
                "a new --participant id"
            )


__all__ = [
    "MECHANISMS",
    "PARTICIPANT_RULE",
    "InputEnded",
    "PRACTICE_SHAPES",
    "ask_section",
    "check_conditions",
    "check_participant",
    "condition_labels",
    "condition_order",
    "participant_problem",
    "run_study",
    "study_design",
    "williams_rows",
]
