"""People's study data: a participant id is a safe folder name, a person's data is never
replaced (a reused id is refused; --resume runs only the unfinished trials and questions),
every answer is kept the moment it is given, consent comes first, a report of no trials is an
error, the export is long-format CSV, and play's and study's numbers are checked before
anything runs."""

from __future__ import annotations

import hashlib
import math
import shutil
import string
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.cli import main
from acord_bench.errors import AcordBenchError, BadArgumentError, ConfigFileError
from acord_bench.human.registry import PARTICIPANT_MAX, check_participant, participant_problem
from acord_bench.human.sources import ScriptedSource
from acord_bench.human.study import run_study

# A 60 mm stroke and a scripted input for it, shared by the people-in-the-loop tests.
_DATA = Path(__file__).parent / "data"
LINE = (_DATA / "line.toml").read_text(encoding="utf-8")
SCRIPT = (_DATA / "line_script.toml").read_text(encoding="utf-8")
ID_CHARS = string.ascii_letters + string.digits + "._-"


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("inputs")
    (tmp / "line.toml").write_text(LINE, encoding="utf-8")
    (tmp / "script.toml").write_text(SCRIPT, encoding="utf-8")
    # a practice shape of its own: the stroke turned upright
    (tmp / "dash.toml").write_text(
        LINE.replace('name = "line"', 'name = "dash"').replace(
            "[[-30, 0], [30, 0]]", "[[0, -30], [0, 30]]"
        ),
        encoding="utf-8",
    )
    return tmp / "line.toml", tmp / "script.toml"


def _dash(line: Path) -> str:
    return str(line.parent / "dash.toml")


