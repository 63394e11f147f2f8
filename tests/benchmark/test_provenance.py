"""A run's provenance is the one taken when it starts: ``run``, ``simulate-study`` and a
person's ``study`` write the git commit read at their start, even when the checkout's commit
changes while they run (here the git reader is told to answer another commit as soon as the
run's episodes begin)."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

from acord_bench import provenance
from acord_bench.human.sources import ScriptedSource

if TYPE_CHECKING:
    from acord_bench.human.web.server import WebServer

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
    assert f"git {AT_START}." in path.read_text(encoding="utf-8")
    config = json.loads((tmp_path / "s" / "config.json").read_text(encoding="utf-8"))
    assert config["versions"]["git_commit"] == AT_START
    assert config["machine"] == provenance.describe_machine()
    assert LATER not in path.read_text(encoding="utf-8") + json.dumps(config)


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

    (tmp_path / "line.toml").write_text(
        (_DATA / "line.toml").read_text(encoding="utf-8"), encoding="utf-8"
    )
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
    board = (out / "leaderboard.md").read_text(encoding="utf-8")
    assert f"git_commit {AT_START}." in board
    assert LATER not in board and EARLIER not in board
    config = json.loads((out / "config.json").read_text(encoding="utf-8"))
    assert config["versions"]["git_commit"] == AT_START


def test_a_persons_study_names_the_commit_of_its_start_in_every_session(
    tmp_path: Path, git_at: Callable[[str], None]
) -> None:
    from acord_bench.human.study import run_study
    from acord_bench.scenarios.recorded_user import load_recording

    (tmp_path / "line.toml").write_text(
        (_DATA / "line.toml").read_text(encoding="utf-8"), encoding="utf-8"
    )
    script = tmp_path / "script.toml"
    script.write_text((_DATA / "line_script.toml").read_text(encoding="utf-8"), encoding="utf-8")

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


# ---- every other command that writes a report ------------------------------------------------

#: What a report names of the commit: the whole or its first 7 characters (``unseen``, ``perf``).
SHORT = 7


def _moving_on(
    monkeypatch: pytest.MonkeyPatch, owner: Any, name: str, move: Callable[[], None]
) -> None:
    """``owner.name``, the call where a command's work begins, calls ``move`` first."""
    original = getattr(owner, name)

    def moved(*args: Any, **kwargs: Any) -> Any:
        move()
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, moved)


def _texts(folder: Path) -> str:
    """Every text file a command wrote under ``folder``."""
    return "\n".join(
        p.read_text(encoding="utf-8")
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.suffix in (".md", ".json", ".csv")
    )


def _line(tmp_path: Path) -> str:
    (tmp_path / "line.toml").write_text(
        (_DATA / "line.toml").read_text(encoding="utf-8"), encoding="utf-8"
    )
    return str(tmp_path / "line.toml")


def _validity(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, move: Callable[[], None]) -> Path:
    from acord_bench.evaluation import study
    from acord_bench.evaluation.validity import write_validity

    _moving_on(monkeypatch, study, "run_study", move)
    out = tmp_path / "out"
    write_validity(
        out / "validity.md",
        store=out / "store",
        participants=2,
        replications=1,
        workers=1,
        progress=False,
        protocols=("paper",),
    )
    return out


def _sa_constants(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, move: Callable[[], None]
) -> Path:
    import acord_bench.evaluation.sa_constants as sa

    # one constant, two grid points, one intent and shape (as tests/.../test_sa_constants.py)
    monkeypatch.setattr(sa, "CONSTANTS", {"assist_gain": 4.0})
    monkeypatch.setattr(sa, "GRID", {"assist_gain": (1.0, 4.0)})
    monkeypatch.setattr(sa, "CALIBRATION_INTENTS", ("steps",))
    monkeypatch.setattr(sa, "CALIBRATION_SHAPES", ("triangle",))
    _moving_on(monkeypatch, sa, "fit", move)
    out = tmp_path / "out"
    sa.write_sa_constants(
        out / "sa.md", store=out / "store", replications=1, participants=2, progress=False
    )
    return out


