"""A person in the loop: play (under Xvfb, a script standing in for the person), recordings
replayed as users, the study's counterbalancing and its report."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from acord_bench.errors import AcordBenchError

# A 60 mm stroke and a scripted input for it, shared by the people-in-the-loop tests.
_DATA = Path(__file__).parent / "data"
LINE = (_DATA / "line.toml").read_text(encoding="utf-8")
SCRIPT = (_DATA / "line_script.toml").read_text(encoding="utf-8")


def _cli(
    *args: str,
    env: dict[str, str] | None = None,
    wrap: list[str] | None = None,
    timeout: float = 300,
) -> subprocess.CompletedProcess[str]:
    cmd = [*(wrap or []), sys.executable, "-m", "acord_bench.cli", *args]
    return subprocess.run(
        cmd, capture_output=True, text=True, timeout=timeout, env={**os.environ, **(env or {})}
    )


def _comparable(scores: dict) -> dict:
    return {k: v for k, v in scores.items() if k not in ("wall_time_s", "config", "user")}


@pytest.fixture
def files(tmp_path: Path) -> tuple[Path, Path]:
    (tmp_path / "line.toml").write_text(LINE, encoding="utf-8")
    (tmp_path / "script.toml").write_text(SCRIPT, encoding="utf-8")
    return tmp_path / "line.toml", tmp_path / "script.toml"


def test_play_under_xvfb_paints_and_replays(tmp_path: Path, files: tuple[Path, Path]) -> None:
    if shutil.which("xvfb-run") is None:
        pytest.skip(
            "xvfb-run is not installed (apt-get install xvfb xauth): the GUI test "
            "needs a virtual display"
        )
    _, script = files
    heart = tmp_path / "small_heart.toml"
    from acord_bench.scenarios.shapes import load_scenario  # noqa: F401 - the file exists

    text = Path(__file__).resolve().parents[2] / "scenarios/data/scenarios/heart.toml"
    heart.write_text(
        text.read_text(encoding="utf-8").replace("scale = 1.0", "scale = 0.55"), encoding="utf-8"
    )
    out = tmp_path / "play"
    done = _cli(
        "play",
        "--controller",
        "acord",
        "--scenario",
        str(heart),
        "--script",
        str(script),
        "--no-questions",
        "--speed",
        "max",
        "--out",
        str(out),
        wrap=["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24"],
    )
    assert done.returncode == 0, done.stderr[-3000:]
    for name in (
        "painting.png",
        "scores.json",
        "style.png",
        "trace.csv",
        "recording.json",
        "screenshot.png",
    ):
        assert (out / name).is_file(), name
    from PIL import Image

    shot = np.asarray(Image.open(out / "screenshot.png").convert("RGB")).astype(int)
    r, g, b = shot[..., 0], shot[..., 1], shot[..., 2]
    paint = (b > r + 40) & (b > g + 25)  # the ink's blue on the paper
    red = (r > 150) & (g < 110) & (b < 110)  # the template line where paint left it
    grey = (abs(r - g) < 12) & (abs(g - b) < 12) & (r < 120)  # the arm
    assert paint.sum() > 300, paint.sum()
    # The red line shows only where the paint left it: little, with a policy that covers well.
    assert red.sum() > 0, red.sum()
    assert grey.sum() > 5000, grey.sum()
    rec = json.loads((out / "recording.json").read_text(encoding="utf-8"))
    assert rec["input_kind"] == "sliders" and rec["controller"] == "acord"
    assert len(rec["inputs"]) == len(rec["t"]) == len(rec["progress"]) > 10
    assert rec["versions"]["acord-bench"]
    # the recording replays (DIRECT, through `episode --user`) to the same scores
    replay = tmp_path / "replay"
    done = _cli(
        "episode",
        "--controller",
        "acord",
        "--scenario",
        str(heart),
        "--user",
        str(out / "recording.json"),
        "--out",
        str(replay),
    )
    assert done.returncode == 0, done.stderr[-3000:]
    live = json.loads((out / "scores.json").read_text(encoding="utf-8"))
    again = json.loads((replay / "scores.json").read_text(encoding="utf-8"))
    assert _comparable(live) == _comparable(again)


def test_recording_replays_to_the_same_scores(tmp_path: Path, files) -> None:  # noqa: ANN001
    from acord_bench.human.session import play
    from acord_bench.human.sources import ScriptedSource
    from acord_bench.rollout import run_episode

    line, script = files
    for controller in ("shared_autonomy", "library"):
        session = play(
            controller,
            str(line),
            out=tmp_path / controller,
            source=ScriptedSource.from_file(script),
            gui=False,
            questions=False,
            seed=3,
            intent="steady",
        )
        replay = run_episode(
            controller, str(line), tmp_path / controller / "recording.json", seed=3
        )
        assert _comparable(session.record.scores) == _comparable(replay.scores)
        assert replay.user == session.recording.name
        assert np.isfinite(replay.scores["intent_error"])  # the intent came with it


def test_a_recording_is_refused_by_a_controller_of_another_kind(tmp_path: Path, files) -> None:  # noqa: ANN001
    from acord_bench.human.session import play
    from acord_bench.human.sources import ScriptedSource
    from acord_bench.rollout import run_episode

    line, script = files
    play(
        "acord",
        str(line),
        out=tmp_path / "play",
        source=ScriptedSource.from_file(script),
        gui=False,
        questions=False,
    )
    with pytest.raises(AcordBenchError, match="holds sliders input.*takes joystick"):
        run_episode("shared_autonomy", str(line), tmp_path / "play" / "recording.json")


def test_a_script_that_does_not_fit_the_controller_says_its_file_and_field(
    tmp_path: Path,
    files,  # noqa: ANN001
) -> None:
    """A script's -1..1 rows are a joystick's: sliders take 0 to 1, and a menu's choice is
    one of its presets. Both were found only in the episode (a -1 slider taken as it is, a
    choice of 99 a controller error): now the file and the field, before anything runs."""
    from acord_bench.errors import ConfigFileError
    from acord_bench.human.session import play
    from acord_bench.human.sources import ScriptedSource

    line, _ = files
    cases = {
        "acord": ("keyframes = [[0.0, 0.5, 0.5], [1.0, -0.5, 0.5]]\n", "keyframes[1][1]"),
        "library": ("choice = 99\n", "choice"),
    }
    for controller, (text, field) in cases.items():
        script = tmp_path / f"{controller}.toml"
        script.write_text(text, encoding="utf-8")
        with pytest.raises(ConfigFileError) as info:
            play(
                controller,
                str(line),
                out=tmp_path / f"out-{controller}",
                source=ScriptedSource.from_file(script),
                gui=False,
                questions=False,
            )
        assert (info.value.path, info.value.field) == (str(script), field)


def test_without_a_display_play_and_study_say_so(files) -> None:  # noqa: ANN001
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    for args in (["play", "--controller", "acord"], ["study", "--participant", "P1"]):
        done = subprocess.run(
            [sys.executable, "-m", "acord_bench.cli", *args],
            capture_output=True,
            text=True,
            env=env,
            timeout=60,
        )
        assert done.returncode == 2
        # (pybullet itself prints its build time on import; that line is not ours)
        lines = [
            x for x in done.stderr.strip().splitlines() if not x.startswith("pybullet build time")
        ]
        assert len(lines) == 1 and "xvfb-run -a acord-bench" in lines[0], done.stderr


def test_latin_square_is_balanced() -> None:
    from acord_bench.human.study import condition_order, williams_rows

    for n in (2, 3, 4):
        rows = williams_rows(n)
        assert len(rows) == (n if n % 2 == 0 else 2 * n)
        firsts = [row[0] for row in rows]
        assert sorted(set(firsts)) == list(range(n))
        assert len({firsts.count(c) for c in range(n)}) == 1
        pairs = [(row[i], row[i + 1]) for row in rows for i in range(n - 1)]
        counts = {pairs.count((a, b)) for a in range(n) for b in range(n) if a != b}
        assert len(counts) == 1  # every condition follows every other equally often
    assert condition_order(["a", "b", "c"], 0) != condition_order(["a", "b", "c"], 1)


def _after_condition_replies(questionnaire: str = "paper") -> tuple[list[str], dict]:
    """One terminal reply per after-condition item of ``questionnaire`` (each Likert item
    its second point, each text item a sentence), and the answers they give."""
    from acord_bench.human.questionnaire import load_questionnaire

    replies, want = [], {}
    for section in load_questionnaire(questionnaire).sections_when("after_condition"):
        for item in section.items:
            assert item.kind in ("likert", "text"), item  # what the paper asks after a session
            reply = "2" if item.kind == "likert" else "It followed me."
            replies.append(reply)
            want.setdefault(section.id, {})[item.id] = 2 if item.kind == "likert" else reply
    return replies, want


def test_play_asks_the_questionnaire_files_after_condition_sections(
    tmp_path: Path, files, capsys
) -> None:  # noqa: ANN001
    """The paper's 5-point items (NASA-TLX, UTAUT, its own two and its open question), each
    answer checked (an answer off the scale is asked again), kept in recording.json; the
    recording still replays to the session's scores."""
    import io

    from acord_bench.human.session import play
    from acord_bench.human.sources import ScriptedSource
    from acord_bench.rollout import run_episode
    from acord_bench.scenarios.recorded_user import load_recording

    line, script = files
    replies, want = _after_condition_replies()
    stdin = io.StringIO("\n".join(["7", *replies]) + "\n")  # 7: off the 5-point scale
    session = play(
        "acord",
        str(line),
        out=tmp_path / "s",
        source=ScriptedSource.from_file(script),
        gui=False,
        seed=3,
        intent="steady",
        stdin=stdin,
    )
    shown = capsys.readouterr().out
    assert "7 is out of range: a whole number from 1 (Very low) to 5 (Very high)" in shown
    assert "I had control over the robot's behavior" in shown
    rec = load_recording(tmp_path / "s" / "recording.json")
    assert rec.survey is not None and rec.survey["complete"] is True
    assert rec.survey["questionnaire"] == "paper" and len(rec.survey["digest"]) == 64
    assert rec.survey["answers"] == want
    assert rec.questionnaire == {}  # the 7-point items are gone
    replay = run_episode("acord", str(line), tmp_path / "s" / "recording.json", seed=3)
    assert _comparable(replay.scores) == _comparable(session.record.scores)


