"""``acord-bench study``: one participant through every condition in a counterbalanced order.

The order of the conditions (controllers) is a row of a balanced Latin square (Williams
design: every condition comes first equally often and follows every other equally often;
an odd number of conditions takes two squares, 2n rows) chosen by the participant's number;
the scenarios' order rotates with it. Each condition starts with a practice run (its first
scenario, not scored in the report), then one trial per scenario, then the questionnaire
(optional). Everything goes in ``DIR/<participant>/``: ``practice-<controller>/``,
``<NN>-<controller>-<scenario>/`` (a session's files and ``recording.json``, the
questionnaire's answers in each of that condition's recordings) and ``study.json``.

A participant id names a folder, so it is a safe name (:func:`check_participant`). A
person's study data is never replaced: an id that already has a folder is refused, and
``resume=True`` (``--resume``) runs only that person's unfinished trials, with the settings
the study was started with (``study.json`` holds them from the start), never touching a
finished one (a trial is finished once its ``recording.json`` is written; it is written
whole or not at all).
"""

from __future__ import annotations

import re
import string
import unicodedata
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from acord_bench.errors import BadArgumentError
from acord_bench.human.session import ask_questions, check_speed, play
from acord_bench.human.sources import InputSource
from acord_bench.outputs import MARKER, inside, safe_stem
from acord_bench.scenarios.recorded_user import load_recording, read_json, write_json_atomic

#: The longest participant id (it is a folder name).
PARTICIPANT_MAX = 64
_ID_CHARS = frozenset(string.ascii_letters + string.digits + "._-")
PARTICIPANT_RULE = (f"1 to {PARTICIPANT_MAX} of the letters A-Z and a-z, the digits 0-9, '-', "
                    "'_' and '.', starting with a letter or a digit (it names the "
                    "participant's folder), e.g. P07")
STUDY_LOG = "study.json"
#: study.json's settings and the switch that sets each (a resume must repeat them).
SETTINGS = {"order": "--controllers", "scenarios": "--scenarios", "protocol": "--protocol",
            "seed": "--seed", "intent": "--intent", "practice": "--no-practice"}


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
        return f"it holds {_describe(bad)}"
    if participant[0] in "._-":  # ".", "..", hidden folders, and ids that read as options
        return f"it starts with {participant[0]!r}"
    return ""


def _describe(ch: str) -> str:
    name = unicodedata.name(ch, "")
    return f"{ch!r} (U+{ord(ch):04X}{' ' + name if name else ''})"


def check_participant(participant: str) -> str:
    """``participant`` if it is a safe id, else a :class:`BadArgumentError` saying what is."""
    problem = participant_problem(participant)
    if problem:
        shown = repr(participant)
        shown = shown if len(shown) <= 80 else shown[:77] + "..."
        raise BadArgumentError(f"participant id {shown} is not allowed: {problem}; an id is "
                               f"{PARTICIPANT_RULE}")
    return participant


def participant_number(participant: str) -> int:
    """The number in a participant id (``P07`` -> 7), or a stable hash of it."""
    digits = re.findall(r"\d+", participant)
    return int(digits[-1]) if digits else zlib.crc32(participant.encode())


def williams_rows(n: int) -> list[list[int]]:
    """A balanced Latin square over ``n`` conditions (2n rows when n is odd)."""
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


def condition_order(conditions: Sequence[str], participant: str) -> list[str]:
    rows = williams_rows(len(conditions))
    row = rows[participant_number(participant) % len(rows)]
    return [conditions[i] for i in row]


def scenario_order(scenarios: Sequence[str], participant: str) -> list[str]:
    k = participant_number(participant) % max(1, len(scenarios))
    return list(scenarios[k:]) + list(scenarios[:k])


def practice_folder(controller: str) -> str:
    return f"practice-{safe_stem(controller)}"


def trial_folder(n: int, controller: str, scenario: str) -> str:
    return f"{n:02d}-{safe_stem(controller)}-{safe_stem(Path(scenario).stem)}"


