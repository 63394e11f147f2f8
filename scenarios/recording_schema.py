"""The one schema of a recording file (``recording.json``, written by ``acord-bench play``):
:class:`RecordingFile`, strict types, finite numbers, no unknown fields, step times
``i * control_dt``, progress in 0..1 and never going back, inputs in the device's range; its
tables (``survey``, ``extra``, ``realtime``) and the checks of one line of text
(:func:`text_problem`) and of a JSON value (:func:`json_problem`). Every problem is a
:class:`~acord_bench.errors.ConfigFileError` naming the file and the field (``inputs[12][0]``).
The recording itself is :mod:`acord_bench.scenarios.recording`.
"""

from __future__ import annotations

import math
import unicodedata
from collections.abc import Sequence
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Strict, model_validator

from acord_bench import tomlfile

#: The ``format`` field of a recording file.
RECORDING_FORMAT = "acord-bench-recording"
#: 2 added the wall clock (``started_at``, ``wall_t``, ``menu_wall_t``) and ``realtime``;
#: 3 the questionnaire file's answers (``survey``; the 7-point ``questionnaire`` of versions
#: 1-2 stays readable). Older files (without them) still read.
RECORDING_VERSION = 3
READS_VERSIONS = (1, 2, 3)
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
    factor: tomlfile.Positive | None  #: control-rate s per wall-clock s; null: one step only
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
        if self.menu_wall_t is not None and (self.input_kind != "menu" or self.menu_wall_t < 0):
            why = (
                f"a {self.input_kind} recording has no menu pick"
                if self.input_kind != "menu"
                else "the pick was made after the session started"
            )
            raise tomlfile.fail(
                f"must be null or 0 or more: {why}, got {self.menu_wall_t}", "menu_wall_t"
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