def test_a_questionnaire_stopped_midway_keeps_what_was_answered(tmp_path: Path, files) -> None:  # noqa: ANN001
    import io

    from acord_bench.human.session import play
    from acord_bench.human.sources import ScriptedSource
    from acord_bench.scenarios.recorded_user import load_recording

    line, script = files
    play(
        "acord",
        str(line),
        out=tmp_path / "s",
        source=ScriptedSource.from_file(script),
        gui=False,
        stdin=io.StringIO("4\n5\n"),
    )  # then the input ends (Ctrl-D)
    rec = load_recording(tmp_path / "s" / "recording.json")
    assert rec.survey is not None and rec.survey["complete"] is False
    assert rec.survey["answers"] == {"tlx": {"tlx_mental": 4, "tlx_physical": 5}}


def test_a_questionnaire_with_nothing_to_ask_after_a_session_is_refused_first(
    tmp_path: Path, files
) -> None:  # noqa: ANN001
    from acord_bench.cli import main
    from acord_bench.human.questionnaire import questionnaires_dir
    from acord_bench.human.session import play
    from acord_bench.human.sources import ScriptedSource

    line, script = files
    text = (questionnaires_dir() / "paper.toml").read_text(encoding="utf-8")
    only_final = tmp_path / "final_only.toml"  # every after-condition section made final
    only_final.write_text(
        text.replace('when = "after_condition"', 'when = "final"'), encoding="utf-8"
    )
    with pytest.raises(AcordBenchError, match="no section with when = 'after_condition'"):
        play(
            "acord",
            str(line),
            out=tmp_path / "s",
            source=ScriptedSource.from_file(script),
            gui=False,
            questionnaire=only_final,
        )
    assert not (tmp_path / "s").exists()  # refused before the session: nothing made
    code = main(
        [
            "play",
            "--controller",
            "acord",
            "--scenario",
            str(line),
            "--direct",
            "--script",
            str(script),
            "--no-questions",
            "--questionnaire",
            "paper",
            "--out",
            str(tmp_path / "t"),
        ]
    )
    assert code == 2 and not (tmp_path / "t").exists()


