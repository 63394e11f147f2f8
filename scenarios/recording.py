"""A recording (:class:`Recording`): what a person gave a controller in one ``play`` session,
step by step, with where and when it was made; read with :func:`load_recording` (checked
against :class:`~acord_bench.scenarios.recording_schema.RecordingFile`, every problem naming
the file and the field) and written with :meth:`Recording.save` (checked against the same
schema first, so nothing ``play`` writes is unreadable)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench import tomlfile
from acord_bench.errors import ConfigFileError
from acord_bench.scenarios.json_files import read_json, write_json_atomic
from acord_bench.scenarios.recording_schema import (
    RECORDING_FORMAT,
    RECORDING_VERSION,
    RecordingFile,
)

_FIELDS = (
    "name",
    "participant",
    "controller",
    "input_kind",
    "scenario",
    "scenario_digest",
    "protocol",
    "protocol_definition",
    "seed",
    "control_dt",
    "menu_choice",
    "intent",
    "source",
    "versions",
    "scores",
    "questionnaire",
    "survey",
    "extra",
    "t",
    "progress",
    "inputs",
    "started_at",
    "wall_t",
    "menu_wall_t",
    "realtime",
)


@dataclass
class Recording:
    """One person's session with one controller: the inputs over time and over the path."""

    controller: str
    input_kind: str
    scenario: str
    protocol: str
    seed: int
    control_dt: float
    t: list[float] = field(default_factory=list)
    progress: list[float] = field(default_factory=list)
    inputs: list[list[float] | None] = field(default_factory=list)
    menu_choice: int | None = None
    name: str = "recording"
    participant: str = ""
    intent: str | None = None
    source: str = ""  #: the input source the person used (gui-sliders, keyboard, gamepad, ...)
    versions: dict[str, Any] = field(default_factory=dict)
    scores: dict[str, Any] = field(default_factory=dict)
    #: the 7-point answers of versions 1-2 (:data:`LEGACY_ITEMS`); empty from version 3
    questionnaire: dict[str, Any] = field(default_factory=dict)
    #: the questionnaire file's after-condition answers (:class:`SurveyTable`), or None
    survey: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    #: :func:`scenario_digest` of the scenario it was made on (None in early recordings)
    scenario_digest: str | None = None
    #: ``Protocol.as_dict()`` of the protocol it was made under (None in early recordings)
    protocol_definition: dict[str, Any] | None = None
    #: the wall clock (None in recordings before version 2): the session's start (ISO 8601),
    #: each step's input's wall-clock seconds from it, the menu pick's
    started_at: str | None = None
    wall_t: list[float] | None = None
    menu_wall_t: float | None = None
    #: how well the session kept real time (``RealTimeSummary.as_dict()``; None before 2)
    realtime: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"format": RECORDING_FORMAT, "format_version": RECORDING_VERSION}
        for key in _FIELDS:
            out[key] = getattr(self, key)
        return out

    def save(self, path: str | Path) -> Path:
        """Write it (atomically), after checking it against the schema it is read with."""
        from acord_bench.jsonable import to_jsonable

        data = to_jsonable(self.as_dict())
        tomlfile.validate(RecordingFile, data, str(path))
        return write_json_atomic(path, data)

    def input_array(self) -> np.ndarray:
        """The inputs as an (N, 2) array (NaN where there was none)."""
        return np.array(
            [[math.nan, math.nan] if u is None else u for u in self.inputs], dtype=float
        ).reshape(-1, 2)


def is_recording_file(path: str | Path) -> bool:
    """Whether ``path`` is to be read as a recording: any ``.json`` file (user files are
    TOML), so a broken recording gets the recording's error, not the TOML reader's."""
    p = Path(path)
    return p.suffix.lower() == ".json" and p.is_file()


def load_recording(path: str | Path) -> Recording:
    """A recording file, checked against :class:`RecordingFile`; every problem names the file
    and the field."""
    source = str(path)
    raw = read_json(path)
    if not isinstance(raw, dict):
        raise ConfigFileError(
            source, None, "must be a JSON object (a recording written by acord-bench play)"
        )
    if raw.get("format") != RECORDING_FORMAT:
        raise ConfigFileError(
            source,
            "format",
            f"must be {RECORDING_FORMAT!r} (a recording "
            f"written by acord-bench play), got "
            f"{raw.get('format')!r}",
        )
    version = raw.get("format_version")
    if isinstance(version, int) and not isinstance(version, bool) and version > RECORDING_VERSION:
        raise ConfigFileError(
            source,
            "format_version",
            f"{version} is newer than this acord-bench reads "
            f"({RECORDING_VERSION}): upgrade acord-bench",
        )
    data = tomlfile.validate(RecordingFile, raw, source)
    values = data.model_dump(exclude={"format", "format_version"})
    values["extra"] = {k: v for k, v in values["extra"].items() if v is not None}
    return Recording(**values)
