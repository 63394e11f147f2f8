"""Users whose input comes from a person: live (through an input source) or recorded.

A **recording** (``recording.json``, written by ``acord-bench play``) holds what a person gave
a controller, step by step: the menu pick, the input at every control step (with the time
and the path progress it was given at), the scenario, controller, protocol, seed and
versions of the session, its wall clock, and the person's answers to the questionnaire asked
after it (``survey``; none of it is an input of the replay). :class:`RecordedUser` replays
it **open loop by time step**: step ``i`` of the replay gets the input of step ``i`` of the
session, whatever the replay shows. With the same controller, scenario, seed and protocol
the replay is the live session again, score for score.

The file's one schema is :class:`RecordingFile` (strict types, finite numbers, no unknown
fields, step times ``i * control_dt``, progress in 0..1 and never going back, inputs in the
device's range); every problem is a :class:`~acord_bench.errors.ConfigFileError` naming the
file and the field (``inputs[12][0]``). :meth:`Recording.save` checks against the same
schema before it writes, so nothing ``play`` writes is unreadable.

A recording replays only on the **scenario and protocol it was recorded on**
(:meth:`RecordedUser.check_episode`): the person's inputs answer what they saw on that shape
under that painting policy, so on another one they are not that person's session. Other
seeds and other controllers of the same input kind may replay it (a sweep's seeds; a
controller compared on the same inputs).

:class:`InputUser` is what the live user and the recorded one share: the device effort and
the comparable input counts, computed from the inputs alone (so the live session and its
replay count them alike), and the intent the person was asked to paint (if any).

Recordings load through :func:`acord_bench.scenarios.users.load_user` like any user file
(a ``.json`` path), so ``acord-bench episode --user rec.json`` and
``acord-bench run --users rec.json`` run them beside the simulated users.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tempfile
import unicodedata
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, Strict, model_validator

from acord_bench import tomlfile
from acord_bench.errors import AcordBenchError, ConfigFileError
from acord_bench.scenarios.inputs import InputKind
from acord_bench.scenarios.intents import Intent
from acord_bench.scenarios.perception import Seen

#: The ``format`` field of a recording file.
RECORDING_FORMAT = "acord-bench-recording"
#: 2 added the wall clock (``started_at``, ``wall_t``, ``menu_wall_t``) and ``realtime``;
#: 3 the questionnaire file's answers (``survey``; the 7-point ``questionnaire`` of versions
#: 1-2 stays readable). Older files (without them) still read.
RECORDING_VERSION = 3
READS_VERSIONS = (1, 2, 3)
#: A joystick deflection below this is the hand at rest (as the metrics read it).
JOYSTICK_REST = 0.05
SLIDER_REST = 1e-4
#: No recording is near this large (a 10-minute session is about 1 MB); a bigger file is not
#: one, and reading it whole would only exhaust memory.
MAX_FILE_BYTES = 256 * 1024 * 1024
#: The longest text a recording's name-like fields may hold (a scenario path included).
MAX_TEXT = 4096
#: Float rounding of the env's arc-length sums may put the end of the path a hair past 1.
PROGRESS_SLACK = 1e-9
#: Step ``i`` is at ``i * control_dt``; a file may round its times this much (seconds).
TIME_SLACK = 1e-6

#: The items ``play`` asked before version 3 (7-point Likert; the ``questionnaire`` field of
#: older recordings holds these keys). ``play`` now asks the questionnaire file's
#: after-condition sections (:mod:`acord_bench.human.questionnaire`), kept in ``survey``.
LEGACY_ITEMS = ("in_control", "easy_to_use", "mental_demand")
LEGACY_LIKERT = (1, 7)


# ---- the file's schema ------------------------------------------------------------------------


def text_problem(value: str, *, limit: int = MAX_TEXT) -> str:
    """What makes ``value`` unfit as one line of text ("" if nothing): control, format
    (bidi overrides, zero-width) or unassigned characters, line breaks, or too long."""
    if len(value) > limit:
        return f"must be at most {limit} characters, got {len(value)}"
    for ch in value:
        if unicodedata.category(ch)[0] == "C" or unicodedata.category(ch) in ("Zl", "Zp"):
            return (
                f"must be printable text on one line; it holds the character "
                f"U+{ord(ch):04X} ({unicodedata.name(ch, 'a control character')})"
            )
    return ""


def _check_text(value: str) -> str:
    problem = text_problem(value)
    if problem:
        raise tomlfile.fail(problem)
    return value


def _check_name_text(value: str) -> str:
    if not value:
        raise tomlfile.fail("must be a non-empty string, got ''")
    return _check_text(value)


def _check_seed(value: int) -> int:
    if value < 0:
        raise tomlfile.fail(f"must be 0 or more, got {value}")
    return value


def _check_menu_index(value: int) -> int:
    if value < 0:
        raise tomlfile.fail(f"must be a menu index (0 or more), got {value}")
    return value


def _check_digest(value: str) -> str:
    if len(value) != 64 or any(c not in "0123456789abcdef" for c in value):
        raise tomlfile.fail(f"must be a sha256 digest (64 lowercase hex digits), got {value!r}")
    return value


def json_problem(value: Any, depth: int = 0) -> tuple[list[str | int], str] | None:
    """Where a JSON value holds a non-finite number, and what it is (None if nowhere)."""
    if isinstance(value, float) and not math.isfinite(value):
        return [], f"must be a finite number, got {value!r}"
    if depth > 8 and isinstance(value, (dict, list)):
        return [], "is nested too deeply"
    items = (
        value.items()
        if isinstance(value, dict)
        else enumerate(value)
        if isinstance(value, list)
        else ()
    )
    for key, item in items:
        found = json_problem(item, depth + 1)
        if found is not None:
            return [key, *found[0]], found[1]
    return None


def _check_json(value: dict[str, Any]) -> dict[str, Any]:
    found = json_problem(value)
    if found is not None:
        raise tomlfile.fail(found[1], *found[0])
    return value


def _check_questionnaire(value: dict[str, int | None]) -> dict[str, int | None]:
    keys = list(LEGACY_ITEMS)
    lo, hi = LEGACY_LIKERT
    for key, answer in value.items():
        if key not in keys:
            raise tomlfile.fail(tomlfile.unknown_problem("item", key, keys), key)
        if answer is not None and not lo <= answer <= hi:
            raise tomlfile.fail(
                f"must be a whole number from {lo} to {hi} or null (skipped), got {answer!r}", key
            )
    return value


#: One line of printable text (see :func:`text_problem`).
Text = Annotated[str, Strict(), AfterValidator(_check_text)]
#: A non-empty line of printable text.
NameText = Annotated[str, Strict(), AfterValidator(_check_name_text)]
Seed = Annotated[int, Strict(), AfterValidator(_check_seed)]
MenuIndex = Annotated[int, Strict(), AfterValidator(_check_menu_index)]
Digest = Annotated[str, Strict(), AfterValidator(_check_digest)]
JsonTable = Annotated[dict[str, Any], AfterValidator(_check_json)]
Answers = Annotated[
    dict[str, Annotated[int, Strict()] | None], AfterValidator(_check_questionnaire)
]


def _check_survey_answer(value: Any) -> int | float | str | None:
    if value is None or (isinstance(value, int) and not isinstance(value, bool)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise tomlfile.fail(f"must be a finite number, got {value!r}")
        return value
    if isinstance(value, str):
        bad = next(
            (
                ch
                for ch in value
                if ch not in "\n\t" and unicodedata.category(ch) in ("Cc", "Cs", "Co", "Cn")
            ),
            None,
        )
        if bad is not None:
            raise tomlfile.fail(f"holds the control character U+{ord(bad):04X}")
        return value
    raise tomlfile.fail(
        f"must be an answer (a number, a choice or text) or null (skipped), got {value!r}"
    )


#: One answer of a questionnaire item: a number, a choice or free text (which may hold line
#: breaks), or null (an optional item skipped).
SurveyAnswer = Annotated[Any, AfterValidator(_check_survey_answer)]


class SurveyTable(tomlfile.FileModel):
    """``survey`` (version 3): the answers to the questionnaire file's after-condition
    sections that ``play`` asked after the session, each checked against the file as it was
    given (:meth:`acord_bench.human.questionnaire.Questionnaire.check_answers`)."""

    questionnaire: NameText  #: the questionnaire's name (``paper``)
    source: NameText  #: where it was read from (``paper``, or the file's path)
    digest: Digest  #: sha256 of its text, which says which version of it was asked
    #: whether every section was answered (false: the person stopped, or is still answering)
    complete: Annotated[bool, Strict()]
    #: section id -> item id -> answer, in the order asked
    answers: dict[str, dict[str, SurveyAnswer]] = {}


class ExtraTable(tomlfile.FileModel):
    """``extra``: what the session adds for its reports."""

    resolution: tomlfile.Positive | None = None  #: the canvas's metres per pixel


def _check_iso_time(value: str) -> str:
    from datetime import datetime

    try:
        when = datetime.fromisoformat(value)
    except ValueError:
        raise tomlfile.fail(
            f"must be an ISO 8601 time (2026-01-31T14:05:00+00:00), got {value!r}"
        ) from None
    if when.tzinfo is None:
        raise tomlfile.fail(f"must give its time zone (+00:00 for UTC), got {value!r}")
    return value


IsoTime = Annotated[str, Strict(), AfterValidator(_check_iso_time)]


class RealtimeTable(tomlfile.FileModel):
    """``realtime``: how well the session kept real time (written by ``play``; see
    :func:`acord_bench.human.session.real_time` and docs/human_in_the_loop.md)."""

    speed: tomlfile.Positive | None  #: the pace asked (1: real time); null: unpaced
    factor: tomlfile.Number | None  #: control-rate s per wall-clock s; null: one step only
    worst_step_s: tomlfile.Number
    median_step_s: tomlfile.Number
    late_steps: Annotated[int, Strict()]
    behind: Annotated[bool, Strict()]
    min_factor: tomlfile.Positive
    late_step: tomlfile.Positive
    warnings: list[tomlfile.Number] = []  #: session times (s) of the live warnings


class RecordingFile(tomlfile.FileModel):
    """The one schema of ``recording.json`` (see the module's docstring)."""

    format: Literal["acord-bench-recording"]
    format_version: Annotated[int, Strict()]
    name: NameText = "recording"
    participant: Text = ""
    controller: NameText
    input_kind: Literal["none", "menu", "joystick", "sliders"]
    scenario: NameText
    #: the resolved scenario's content (:func:`scenario_digest`); absent in early recordings
    scenario_digest: Digest | None = None
    protocol: NameText
    #: the protocol's definition (``Protocol.as_dict()``); absent in early recordings
    protocol_definition: JsonTable | None = None
    seed: Seed
    control_dt: tomlfile.Positive
    menu_choice: MenuIndex | None = None
    intent: NameText | None = None
    source: Text = ""
    versions: dict[str, Text] = {}
    scores: JsonTable = {}
    #: the 7-point items of versions 1-2 (:data:`LEGACY_ITEMS`); ``play`` leaves it empty now
    questionnaire: Answers = {}
    #: the questionnaire file's after-condition answers (version 3); null: none asked
    survey: SurveyTable | None = None
    extra: ExtraTable = ExtraTable()
    t: list[tomlfile.Number]
    progress: list[tomlfile.Number]
    inputs: list[tomlfile.Pair | None]
    #: when the session started (ISO 8601 with its zone); the wall clock's origin
    started_at: IsoTime | None = None
    #: the wall-clock seconds from ``started_at`` at which each step's input was read
    wall_t: list[tomlfile.Number] | None = None
    #: the wall-clock seconds from ``started_at`` at which the menu pick was made
    menu_wall_t: tomlfile.Number | None = None
    realtime: RealtimeTable | None = None

    @model_validator(mode="after")
    def _steps(self) -> RecordingFile:
        if self.format_version not in READS_VERSIONS:
            raise tomlfile.fail(
                f"must be one of {', '.join(map(str, READS_VERSIONS))}, got {self.format_version}",
                "format_version",
            )
        n = len(self.inputs)
        if n == 0:
            raise tomlfile.fail("a recording holds at least one step, got none", "inputs")
        for key in ("t", "progress"):
            got = len(getattr(self, key))
            if got != n:
                raise tomlfile.fail(f"must hold one entry per step of inputs ({n}), got {got}", key)
        _check_times(self.t, self.control_dt)
        if self.wall_t is not None:
            _check_wall_times(self.wall_t, n)
        _check_progress(self.progress)
        _check_inputs(self.inputs, self.input_kind)
        if self.input_kind == "menu" and self.menu_choice is None:
            raise tomlfile.fail(
                "a menu recording needs the person's pick (a menu index), got null", "menu_choice"
            )
        if self.input_kind != "menu" and self.menu_choice is not None:
            raise tomlfile.fail(
                f"must be null: a {self.input_kind} recording has no menu pick, "
                f"got {self.menu_choice}",
                "menu_choice",
            )
        return self


def _check_times(t: Sequence[float], dt: float) -> None:
    # The replay is by step: step i's input was given at i * control_dt, and a time that
    # says otherwise (running backwards, skipping, standing still) is not this session's.
    for i, ti in enumerate(t):
        if i and ti <= t[i - 1]:
            raise tomlfile.fail(
                f"times must increase step by step: {ti!r} comes after t[{i - 1}] = {t[i - 1]!r}",
                "t",
                i,
            )
        if abs(ti - i * dt) > TIME_SLACK:
            raise tomlfile.fail(
                f"step {i} of a recording made every {dt:g} s is at {i * dt:g} s, got {ti!r}",
                "t",
                i,
            )


def _check_wall_times(wall_t: Sequence[float], n: int) -> None:
    if len(wall_t) != n:
        raise tomlfile.fail(
            f"must hold one entry per step of inputs ({n}), got {len(wall_t)}", "wall_t"
        )
    for i, w in enumerate(wall_t):
        if w < 0:
            raise tomlfile.fail(
                f"must be 0 or more (seconds from started_at), got {w!r}", "wall_t", i
            )
        if i and w < wall_t[i - 1]:
            raise tomlfile.fail(
                f"the wall clock never runs backwards: {w!r} comes after "
                f"wall_t[{i - 1}] = {wall_t[i - 1]!r}",
                "wall_t",
                i,
            )


def _check_progress(progress: Sequence[float]) -> None:
    for i, x in enumerate(progress):
        if not 0.0 <= x <= 1.0 + PROGRESS_SLACK:
            raise tomlfile.fail(
                f"must be between 0 and 1 (the share of the path painted), got {x!r}", "progress", i
            )
        if i and x < progress[i - 1]:
            raise tomlfile.fail(
                f"the share of the path painted never goes back: {x!r} comes "
                f"after {progress[i - 1]!r}",
                "progress",
                i,
            )


def _check_inputs(inputs: Sequence[list[float] | None], kind: str) -> None:
    lo = {"joystick": -1.0, "sliders": 0.0}.get(kind)
    for i, u in enumerate(inputs):
        if lo is None:  # a menu or no input: nothing per step
            if u is not None:
                raise tomlfile.fail(
                    f"must be null: a {kind} recording has no input per step, got {u!r}",
                    "inputs",
                    i,
                )
            continue
        if u is None:
            raise tomlfile.fail(
                f"must be [a, b]: a {kind} recording has an input at every step, got null",
                "inputs",
                i,
            )
        for j, v in enumerate(u):
            if not lo <= v <= 1.0:
                raise tomlfile.fail(
                    f"must be between {lo:g} and 1 ({kind}), got {v!r}", "inputs", i, j
                )


# ---- reading JSON -----------------------------------------------------------------------------


class _DuplicateKey(ValueError):
    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:  # json.loads would keep the last silently
            raise _DuplicateKey(key)
        out[key] = value
    return out


def read_json(path: str | Path, *, what: str = "recording") -> Any:
    """A JSON file, parsed; every problem is a :class:`ConfigFileError` naming it.

    NaN and Infinity (which Python's parser takes) come back as floats for the schema to
    refuse at their field; a key given twice is refused here (the parser keeps the last)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigFileError(p, None, f"no such {what} file")
    try:
        if p.stat().st_size > MAX_FILE_BYTES:
            raise ConfigFileError(
                p, None, f"is larger than {MAX_FILE_BYTES >> 20} MiB; no {what} file is that large"
            )
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigFileError(p, None, f"cannot be read ({exc})") from None
    try:
        return json.loads(text, object_pairs_hook=_unique_keys)
    except _DuplicateKey as exc:
        raise ConfigFileError(p, exc.key, "is given twice (give each field once)") from None
    except json.JSONDecodeError as exc:
        raise ConfigFileError(p, None, f"not valid JSON ({exc})") from None
    except RecursionError:
        raise ConfigFileError(p, None, "not valid JSON (nested too deeply)") from None


def write_json_atomic(path: str | Path, data: Any) -> Path:
    """``data`` as strict JSON at ``path``, whole or not at all (a crash mid-write leaves the
    old file or none, never half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, indent=1, allow_nan=False) + "\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


# ---- the recording ----------------------------------------------------------------------------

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


# ---- where a recording replays ----------------------------------------------------------------

#: What names a scenario or a protocol but does not change an episode.
_LABELS = ("name", "description", "source")


def scenario_digest(scenario: Any) -> str:
    """sha256 of a resolved scenario's content (its shape, placement and task; not its name,
    description or file), so the same shape from another path or name has the same digest."""
    from acord_bench.jsonable import to_jsonable

    content = {
        f.name: getattr(scenario, f.name)
        for f in dataclasses.fields(scenario)
        if f.name not in _LABELS
    }
    return hashlib.sha256(json.dumps(to_jsonable(content), sort_keys=True).encode()).hexdigest()


def _protocol_content(definition: Mapping[str, Any]) -> dict[str, Any]:
    from acord_bench.jsonable import to_jsonable

    return to_jsonable({k: v for k, v in definition.items() if k not in _LABELS})


def _resolve_scenario(scenario: Any) -> Any:
    from acord_bench.scenarios.shapes import Scenario, load_scenario

    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def _resolve_protocol(protocol: Any) -> Any:
    from acord_bench.protocol import load_protocol

    return protocol if hasattr(protocol, "as_dict") else load_protocol(protocol)


def _recorded_scenario_digest(rec: Recording) -> str | None:
    """The digest the recording holds, or (an early recording) that of its scenario if it
    still resolves here."""
    if rec.scenario_digest is not None:
        return rec.scenario_digest
    try:
        return scenario_digest(_resolve_scenario(rec.scenario))
    except AcordBenchError:
        return None


def _recorded_protocol(rec: Recording) -> dict[str, Any] | None:
    if rec.protocol_definition is not None:
        return _protocol_content(rec.protocol_definition)
    try:
        return _protocol_content(_resolve_protocol(rec.protocol).as_dict())
    except AcordBenchError:
        return None


def _names(text: str) -> set[str]:
    return {text, Path(text).stem}


def replay_problem(rec: Recording, scenario: Any, protocol: Any) -> str:
    """Why ``rec`` cannot replay on ``scenario`` under ``protocol`` ("" if it can)."""
    sc = _resolve_scenario(scenario)
    proto = _resolve_protocol(protocol)
    made = _recorded_scenario_digest(rec)
    # An early recording whose scenario file is gone can only be told by its name.
    same_shape = (
        (made == scenario_digest(sc))
        if made is not None
        else bool(_names(rec.scenario) & {sc.name, Path(str(sc.source).split(" ")[0]).stem})
    )
    if not same_shape:
        return (
            f"was recorded on scenario {rec.scenario!r}, this episode is on {sc.name!r} "
            f"({sc.source}); a person's inputs answer the shape they saw, so a recording "
            f"replays only on its own scenario: give --scenario {rec.scenario}"
        )
    recorded = _recorded_protocol(rec)
    same_protocol = (
        (recorded == _protocol_content(proto.as_dict()))
        if recorded is not None
        else bool(_names(rec.protocol) & {proto.name})
    )
    if not same_protocol:
        return (
            f"was recorded under protocol {rec.protocol!r}, this episode runs under "
            f"{proto.name!r}; a recording replays only under its own protocol: give "
            f"--protocol {rec.protocol}"
        )
    return ""


class InputUser:
    """A person at the controls: effort and input counts from the inputs, an optional intent.

    Subclasses give :meth:`next_input` (this step's input) and :meth:`choose`.
    """

    name = "person"

    def __init__(self, intent: Intent | None = None, name: str | None = None) -> None:
        self.intent = intent
        if name:
            self.name = name
        self._reset_counts(InputKind.NONE, 0.05)

    def _reset_counts(self, kind: InputKind, control_dt: float) -> None:
        self.input_kind, self.control_dt = kind, float(control_dt)
        self.effort = 0.0
        self.last_effort = 0.0
        self.moving_steps = 0
        self.corrections = 0
        self.last_moving = False
        self.last_correction = False
        self._previous: np.ndarray | None = None
        self.steps = 0
        self.choice: int | None = None

    def reset(self, seed: int, input_kind: InputKind | str, control_dt: float) -> None:
        self._reset_counts(InputKind(input_kind), control_dt)

    def choose(self, options: list[Any]) -> int:  # pragma: no cover - subclasses
        raise NotImplementedError

    def _chose(self, choice: int) -> int:
        self.choice = int(choice)
        self.corrections += 1
        return self.choice

    def intended(self, t: float, progress: float) -> np.ndarray:
        if self.intent is None:
            return np.full(2, np.nan)
        return self.intent.at(t, progress)

    def next_input(self, seen: Seen) -> Sequence[float] | None:  # pragma: no cover
        raise NotImplementedError

    def act(self, seen: Seen) -> np.ndarray | None:
        kind = self.input_kind
        if kind in (InputKind.NONE, InputKind.MENU):
            self.steps += 1
            self.last_effort, self.last_moving, self.last_correction = 0.0, False, False
            return None
        raw = self.next_input(seen)
        lo = -1.0 if kind is InputKind.JOYSTICK else 0.0
        u = np.clip(
            np.asarray(raw if raw is not None else [0.0, 0.0], dtype=float).reshape(2), lo, 1.0
        )
        if kind is InputKind.JOYSTICK:
            moving = bool(np.any(np.abs(u) > JOYSTICK_REST))
            self.last_effort = float(np.abs(u).sum() * self.control_dt)
        else:
            moved = np.zeros(2) if self._previous is None else u - self._previous
            moving = bool(np.any(np.abs(moved) > SLIDER_REST))
            self.last_effort = float(np.abs(moved).sum())
        self.last_correction = moving and not self.last_moving
        self.last_moving = moving
        self.moving_steps += int(moving)
        self.corrections += int(self.last_correction)
        self.effort += self.last_effort
        self._previous = u
        self.steps += 1
        return u

    def diagnostics(self) -> Mapping[str, Any]:
        return {
            "user_moving": float(self.last_moving),
            "user_correction": float(self.last_correction),
            "user_effort": self.last_effort,
        }


class RecordedUser(InputUser):
    """A recording replayed open loop by time step (see the module's docstring)."""

    def __init__(
        self, recording: Recording, intent: Intent | None = None, name: str | None = None
    ) -> None:
        self.recording = recording
        super().__init__(intent, name or recording.name)

    def check_episode(self, scenario: Any, protocol: Any) -> None:
        """Refuse an episode on another scenario or protocol than the recording's (a name,
        a path or the resolved object of each; see the module's docstring)."""
        problem = replay_problem(self.recording, scenario, protocol)
        if problem:
            raise AcordBenchError(f"recording {self.name!r} {problem}")

    def reset(self, seed: int, input_kind: InputKind | str, control_dt: float) -> None:
        kind = InputKind(input_kind)
        rec = self.recording
        if kind.value != rec.input_kind:
            raise AcordBenchError(
                f"recording {self.name!r} holds {rec.input_kind} input (controller "
                f"{rec.controller!r}); a controller that takes {kind.value} input cannot "
                f"replay it: pair it with a {rec.input_kind} controller"
            )
        if not math.isclose(float(control_dt), rec.control_dt, rel_tol=1e-9):
            raise AcordBenchError(
                f"recording {self.name!r} was made at a control period of {rec.control_dt} s, "
                f"this env steps every {control_dt} s"
            )
        super().reset(seed, kind, control_dt)

    def choose(self, options: list[Any]) -> int:
        choice = self.recording.menu_choice
        if choice is None:
            raise AcordBenchError(f"recording {self.name!r} has no menu choice")
        if not 0 <= choice < len(options):
            raise AcordBenchError(
                f"recording {self.name!r} chose option {choice}, the menu has {len(options)}"
            )
        return self._chose(choice)

    def next_input(self, seen: Seen) -> Sequence[float] | None:
        inputs = self.recording.inputs
        if not inputs:
            return None
        if self.steps < len(inputs):
            return inputs[self.steps]
        # past the end of the session: the joystick springs back, a slider stays
        if self.input_kind is InputKind.JOYSTICK:
            return [0.0, 0.0]
        return inputs[-1]


@dataclass(frozen=True)
class RecordingSpec:
    """A recording as a user file: what :func:`~acord_bench.scenarios.users.make_user` turns
    into a :class:`RecordedUser`."""

    name: str
    description: str
    recording: Recording = field(repr=False)
    intent: Intent | None = None
    source: str = "<memory>"


__all__ = [
    "LEGACY_ITEMS",
    "RECORDING_FORMAT",
    "RECORDING_VERSION",
    "InputUser",
    "RecordedUser",
    "Recording",
    "RecordingFile",
    "RecordingSpec",
    "SurveyTable",
    "is_recording_file",
    "load_recording",
    "read_json",
    "replay_problem",
    "scenario_digest",
    "text_problem",
    "write_json_atomic",
]