def test_the_paint_kernels_are_warm_before_the_sessions_clock_starts(
    tmp_path: Path, files, monkeypatch: pytest.MonkeyPatch
) -> None:  # noqa: ANN001
    """play warms up (the compiled stamps, matplotlib) before the real-time pacing takes its
    first stamp, and the warm-up compiles every stamp a session paints with: nothing is
    compiled once the clock runs, so no first step stalls on it."""
    from acord_bench.human import session as session_module
    from acord_bench.human.sources import ScriptedSource

    line, script = files
    events: list[str] = []
    warm_up = session_module.warm_up
    step = session_module.RealTime.step

    def warm() -> None:
        events.append("warm up")
        warm_up()

    def stepped(self, action):  # noqa: ANN001, ANN202
        events.append("step")
        return step(self, action)

    monkeypatch.setattr(session_module, "warm_up", warm)
    monkeypatch.setattr(session_module.RealTime, "step", stepped)
    kernels = pytest.importorskip("acord_bench.scenarios.raster_kernels")
    compiled: dict[str, list] = {}

    def spy(self, action):  # noqa: ANN001, ANN202
        if not compiled:  # the first step: what the warm-up compiled
            compiled.update({k: list(getattr(kernels, k).signatures) for k in ("capsule", "hull")})
        return stepped(self, action)

    monkeypatch.setattr(session_module.RealTime, "step", spy)
    session_module.play(
        "acord",
        str(line),
        out=tmp_path / "s",
        gui=False,
        questions=False,
        source=ScriptedSource.from_file(script),
        speed=float("inf"),
    )
    assert events[0] == "warm up" and events.count("warm up") == 1 and "step" in events
    assert all(compiled.values()), compiled  # each stamp compiled for the session's types
    after = {k: list(getattr(kernels, k).signatures) for k in compiled}
    assert after == compiled  # and nothing new once the clock ran


