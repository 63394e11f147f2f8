"""People's study data: a participant id is a safe folder name, a person's data is never
replaced (a reused id is refused; --resume runs only the unfinished trials), a report of no
trials is an error, and play's and study's numbers are checked before anything runs."""

from __future__ import annotations

import hashlib
import math
import shutil
import string
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.cli import main
from acord_bench.errors import AcordBenchError, BadArgumentError, ConfigFileError
from acord_bench.human.sources import ScriptedSource
from acord_bench.human.study import (
    PARTICIPANT_MAX,
    check_participant,
    participant_problem,
    run_study,
)

# A 60 mm stroke and a scripted input for it, shared by the people-in-the-loop tests.
_DATA = Path(__file__).parent / "data"
LINE = (_DATA / "line.toml").read_text()
SCRIPT = (_DATA / "line_script.toml").read_text()
ID_CHARS = string.ascii_letters + string.digits + "._-"


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("inputs")
    (tmp / "line.toml").write_text(LINE)
    (tmp / "script.toml").write_text(SCRIPT)
    return tmp / "line.toml", tmp / "script.toml"


def _digests(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` (but the study log) -> its content's sha256."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != "study.json"}


def _study(participant: str, out: Path, script: Path, line: Path, *,
           controllers: tuple[str, ...] = ("acord", "library"), calls: list[str] | None = None,
           fail_at: int | None = None, **kwargs) -> Path:  # noqa: ANN003
    """A scripted study (DIRECT, no questions, no practice unless asked); ``fail_at``: the
    session (1-based) at which the person's input breaks off, as a crash would."""
    calls = [] if calls is None else calls

    def source(controller: str) -> ScriptedSource:
        calls.append(controller)
        if fail_at is not None and len(calls) == fail_at:
            raise KeyboardInterrupt
        return ScriptedSource.from_file(script)

    options = {"gui": False, "questions": False, "practice": False, "intent": "steady",
               "announce": lambda _: None, **kwargs}
    return run_study(participant, list(controllers), [str(line)], out=out,
                     make_source=source, **options)


# ---- participant ids --------------------------------------------------------------------


_TRICKY = st.sampled_from(["", ".", "..", "../x", "../../x", "/abs", "a/b", "a\\b", "P1\x00",
                           "P\u202e1", "P1\n", " P1", "-P1", ".hidden", "x" * 65, "P\u00e91",
                           "\uff30\uff11", "P1\u200b", "C:x", "~", "$HOME", "P1 "])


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
@given(st.one_of(st.text(min_size=1).filter(lambda s: bool(participant_problem(s))), _TRICKY
                 .filter(lambda s: bool(participant_problem(s)))))
def test_a_refused_id_writes_nothing(participant: str) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "study" / "inner"
        with pytest.raises(BadArgumentError, match="is not allowed"):
            run_study(participant, ["acord"], ["heart"], out=out, make_source=lambda c: None,
                      gui=False)
        assert list(Path(tmp).iterdir()) == []


def test_the_command_line_refuses_a_path_as_an_id(tmp_path: Path, files, capsys) -> None:  # noqa: ANN001
    line, script = files
    out = tmp_path / "study"
    for bad in ("../../escaped", str(tmp_path / "abs"), "P1\u202e", ".."):
        with pytest.raises(SystemExit) as stop:
            main(["study", "--participant", bad, "--direct", "--script", str(script),
                  "--scenarios", str(line), "--out", str(out)])
        assert stop.value.code == 2
        err = capsys.readouterr().err
        assert "is not allowed" in err and "letters A-Z and a-z" in err
    assert list(tmp_path.iterdir()) == []  # not even the study folder
    assert not (tmp_path.parent / "escaped").exists()


# ---- a person's data is never replaced -----------------------------------------------------


def test_a_reused_id_is_refused_and_resume_runs_only_unfinished_trials(
        tmp_path: Path, files) -> None:  # noqa: ANN001
    line, script = files
    out = tmp_path / "study"
    with pytest.raises(KeyboardInterrupt):  # the second condition's trial breaks off
        _study("P3", out, script, line, fail_at=2)
    folder = out / "P3"
    finished = _digests(folder)
    assert len([k for k in finished if k.endswith("recording.json")]) == 1

    # the same id again: refused, nothing touched, and the message says how to go on
    with pytest.raises(BadArgumentError, match=r"never replaced.*new --participant.*--resume"):
        _study("P3", out, script, line)
    assert _digests(folder) == finished
    # a resume with other settings than the study's own: refused, nothing touched
    for changed, switch in (({"seed": 4}, "--seed"), ({"controllers": ("acord",)},
                                                      "--controllers")):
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

    log = json.loads((folder / "study.json").read_text())
    assert log["finished"] is True and len(log["trials"]) == 2

    # a finished study resumed runs nothing; a foreign folder in it stops a resume
    calls.clear()
    _study("P3", out, script, line, resume=True, calls=calls)
    assert calls == [] and _digests(folder) == after
    (folder / "99-other-heart").mkdir()
    with pytest.raises(BadArgumentError, match="not a session of this study's plan"):
        _study("P3", out, script, line, resume=True)
    with pytest.raises(BadArgumentError, match="no study .* to resume"):
        _study("P4", out, script, line, resume=True)


def test_names_are_checked_before_a_folder_is_made(tmp_path: Path, files) -> None:  # noqa: ANN001
    line, script = files
    out = tmp_path / "study"
    for kwargs, words in (({"controllers": ("acord", "nope")}, "unknown controller"),
                          ({"controllers": ("acord", "acord")}, "twice"),
                          ({"controllers": ()}, "names none"),
                          ({"protocol": "nope"}, "unknown protocol"),
                          ({"intent": "nope"}, "unknown intent"),
                          ({"seed": -1}, "0 or more"),
                          ({"speed": math.nan}, "speed must be above 0")):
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
    err = [x for x in capsys.readouterr().err.splitlines()
           if not x.startswith("pybullet build time")]
    return code, err


def test_a_report_of_no_trials_is_an_error(tmp_path: Path, study: Path, capsys) -> None:  # noqa: ANN001
    empty = tmp_path / "empty"
    empty.mkdir()
    practice_only = tmp_path / "practice"
    shutil.copytree(study / "P1" / "practice-acord", practice_only / "P1" / "practice-acord")
    for folder, words in ((empty, "holds no study trials"), (practice_only, "no study trials"),
                          (tmp_path / "absent", "is not a folder")):
        code, err = _report(folder, tmp_path / "report.md", capsys)
        assert code == 2 and len(err) == 1 and words in err[0], err
    assert not (tmp_path / "report.md").exists()
    code, err = _report(study, tmp_path / "report.md", capsys)
    assert code == 0, err
    assert (tmp_path / "report.md").read_text().startswith("# Study report")


def test_a_report_never_pools_unlike_trials_or_writes_over_a_file(tmp_path: Path, study: Path,
                                                                  capsys) -> None:  # noqa: ANN001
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
    mine.write_text("my own notes\n")
    code, err = _report(study, mine, capsys)
    assert code == 2 and "is not a study report" in err[-1]
    assert mine.read_text() == "my own notes\n"


# ---- play's numbers and folders ------------------------------------------------------------


@pytest.mark.parametrize("speed", ["nan", "inf", "-inf", "0", "-1", "0.0", "fast", ""])
def test_play_and_study_refuse_a_speed_that_is_no_pace(speed: str, files, capsys) -> None:  # noqa: ANN001
    line, script = files
    for cmd in (["play", "--controller", "acord"], ["study", "--participant", "P1"]):
        with pytest.raises(SystemExit) as stop:
            main([*cmd, "--direct", "--script", str(script), f"--speed={speed}",
                  "--out", "/nonexistent/never"])
        assert stop.value.code == 2
        assert "--speed must be a number above 0" in capsys.readouterr().err


def test_speed_max_and_positive_numbers_are_paces() -> None:
    from acord_bench.cli.play import speed_arg
    from acord_bench.human.session import check_speed

    assert speed_arg("max") == math.inf and speed_arg("2.5") == 2.5
    for bad in (0, -1.0, math.nan, True, "1"):
        with pytest.raises(BadArgumentError):
            check_speed(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("args", [["--seed=-1"], ["--seed", "1.5"],
                                  ["--participant", "../x"]])
def test_play_refuses_other_bad_numbers_and_ids(args: list[str], capsys) -> None:  # noqa: ANN001
    with pytest.raises(SystemExit) as stop:
        main(["play", "--controller", "acord", "--direct", *args, "--out", "/nonexistent/x"])
    assert stop.value.code == 2
    assert "error: argument" in capsys.readouterr().err


def test_play_never_replaces_a_session_or_writes_into_a_foreign_folder(
        tmp_path: Path, files) -> None:  # noqa: ANN001
    from acord_bench.human.session import play

    line, script = files

    def session(out: Path) -> None:
        play("acord", str(line), out=out, source=ScriptedSource.from_file(script), gui=False,
             questions=False)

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
    (tmp_path / "a-file").write_text("x")
    with pytest.raises(BadArgumentError, match="existing file"):
        session(tmp_path / "a-file")


@pytest.mark.parametrize(("text", "field"), [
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
])
def test_a_bad_script_names_its_field(tmp_path: Path, text: str, field: str) -> None:
    path = tmp_path / "script.toml"
    path.write_text(text + "\n")
    with pytest.raises(ConfigFileError) as info:
        ScriptedSource.from_file(path)
    assert info.value.path == str(path) and info.value.field == field, str(info.value)
    as_json = tmp_path / "script.json"
    as_json.write_text('{"keyframes": [[0.0, NaN, 0.5]]}')
    with pytest.raises(ConfigFileError, match="keyframes\\[0\\]\\[1\\].*finite"):
        ScriptedSource.from_file(as_json)


def test_a_session_that_could_not_be_recorded_is_refused_before_it_runs(
        tmp_path: Path, files) -> None:  # noqa: ANN001
    from acord_bench.human.session import play

    line, script = files
    odd = tmp_path / "li\nne.toml"
    odd.write_text(LINE)
    with pytest.raises(BadArgumentError, match="--scenario .* cannot be recorded"):
        play("acord", str(odd), out=tmp_path / "out", source=ScriptedSource.from_file(script),
             gui=False, questions=False)
    assert not (tmp_path / "out").exists()
    # a source giving NaN stops the session with the reason, and nothing is recorded
    broken = ScriptedSource(lambda t: [math.nan, 0.5] if t > 0.5 else [0.5, 0.5])
    with pytest.raises(AcordBenchError, match=r"gave \[nan, 0.5\] at t = 0.55 s"):
        play("acord", str(line), out=tmp_path / "nan", source=broken, gui=False,
             questions=False)
    assert not (tmp_path / "nan" / "recording.json").exists()


def test_a_report_replaces_only_a_study_report_unless_forced(tmp_path: Path, study: Path,
                                                             capsys) -> None:  # noqa: ANN001
    report = tmp_path / "r.md"
    assert _report(study, report, capsys)[0] == 0
    assert _report(study, report, capsys)[0] == 0  # its own report: written again
    other = tmp_path / "leaderboard.md"
    other.write_text("# Leaderboard\n\nMade by acord-bench run\n")
    code, err = _report(study, other, capsys)
    assert code == 2 and "--force" in err[-1] and other.read_text().startswith("# Leaderboard")
    code = main(["study-report", str(study), "--fit", "none", "--force", "--out", str(other)])
    assert code == 0 and other.read_text().startswith("# Study report")