def check_conditions(controllers: Sequence[str], scenarios: Sequence[str], protocol: str,
                     intent: str | None, seed: int) -> None:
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
            raise BadArgumentError(f"--scenarios {stems[stem]!r} and {scenario!r} share the name "
                                   f"{stem!r}, which the trials' folders and the report tell "
                                   "them apart by: rename one file")
        stems[stem] = scenario
    for controller in controllers:
        controller_class(controller)
    for scenario in scenarios:
        load_scenario(scenario)
    load_protocol(protocol)
    if intent:
        load_intent(intent)


def study_plan(participant: str, controllers: Sequence[str], scenarios: Sequence[str], *,
               protocol: str, seed: int, intent: str | None, practice: bool) -> dict[str, Any]:
    """study.json's settings: what decides every trial (a resume must match them)."""
    return {"participant": participant, "order": condition_order(list(controllers), participant),
            "scenarios": scenario_order(list(scenarios), participant), "protocol": protocol,
            "seed": seed, "intent": intent, "practice": practice}


def _planned_folders(plan: dict[str, Any]) -> dict[str, tuple[str, str, int]]:
    """Folder name -> (controller, scenario, seed) of every session the plan holds."""
    out: dict[str, tuple[str, str, int]] = {}
    n = 0
    for controller in plan["order"]:
        if plan["practice"]:
            out[practice_folder(controller)] = (controller, plan["scenarios"][0],
                                                plan["seed"] + 1000)
        for scenario in plan["scenarios"]:
            n += 1
            out[trial_folder(n, controller, scenario)] = (controller, scenario, plan["seed"])
    return out


def _finished(where: Path) -> bool:
    return (where / "recording.json").is_file()


def _count_finished(folder: Path) -> int:
    return sum(1 for rec in folder.glob("*/recording.json")
               if not rec.parent.name.startswith("practice-"))


def _new_log(folder: Path, plan: dict[str, Any]) -> dict[str, Any]:
    participant = plan["participant"]
    if folder.exists() or folder.is_symlink():
        done = _count_finished(folder) if folder.is_dir() else 0
        raise BadArgumentError(
            f"participant {participant} already has study data in {folder} ({done} trial(s) "
            f"finished); a person's study data is never replaced: give a new --participant "
            f"id, or add --resume to run only {participant}'s unfinished trials (finished ones "
            "are kept as they are)")
    try:
        folder.mkdir(parents=True)
    except FileExistsError:  # made between the check and now: someone else's run
        raise BadArgumentError(f"{folder} appeared while this study started: is another "
                               f"study of {participant} running?") from None
    except OSError as exc:
        raise BadArgumentError(f"cannot create {folder}: {exc.strerror or exc}; choose another "
                               "--out") from None
    return {**plan, "trials": [], "questionnaire": {}, "finished": False}


def _resume_log(folder: Path, plan: dict[str, Any]) -> dict[str, Any]:
    participant = plan["participant"]
    if folder.is_symlink() or not folder.is_dir():
        raise BadArgumentError(f"participant {participant} has no study in {folder} to resume: "
                               "start it without --resume")
    log: dict[str, Any] = {**plan, "trials": [], "questionnaire": {}, "finished": False}
    path = folder / STUDY_LOG
    if path.exists():
        old = read_json(path, what="study log")
        if not isinstance(old, dict):
            raise BadArgumentError(f"{path} is not a study log (a JSON object); it was not "
                                   "written by acord-bench study")
        for key, switch in SETTINGS.items():
            if key in old and old[key] != plan[key]:
                raise BadArgumentError(
                    f"participant {participant}'s study was started with {key} {old[key]!r}, "
                    f"this command gives {plan[key]!r}: resume with the {switch} it was "
                    "started with")
        trials = old.get("trials")
        log["trials"] = list(trials) if isinstance(trials, list) else []
        answers = old.get("questionnaire")
        log["questionnaire"] = dict(answers) if isinstance(answers, dict) else {}
    planned = _planned_folders(plan)
    for entry in sorted(folder.iterdir()):
        if entry.name in (STUDY_LOG, MARKER) or entry.name.startswith(f".{STUDY_LOG}."):
            continue
        if entry.name not in planned:
            raise BadArgumentError(
                f"{entry} is not a session of this study's plan (the conditions and scenarios "
                f"given): resume with the {', '.join(SETTINGS.values())} the study was started "
                "with")
        if _finished(entry):
            _check_finished(entry, planned[entry.name], plan)
    return log


