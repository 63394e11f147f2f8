"""Every row of a run records the code of the run's start: the provenance the run took when it
started (``capture_provenance()``), which the sweep hands its workers, whatever git says while
the episodes run. The workers are fresh processes that would read git (and the package
metadata) themselves; here the parent's git reader answers a commit no checkout has
(:data:`AT_START`), then another as soon as the episodes begin (:data:`LATER`), so a row that
names the real checkout, or the later commit, was not handed the run's provenance."""

from __future__ import annotations

import json
import os
import textwrap
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from acord_bench import provenance
from acord_bench.provenance import Provenance
from acord_bench.store import ResultsStore
from acord_bench.sweep.engine import plan, run_sweep

_DATA = Path(__file__).parent.parent / "data"
EARLIER = "e" * 40
AT_START = "a" * 40
LATER = "b" * 40 + "-dirty"

PLUGIN = textwrap.dedent("""
    import os
    import sys
    from acord_bench.controllers.tracer import TracerController

    class Exits(TracerController):
        name = "exits"
        def act(self, obs, user_input):
            sys.exit(4)

    class Dies(TracerController):
        name = "dies"
        def act(self, obs, user_input):
            os._exit(9)
""")


@pytest.fixture
def git_at(monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[str], None]]:
    """The checkout's commit as this process's git reader answers it: :data:`AT_START` until
    the function this yields sets another (the per-process cache emptied first)."""
    now = [AT_START]

    def set_commit(commit: str) -> None:
        now[0] = commit

    monkeypatch.setattr(provenance, "git_commit", lambda: now[0])
    provenance.code_versions.cache_clear()
    yield set_commit
    provenance.code_versions.cache_clear()


def _moving_on(monkeypatch: pytest.MonkeyPatch, module: Any, move: Callable[[], None]) -> None:
    """``module``'s ``run_sweep`` calls ``move`` as the episodes begin."""
    original = module.run_sweep

    def moved(*args: Any, **kwargs: Any) -> Any:
        move()
        return original(*args, **kwargs)

    monkeypatch.setattr(module, "run_sweep", moved)


def _line(tmp_path: Path) -> str:
    path = tmp_path / "line.toml"
    path.write_text((_DATA / "line.toml").read_text(encoding="utf-8"), encoding="utf-8")
    return str(path)


def _commits(store_path: Path) -> list[str]:
    with ResultsStore(store_path) as store:
        return [row.versions["git_commit"] for row in store.rows()]


def test_every_row_of_a_run_records_the_commit_of_its_start(
    tmp_path: Path, git_at: Callable[[str], None], monkeypatch: pytest.MonkeyPatch
) -> None:
    from acord_bench.sweep import leaderboard_run

    git_at(EARLIER)
    assert provenance.code_versions()["git_commit"] == EARLIER  # read, and cached, before
    git_at(AT_START)
    _moving_on(monkeypatch, leaderboard_run, lambda: git_at(LATER))
    out = tmp_path / "out"
    leaderboard_run.run_leaderboard(
        out=out,
        controllers=["tracer"],
        scenarios=[_line(tmp_path)],
        users=["steady"],
        seeds=[0, 1, 2],
        workers=2,
        report=False,
        progress=False,
        quiet=True,
    )
    assert provenance.read_versions()["git_commit"] == LATER  # git moved on as it ran
    config = json.loads((out / "config.json").read_text(encoding="utf-8"))
    with ResultsStore(out / "results.sqlite") as store:
        rows = list(store.rows())
    assert len(rows) == 3
    for row in rows:  # the run's versions, all of them, not only its commit
        assert row.versions == config["versions"]
        assert row.versions["git_commit"] == AT_START


