"""A run's provenance is the one taken when it starts: ``run``, ``simulate-study`` and a
person's ``study`` write the git commit read at their start, even when the checkout's commit
changes while they run (here the git reader is told to answer another commit as soon as the
run's episodes begin)."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from acord_bench import provenance
from acord_bench.human.sources import ScriptedSource

_DATA = Path(__file__).parent / "data"
EARLIER = "e" * 40
AT_START = "a" * 40
LATER = "b" * 40 + "-dirty"


@pytest.fixture
def git_at(monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[str], None]]:
    """The checkout's commit as the git reader answers it: :data:`AT_START` until the
    function this yields sets another. The per-process cache is emptied first, so a read
    made after a change, cached or not, gets the changed commit."""
    now = [AT_START]

    def set_commit(commit: str) -> None:
        now[0] = commit

    monkeypatch.setattr(provenance, "git_commit", lambda: now[0])
    provenance.code_versions.cache_clear()
    yield set_commit
    provenance.code_versions.cache_clear()


def _moving_on_sweep(
    monkeypatch: pytest.MonkeyPatch, move: Callable[[], None], *where: Any
) -> None:
    """``run_sweep``, where each of ``where`` calls it, calls ``move`` as the episodes begin."""
    from acord_bench.sweep import engine

    original = engine.run_sweep

    def moved(*args: Any, **kwargs: Any) -> Any:
        move()
        return original(*args, **kwargs)

    for module in where:
        monkeypatch.setattr(module, "run_sweep", moved)


def test_capture_reads_git_afresh_and_keeps_what_it_read(git_at: Callable[[str], None]) -> None:
    first = provenance.capture_provenance()
    git_at(LATER)
    second = provenance.capture_provenance()
    assert first.git_commit == AT_START and second.git_commit == LATER
    assert first.versions["git_commit"] == AT_START  # a Provenance never changes after
    assert first.versions_line().endswith(f"git_commit {AT_START}")
    assert "python" in first.versions and first.machine == provenance.describe_machine()


def test_simulate_study_writes_the_commit_of_its_start(
    tmp_path: Path, git_at: Callable[[str], None], monkeypatch: pytest.MonkeyPatch
) -> None:
    from acord_bench.evaluation.study import StudyDesign
    from acord_bench.evaluation.study_report import simulate_study
    from acord_bench.sweep import engine

    _moving_on_sweep(monkeypatch, lambda: git_at(LATER), engine)  # the study imports it as it runs

    design = StudyDesign(
        participants=3, replications=1, controllers=("library",), scenarios=("heart",)
    )
    path = simulate_study(design, tmp_path / "s", workers=1, progress=False)
    assert provenance.read_versions()["git_commit"] == LATER  # git moved on after the start
    assert f"git {AT_START}." in path.read_text()
    config = json.loads((tmp_path / "s" / "config.json").read_text())
    assert config["versions"]["git_commit"] == AT_START
    assert config["machine"] == provenance.describe_machine()
    assert LATER not in path.read_text() + json.dumps(config)


def test_run_writes_the_commit_of_its_start(
    tmp_path: Path, git_at: Callable[[str], None], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Not an earlier read's of the same process (a notebook that ran before a commit), nor
    one made after the episodes began."""
    from acord_bench.sweep import leaderboard_run
    from acord_bench.sweep.leaderboard_run import run_leaderboard

    git_at(EARLIER)
    assert provenance.code_versions()["git_commit"] == EARLIER  # read, and cached, before
    git_at(AT_START)
    _moving_on_sweep(monkeypatch, lambda: git_at(LATER), leaderboard_run)

    (tmp_path / "line.toml").write_text((_DATA / "line.toml").read_text())
    out = tmp_path / "out"
    run_leaderboard(
        out=out,
        controllers=["tracer"],
        scenarios=[str(tmp_path / "line.toml")],
        users=["steady"],
        seeds=[0],
        workers=1,
        report=False,
        progress=False,
        quiet=True,
    )
    assert provenance.read_versions()["git_commit"] == LATER
    board = (out / "leaderboard.md").read_text()
    assert f"git_commit {AT_START}." in board
    assert LATER not in board and EARLIER not in board
    config = json.loads((out / "config.json").read_text())
    assert config["versions"]["git_commit"] == AT_START


def test_a_persons_study_names_the_commit_of_its_start_in_every_session(
    tmp_path: Path, git_at: Callable[[str], None]
) -> None:
    from acord_bench.human.study import run_study
    from acord_bench.scenarios.recorded_user import load_recording

    (tmp_path / "line.toml").write_text((_DATA / "line.toml").read_text())
    script = tmp_path / "script.toml"
    script.write_text((_DATA / "line_script.toml").read_text())

    def source(_: str) -> ScriptedSource:  # each session's input: git moves as it begins
        git_at(LATER)
        return ScriptedSource.from_file(script)

    folder = run_study(
        "P1",
        ["acord", "library"],
        [str(tmp_path / "line.toml")],
        out=tmp_path / "study",
        make_source=source,
        gui=False,
        questions=False,
        practice=False,
        intent="steady",
        speed=math.inf,
        announce=lambda _: None,
    )
    recordings = sorted(folder.glob("*/recording.json"))
    assert len(recordings) == 2
    for path in recordings:  # the second session too: the study's start, not its own
        assert load_recording(path).versions["git_commit"] == AT_START
    assert provenance.read_versions()["git_commit"] == LATER
