"""What a person goes through in the browser: one session (``play --web``), or a whole study
(``study --web``: the consent form, the demographics, every trial of their counterbalanced
plan, the questionnaires after each condition and the final rankings).

The study is kept by the registry (:mod:`acord_bench.human.registry`: ids, orders, seeds,
every answer written as it is given); the forms are drawn from its questionnaire file
(:mod:`acord_bench.human.questionnaire`); every session is the one session loop
(:func:`acord_bench.human.session.play`) with the browser's source and view
(:mod:`acord_bench.human.web.live`), so its ``recording.json`` is the GUI's and replays
through ``acord-bench episode --user``.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from acord_bench.human.session import Session, ended_early, warm_up
from acord_bench.human.web.live import WebLink
from acord_bench.human.web.server import Reply, WebServer
from acord_bench.provenance import Provenance, capture_provenance
from acord_bench.scenarios.inputs import InputKind

#: Where the preset pictures are kept in a study or session folder.
PRESETS_CACHE = ".presets"


def _kind(controller: str) -> InputKind:
    from acord_bench.controllers.registry import make_controller

    return InputKind(make_controller(controller).input_kind)


def serve(server: WebServer, ready: Callable[[str], None] | None) -> None:
    """Start ``server`` if it is not serving yet and hand its link to ``ready``: called once
    what is slow to set up (the controllers, their policies) is done, so the page answers
    at once when the person opens the link."""
    if not server.started:
        url = server.start()
        if ready is not None:
            ready(url)


#: In a participant's folder: their page's link key, so that a page left open through a
#: stop and a ``--resume`` (on the same host and port) reconnects to the resumed session.
KEY_FILE = ".web-key"
_KEY_RULE = re.compile(r"[A-Za-z0-9_-]{16,64}")


def keep_key(server: WebServer, folder: Path, resume: bool) -> None:
    """Before ``server`` starts: on a resume, serve with the key the participant's earlier
    session kept in ``folder`` (their page, still open, reconnects to this one); else keep
    this server's key there (owner-only, as the printed link is the researcher's)."""
    if server.started:
        return
    path = folder / KEY_FILE
    if resume and path.is_file() and not path.is_symlink():
        kept = path.read_text(encoding="ascii", errors="replace").strip()
        if _KEY_RULE.fullmatch(kept):
            server.key = kept
            return
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as out:
        out.write(server.key + "\n")


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def condition_labels(order: Sequence[str]) -> dict[str, str]:
    """Each condition as the person knows it: its input (the terminal study's label) and
    when they used it ("the two sliders (the 2nd way you used)")."""
    from acord_bench.human.study import condition_labels as labels

    names = labels(order)
    return {c: f"{names[c]} (the {_ordinal(i + 1)} way you used)" for i, c in enumerate(order)}


# ---- one session ------------------------------------------------------------------------------


def play_web(
    controller: str,
    scenario: str,
    *,
    out: str | Path,
    server: WebServer,
    protocol: str = "paper",
    seed: int = 0,
    intent: str | None = None,
    speed: float = 1.0,
    participant: str = "",
    heading: str = "",
    pictures: Path | None = None,
    name: str | None = None,
    kind: InputKind | None = None,
    ready: Callable[[str], None] | None = None,
    announce: Callable[[str], None] = print,
    provenance: Provenance | None = None,
) -> tuple[Any, dict[str, Any]]:
    """One live session in the browser, written to ``out`` as ``play`` writes it (paced at
    ``speed``, 1 being real time); returns the session and how well it kept real time (the
    recording's ``realtime``). ``pictures``: where the preset pictures are kept (default
    ``out/.presets``). ``server`` is started here if it is not yet (its link handed to
    ``ready``). ``provenance``: the recording's versions (a study's, taken when it started;
    default: taken as this session starts)."""
    from acord_bench.human.session import play, session_folder

    session_folder(out)  # refused before the link is given, not once the person is there
    warm_up()
    link = WebLink(
        server,
        kind if kind is not None else _kind(controller),
        scenario,
        heading=heading,
        controller=controller,
        pictures=pictures if pictures is not None else Path(out) / PRESETS_CACHE,
    )
    serve(server, ready)
    session = play(
        controller,
        scenario,
        out=out,
        source=link.source,
        protocol=protocol,
        seed=seed,
        intent=intent,
        gui=False,
        speed=speed,
        questions=False,
        participant=participant,
        name=name,
        announce=announce,
        make_view=link.make_view,
        provenance=provenance,
    )
    timing = dict(session.recording.realtime or {})
    # a session that ended early says why, on the page as on the console
    ended = ended_early(session.record.failure if not session.record.success else None)
    finished = {**link.session_screen("finished"), "button": "Continue", "ended": ended}
    server.ask(finished, {"continue"})
    return session, timing


def play_session(
    controller: str,
    scenario: str,
    *,
    out: str | Path,
    server: WebServer,
    announce: Callable[[str], None] = print,
    questionnaire: Any = None,
    **kwargs: Any,
) -> Any:
    """``acord-bench play --web``: one session, then (given a ``questionnaire``: a loaded
    one, a shipped name or a file) its after-condition sections as forms about it, then its
    scores on the page."""
    from acord_bench.human.survey import resolve_questionnaire
    from acord_bench.metrics import METRICS

    q = resolve_questionnaire(questionnaire) if questionnaire is not None else None
    session, timing = play_web(
        controller, scenario, out=out, server=server, announce=announce, **kwargs
    )
    if q is not None:
        ask_forms(server, session, q, heading=str(kwargs.get("heading") or ""))
    scores = session.record.scores
    lines = [
        f"{m.name}: {scores[m.name]:.3f}"
        for m in METRICS
        # a score the episode has none of (NaN: no intent was given) is left out, not "nan"
        if isinstance(scores.get(m.name), (int, float)) and math.isfinite(scores[m.name])
    ]
    server.show(
        {
            "kind": "message",
            "title": "Thank you: the session is recorded",
            "text": f"{_factor(timing)}You may close this page.",
            "lines": lines,
        }
    )
    return session, timing


def ask_forms(
    server: WebServer, session: Session, questionnaire: Any, *, heading: str = ""
) -> None:
    """The questionnaire's after-condition sections as the page's forms, about the session
    just recorded; each section's answers are checked (the page marks what is wrong) and
    kept in its ``recording.json`` once sent (``survey``, as the terminal keeps them)."""
    from acord_bench.human.survey import SurveyKeeper
    from acord_bench.human.terminal_forms import MECHANISMS

    keeper = SurveyKeeper(session.recording, session.out / "recording.json", questionnaire)
    controller = session.recording.controller
    label = MECHANISMS.get(session.recording.input_kind, controller)
    for section in keeper.sections:
        screen = form_screen(
            section,
            conditions=[controller],
            labels={controller: label},
            heading=heading,
            about=label,
        )

        def check(reply: Reply, section_id: str = section.id) -> dict[str, str] | None:
            return item_problems(questionnaire, section_id, reply.data, [controller]) or None

        reply = server.ask(screen, {"submit"}, check=check)
        keeper.keep(section.id, reply.data)
    keeper.finish()


# ---- the study --------------------------------------------------------------------------------


def form_screen(
    section: Any,
    *,
    conditions: Sequence[str],
    labels: Mapping[str, str],
    heading: str,
    about: str = "",
) -> dict[str, Any]:
    """A questionnaire section as the page's form (a ranking lists what it ranks, with the
    labels the person knows the conditions by)."""
    items = []
    for item in section.items:
        entry = item.as_dict()
        if item.kind == "ranking":
            ranked = list(item.options) if item.options else list(conditions)
            entry["ranked"] = [{"value": r, "label": labels.get(r, r)} for r in ranked]
        items.append(entry)
    return {
        "kind": "form",
        "heading": heading,
        "form": {
            "id": section.id,
            "title": section.title,
            "about": about,
            "intro": section.intro,
            "items": items,
        },
        "button": "Continue",
    }


def item_problems(
    questionnaire: Any, section_id: str, answers: Any, conditions: Sequence[str]
) -> dict[str, str]:
    """Every item of the section whose answer is missing or wrong, with what is wrong (the
    page marks them all at once)."""
    from acord_bench.human.questionnaire import AnswerError, check_answer

    section = questionnaire.section(section_id)
    if not isinstance(answers, Mapping):
        return {"": "the form's answers did not arrive as a table: send the form again"}
    out: dict[str, str] = {}
    known = {item.id for item in section.items}
    unknown = sorted(str(k) for k in answers if k not in known)
    if unknown:
        out[""] = f"the form sent answers to items it does not have ({', '.join(unknown)[:200]})"
    for item in section.items:
        try:
            check_answer(section_id, item, answers.get(item.id), conditions)
        except AnswerError as exc:
            out[item.id] = f"This answer {exc.problem}."
    return out


def web_study(
    participant: str,
    design: Any,
    questionnaire: Any,
    *,
    out: str | Path,
    server: WebServer,
    speed: float = 1.0,
    resume: bool = False,
    ready: Callable[[str], None] | None = None,
    announce: Callable[[str], None] = print,
) -> Path:
    """Take one participant through the study in the browser (see the module's docstring);
    returns their folder. ``resume`` goes on with a registered person's unfinished study.
    ``server`` is started once the study is set up, if it is not yet (its link handed to
    ``ready``). Every session's recording names the versions taken as this call starts."""
    from acord_bench.human.registry import Registry
    from acord_bench.human.study import MECHANISMS, _check_sessions

    registry = Registry(out, design, questionnaire)
    provenance = capture_provenance()  # the code every session of this run runs
    with registry.session(participant, resume=resume) as person:
        _check_sessions(registry, participant)
        q = registry.questionnaire
        order = list(person.order)
        kinds = {c: _kind(c) for c in order}
        labels = condition_labels(order)
        conditions = list(design.conditions)
        total = sum(1 for t in person.trials if not t.practice)
        cache = Path(out) / PRESETS_CACHE
        announce(
            f"participant {participant} (number {person.index + 1} of this study): "
            f"conditions {', '.join(order)}"
        )
        keep_key(server, person.folder, resume)
        serve(server, ready)
        last_condition: str | None = None
        while True:
            pending = registry.pending(participant)
            if pending:
                section_id, condition = pending[0]
                section = q.section(section_id)
                about = labels[condition] if condition is not None else ""
                screen = form_screen(
                    section,
                    conditions=conditions,
                    labels=labels,
                    heading=f"Participant {participant}",
                    about=about,
                )
                draft = registry.participant(participant).draft(section_id, condition)
                if draft:  # answers kept from a session that broke off
                    screen["data"] = draft

                def check(reply: Reply, section_id: str = section_id) -> dict[str, str] | None:
                    return item_problems(q, section_id, reply.data, conditions) or None

                reply = server.ask(screen, {"submit"}, check=check)
                if section.when == "consent":
                    if not registry.record_consent(participant, reply.data):
                        server.show(
                            {
                                "kind": "message",
                                "title": "Thank you",
                                "text": "You chose not to take part: nothing more is "
                                "recorded. You may close this page.",
                            }
                        )
                        announce(f"participant {participant} did not consent; withdrawn")
                        return person.folder
                elif section.when == "final":
                    registry.record_final(participant, section_id, reply.data)
                elif condition is not None:
                    registry.record_condition(participant, condition, section_id, reply.data)
                else:
                    registry.record_answers(participant, section_id, reply.data)
                continue
            trial = registry.next_trial(participant)
            if trial is None:
                break
            kind = kinds[trial.condition]
            if trial.condition != last_condition:
                what = "a practice run, then the trials" if trial.practice else "the trials"
                server.ask(
                    {
                        "kind": "message",
                        "heading": f"Participant {participant}",
                        "title": f"Next: {MECHANISMS[kind.value]}",
                        "text": f"{_instructions(kind)}\n\nYou will do {what} with it.",
                        "button": "Continue",
                    },
                    {"continue"},
                )
                last_condition = trial.condition
            what = "Practice" if trial.practice else f"Trial {trial.n} of {total}"
            heading = f"Participant {participant} \u00b7 {what} \u00b7 {MECHANISMS[kind.value]}"
            announce(f"{what.lower()}: {trial.condition} on {trial.scenario} (seed {trial.seed})")
            where = person.folder / trial.folder
            if (where / "recording.json").is_file():  # recorded, but not noted in the record
                registry.record_trial(participant, trial)
                continue
            _, timing = play_web(
                trial.condition,
                trial.scenario,
                out=where,
                server=server,
                protocol=design.protocol,
                seed=trial.seed,
                intent=design.intent,
                speed=speed,
                participant=participant,
                heading=heading,
                pictures=cache,
                kind=kind,
                announce=announce,
                provenance=provenance,
            )
            registry.record_trial(participant, trial, realtime=timing)
        registry.finish_if_done(participant)
        server.show(
            {
                "kind": "message",
                "heading": f"Participant {participant}",
                "title": "Thank you!",
                "text": "The study is finished and everything is recorded. You may close this "
                "page.",
            }
        )
        return person.folder


def _factor(timing: Mapping[str, Any]) -> str:
    factor = timing.get("factor")
    return f"It ran at {factor:.2f} x real time. " if isinstance(factor, (int, float)) else ""


def _instructions(kind: InputKind) -> str:
    from acord_bench.human.web.live import INSTRUCTIONS

    return INSTRUCTIONS[kind]


__all__ = [
    "PRESETS_CACHE",
    "ask_forms",
    "condition_labels",
    "form_screen",
    "item_problems",
    "play_session",
    "play_web",
    "web_study",
]
