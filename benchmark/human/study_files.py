"""The study folder's files: every write durable and atomic (:func:`write_json_durable`: a
temporary file, flushed to disk, then renamed over the old one), each file read back with its
format checked, and a participant's record as read from ``participant.json``
(:class:`Participant`). The folder itself is :class:`acord_bench.human.registry.Registry`'s.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from acord_bench.errors import ConfigFileError
from acord_bench.human.study_design import Trial
from acord_bench.outputs import write_text_atomic

REGISTRY = "registry.json"
PARTICIPANT = "participant.json"
LOCK = ".registry.lock"
#: In a participant's folder: held while one of their sessions runs (Registry.session).
SESSION_LOCK = ".session.lock"
REGISTRY_FORMAT = "acord-bench-study-registry"
PARTICIPANT_FORMAT = "acord-bench-participant"
FORMAT_VERSION = 1


def write_json_durable(path: Path, data: Any) -> Path:
    """``data`` as strict JSON at ``path``, whole or not at all, readable by its owner only:
    written to a temporary file beside it, flushed to disk, renamed over it, and the rename
    flushed (a killed process or a power cut leaves the old file or the new one, never half
    of one): :func:`acord_bench.outputs.write_text_atomic`, ``durable``."""
    text = json.dumps(data, indent=1, allow_nan=False, ensure_ascii=False) + "\n"
    return write_text_atomic(path, text, private=True, durable=True)


def _read_json(path: Path, fmt: str) -> dict[str, Any]:
    from acord_bench.scenarios.recorded_user import read_json

    data = read_json(path, what="study")
    if not isinstance(data, dict) or data.get("format") != fmt:
        raise ConfigFileError(
            path,
            "format",
            f"must be {fmt!r} (a file acord-bench study writes); this is not one: was it replaced?",
        )
    version = data.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version > FORMAT_VERSION:
        raise ConfigFileError(
            path,
            "format_version",
            f"{version!r} is not one this acord-bench reads ({FORMAT_VERSION}): upgrade it",
        )
    return data


@dataclass
class Participant:
    """A participant's record (``participant.json``) as read: plain data, see
    :meth:`Registry.participant`."""

    id: str
    index: int
    folder: Path
    order: list[str]
    trials: list[Trial]
    record: dict[str, Any] = field(repr=False)

    @property
    def consent(self) -> dict[str, Any] | None:
        """``{"answers", "given", "at"}`` once consent was asked, else None."""
        return self.record.get("consent")

    @property
    def finished(self) -> bool:
        return bool(self.record.get("finished"))

    @property
    def withdrawn(self) -> bool:
        return bool(self.record.get("withdrawn"))

    def trial_done(self, trial: Trial) -> bool:
        """Whether ``trial``'s session was recorded (its ``recording.json`` exists)."""
        return (self.folder / trial.folder / "recording.json").is_file()

    def answers(self, section_id: str, condition: str | None = None) -> dict[str, Any] | None:
        """The checked answers of a section (after ``condition`` for an after-condition
        section), or None if not given yet."""
        if condition is None:
            entry = self.record.get("sections", {}).get(section_id)
        else:
            entry = self.record.get("conditions", {}).get(condition, {}).get(section_id)
        return None if entry is None else dict(entry["answers"])

    def draft(self, section_id: str, condition: str | None = None) -> dict[str, Any]:
        """Answers given so far to a section not yet complete (see ``partial``)."""
        key = f"{condition}/{section_id}" if condition is not None else section_id
        return dict(self.record.get("drafts", {}).get(key, {}).get("answers", {}))
