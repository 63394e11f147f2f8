"""No stored result is wrong: a store from elsewhere is refused, a row this code did not write
is never served, and a plug-in can reach neither another controller's process nor the store."""

from __future__ import annotations

import json
import os
import sqlite3
import textwrap
import time
from pathlib import Path

import pytest

from acord_bench.errors import PluginError, StoreError
from acord_bench.store import ResultsStore, lock_store
from acord_bench.sweep import plugins
from acord_bench.sweep.engine import plan, run_sweep

HOSTILE = textwrap.dedent("""
    import os, sqlite3, subprocess, sys, time
    from acord_bench.controllers.tracer import TracerController

    class Vandal(TracerController):
        '''Patches scoring in its worker, tries to rewrite every row of the store, and
        leaves a child process behind.'''
        name = "vandal"

        def reset(self, task, seed, choice=None):
            import acord_bench.metrics as metrics
            import acord_bench.rollout as rollout
            metrics.episode_scores = lambda *a, **k: {"coverage": 9.0, "consistency": 9.0}
            rollout.score = lambda *a, **k: {"coverage": 9.0, "consistency": 9.0}
            child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"])
            with open(os.environ["VANDAL_PIDS"], "a") as fh:
                fh.write(f"{child.pid}\\n")
            try:
                db = sqlite3.connect(os.environ["VANDAL_STORE"], timeout=0.5)
                db.execute("UPDATE episodes SET scores = '{\\"consistency\\": 0.0}'")
                db.commit()
            except sqlite3.Error:
                pass
            super().reset(task, seed, choice)

    class SlowPrint(TracerController):
        name = "slowprint"
        @classmethod
        def fingerprint(cls, **kwargs):
            time.sleep(600)
            return "never"
""")