def _dynamics(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, move: Callable[[], None]) -> Path:
    from acord_bench.evaluation import dynamics, dynamics_report

    for name, value in (  # fewer styles, shapes, controllers and constants
        ("TRACER_PRESSES_MM", (2.0, 8.0)),
        ("SHAPES", ("triangle",)),
        ("CONTROLLERS", ("tracer", "acord")),
        ("SENSITIVITY", ("tuft_stiffness",)),
    ):
        monkeypatch.setattr(dynamics, name, value)
    shown = (("tracer-8mm", "triangle", "steady", 0), ("acord", "triangle", "steady", 0))
    monkeypatch.setattr(dynamics_report, "SIDE_BY_SIDE", shown)
    _moving_on(monkeypatch, dynamics, "tracer_styles", move)
    out = tmp_path / "out"
    dynamics_report.write_dynamics(
        out / "dynamics.md", seeds=(0,), users=["steady"], transfer=False, progress=False
    )
    return out


def _ablation(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, move: Callable[[], None]) -> Path:
    from acord_bench.evaluation import ablation
    from acord_bench.policies.serving import shipped_policy_path

    _moving_on(monkeypatch, ablation, "evaluate_run", move)
    out = tmp_path / "out"
    ablation.write_ablation_report(
        [shipped_policy_path("acord").with_suffix(".json")],
        out / "abl.md",
        episodes=1,
        levels=2,
        others=(0.5,),
    )
    return out


def _unseen(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, move: Callable[[], None]) -> Path:
    """The command: it takes the provenance, compares, then writes the page."""
    from functools import partial

    from acord_bench.cli import main
    from acord_bench.evaluation import unseen
    from acord_bench.scenarios.shapes import load_scenario

    small = partial(unseen.compare, k_levels=[(0.5, 0.5)], shapes=[load_scenario(_line(tmp_path))])
    monkeypatch.setattr(unseen, "compare", small)
    _moving_on(monkeypatch, unseen, "compare", move)
    out = tmp_path / "out"
    assert main(["unseen-report", "--protocol", "paper", "--out", str(out / "unseen.md")]) == 0
    return out


def _perf(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, move: Callable[[], None]) -> Path:
    """The command, ``--quick`` with its curves: both tables name the commit of its start."""
    from acord_bench.cli import main
    from acord_bench.evaluation import perf_curves

    _moving_on(monkeypatch, perf_curves, "resolution_curve", move)
    out = tmp_path / "out"
    args = ["perf", "--quick", "--no-training", "--no-ray", "--json", str(out / "perf.json")]
    assert main([*args, "--curves", str(out / "curves")]) == 0
    return out


def _condition(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, move: Callable[[], None]) -> Path:
    from acord_bench.evaluation.condition import write_condition_report
    from acord_bench.sweep import engine

    _moving_on(monkeypatch, engine, "run_sweep", move)
    out = tmp_path / "out"
    write_condition_report(
        "tracer",
        out / "tracer.md",
        scenarios=["triangle"],
        users=["steady"],
        seeds=[0],
        showcase=[("triangle", "steady")],
        workers=1,
    )
    return out


def _reliability(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, move: Callable[[], None]) -> Path:
    from acord_bench.evaluation import reliability_page
    from acord_bench.evaluation.reliability import ClearError, Probe

    _moving_on(monkeypatch, reliability_page, "run_probes", move)
    probe = Probe(
        "one",
        "only",
        ClearError("--press must be a finite number"),
        args=("trace", "--press", "nan", "--out", "$S/out"),
    )
    out = tmp_path / "out"
    reliability_page.write_reliability(out / "r.md", command="test", probes=[probe])
    return out


_SLOW = pytest.mark.slow