def test_a_sweep_without_a_provenance_takes_its_own_when_it_starts(
    tmp_path: Path, git_at: Callable[[str], None]
) -> None:
    jobs = plan(["tracer"], [_line(tmp_path)], ["steady"], [0, 1])
    with ResultsStore(tmp_path / "r.sqlite") as store:
        # git moves on once the first row is in: the second episode is still the sweep's
        run_sweep(jobs, store, workers=1, progress=False, on_row=lambda row: git_at(LATER))
    assert _commits(tmp_path / "r.sqlite") == [AT_START, AT_START]


def test_rows_of_episodes_that_failed_record_the_runs_provenance(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A row the worker makes (an episode, a plug-in's sys.exit) and one the parent makes (a
    # worker that died) alike.
    (tmp_path / "prov_plugin.py").write_text(PLUGIN, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    run = Provenance("the run's machine", {"python": "3.x", "git_commit": AT_START})
    jobs = plan(
        ["prov_plugin:Exits", "prov_plugin:Dies", "tracer"], [_line(tmp_path)], ["steady"], [0]
    )
    with ResultsStore(tmp_path / "r.sqlite") as store:
        run_sweep(jobs, store, workers=1, progress=False, provenance=run)
        rows = {row.controller: row for row in store.rows()}
    assert rows["prov_plugin:Exits"].status == "failed"
    assert "sys.exit(4)" in (rows["prov_plugin:Exits"].failure or "")
    assert rows["prov_plugin:Dies"].status == "failed"
    assert "exited with status 9" in (rows["prov_plugin:Dies"].failure or "")
    assert rows["tracer"].status == "ok"
    for row in rows.values():
        assert row.versions == {"python": "3.x", "git_commit": AT_START}


def test_a_baseline_records_the_code_of_its_start(
    tmp_path: Path, git_at: Callable[[str], None], monkeypatch: pytest.MonkeyPatch
) -> None:
    from acord_bench.sweep import engine, regression

    git_at(EARLIER)
    assert provenance.code_versions()["git_commit"] == EARLIER  # read, and cached, before
    git_at(AT_START)
    _moving_on(monkeypatch, engine, lambda: git_at(LATER))  # imported as it runs
    path = tmp_path / "baseline.json"
    regression.make_baseline(
        path, controllers=["tracer"], scenarios=["house"], seeds=[0], workers=1
    )
    assert provenance.read_versions()["git_commit"] == LATER
    recorded = json.loads(path.read_text(encoding="utf-8"))["provenance"]
    assert recorded["versions"]["git_commit"] == AT_START
    assert recorded["machine"] == provenance.describe_machine()


def test_ray_rows_record_the_runs_provenance(tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="the ray backend needs Ray: pip install 'acord-bench[ray]'")
    run = Provenance("the run's machine", {"python": "3.x", "git_commit": AT_START})
    jobs = plan(["tracer"], [_line(tmp_path)], ["steady"], [0, 1])
    with ResultsStore(tmp_path / "r.sqlite") as store:
        run_sweep(jobs, store, backend="ray", progress=False, provenance=run)
        versions = [row.versions for row in store.rows()]
    assert versions == [{"python": "3.x", "git_commit": AT_START}] * 2


def test_every_row_of_a_simulated_study_records_the_commit_of_its_start(
    tmp_path: Path, git_at: Callable[[str], None], monkeypatch: pytest.MonkeyPatch
) -> None:
    from acord_bench.evaluation.study import StudyDesign
    from acord_bench.evaluation.study_report import simulate_study
    from acord_bench.sweep import engine

    _moving_on(monkeypatch, engine, lambda: git_at(LATER))  # the study imports it as it runs
    design = StudyDesign(
        participants=2, replications=1, controllers=("shared_autonomy",), scenarios=("heart",)
    )
    simulate_study(design, tmp_path / "s", workers=1, progress=False)
    config = json.loads((tmp_path / "s" / "config.json").read_text(encoding="utf-8"))
    assert config["versions"]["git_commit"] == AT_START
    with ResultsStore(tmp_path / "s" / "results.sqlite") as store:
        versions = [row.versions for row in store.rows()]
    assert len(versions) == 2 and all(v == config["versions"] for v in versions)