def _digests(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` (but the participant's record, which notes each session
    date) -> its content's sha256."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != "participant.json"
    }


def _study(
    participant: str,
    out: Path,
    script: Path,
    line: Path,
    *,
    controllers: tuple[str, ...] = ("acord", "library"),
    calls: list[str] | None = None,
    fail_at: int | None = None,
    **kwargs,
) -> Path:  # noqa: ANN003
    """A scripted study (DIRECT, no questions, no practice unless asked); ``fail_at``: the
    session (1-based) at which the person's input breaks off, as a crash would."""
    calls = [] if calls is None else calls

    def source(controller: str) -> ScriptedSource:
        calls.append(controller)
        if fail_at is not None and len(calls) == fail_at:
            raise KeyboardInterrupt
        return ScriptedSource.from_file(script)

    options = {
        "gui": False,
        "questions": False,
        "practice": False,
        "intent": "steady",
        "announce": lambda _: None,
        "practice_scenarios": [_dash(line)],
        **kwargs,
    }
    return run_study(
        participant, list(controllers), [str(line)], out=out, make_source=source, **options
    )


# ---- participant ids --------------------------------------------------------------------


_TRICKY = st.sampled_from(
    [
        "",
        ".",
        "..",
        "../x",
        "../../x",
        "/abs",
        "a/b",
        "a\\b",
        "P1\x00",
        "P\u202e1",
        "P1\n",
        " P1",
        "-P1",
        ".hidden",
        "x" * 65,
        "P\u00e91",
        "\uff30\uff11",
        "P1\u200b",
        "C:x",
        "~",
        "$HOME",
        "P1 ",
    ]
)


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.text(), st.text(alphabet=ID_CHARS, max_size=70), _TRICKY))
def test_no_accepted_id_leaves_the_study_folder(participant: str) -> None:
    study = Path("/tmp/acord-study-root")  # only resolved, never written
    if participant_problem(participant):
        with pytest.raises(BadArgumentError, match="letters A-Z and a-z, the digits 0-9"):
            check_participant(participant)
        return
    target = (study / participant).resolve()
    assert target.parent == study.resolve() and target.name == participant
    assert 1 <= len(participant) <= PARTICIPANT_MAX
    assert set(participant) <= set(ID_CHARS) and participant[0] not in "._-"


@settings(max_examples=60, deadline=None)
@given(
    st.one_of(
        st.text(min_size=1).filter(lambda s: bool(participant_problem(s))),
        _TRICKY.filter(lambda s: bool(participant_problem(s))),
    )
)
def test_a_refused_id_writes_nothing(participant: str) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "study" / "inner"
        with pytest.raises(BadArgumentError, match="is not allowed"):
            run_study(
                participant, ["acord"], ["heart"], out=out, make_source=lambda c: None, gui=False
            )
        assert list(Path(tmp).iterdir()) == []


def test_the_command_line_refuses_a_path_as_an_id(tmp_path: Path, files, capsys) -> None:  # noqa: ANN001
    line, script = files
    out = tmp_path / "study"
    for bad in ("../../escaped", str(tmp_path / "abs"), "P1\u202e", ".."):
        with pytest.raises(SystemExit) as stop:
            main(
                [
                    "study",
                    "--participant",
                    bad,
                    "--direct",
                    "--script",
                    str(script),
                    "--scenarios",
                    str(line),
                    "--out",
                    str(out),
                ]
            )
        assert stop.value.code == 2
        err = capsys.readouterr().err
        assert "is not allowed" in err and "letters A-Z and a-z" in err
    assert list(tmp_path.iterdir()) == []  # not even the study folder
    assert not (tmp_path.parent / "escaped").exists()


# ---- a person's data is never replaced -----------------------------------------------------


def test_a_reused_id_is_refused_and_resume_runs_only_unfinished_trials(
    tmp_path: Path, files
) -> None:  # noqa: ANN001
    line, script = files
    out = tmp_path / "study"
    with pytest.raises(KeyboardInterrupt):  # the second condition's trial breaks off
        _study("P3", out, script, line, fail_at=2)
    folder = out / "P3"
    finished = _digests(folder)
    assert len([k for k in finished if k.endswith("recording.json")]) == 1

    # the same id again: refused, nothing touched, and the message says how to go on
    with pytest.raises(
        BadArgumentError,
        match=r"registered .* already.*never replaced.*new "
        r"--participant.*--resume",
    ):
        _study("P3", out, script, line)
    assert _digests(folder) == finished
    # a resume with other settings than the study's own: refused, nothing touched
    changed: dict[str, Any]
    for changed, switch in (
        ({"seed": 4}, "--seed"),
        ({"controllers": ("acord",)}, "--controllers"),
    ):
        with pytest.raises(BadArgumentError, match=switch):
            _study("P3", out, script, line, resume=True, **changed)
        assert _digests(folder) == finished

    calls: list[str] = []
    _study("P3", out, script, line, resume=True, calls=calls)
    assert len(calls) == 1  # only the unfinished trial ran
    after = _digests(folder)
    assert {k: after[k] for k in finished} == finished  # the finished trial is as it was
    assert len([k for k in after if k.endswith("recording.json")]) == 2
    import json

    log = json.loads((folder / "participant.json").read_text(encoding="utf-8"))
    assert log["finished"] is True and len(log["trials"]) == 2
    assert all(t["recorded"] for t in log["trials"])
    assert [s["resumed"] for s in log["sessions"]] == [False, True]  # a date per session

    # a finished study resumed runs nothing and says so, its record as it was
    calls.clear()
    with pytest.raises(BadArgumentError, match="is finished .* nothing to resume"):
        _study("P3", out, script, line, resume=True, calls=calls)
    assert calls == [] and _digests(folder) == after
    # a foreign folder in an unfinished one's stops a resume
    with pytest.raises(KeyboardInterrupt):
        _study("P5", out, script, line, fail_at=2)
    (out / "P5" / "99-other-heart").mkdir()
    with pytest.raises(BadArgumentError, match="not a session of P5's plan"):
        _study("P5", out, script, line, resume=True)
    with pytest.raises(BadArgumentError, match="no study .* to resume"):
        _study("P4", out, script, line, resume=True)
    with pytest.raises(BadArgumentError, match="holds no study .* nobody to resume"):
        _study("P3", tmp_path / "elsewhere", script, line, resume=True)
    assert not (tmp_path / "elsewhere").exists()  # a refused resume writes nothing


def test_names_are_checked_before_a_folder_is_made(tmp_path: Path, files) -> None:  # noqa: ANN001
    line, script = files
    out = tmp_path / "study"
    kwargs: dict[str, Any]
    for kwargs, words in (
        ({"controllers": ("acord", "nope")}, "unknown controller"),
        ({"controllers": ("acord", "acord")}, "twice"),
        ({"controllers": ()}, "names none"),
        ({"protocol": "nope"}, "unknown protocol"),
        ({"intent": "nope"}, "unknown intent"),
        ({"seed": -1}, "0 or more"),
        ({"speed": math.nan}, "speed must be above 0"),
    ):
        with pytest.raises(AcordBenchError, match=words):
            _study("P5", out, script, line, **kwargs)
        assert not out.exists()


# ---- study-report ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def study(files, tmp_path_factory: pytest.TempPathFactory) -> Path:  # noqa: ANN001
    line, script = files
    out = tmp_path_factory.mktemp("report") / "study"
    _study("P1", out, script, line, controllers=("acord",), practice=True)
    return out


def _report(study_dir: Path, out: Path, capsys) -> tuple[int, list[str]]:  # noqa: ANN001
    code = main(["study-report", str(study_dir), "--fit", "none", "--out", str(out)])
    err = [
        x for x in capsys.readouterr().err.splitlines() if not x.startswith("pybullet build time")
    ]
    return code, err


def test_a_report_of_no_trials_is_an_error(tmp_path: Path, study: Path, capsys) -> None:  # noqa: ANN001
    empty = tmp_path / "empty"
    empty.mkdir()
    practice_only = tmp_path / "practice"
    shutil.copytree(study / "P1" / "practice-acord", practice_only / "P1" / "practice-acord")
    for folder, words in (
        (empty, "holds no study trials"),
        (practice_only, "no study trials"),
        (tmp_path / "absent", "is not a folder"),
    ):
        code, err = _report(folder, tmp_path / "report.md", capsys)
        assert code == 2 and len(err) == 1 and words in err[0], err
    assert not (tmp_path / "report.md").exists()
    code, err = _report(study, tmp_path / "report.md", capsys)
    assert code == 0, err
    assert (tmp_path / "report.md").read_text(encoding="utf-8").startswith("# Study report")


def test_a_report_never_pools_unlike_trials_or_writes_over_a_file(
    tmp_path: Path, study: Path, capsys
) -> None:  # noqa: ANN001
    copied = tmp_path / "copied"
    shutil.copytree(study, copied)
    shutil.copytree(copied / "P1", copied / "P1-again")
    code, err = _report(copied, tmp_path / "r.md", capsys)
    assert code == 2 and "counted twice" in err[-1], err

    damaged = tmp_path / "damaged"
    shutil.copytree(study, damaged)
    trial = next(p for p in (damaged / "P1").iterdir() if p.name.startswith("01-"))
    (trial / "paint.npz").write_bytes(b"not a zip")
    code, err = _report(damaged, tmp_path / "r.md", capsys)
    assert code == 2 and f"{trial / 'paint.npz'}: cannot be read" in err[-1], err

    mine = tmp_path / "notes.md"
    mine.write_text("my own notes\n", encoding="utf-8")
    code, err = _report(study, mine, capsys)
    assert code == 2 and "is not a study report" in err[-1]
    assert mine.read_text(encoding="utf-8") == "my own notes\n"


# ---- play's numbers and folders ------------------------------------------------------------


@pytest.mark.parametrize("speed", ["nan", "inf", "-inf", "0", "-1", "0.0", "fast", ""])
def test_play_and_study_refuse_a_speed_that_is_no_pace(speed: str, files, capsys) -> None:  # noqa: ANN001
    line, script = files
    for cmd in (["play", "--controller", "acord"], ["study", "--participant", "P1"]):
        with pytest.raises(SystemExit) as stop:
            main(
                [
                    *cmd,
                    "--direct",
                    "--script",
                    str(script),
                    f"--speed={speed}",
                    "--out",
                    "/nonexistent/never",
                ]
            )
        assert stop.value.code == 2
        assert "--speed must be a number above 0" in capsys.readouterr().err


def test_speed_max_and_positive_numbers_are_paces() -> None:
    from acord_bench.cli.play import speed_arg
    from acord_bench.human.session import check_speed

    assert speed_arg("max") == math.inf and speed_arg("2.5") == 2.5
    for bad in (0, -1.0, math.nan, True, "1"):
        with pytest.raises(BadArgumentError):
            check_speed(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("args", [["--seed=-1"], ["--seed", "1.5"], ["--participant", "../x"]])
def test_play_refuses_other_bad_numbers_and_ids(args: list[str], capsys) -> None:  # noqa: ANN001
    with pytest.raises(SystemExit) as stop:
        main(["play", "--controller", "acord", "--direct", *args, "--out", "/nonexistent/x"])
    assert stop.value.code == 2
    assert "error: argument" in capsys.readouterr().err


def test_play_never_replaces_a_session_or_writes_into_a_foreign_folder(
    tmp_path: Path, files
) -> None:  # noqa: ANN001
    from acord_bench.human.session import play

    line, script = files

    def session(out: Path) -> None:
        play(
            "acord",
            str(line),
            out=out,
            source=ScriptedSource.from_file(script),
            gui=False,
            questions=False,
        )

    session(tmp_path / "one")
    before = _digests(tmp_path / "one")
    with pytest.raises(BadArgumentError, match="already holds a recorded session"):
        session(tmp_path / "one")
    assert _digests(tmp_path / "one") == before
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "painting.png").write_bytes(b"a person's own picture")
    with pytest.raises(BadArgumentError, match="did not make"):
        session(theirs)
    assert (theirs / "painting.png").read_bytes() == b"a person's own picture"
    (tmp_path / "a-file").write_text("x", encoding="utf-8")
    with pytest.raises(BadArgumentError, match="existing file"):
        session(tmp_path / "a-file")


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("choice = true", "choice"),
        ("choice = -1", "choice"),
        ("keyframes = [[0.0, nan, 0.5]]", "keyframes[0][1]"),
        ("keyframes = [[0.0, inf, 0.5]]", "keyframes[0][1]"),
        ("keyframes = [[0.0, 0.5]]", "keyframes[0]"),
        ("keyframes = [[0.0, 5.0, 0.5]]", "keyframes[0][1]"),
        ("keyframes = [[-1.0, 0.5, 0.5]]", "keyframes[0][0]"),
        ("keyframes = [[1.0, 0.5, 0.5], [0.5, 0.5, 0.5]]", "keyframes[1][0]"),
        ("keyframes = [[0.0, 'a', 0.5]]", "keyframes[0][1]"),
        ("keyframes = 3", "keyframes"),
        ("keyfames = []", "keyfames"),
    ],
)
def test_a_bad_script_names_its_field(tmp_path: Path, text: str, field: str) -> None:
    path = tmp_path / "script.toml"
    path.write_text(text + "\n", encoding="utf-8")
    with pytest.raises(ConfigFileError) as info:
        ScriptedSource.from_file(path)
    assert info.value.path == str(path) and info.value.field == field, str(info.value)
    as_json = tmp_path / "script.json"
    as_json.write_text('{"keyframes": [[0.0, NaN, 0.5]]}', encoding="utf-8")
    with pytest.raises(ConfigFileError, match="keyframes\\[0\\]\\[1\\].*finite"):
        ScriptedSource.from_file(as_json)


def test_a_session_that_could_not_be_recorded_is_refused_before_it_runs(
    tmp_path: Path, files
) -> None:  # noqa: ANN001
    from acord_bench.human.session import play

    line, script = files
    odd = tmp_path / "li\nne.toml"
    odd.write_text(LINE, encoding="utf-8")
    with pytest.raises(BadArgumentError, match="--scenario .* cannot be recorded"):
        play(
            "acord",
            str(odd),
            out=tmp_path / "out",
            source=ScriptedSource.from_file(script),
            gui=False,
            questions=False,
        )
    assert not (tmp_path / "out").exists()
    # a source giving NaN stops the session with the reason, and nothing is recorded
    broken = ScriptedSource(lambda t: [math.nan, 0.5] if t > 0.5 else [0.5, 0.5])
    with pytest.raises(AcordBenchError, match=r"gave \[nan, 0.5\] at t = 0.55 s"):
        play("acord", str(line), out=tmp_path / "nan", source=broken, gui=False, questions=False)
    assert not (tmp_path / "nan" / "recording.json").exists()


def test_a_report_replaces_only_a_study_report_unless_forced(
    tmp_path: Path, study: Path, capsys
) -> None:  # noqa: ANN001
    report = tmp_path / "r.md"
    assert _report(study, report, capsys)[0] == 0
    assert _report(study, report, capsys)[0] == 0  # its own report: written again
    other = tmp_path / "leaderboard.md"
    other.write_text("# Leaderboard\n\nMade by acord-bench run\n", encoding="utf-8")
    code, err = _report(study, other, capsys)
    assert (
        code == 2
        and "--force" in err[-1]
        and other.read_text(encoding="utf-8").startswith("# Leaderboard")
    )
    code = main(["study-report", str(study), "--fit", "none", "--force", "--out", str(other)])
    assert code == 0 and other.read_text(encoding="utf-8").startswith("# Study report")


# ---- the questionnaire in a study: consent first, every answer kept as it is given ----------


def _lines(section_id: str, n_conditions: int = 2, *, first: str = "1") -> list[str]:
    """Terminal answers to one section of the paper's questionnaire (a ranking: one line per
    condition)."""
    from acord_bench.human.questionnaire import load_questionnaire

    out = []
    for item in load_questionnaire().section(section_id).items:
        if item.kind == "ranking":
            out += [str(i + 1) for i in range(n_conditions)]
        elif item.kind == "text":
            out.append("" if not item.required else "fine")
        elif item.kind == "number":
            out.append("4")
        elif item.kind == "choice":
            out.append(first)
        else:
            out.append("4")
    return out


def _all_lines(n_conditions: int = 2) -> list[str]:
    lines = _lines("consent") + _lines("background")
    for _ in range(n_conditions):
        lines += _lines("tlx") + _lines("utaut") + _lines("paper_items")
    return lines + _lines("rankings", n_conditions) + _lines("comments")


def test_a_study_asks_the_questionnaire_and_keeps_every_answer_through_a_break(
    tmp_path: Path, files
) -> None:  # noqa: ANN001
    import io
    import json

    line, script = files
    out = tmp_path / "study"
    lines = _all_lines()
    cut = len(_lines("consent") + _lines("background")) + 3  # 3 TLX items into condition 1
    with pytest.raises(BadArgumentError, match="input ended before tlx.tlx_performance.*--resume"):
        _study(
            "P1",
            out,
            script,
            line,
            questions=True,
            stdin=io.StringIO("\n".join(lines[:cut]) + "\n"),
            stdout=io.StringIO(),
        )
    record = json.loads((out / "P1" / "participant.json").read_text(encoding="utf-8"))
    assert record["consent"]["given"] is True
    assert record["sections"]["background"]["answers"]["programming"] == 4
    assert record["sections"]["background"]["at"]  # when it was answered
    first = record["order"][0]
    assert record["drafts"][f"{first}/tlx"]["answers"] == {
        "tlx_mental": 4,
        "tlx_physical": 4,
        "tlx_temporal": 4,
    }  # each kept as it was given
    assert (out / "P1" / f"01-{first}-line" / "recording.json").is_file()

    # --resume asks only what is missing: the rest of the TLX onwards
    asked = io.StringIO()
    _study(
        "P1",
        out,
        script,
        line,
        questions=True,
        resume=True,
        stdin=io.StringIO("\n".join(lines[cut:]) + "\n"),
        stdout=asked,
    )
    assert "Informed consent" not in asked.getvalue()
    assert "Mental demand" not in asked.getvalue().split("Workload")[1].split("Using")[0]
    record = json.loads((out / "P1" / "participant.json").read_text(encoding="utf-8"))
    assert record["finished"] is True and record["drafts"] == {}
    for condition in record["order"]:
        answers = record["conditions"][condition]
        assert set(answers) == {"tlx", "utaut", "paper_items"}
        assert answers["paper_items"]["answers"]["in_control"] == 4
    assert record["conditions"][first]["tlx"]["answers"]["tlx_mental"] == 4
    # a ranking is asked over the study's conditions as given (acord, library)
    assert record["sections"]["rankings"]["answers"]["rank_preference"] == {
        "acord": 1,
        "library": 2,
    }
    assert set(record["sections"]["rankings"]["answers"]) == {
        "rank_preference",
        "rank_expression",
        "rank_reliability",
        "rank_mechanism",
    }


def test_no_consent_no_study(tmp_path: Path, files) -> None:  # noqa: ANN001
    import io
    import json

    line, script = files
    out = tmp_path / "study"
    calls: list[str] = []
    _study(
        "P2",
        out,
        script,
        line,
        questions=True,
        calls=calls,
        stdin=io.StringIO("2\n"),
        stdout=io.StringIO(),
    )  # "I do not agree"
    assert calls == []  # no session ran
    record = json.loads((out / "P2" / "participant.json").read_text(encoding="utf-8"))
    assert record["withdrawn"] is True and record["consent"]["given"] is False
    kept = sorted(p.name for p in (out / "P2").iterdir() if not p.name.startswith("."))
    assert kept == ["participant.json"]  # (and the session's lock file, .session.lock)
    with pytest.raises(BadArgumentError, match="withdrew"):
        _study("P2", out, script, line, questions=True, resume=True)


def test_a_killed_study_keeps_every_answer_it_was_given(tmp_path: Path, files) -> None:  # noqa: ANN001
    """The study process killed (SIGKILL, no clean-up) right after the background answers:
    the record is whole and holds them."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    line, script = files
    out = tmp_path / "study"
    cmd = [
        sys.executable,
        "-m",
        "acord_bench.cli",
        "study",
        "--participant",
        "K1",
        "--direct",
        "--script",
        str(script),
        "--controllers",
        "acord",
        "--scenarios",
        str(line),
        "--practice-scenarios",
        _dash(line),
        "--intent",
        "steady",
        "--speed",
        "max",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(
        cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, text=True
    )
    assert proc.stdin is not None
    proc.stdin.write("\n".join(_lines("consent") + _lines("background")) + "\n")
    proc.stdin.flush()  # the study then waits on the TLX, with stdin open
    record_path = out / "K1" / "participant.json"
    deadline = time.monotonic() + 120  # a wait for the answers to arrive, not a timing check
    try:
        while time.monotonic() < deadline:
            if record_path.is_file() and "background" in json.loads(
                record_path.read_text(encoding="utf-8")
            ).get("sections", {}):
                break
            time.sleep(0.2)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    record = json.loads(record_path.read_text(encoding="utf-8"))  # whole: valid JSON
    assert record["consent"]["given"] is True
    assert record["sections"]["background"]["answers"]["gender"] == "Female"
    assert not list((out / "K1").glob(".*.tmp"))  # no half-written file left as the record


def test_study_report_exports_long_format_csvs_and_the_papers_tests(
    tmp_path: Path, files, capsys
) -> None:  # noqa: ANN001
    import csv
    import io

    line, script = files
    out = tmp_path / "study"
    for pid in ("anna", "ben"):  # ids without a number
        lines = _all_lines()
        lines[-2:] = ['=HYPERLINK("http://x")', "better sliders"]  # the open answers
        _study(
            pid,
            out,
            script,
            line,
            questions=True,
            practice=True,
            stdin=io.StringIO("\n".join(lines) + "\n"),
            stdout=io.StringIO(),
        )
    export = tmp_path / "export"
    code = main(
        [
            "study-report",
            str(out),
            "--fit",
            "none",
            "--out",
            str(tmp_path / "r.md"),
            "--export",
            str(export),
        ]
    )
    assert code == 0, capsys.readouterr().err

    def rows(name: str) -> list[dict[str, str]]:
        with (export / name).open(newline="", encoding="utf-8") as fh:
            return list(csv.DictReader(fh))

    people = rows("participants.csv")
    assert [p["participant"] for p in people] == ["anna", "ben"]
    assert {p["order"] for p in people} == {"acord;library", "library;acord"}  # balanced
    trials = rows("trials.csv")
    assert len(trials) == 2 * 4  # per person: a practice run and a trial per condition
    practice = [t for t in trials if t["practice"] == "true"]
    assert {t["scenario"] for t in practice} == {"dash"} and {
        t["scenario"] for t in trials if t["practice"] == "false"
    } == {"line"}
    seeds = [t["seed"] for t in trials]
    assert len(set(seeds)) == len(seeds)  # a seed per participant and trial
    assert all(t["coverage"] and t["recorded"] == "true" for t in trials)
    inputs = rows("inputs.csv")
    from acord_bench.scenarios.recorded_user import load_recording

    for t in trials:  # a row per control step of every session, as recorded
        rec = load_recording(out / t["participant"] / t["folder"] / "recording.json")
        mine = [
            r for r in inputs if (r["participant"], r["folder"]) == (t["participant"], t["folder"])
        ]
        assert len(mine) == len(rec.t) > 0
        assert [float(r["t"]) for r in mine] == rec.t
        if t["condition"] == "library":  # the menu gives no input per step
            assert {r["input_0"] for r in mine} == {""} and t["menu_choice"] != ""
        else:
            assert [float(r["input_0"]) for r in mine] == [
                None if u is None else u[0] for u in rec.inputs
            ]
    answers = rows("questionnaire.csv")
    assert {(a["when"], a["item"]) for a in answers} >= {
        ("consent", "consent"),
        ("demographics", "programming"),
        ("after_condition", "tlx_mental"),
        ("after_condition", "express"),
        ("final", "improvements"),
    }
    tlx = [a for a in answers if a["item"] == "tlx_mental"]
    assert len(tlx) == 4 and {a["condition"] for a in tlx} == {"acord", "library"}
    assert all(a["instrument"] == "nasa_tlx" and a["value"] == "4" for a in tlx)
    comments = [a["text"] for a in answers if a["item"] == "general_comments"]
    assert comments == ['\'=HYPERLINK("http://x")'] * 2  # never a spreadsheet formula
    ranks = rows("rankings.csv")
    assert len(ranks) == 2 * 4 * 2
    pairs = rows("ranking_pairs.csv")
    assert len(pairs) == 2 * 4 and {p["value"] for p in pairs} <= {"1", "-1", "0"}
    report = (tmp_path / "r.md").read_text(encoding="utf-8")
    assert "### After each condition" in report and "### Rankings" in report
    assert "| I had control over the robot's behavior. |" in report
