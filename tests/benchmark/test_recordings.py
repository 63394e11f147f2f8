"""A recording is one strict schema: every malformed file is a ConfigFileError naming the file
and the field, whatever is wrong with it; every recording `play` writes (now, and before the
schema) reads back; a recording replays only on the scenario and protocol it was made on."""

from __future__ import annotations

import copy
import json
import math
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from acord_bench.errors import AcordBenchError, ConfigFileError
from acord_bench.protocol import load_protocol
from acord_bench.scenarios.recorded_user import (
    RecordedUser,
    Recording,
    load_recording,
    replay_problem,
)

DATA = Path(__file__).parent / "data"
#: Recordings written by `play` before the schema existed (scripted, on the LINE scenario,
#: seed 3, intent steady): one per input kind.
EARLY = {
    kind: DATA / f"early-recording-{controller}.json"
    for kind, controller in (
        ("sliders", "acord"),
        ("joystick", "shared_autonomy"),
        ("menu", "library"),
    )
}

# A 60 mm stroke and a scripted input for it, shared by the people-in-the-loop tests.
_DATA = Path(__file__).parent / "data"
LINE = (_DATA / "line.toml").read_text(encoding="utf-8")
SCRIPT = (_DATA / "line_script.toml").read_text(encoding="utf-8")


def _early(kind: str = "sliders") -> dict[str, Any]:
    return json.loads(EARLY[kind].read_text(encoding="utf-8"))


def _write(tmp: Path, data: Any, name: str = "rec.json") -> Path:
    path = tmp / name
    path.write_text(
        data if isinstance(data, str) else json.dumps(data, allow_nan=True), encoding="utf-8"
    )
    return path


def _refused(tmp: Path, data: Any) -> ConfigFileError:
    path = _write(tmp, data)
    with pytest.raises(ConfigFileError) as info:
        load_recording(path)
    assert info.value.path == str(path)
    return info.value