@pytest.mark.parametrize(
    "command",
    [
        pytest.param(_validity, id="validity-report"),
        pytest.param(_sa_constants, id="sa-constants-report", marks=_SLOW),
        pytest.param(_dynamics, id="dynamics-report", marks=_SLOW),
        pytest.param(_ablation, id="ablation-report"),
        pytest.param(_unseen, id="unseen-report"),
        pytest.param(_perf, id="perf", marks=_SLOW),
        pytest.param(_condition, id="condition-report"),
        pytest.param(_reliability, id="reliability-report"),
    ],
)
def test_a_report_names_the_commit_of_its_start(
    command: Callable[[Path, pytest.MonkeyPatch, Callable[[], None]], Path],
    tmp_path: Path,
    git_at: Callable[[str], None],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Not an earlier read's of the same process (cached), nor one made after its work began."""
    git_at(EARLIER)
    assert provenance.code_versions()["git_commit"] == EARLIER  # read, and cached, before
    git_at(AT_START)
    text = _texts(command(tmp_path, monkeypatch, lambda: git_at(LATER)))
    assert provenance.read_versions()["git_commit"] == LATER  # git moved on as it worked
    assert AT_START[:SHORT] in text
    assert LATER[:SHORT] not in text and EARLIER[:SHORT] not in text


_ONE_NOTE = """\
name = "One note"

[[sections]]
id = "note"
title = "A note"
when = "after_condition"

[[sections.items]]
id = "remark"
text = "Anything to add?"
kind = "text"
required = false
"""


def _page() -> WebServer:
    """The server, and the person at the browser: every button pressed, every form sent as
    the page shows it (the one note left blank); nothing bound, no page served (the browser
    is tests/benchmark/test_web_study.py's)."""
    from acord_bench.human.web.server import Reply
    from acord_bench.human.web.server import WebServer as Server

    class Page(Server):
        def start(self) -> str:
            return self.url

        def ask(
            self,
            screen: Mapping[str, Any],
            actions: set[str] | frozenset[str],
            *,
            check: Callable[[Reply], Mapping[str, str] | None] | None = None,
            timeout_s: float | None = None,
        ) -> Reply:
            action = "submit" if "submit" in actions else "continue"
            reply = Reply(self.show(screen), action, {})
            assert not (check(reply) if check is not None else None), screen
            return reply

    return Page(port=0)


def test_a_web_study_names_the_commit_of_its_start_in_every_session(
    tmp_path: Path, git_at: Callable[[str], None], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Like the terminal's study: each session's input (the page's link) is made as the
    session begins, and git moves then."""
    from acord_bench.human.questionnaire import load_questionnaire
    from acord_bench.human.study import study_design
    from acord_bench.human.web import flow
    from acord_bench.scenarios.recorded_user import load_recording

    script = tmp_path / "script.toml"
    script.write_text((_DATA / "line_script.toml").read_text(encoding="utf-8"), encoding="utf-8")

    class Link:  # the page's input for one session: the script, no view
        def __init__(self, *_: Any, **__: Any) -> None:
            git_at(LATER)
            self.source = ScriptedSource.from_file(script)
            self.make_view = None

        def session_screen(self, state: str) -> dict[str, Any]:
            return {"kind": "message", "title": state}

    monkeypatch.setattr(flow, "WebLink", Link)
    (tmp_path / "note.toml").write_text(_ONE_NOTE, encoding="utf-8")
    design = study_design(["acord", "library"], [_line(tmp_path)], practice=False, intent="steady")
    folder = flow.web_study(
        "P1",
        design,
        load_questionnaire(tmp_path / "note.toml"),
        out=tmp_path / "study",
        server=_page(),
        speed=math.inf,
        announce=lambda _: None,
    )
    recordings = sorted(folder.glob("*/recording.json"))
    assert len(recordings) == 2
    for path in recordings:  # the second session too: the study's start, not its own
        assert load_recording(path).versions["git_commit"] == AT_START
    assert provenance.read_versions()["git_commit"] == LATER