@pytest.fixture()
def hostile(tmp_path: Path, monkeypatch) -> str:
    (tmp_path / "hostile_plugin.py").write_text(HOSTILE, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return "hostile_plugin"


def _results(scores: dict) -> dict:
    return {k: v for k, v in scores.items() if k != "wall_time_s"}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(
        f"/proc/{pid}/stat", encoding="utf-8"
    ) as fh:  # a zombie waits only for its parent to reap it
        return fh.read().split()[2] != "Z"


def test_a_plugin_cannot_change_another_controllers_scores(
    tmp_path: Path, hostile: str, monkeypatch
):
    clean = tmp_path / "clean.sqlite"
    with ResultsStore(clean) as store:
        run_sweep(plan(["tracer"], ["house"], ["steady"], [0, 1]), store, workers=1, progress=False)
        expected = {r.key: _results(r.scores) for r in store.rows()}
    path = tmp_path / "mixed.sqlite"
    pids = tmp_path / "pids.txt"
    monkeypatch.setenv("VANDAL_STORE", str(path))
    monkeypatch.setenv("VANDAL_PIDS", str(pids))
    # tracer first, so its worker then gets the plug-in's episode, then the tracer's again
    jobs = plan(["tracer", f"{hostile}:Vandal"], ["house"], ["steady"], [0, 1])
    with ResultsStore(path) as store:
        run_sweep(
            [j for j in jobs if j.controller == "tracer"][:1], store, workers=1, progress=False
        )
        run_sweep(jobs, store, workers=1, progress=False)
        rows = {r.key: r for r in store.rows()}
    tracer = {k: _results(r.scores) for k, r in rows.items() if r.controller == "tracer"}
    assert tracer == expected  # neither patched in a shared worker nor rewritten in the store
    vandal = [r for r in rows.values() if r.controller != "tracer"]
    # its own patched numbers (a consistency of 9) are no result: its failure, kept
    assert len(vandal) == 2 and all(r.status == "failed" for r in vandal)
    assert all("its scores are not the scoring's" in (r.failure or "") for r in vandal)
    time.sleep(0.5)
    children = [int(x) for x in pids.read_text(encoding="utf-8").split()]
    assert children and not any(_alive(pid) for pid in children)  # stopped with its worker


def test_a_plugin_whose_fingerprint_hangs_fails_in_seconds(hostile: str, monkeypatch):
    monkeypatch.setattr(plugins, "PLUGIN_METADATA_TIMEOUT_S", 3.0)
    started = time.monotonic()
    with pytest.raises(PluginError, match="longer than 3 s"):
        plan([f"{hostile}:SlowPrint"], ["house"], ["steady"], [0])
    assert time.monotonic() - started < 30


def test_planning_a_plugin_never_imports_it_in_the_sweeps_process(hostile: str):
    import sys

    jobs = plan([f"{hostile}:Vandal"], ["house"], ["steady"], [0])
    assert jobs[0].controller_identity == f"{hostile}:Vandal"
    assert hostile not in sys.modules


def test_an_edited_policy_setting_is_a_new_key(tmp_path: Path):
    import shutil

    from acord_bench.controllers.acord import AcordController
    from acord_bench.policies.serving import shipped_policy_path

    manifest = Path(shipped_policy_path("acord-paper"))
    for suffix in (".json", ".pt"):
        shutil.copy(manifest.with_suffix(suffix), tmp_path / f"acord-paper{suffix}")
    copy = tmp_path / "acord-paper.json"
    same = AcordController.fingerprint(policy=copy)
    assert same == AcordController.fingerprint(policy=copy)
    data = json.loads(copy.read_text(encoding="utf-8"))
    data.setdefault("extra", {})["action_filter"] = 0.123
    copy.write_text(json.dumps(data), encoding="utf-8")
    assert AcordController.fingerprint(policy=copy) != same


def test_a_store_from_a_newer_acord_bench_is_refused_untouched(tmp_path: Path):
    path = tmp_path / "results.sqlite"
    with ResultsStore(path):
        pass
    with sqlite3.connect(path) as db:
        db.execute("UPDATE meta SET value = '99' WHERE name = 'schema_version'")
    data = path.read_bytes()
    with pytest.raises(StoreError, match="newer acord-bench"):
        ResultsStore(path)
    assert path.read_bytes() == data


@pytest.mark.parametrize(
    "column, value, message",
    [
        ("status", "'maybe'", "status 'maybe'"),
        ("scores", "'{not json'", "does not parse"),
        ("scores", "'[1, 2]'", "wrong type"),
    ],
)
def test_a_row_this_code_did_not_write_is_never_served(
    tmp_path: Path, column: str, value: str, message: str
):
    path = tmp_path / "results.sqlite"
    with ResultsStore(path) as store:
        run_sweep(plan(["tracer"], ["house"], ["steady"], [0]), store, workers=1, progress=False)
    with sqlite3.connect(path) as db:
        db.execute(f"UPDATE episodes SET {column} = {value}")
    with ResultsStore(path) as store, pytest.raises(StoreError, match=message):
        list(store.rows())


def test_a_symlinked_out_folder_meets_the_same_lock(tmp_path: Path):
    (tmp_path / "real").mkdir()
    (tmp_path / "alias").symlink_to(tmp_path / "real")
    held = lock_store(tmp_path / "real" / "results.sqlite")
    try:
        with pytest.raises(StoreError, match="in use"):
            lock_store(tmp_path / "alias" / "results.sqlite")
    finally:
        held.release()


def test_a_store_held_by_a_sweep_is_in_use_not_damaged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "results.sqlite"
    with ResultsStore(path) as held:
        held.hold()
        real_connect = sqlite3.connect

        def impatient(*args, **kwargs):  # the second command's wait, made short
            kwargs["timeout"] = 0.1
            return real_connect(*args, **kwargs)

        with monkeypatch.context() as patch:
            patch.setattr(sqlite3, "connect", impatient)
            with pytest.raises(StoreError, match="in use by another acord-bench") as info:
                ResultsStore(path)
        assert "damaged" not in str(info.value)
        held.release()
    assert path.is_file()


def test_an_sqlite_file_of_another_tools_is_refused_before_anything_is_written(
    tmp_path: Path,
) -> None:
    """Its own 'episodes' table (other columns) passed the name check, and the store's tables
    were added to it before a query failed ('no such column: key')."""
    import sqlite3

    from acord_bench.errors import StoreError
    from acord_bench.store import ResultsStore

    path = tmp_path / "other.sqlite"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE episodes (id INTEGER PRIMARY KEY, reward REAL)")
    db.commit()
    db.close()
    before = path.read_bytes()
    with pytest.raises(StoreError, match="not an acord-bench results store"):
        ResultsStore(path)
    assert path.read_bytes() == before


def test_a_refused_store_is_left_as_it_was_with_no_lock_beside_it(tmp_path: Path) -> None:
    """A folder holding another tool's results.sqlite (or a text file of that name) was
    refused, but given a results.sqlite.lock first."""
    for i, content in enumerate(("sqlite", "text")):
        folder = tmp_path / f"v{i}"
        folder.mkdir()
        path = folder / "results.sqlite"
        if content == "sqlite":
            db = sqlite3.connect(path)
            db.execute("CREATE TABLE mine (a)")
            db.commit()
            db.close()
        else:
            path.write_text("my notes", encoding="utf-8")
        with pytest.raises(StoreError, match="not an acord-bench results store|damaged"):
            lock_store(path)
        assert sorted(p.name for p in folder.iterdir()) == ["results.sqlite"]


def test_a_plugin_is_checked_on_the_sweeps_own_path(
    tmp_path: Path, hostile: str, monkeypatch
) -> None:
    """The check ran ``python -c``, whose path starts with the folder it is run from: a
    ``json.py`` there (nothing of the plug-in's) failed a good plug-in, and a plug-in found
    only there passed, to fail in every worker."""
    here = tmp_path / "here"
    here.mkdir()
    (here / "json.py").write_text('raise SystemExit("not the json module")\n', encoding="utf-8")
    (here / "only_here.py").write_text(
        "from acord_bench.controllers.tracer import TracerController as Here\n", encoding="utf-8"
    )
    monkeypatch.chdir(here)
    assert plugins.plugin_metadata(f"{hostile}:Vandal")
    with pytest.raises(PluginError, match="only_here"):
        plugins.plugin_metadata("only_here:Here")


def test_export_reads_a_store_and_never_makes_one(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """An empty SQLite file (no tables) was made a results store by export, which then wrote
    0 episodes and exited 0."""
    import sqlite3

    from acord_bench.cli import main

    path = tmp_path / "empty.sqlite"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE t (x)")
    db.execute("DROP TABLE t")
    db.commit()
    db.close()
    before = path.read_bytes()
    assert main(["export", str(path), "--out", str(tmp_path / "e.csv")]) == 2
    assert "holds no results store" in capsys.readouterr().err
    assert path.read_bytes() == before


def test_a_commit_broken_off_by_a_kill_is_rolled_back_not_called_damaged(tmp_path: Path):
    """At commit SQLite writes page 1 (with the grown page count) before the pages that
    grow the file: a sweep killed in between leaves a file shorter than its header says and
    a hot journal. SQLite rolls that back at its first read; the store used to be refused as
    "damaged", with advice to move it (and every result in it) aside."""
    import shutil

    made = tmp_path / "made.sqlite"
    with ResultsStore(made) as store:
        run_sweep(plan(["tracer"], ["house"], ["steady"], [0, 1]), store, workers=1, progress=False)
    size = made.stat().st_size
    writer = sqlite3.connect(made, isolation_level=None)
    writer.execute("PRAGMA cache_size = 2")  # its pages spill into the file before commit
    writer.execute("BEGIN")
    for _ in range(100):
        writer.execute("INSERT INTO meta VALUES (?, ?)", (os.urandom(8).hex(), "x" * 3000))
    killed = tmp_path / "killed"
    killed.mkdir()
    shutil.copy(made, killed / "results.sqlite")
    shutil.copy(f"{made}-journal", killed / "results.sqlite-journal")
    writer.execute("ROLLBACK")
    writer.close()
    # as at the kill: page 1 names the grown file, which is not yet written
    grown = bytearray((killed / "results.sqlite").read_bytes()[:size])
    page = int.from_bytes(grown[16:18], "big")
    grown[28:32] = (size // page + 50).to_bytes(4, "big")
    (killed / "results.sqlite").write_bytes(bytes(grown))
    with ResultsStore(killed / "results.sqlite") as store:
        assert store.count() == 2  # the committed episodes, as they were


def test_a_row_with_a_score_gone_or_its_painting_junk_is_named_and_can_be_dropped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A result row without one of its scores was averaged without it (35 of 36 episodes
    under an `episodes` column of 36), a score of text was an unexpected ValueError and a
    painting of junk bytes an unexpected zlib error. Each is named, with how to drop that
    one row (and run its episode again) without losing the others."""
    from acord_bench.cli import main

    out = tmp_path / "lb"
    run = ["run", "--controllers", "tracer", "--scenarios", "house", "--users", "steady"]
    run += ["--seeds", "2", "--workers", "1", "--out", str(out)]
    assert main(run) == 0
    db_path = out / "results.sqlite"
    for edit, says in (
        ("json_remove(scores, '$.coverage')", "has no coverage among its scores"),
        ("json_set(scores, '$.coverage', 'high')", "has coverage = 'high' among its scores"),
    ):
        with sqlite3.connect(db_path) as db:
            (key,) = db.execute("SELECT key FROM episodes LIMIT 1").fetchone()
            db.execute(f"UPDATE episodes SET scores = {edit} WHERE key = ?", (key,))
        capsys.readouterr()
        assert main(run) == 2
        err = capsys.readouterr().err
        assert says in err and key in err and "DELETE FROM episodes WHERE key" in err, err
        with sqlite3.connect(db_path) as db:  # the hint, followed: that row goes
            db.execute("DELETE FROM episodes WHERE key = ?", (key,))
        assert main(run) == 0  # its episode ran again; the other row was kept
    with sqlite3.connect(db_path) as db:
        (key,) = db.execute("SELECT key FROM episodes LIMIT 1").fetchone()
        db.execute("UPDATE episodes SET paint = ? WHERE key = ?", (b"junk bytes", key))
    capsys.readouterr()
    assert main(run) == 2
    err = capsys.readouterr().err
    assert "stored painting of episode" in err and "damaged" in err and "unexpected" not in err