def _set(data: dict[str, Any], where: tuple[Any, ...], value: Any) -> dict[str, Any]:
    out = copy.deepcopy(data)
    node = out
    for key in where[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[where[-1]]
    else:
        node[where[-1]] = value
    return out


_DELETE = object()
#: A survey as play keeps it (version 3).
_SURVEY = {
    "questionnaire": "paper",
    "source": "paper",
    "digest": "0" * 64,
    "complete": True,
    "answers": {
        "tlx": {"tlx_mental": 2, "tlx_physical": None},
        "paper_items": {"depended_on_input": "Much.\nMore than I thought."},
    },
}

# (where, new value, the field the error must name, words it must say)
BAD: list[tuple[tuple[Any, ...], Any, str, str]] = [
    (("t", 3), math.nan, "t[3]", "finite"),
    (("t", 3), math.inf, "t[3]", "finite"),
    (("progress", 5), -math.inf, "progress[5]", "finite"),
    (("inputs", 7, 1), math.nan, "inputs[7][1]", "finite"),
    (("control_dt",), math.inf, "control_dt", "finite"),
    (("scores", "coverage"), math.nan, "scores.coverage", "finite"),
    (("t", 4), 0.01, "t[4]", "increase"),  # time running backwards
    (("t", 4), 0.5, "t[4]", "0.2 s"),  # a step skipped
    (("progress", 10), 1.5, "progress[10]", "between 0 and 1"),
    (("progress", 0), -0.1, "progress[0]", "between 0 and 1"),
    (("progress", 49), 0.01, "progress[49]", "never goes back"),
    (("seed",), True, "seed", "whole number"),  # a boolean for a number
    (("seed",), 3.0, "seed", "whole number"),
    (("seed",), -1, "seed", "0 or more"),
    (("inputs", 2, 0), True, "inputs[2][0]", "number"),
    (("control_dt",), False, "control_dt", "number"),
    (("control_dt",), "0.05", "control_dt", "number"),
    (("control_dt",), 0, "control_dt", "positive"),
    (("inputs", 2, 0), 1.5, "inputs[2][0]", "between 0 and 1"),
    (("inputs", 2), [0.5], "inputs[2]", "2 numbers"),
    (("inputs", 2), None, "inputs[2]", "every step"),
    (("inputs",), [], "inputs", "at least one step"),
    (("t",), [0.0], "t", "one entry per step"),
    (("menu_choice",), 2, "menu_choice", "no menu pick"),
    (("input_kind",), "telepathy", "input_kind", "one of"),
    (("format_version",), 99, "format_version", "newer"),
    (("format_version",), 0, "format_version", "must be one of 1, 2, 3"),
    # the wall clock (version 2)
    (("wall_t",), [0.0, 0.05], "wall_t", "one entry per step"),
    (("started_at",), "2026-01-31T14:05:00", "started_at", "time zone"),
    (("started_at",), "at noon", "started_at", "ISO 8601"),
    (("menu_wall_t",), math.nan, "menu_wall_t", "finite"),
    (("menu_wall_t",), -3.0, "menu_wall_t", "has no menu pick"),  # on a sliders recording
    (
        ("realtime",),
        {
            "speed": 1.0,
            "factor": -1.0,
            "worst_step_s": 0.1,
            "median_step_s": 0.05,
            "late_steps": 0,
            "behind": False,
            "min_factor": 0.9,
            "late_step": 2.0,
        },
        "realtime.factor",
        "positive",
    ),
    (("realtime",), {"speed": 1.0}, "realtime.factor", "missing"),
    (
        ("realtime",),
        {
            "speed": 1.0,
            "factor": 0.5,
            "worst_step_s": 0.1,
            "median_step_s": 0.05,
            "late_steps": 0,
            "behind": "no",
            "min_factor": 0.9,
            "late_step": 2.0,
        },
        "realtime.behind",
        "true or false",
    ),
    (("format",), "something-else", "format", "acord-bench-recording"),
    (("wobble",), 1, "wobble", "unknown field"),
    (("extra", "colour"), "red", "extra.colour", "unknown field"),
    (("controller",), _DELETE, "controller", "missing"),
    (("inputs",), _DELETE, "inputs", "missing"),
    (("controller",), "", "controller", "non-empty"),
    (("name",), "a\u202eb", "name", "U+202E"),  # a bidi override in a name
    (("participant",), "P1\nP2", "participant", "one line"),
    (("scenario_digest",), "not-a-digest", "scenario_digest", "sha256"),
    (("questionnaire",), {"in_control": 9}, "questionnaire.in_control", "1 to 7"),
    (("questionnaire",), {"in_control": True}, "questionnaire.in_control", "whole number"),
    (("questionnaire",), {"fun": 3}, "questionnaire.fun", "unknown item"),
    (("versions",), {"numpy": 2}, "versions.numpy", "string"),
    # the questionnaire file's answers (version 3)
    (("survey",), {**_SURVEY, "digest": "abc"}, "survey.digest", "sha256"),
    (("survey",), {**_SURVEY, "complete": "yes"}, "survey.complete", "true or false"),
    (
        ("survey",),
        {k: v for k, v in _SURVEY.items() if k != "questionnaire"},
        "survey.questionnaire",
        "missing",
    ),
    (
        ("survey",),
        {**_SURVEY, "answers": {"tlx": {"tlx_mental": [3]}}},
        "survey.answers.tlx.tlx_mental",
        "must be an answer",
    ),
    (
        ("survey",),
        {**_SURVEY, "answers": {"tlx": {"tlx_mental": True}}},
        "survey.answers.tlx.tlx_mental",
        "must be an answer",
    ),
    (
        ("survey",),
        {**_SURVEY, "answers": {"tlx": {"tlx_mental": math.nan}}},
        "survey.answers.tlx.tlx_mental",
        "finite",
    ),
    (
        ("survey",),
        {**_SURVEY, "answers": {"paper_items": {"depended_on_input": "a\x07"}}},
        "survey.answers.paper_items.depended_on_input",
        "U+0007",
    ),
]


@pytest.mark.parametrize(
    ("where", "value", "field", "words"),
    BAD,
    ids=[f"{b[2]}={'(deleted)' if b[1] is _DELETE else repr(b[1])}" for b in BAD],
)
def test_each_kind_of_bad_recording_names_its_field(
    tmp_path: Path, where, value, field, words
) -> None:  # noqa: ANN001
    err = _refused(tmp_path, _set(_early(), where, value))
    assert err.field == field, str(err)
    assert words in err.problem, str(err)


def test_a_menu_recording_needs_its_pick_and_no_inputs(tmp_path: Path) -> None:
    menu = _early("menu")
    assert _refused(tmp_path, _set(menu, ("menu_choice",), None)).field == "menu_choice"
    assert _refused(tmp_path, _set(menu, ("menu_choice",), -1)).field == "menu_choice"
    assert _refused(tmp_path, _set(menu, ("inputs", 0), [0.5, 0.5])).field == "inputs[0]"
    joystick = _early("joystick")
    assert _refused(tmp_path, _set(joystick, ("inputs", 3, 1), -1.5)).field == "inputs[3][1]"
    assert load_recording(_write(tmp_path, _set(joystick, ("inputs", 3), [-1.0, 1.0])))
    assert _refused(tmp_path, _set(menu, ("menu_wall_t",), -0.5)).field == "menu_wall_t"


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("", "not valid JSON"),
        ("{", "not valid JSON"),
        ("[1, 2]", "must be a JSON object"),
        ('"acord-bench-recording"', "must be a JSON object"),
        ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
        ('{"format": "acord-bench-recording", "format": "x"}', "given twice"),
    ],
)
def test_unparseable_files_name_the_file(tmp_path: Path, text: str, problem: str) -> None:
    err = _refused(tmp_path, text)
    assert problem in str(err)