def test_study_and_its_report(tmp_path: Path, files) -> None:  # noqa: ANN001
    line, script = files
    out = tmp_path / "study"
    (line.parent / "dash.toml").write_text(  # the practice shape: the stroke upright
        LINE.replace('name = "line"', 'name = "dash"').replace(
            "[[-30, 0], [30, 0]]", "[[0, -30], [0, 30]]"
        ),
        encoding="utf-8",
    )
    for who in ("P1", "P2"):  # the questionnaire: tests/benchmark/test_study_data.py
        done = subprocess.run(
            [
                sys.executable,
                "-m",
                "acord_bench.cli",
                "study",
                "--participant",
                who,
                "--controllers",
                "acord,library",
                "--scenarios",
                str(line),
                "--direct",
                "--script",
                str(script),
                "--speed",
                "max",
                "--intent",
                "steady",
                "--practice-scenarios",
                str(line.parent / "dash.toml"),
                "--no-questions",
                "--out",
                str(out),
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr[-3000:]
    log1 = json.loads((out / "P1" / "participant.json").read_text(encoding="utf-8"))
    log2 = json.loads((out / "P2" / "participant.json").read_text(encoding="utf-8"))
    assert log1["order"] == list(reversed(log2["order"]))
    assert (out / "P1" / "practice-acord" / "recording.json").is_file()
    assert all(t["recorded"] for t in log1["trials"]) and log1["finished"] is True
    report = tmp_path / "report.md"
    done = _cli("study-report", str(out), "--out", str(report), "--fit", "quick")
    assert done.returncode == 0, done.stderr[-3000:]
    text = report.read_text(encoding="utf-8")
    for part in (
        "## Consistency heatmaps",
        "## Coverage and consistency per condition",
        "| acord | library | consistency |",
        "## Participants and questionnaire",
        "2 registered",
        "## Simulated vs human",
        "effective_delay",
    ):
        assert part in text, part
    assert list((tmp_path / "report_img").glob("heat-line-*.png"))
    # a folder of recordings is a list of users for `run --users`
    from acord_bench.cli.common import user_list

    assert len(user_list(str(out))) == 4


def test_a_session_that_ends_before_its_first_step_says_why_and_records_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A script's menu choice the menu does not have ended the episode at once; the session
    then failed at the recording ('a recording holds at least one step'), naming a file the
    user never gave, with the painting written beside it."""
    from acord_bench.cli import main

    script = tmp_path / "menu9.toml"
    script.write_text("choice = 9\n", encoding="utf-8")
    out = tmp_path / "play"
    argv = ["play", "--controller", "library", "--scenario", "triangle", "--script", str(script)]
    argv += ["--direct", "--speed", "max", "--no-questions", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err  # a script file's choice: its file and field
    assert f"{script}: field 'choice': 9 is not one of this menu's 6 presets" in err
    assert not (out / "recording.json").exists() and not (out / "painting.png").exists()
    # a source of no file (a plug-in's device): the session says why it ended
    from acord_bench.errors import AcordBenchError
    from acord_bench.human.session import play
    from acord_bench.human.sources import ScriptedSource

    with pytest.raises(AcordBenchError, match="ended before its first step.*not one of 0..5"):
        play(
            "library",
            "triangle",
            out=tmp_path / "api",
            source=ScriptedSource(lambda t: None, choice=9),
            gui=False,
            questions=False,
        )
    assert not (tmp_path / "api" / "recording.json").exists()