def _check_finished(where: Path, expected: tuple[str, str, int], plan: dict[str, Any]) -> None:
    """A finished session of a resumed study must be the one its folder's name says."""
    rec = load_recording(where / "recording.json")
    controller, scenario, seed = expected
    got = (rec.controller, rec.scenario, rec.seed, rec.protocol, rec.participant)
    want = (controller, scenario, seed, plan["protocol"], plan["participant"])
    if got != want:
        raise BadArgumentError(
            f"{where / 'recording.json'} is {rec.participant or 'someone'}'s {rec.controller} on "
            f"{rec.scenario} (seed {rec.seed}, protocol {rec.protocol}), not the session this "
            "study's plan puts there; it is left as it is: resume with the switches the study "
            "was started with, or give a new --participant id")


def run_study(participant: str, controllers: Sequence[str], scenarios: Sequence[str], *,
              out: str | Path, make_source: Callable[[str], InputSource | None],
              protocol: str = "paper", seed: int = 0, intent: str | None = "return",
              gui: bool = True, speed: float = 1.0, questions: bool = True,
              practice: bool = True, resume: bool = False, stdin: TextIO | None = None,
              announce: Callable[[str], None] = print) -> Path:
    """Run one participant's study (or, with ``resume``, its unfinished trials); returns
    their folder."""
    check_participant(participant)
    check_speed(speed)
    check_conditions(controllers, scenarios, protocol, intent, seed)
    folder = inside(Path(out), participant)  # the id is one safe name; this says so again
    plan = study_plan(participant, controllers, scenarios, protocol=protocol, seed=seed,
                      intent=intent, practice=practice)
    log = _resume_log(folder, plan) if resume else _new_log(folder, plan)
    write_json_atomic(folder / STUDY_LOG, log)
    order, shapes = plan["order"], plan["scenarios"]
    announce(f"participant {participant}: conditions {', '.join(order)}; "
             f"scenarios {', '.join(shapes)}")

    def session(where: Path, controller: str, scenario: str, seed: int, what: str) -> None:
        if _finished(where):
            announce(f"{what}: {controller} on {scenario}: finished before, kept")
            return
        announce(f"{what}: {controller} on {scenario}")
        play(controller, scenario, out=where, source=make_source(controller),
             protocol=protocol, seed=seed, intent=intent, gui=gui, speed=speed,
             questions=False, participant=participant, announce=announce)

    n = 0
    for controller in order:
        trial_dirs = [(folder / trial_folder(n + i + 1, controller, s), s)
                      for i, s in enumerate(shapes)]
        if practice and not all(_finished(where) for where, _ in trial_dirs):
            session(folder / practice_folder(controller), controller, shapes[0], seed + 1000,
                    "practice")
        for where, scenario in trial_dirs:
            n += 1
            session(where, controller, scenario, seed, f"trial {n}")
            if not any(t.get("folder") == where.name for t in log["trials"]
                       if isinstance(t, dict)):
                log["trials"].append({"n": n, "controller": controller, "scenario": scenario,
                                      "folder": where.name})
            write_json_atomic(folder / STUDY_LOG, log)
        if controller in log["questionnaire"]:
            continue  # answered before this resume
        answers = ask_questions(stdin) if questions else {}
        for where, _ in trial_dirs:
            rec = load_recording(where / "recording.json")
            rec.questionnaire = dict(answers)
            rec.save(where / "recording.json")
        log["questionnaire"][controller] = answers
        write_json_atomic(folder / STUDY_LOG, log)
    log["finished"] = True
    write_json_atomic(folder / STUDY_LOG, log)
    return folder


__all__ = ["PARTICIPANT_RULE", "check_conditions", "check_participant", "condition_order",
           "participant_number", "participant_problem", "run_study", "scenario_order",
           "study_plan", "williams_rows"]