def test_a_binary_or_missing_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "rec.json"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigFileError, match="cannot be read"):
        load_recording(path)
    with pytest.raises(ConfigFileError, match="no such recording file"):
        load_recording(tmp_path / "absent.json")
    with pytest.raises(ConfigFileError, match="no such recording file"):
        load_recording(tmp_path)


_JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**20), 10**20)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
_FIELDS = sorted(_early())


@st.composite
def _mutated(draw: st.DrawFn) -> dict[str, Any]:
    """An early recording with a few fields, or entries of its step lists, replaced by
    arbitrary JSON (or deleted), or a new field added."""
    data = _early(draw(st.sampled_from(sorted(EARLY))))
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.sampled_from([*_FIELDS, "extra_field"]))
        # (an earlier mutation may have deleted or replaced the list)
        if (
            key in ("t", "progress", "inputs")
            and isinstance(data.get(key), list)
            and data[key]
            and draw(st.booleans())
        ):
            where: tuple[Any, ...] = (key, draw(st.integers(0, len(data[key]) - 1)))
        else:
            where = (key,)
        value = _DELETE if draw(st.integers(0, 9)) == 0 and key in data else draw(_JSON)
        data = _set(data, where, value)
    return data


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_mutated())
def test_any_mutation_is_read_whole_or_refused_naming_the_file(data: dict[str, Any]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = _write(Path(tmp), data)
        try:
            rec = load_recording(path)
        except ConfigFileError as exc:  # never another exception
            assert exc.path == str(path)
            return
        # what is accepted holds the schema's promises, and reads back as itself
        assert len(rec.inputs) == len(rec.t) == len(rec.progress) >= 1
        assert all(math.isfinite(x) for x in [*rec.t, *rec.progress, rec.control_dt])
        assert all(b > a for a, b in zip(rec.t, rec.t[1:]))
        assert all(0 <= p <= 1 + 1e-9 for p in rec.progress)
        assert isinstance(rec.seed, int) and not isinstance(rec.seed, bool) and rec.seed >= 0
        again = rec.save(Path(tmp) / "again.json")
        assert load_recording(again) == rec


# ---- recordings play writes --------------------------------------------------------------


@pytest.fixture(scope="module")
def line_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("line")
    (tmp / "line.toml").write_text(LINE, encoding="utf-8")
    (tmp / "script.toml").write_text(SCRIPT, encoding="utf-8")
    return tmp / "line.toml", tmp / "script.toml"


@pytest.fixture(scope="module")
def recorded(line_files: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A recording written by today's play (scripted, DIRECT), as the existing tests make it."""
    from acord_bench.human.session import play
    from acord_bench.human.sources import ScriptedSource

    line, script = line_files
    out = tmp_path_factory.mktemp("play") / "session"
    play(
        "acord",
        str(line),
        out=out,
        source=ScriptedSource.from_file(script),
        gui=False,
        questions=False,
        seed=3,
        intent="steady",
    )
    return out / "recording.json"


def test_what_play_writes_reads_back_and_carries_where_it_was_made(recorded: Path) -> None:
    rec = load_recording(recorded)
    assert rec.scenario_digest is not None and len(rec.scenario_digest) == 64
    assert rec.protocol_definition is not None and rec.protocol_definition["name"] == "paper"
    assert rec == load_recording(rec.save(recorded.parent / "copy.json"))
    assert json.loads(recorded.read_text(encoding="utf-8"))["format_version"] == 3


def test_a_recording_with_the_old_seven_point_answers_still_reads(tmp_path: Path) -> None:
    """Before version 3, play asked three 7-point items; those recordings read as they were
    (their answers kept, still checked), and keep them when written again (as version 3)."""
    old = {
        **_early(),
        "format_version": 2,
        "questionnaire": {"in_control": 6, "easy_to_use": None, "mental_demand": 2},
    }
    rec = load_recording(_write(tmp_path, old))
    assert rec.questionnaire == old["questionnaire"] and rec.survey is None
    again = rec.save(tmp_path / "again.json")
    assert json.loads(again.read_text(encoding="utf-8"))["format_version"] == 3
    assert load_recording(again) == rec
    new = load_recording(
        _write(tmp_path, {**_early(), "format_version": 3, "survey": _SURVEY}, "new.json")
    )
    assert new.survey == _SURVEY


def test_what_play_writes_carries_its_wall_clock(recorded: Path, tmp_path: Path) -> None:
    """Every input's wall-clock stamp, the session's start and its real-time summary, which
    is the summary of those stamps."""
    from datetime import datetime

    from acord_bench.human.session import real_time

    rec = load_recording(recorded)
    assert rec.wall_t is not None and len(rec.wall_t) == len(rec.inputs)
    assert all(b >= a for a, b in zip(rec.wall_t, rec.wall_t[1:]))
    assert datetime.fromisoformat(rec.started_at or "").tzinfo is not None
    assert rec.realtime is not None and rec.realtime["speed"] == 1.0
    again = real_time(rec.wall_t, rec.control_dt, 1.0)
    assert rec.realtime["factor"] == pytest.approx(again.factor, rel=1e-4)
    assert rec.realtime["late_steps"] == again.late_steps
    # a stamp that runs backwards is refused, naming it
    data = json.loads(recorded.read_text(encoding="utf-8"))
    data["wall_t"][5] = data["wall_t"][4] - 0.01
    err = _refused(tmp_path, data)
    assert err.field == "wall_t[5]" and "backwards" in err.problem


@pytest.mark.parametrize("kind", sorted(EARLY))
def test_recordings_made_before_the_schema_still_read_and_replay(
    kind: str, line_files: tuple[Path, Path], tmp_path: Path
) -> None:
    from acord_bench.rollout import run_episode

    line, _ = line_files
    rec = load_recording(EARLY[kind])
    assert rec.input_kind == kind and rec.scenario_digest is None
    user = RecordedUser(rec)
    paper = load_protocol("paper")
    user.check_episode(str(line), paper, load_protocol)  # its scenario file is gone: its name
    with pytest.raises(AcordBenchError, match="recorded on scenario 'line.toml'"):
        user.check_episode("heart", paper, load_protocol)
    with pytest.raises(AcordBenchError, match="under protocol 'paper'"):
        user.check_episode(str(line), load_protocol("open"), load_protocol)
    replay = run_episode(rec.controller, str(line), EARLY[kind], seed=rec.seed)
    assert replay.steps == len(rec.inputs)


def test_a_recording_replays_only_on_its_scenario_and_protocol(
    recorded: Path, line_files: tuple[Path, Path], tmp_path: Path
) -> None:
    line, _ = line_files
    rec = load_recording(recorded)
    # the same shape under another file name and scenario name is the same scenario
    twin = tmp_path / "twin.toml"
    twin.write_text(LINE.replace('name = "line"', 'name = "twin"'), encoding="utf-8")
    assert replay_problem(rec, str(twin), load_protocol("paper"), load_protocol) == ""
    # a shape one millimetre longer is not, nor the built-in heart, nor another protocol
    longer = tmp_path / "line.toml"
    longer.write_text(LINE.replace("[30, 0]", "[31, 0]"), encoding="utf-8")
    for scenario, protocol, words in (
        (str(longer), "paper", "recorded on scenario"),
        ("heart", "paper", "recorded on scenario"),
        (str(line), "open", "under protocol 'paper'"),
        (str(line), "paper-dynamic", "under protocol 'paper'"),
    ):
        with pytest.raises(AcordBenchError, match=words):
            RecordedUser(rec).check_episode(scenario, load_protocol(protocol), load_protocol)
    # the protocol's definition, not its name, decides: a copy of paper under another name
    copy_of_paper = tmp_path / "mine.toml"
    from acord_bench.protocol import _root

    copy_of_paper.write_text(
        (_root() / "paper.toml")
        .read_text(encoding="utf-8")
        .replace('name = "paper"', 'name = "mine"'),
        encoding="utf-8",
    )
    mine = load_protocol(str(copy_of_paper))
    assert replay_problem(rec, str(line), mine, load_protocol) == ""


def test_an_episode_refuses_a_recording_of_another_scenario(recorded: Path) -> None:
    from acord_bench.rollout import run_episode

    with pytest.raises(AcordBenchError, match="recorded on scenario"):
        run_episode("acord", "heart", recorded)


def test_a_sweep_pairing_a_recording_with_another_scenario_is_refused_before_it_runs(
    recorded: Path, line_files: tuple[Path, Path], tmp_path: Path, capsys
) -> None:  # noqa: ANN001
    from acord_bench.cli import main

    out = tmp_path / "lb"
    code = main(
        [
            "run",
            "--controllers",
            "acord",
            "--scenarios",
            "heart",
            "--users",
            str(recorded),
            "--seeds",
            "1",
            "--no-report",
            "--out",
            str(out),
        ]
    )
    assert code == 2 and "recorded on scenario" in capsys.readouterr().err
    assert not out.exists()  # refused while planning: nothing was made


def test_a_bad_recording_is_one_line_at_the_command_line(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    from acord_bench.cli import main

    path = _write(tmp_path, _set(_early(), ("t", 3), math.nan))
    code = main(
        ["episode", "--controller", "acord", "--user", str(path), "--out", str(tmp_path / "out")]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1].startswith("acord-bench: error: ") and f"{path}: field 't[3]'" in err[-1]
    assert not any("unexpected" in line for line in err)


def test_recording_save_refuses_what_it_could_not_read(tmp_path: Path) -> None:
    rec = load_recording(EARLY["sliders"])
    broken = Recording(**{**rec.__dict__, "t": list(reversed(rec.t))})
    with pytest.raises(ConfigFileError, match="field 't\\[0\\]'"):
        broken.save(tmp_path / "rec.json")
    assert not (tmp_path / "rec.json").exists()


def test_a_protocol_changed_since_the_recording_names_what_changed() -> None:
    """The same protocol name with another definition (its file edited since): the message
    says which fields differ, not only the names (which were the same)."""
    import dataclasses

    from acord_bench.protocol import load_protocol
    from acord_bench.scenarios.replay_check import _differences

    paper = load_protocol("paper")
    edited = dataclasses.replace(paper, settle_s=1.5)
    text = _differences(paper.as_dict(), edited.as_dict())
    assert text == "settle_s: 1.0 recorded, 1.5 now"


def test_an_episode_says_when_it_replays_a_recording_away_from_its_session(
    recorded: Path, line_files: tuple[Path, Path], tmp_path: Path, capsys
) -> None:  # noqa: ANN001
    """Open loop, under another seed the same inputs are another episode: said, not
    refused (a what-if is a fair question); under the session's own, nothing is said."""
    from acord_bench.cli import main

    line = str(line_files[0])
    base = ["episode", "--controller", "acord", "--scenario", line, "--user", str(recorded)]
    assert main([*base, "--seed", "3", "--out", str(tmp_path / "same")]) == 0
    assert "note:" not in capsys.readouterr().err
    assert main([*base, "--seed", "4", "--out", str(tmp_path / "other")]) == 0
    err = capsys.readouterr().err
    assert "under seed 4 (the session's: 3)" in err and "not the session's" in err


def test_a_sweep_replays_each_recording_only_where_it_can(
    recorded: Path, line_files: tuple[Path, Path], tmp_path: Path
) -> None:
    """A study's folder holds recordings of both shapes and every input kind: ``--users``
    of it plans each recording on its own scenario and protocol, under the controllers that
    take its kind of input, and the simulated users on everything."""
    from acord_bench.sweep.engine import plan

    line = str(line_files[0])
    jobs = plan(
        ["acord", "library"], [line, "house"], [str(recorded), str(EARLY["menu"]), "steady"], [3]
    )
    cells = {(j.controller, j.scenario, Path(j.user).name) for j in jobs}
    assert cells == {
        ("acord", line, "recording.json"),
        ("library", line, "early-recording-library.json"),
        *((c, s, "steady") for c in ("acord", "library") for s in (line, "house")),
    }
    assert len(jobs) == len(list(jobs)) == 6 and [j.key for j in jobs[:]] == [j.key for j in jobs]
    with pytest.raises(AcordBenchError, match="holds menu input, and none of the controllers"):
        plan(["acord"], [line], [str(EARLY["menu"])], [3])
