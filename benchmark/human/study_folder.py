"""A study folder as a whole (its participants are :class:`acord_bench.human.registry.Registry`'s):
made with its design and the questionnaire's text in ``registry.json`` (:func:`setup_folder`),
refused when it holds someone else's files, checked against the design it was made with (the
error names the switch that differs), opened with the design and questionnaire it was made with
(:func:`read_folder`), and locked while one process writes (:func:`locked`, a lock file, so a
terminal and a web server never register one index twice)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from acord_bench.errors import BadArgumentError, ConfigFileError
from acord_bench.human.questionnaire import Questionnaire, questionnaire_from_text
from acord_bench.human.study_design import DESIGN_SWITCHES, StudyDesign, now
from acord_bench.human.study_files import (
    FORMAT_VERSION,
    LOCK,
    REGISTRY,
    REGISTRY_FORMAT,
    _read_json,
    write_json_durable,
)
from acord_bench.outputs import MARKER, make_folder, mark_folder


@contextmanager
def locked(folder: Path) -> Iterator[None]:
    """The study folder's lock, held (waiting up to a minute for another process's)."""
    from filelock import FileLock

    with FileLock(str(folder / LOCK), timeout=60):
        yield


def setup_folder(folder: Path, design: StudyDesign, questionnaire: Questionnaire) -> None:
    """Make ``folder`` a study folder of ``design`` and ``questionnaire``, or check that the
    study it holds is of them; a file, or a folder of someone else's files, is refused."""
    make_folder(folder)
    _refuse_foreign(folder)  # before the lock file is made in someone else's folder
    with locked(folder):
        path = folder / REGISTRY
        if path.is_file():
            _check_same(folder, _read_json(path, REGISTRY_FORMAT), design, questionnaire)
            return
        _refuse_foreign(folder)
        mark_folder(folder)
        write_json_durable(
            path,
            {
                "format": REGISTRY_FORMAT,
                "format_version": FORMAT_VERSION,
                "created": now(),
                "design": design.as_dict(),
                "questionnaire": {
                    "name": questionnaire.name,
                    "source": questionnaire.source,
                    "digest": questionnaire.digest,
                    "text": questionnaire.text,
                },
                "participants": [],
            },
        )


def _refuse_foreign(folder: Path) -> None:
    """A folder with files but no registry is someone else's: refused, left as it is."""
    if (folder / REGISTRY).is_file():
        return
    entries = [p.name for p in folder.iterdir() if p.name not in (MARKER, LOCK)]
    if entries:
        shown = ", ".join(sorted(entries)[:4]) + (", ..." if len(entries) > 4 else "")
        raise BadArgumentError(
            f"--out {folder} holds files but no study ({REGISTRY} is missing: "
            f"{shown}); give a new or empty folder, or the folder of the study these "
            "belong to"
        )


def _check_same(
    folder: Path, data: dict[str, Any], design: StudyDesign, questionnaire: Questionnaire
) -> None:
    old = dict(data.get("design") or {})
    old["questionnaire_digest"] = (data.get("questionnaire") or {}).get("digest")
    new = {**design.as_dict(), "questionnaire_digest": questionnaire.digest}
    q_source = (data.get("questionnaire") or {}).get("source")
    for key, switch in DESIGN_SWITCHES.items():
        if old.get(key) != new[key]:
            was, now_given = old.get(key), new[key]
            if key == "questionnaire_digest":
                was, now_given = (
                    f"{q_source} (sha256 {str(was)[:12]})",
                    f"{questionnaire.source} (sha256 {str(now_given)[:12]})",
                )
            raise BadArgumentError(
                f"the study in {folder} was set up with {key.replace('_', ' ')} "
                f"{was!r}, this command gives {now_given!r}: give the {switch} it was "
                "set up with (every participant of a study follows one design), or a new "
                "--out folder for a new study"
            )


def read_folder(folder: Path) -> tuple[StudyDesign, Questionnaire]:
    """An existing study folder's design and questionnaire, as it was made with them."""
    path = folder / REGISTRY
    if not path.is_file():
        raise BadArgumentError(
            f"{folder} holds no study ({REGISTRY} is missing): give the "
            "--out folder of acord-bench study"
        )
    data = _read_json(path, REGISTRY_FORMAT)
    d = data.get("design")
    if not isinstance(d, dict):
        raise ConfigFileError(path, "design", "must be a table (the study's design)")
    try:
        design = StudyDesign(
            tuple(d["conditions"]),
            tuple(d["scenarios"]),
            tuple(d["practice_scenarios"]),
            tuple(d["practice_conditions"]),
            d["protocol"],
            d["seed"],
            d["intent"],
        )
    except (KeyError, TypeError) as exc:
        raise ConfigFileError(path, "design", f"is damaged ({exc!r})") from None
    return design, _stored_questionnaire(path, data)


def _stored_questionnaire(path: Path, data: dict[str, Any]) -> Questionnaire:
    """The questionnaire kept in ``registry.json`` (its text; read as the file it was)."""
    stored = data.get("questionnaire")
    text = stored.get("text") if isinstance(stored, dict) else None
    if not isinstance(text, str):
        raise ConfigFileError(
            path,
            "questionnaire.text",
            "must be the questionnaire's text (every study keeps it): is the file damaged?",
        )
    return questionnaire_from_text(text, f"{path} (questionnaire.text)")


__all__ = ["locked", "read_folder", "setup_folder"]
