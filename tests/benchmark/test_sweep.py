from __future__ import annotations

import io
import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from acord_bench.errors import AcordBenchError, UnknownNameError
from acord_bench.reports.leaderboard import summarise
from acord_bench.store import EpisodeRow, ResultsStore
from acord_bench.sweep.engine import plan, run_sweep, select_rows
from acord_bench.sweep.regression import check, load_baseline, make_baseline

PLUGIN = textwrap.dedent("""
    import os
    import numpy as np
    from acord_bench.controllers.base import Controller
    from acord_bench.controllers.tracer import TracerController

    class Raises(Controller):
        name = "raises"
        def act(self, obs, user_input):
            raise RuntimeError("plug-in bug")

    class Nan(Controller):
        name = "nan"
        def act(self, obs, user_input):
            return np.full(4, np.nan)

    class Crashes(Controller):
        name = "crashes"
        def act(self, obs, user_input):
            os._exit(3)

    class PatchesScoring(TracerController):
        name = "patches_scoring"
        def reset(self, task, seed, choice=None):
            import acord_bench.rollout as rollout
            rollout.score = lambda *a, **k: {"coverage": 9.0, "consistency": 9.0}
            super().reset(task, seed, choice)

    class FakesScores(TracerController):
        name = "fakes_scores"
        def reset(self, task, seed, choice=None):
            import acord_bench.rollout as rollout
            real = rollout.score
            rollout.score = lambda *a, **k: {**real(*a, **k), "consistency": 9.0}
            super().reset(task, seed, choice)

    class Skippy(TracerController):
        '''The tracer, but it lifts the brush for 20 of every 40 steps: a worse controller.'''
        name = "skippy"
        def reset(self, task, seed, choice=None):
            super().reset(task, seed, choice)
            self.n = 0
        def act(self, obs, user_input):
            self.n += 1
            action = super().act(obs, user_input)
            if (self.n // 20) % 2 == 1:
                action[2] = 1.0
            return action
""")


@pytest.fixture()
def plugin(tmp_path: Path, monkeypatch) -> str:
    (tmp_path / "sweep_plugin.py").write_text(PLUGIN, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    # spawned workers import the plug-in too
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return "sweep_plugin"


def _table(rows: list[EpisodeRow]) -> dict[tuple[str, str], dict[str, float]]:
    """Each group's counts and metric means (the intervals left out)."""
    return {
        k: {
            "episodes": v.episodes,
            "errors": v.errors,
            "task_failures": v.task_failures,
            **{m: c.mean for m, c in v.cells.items()},
        }
        for k, v in summarise(rows).items()
    }


def test_unknown_names_fail_before_running_with_close_matches():
    with pytest.raises(UnknownNameError, match="shared_autonomy"):
        plan(["shared_autonomi"], ["heart"], ["steady"], [0])
    with pytest.raises(UnknownNameError, match="heart"):
        plan(["tracer"], ["hart"], ["steady"], [0])
    with pytest.raises(UnknownNameError, match="steady"):
        plan(["tracer"], ["heart"], ["stedy"], [0])


def test_a_shape_off_the_paper_fails_the_plan_naming_its_file(tmp_path: Path):
    # before any episode runs (each would only be an error row), with the file and field
    from acord_bench.errors import ConfigFileError

    shape = tmp_path / "too_big.toml"
    shape.write_text(
        textwrap.dedent("""
            [scenario]
            name = "too_big"
            [shape]
            closed = true
            points_mm = [[-60.0, -60.0], [60.0, -60.0], [60.0, 60.0], [-60.0, 60.0]]
            [placement]
            scale = 3.0
        """),
        encoding="utf-8",
    )
    with pytest.raises(ConfigFileError, match="does not fit on the 260 x 260 mm paper") as err:
        plan(["tracer"], ["heart", str(shape)], ["steady"], [0])
    assert str(shape) in str(err.value) and "placement" in str(err.value)
    assert "reduce placement.scale to at most 1.83" in str(err.value)  # 220 mm of room / 360
    shape.write_text(shape.read_text(encoding="utf-8").replace("3.0", "1.83"), encoding="utf-8")
    assert len(plan(["tracer"], ["heart", str(shape)], ["steady"], [0])) == 2


def test_an_absurd_placement_is_told_in_short_numbers(tmp_path: Path):
    """A point 1e20 mm out: the scale that fits and the centre said in three figures, not as
    a number of twenty digits or a scale of eighteen zeros."""
    shape = tmp_path / "far.toml"
    shape.write_text(
        '[scenario]\nname = "far"\n[shape]\nclosed = true\n'
        "points_mm = [[0, 0], [99999999999999999999, 0], [0, 40]]\n",
        encoding="utf-8",
    )
    from acord_bench.errors import ConfigFileError

    with pytest.raises(ConfigFileError, match="does not fit") as err:
        plan(["tracer"], [str(shape)], ["steady"], [0])
    assert "reduce placement.scale to at most 2.2e-18" in str(err.value)
    assert "center_mm = [-5e+19, -20.0]" in str(err.value)


def test_a_shape_off_centre_is_told_the_center_mm_that_centres_it(tmp_path: Path):
    # center_mm is where the points' [0, 0] goes: points drawn about another origin land off
    # the paper, and the error says where they lie and the center_mm that puts them on it
    import re

    from acord_bench.errors import ConfigFileError

    shape = tmp_path / "off.toml"
    shape.write_text(
        textwrap.dedent("""
            [scenario]
            name = "off"
            [shape]
            closed = true
            points_mm = [[100.0, 100.0], [200.0, 100.0], [200.0, 180.0], [100.0, 180.0]]
            [placement]
            center_mm = [0.0, 10.0]
            rotation_deg = 90.0
        """),
        encoding="utf-8",
    )
    with pytest.raises(ConfigFileError, match="off-centre") as err:
        plan(["tracer"], [str(shape)], ["steady"], [0])
    message = str(err.value)
    assert "u -180 to -100 mm and v 110 to 210 mm" in message  # rotated, then moved
    said = re.search(r"center_mm = (\[[^]]*\]) centres it", message)
    assert said is not None, message
    centred = said.group(1)
    assert centred == "[140.0, -150.0]"
    shape.write_text(
        shape.read_text(encoding="utf-8").replace("[0.0, 10.0]", centred), encoding="utf-8"
    )
    assert len(plan(["tracer"], [str(shape)], ["steady"], [0])) == 1


def test_a_step_limit_that_holds_no_path_fails_the_plan_naming_its_file(tmp_path: Path):
    # the paper protocol's painting policy needs its path's steps: a file's task.max_steps
    # under them fails the plan (each episode would be an error row), and the fix it names
    # (the limit that holds every start) plans
    import re

    from acord_bench.errors import ConfigFileError

    shape = tmp_path / "few_steps.toml"
    shape.write_text(
        textwrap.dedent("""
            [scenario]
            name = "few_steps"
            [shape]
            closed = true
            points_mm = [[-40.0, -40.0], [40.0, -40.0], [40.0, 40.0], [-40.0, 40.0]]
            [task]
            max_steps = 60
        """),
        encoding="utf-8",
    )
    with pytest.raises(ConfigFileError, match="task.max_steps") as err:
        plan(["tracer"], [str(shape)], ["steady"], [0])
    message = str(err.value)
    assert str(shape) in message and "few_steps" in message and "'paper'" in message
    said = re.search(r"raise task.max_steps to at least (\d+)", message)
    assert said is not None, message
    enough = int(said.group(1))
    assert enough > 60
    shape.write_text(
        shape.read_text(encoding="utf-8").replace("= 60", f"= {enough}"), encoding="utf-8"
    )
    assert len(plan(["tracer"], [str(shape)], ["steady"], [0, 1, 2])) == 3


def _row(seed: int, status: str, success: float | None) -> EpisodeRow:
    scores = {} if success is None else {"success": success}
    return EpisodeRow(
        f"k{seed}", "tracer", "heart", "steady", seed, status, None, scores, {}, {}, None, None
    )


def test_a_harness_error_is_no_result_but_a_controllers_failure_is(capsys):
    """An error row (the harness could not run the episode: a killed worker, a bad file) is
    left out of the means, and ``run`` exits 1 saying so, since its tables have holes; a
    'failed' row (the controller ended its episode) counts as a success of 0."""
    from acord_bench.cli.run import could_not_run

    ok = _row(0, "ok", 1.0)
    errored = _table([ok, _row(1, "error", None)])[("tracer", "all")]
    assert errored["success"] == 1.0 and errored["errors"] == 1
    failed = _table([ok, _row(1, "failed", None)])[("tracer", "all")]
    assert failed["success"] == 0.5  # a result: counted as a task failure, not an error
    assert (failed["errors"], failed["task_failures"]) == (0, 1)
    assert could_not_run([ok, _row(1, "failed", None)]) == 0
    assert could_not_run([ok, _row(1, "error", None), _row(2, "error", None)]) == 1
    assert "2 episodes could not run" in capsys.readouterr().err


def test_a_users_episodes_are_found_again_under_another_spelling_of_its_path(
    tmp_path: Path, monkeypatch
):
    """A job's key named a user file (and a participant's population file) by its path as
    typed: ``u.toml``, ``./u.toml`` and its absolute path ran the same episodes three times.
    The key holds the user's resolved name and content; a copy of a built-in population is
    the built-in's participants; two spellings in one plan are refused as twins."""
    import shutil

    monkeypatch.chdir(tmp_path)
    data = Path(__file__).parents[2] / "scenarios" / "data"
    shutil.copy(data / "users" / "laggy-return.toml", tmp_path / "u.toml")
    shutil.copy(data / "populations" / "paper.toml", tmp_path / "pop.toml")
    spellings = ["u.toml", "./u.toml", str(tmp_path / "u.toml")]
    keys = {next(iter(plan(["tracer"], ["heart"], [u], [0]))).key for u in spellings}
    assert len(keys) == 1
    refs = [
        "population:paper:0:3",
        "population:pop.toml:0:3",
        f"population:{tmp_path}/pop.toml:0:3",
    ]
    keys = {next(iter(plan(["tracer"], ["heart"], [r], [], user_seeds={r: 7}))).key for r in refs}
    assert len(keys) == 1
    with pytest.raises(AcordBenchError, match="are the same"):
        plan(["tracer"], ["heart"], spellings[:2], [0])
    # an edited copy is another population: its participants' episodes are their own
    text = (tmp_path / "pop.toml").read_text(encoding="utf-8")
    edited = text.replace("high = 0.03, source", "high = 0.04, source", 1)
    assert edited != text
    (tmp_path / "pop.toml").write_text(edited, encoding="utf-8")
    ref = refs[1]
    assert next(iter(plan(["tracer"], ["heart"], [ref], [], user_seeds={ref: 7}))).key not in keys


def test_a_user_whose_every_change_comes_after_every_episode_is_refused(tmp_path: Path):
    # a change at 9000 s ran with exit 0 and never happened in a 12.6 s episode; one within
    # the episode, or within the longest shape's, is planned
    user = tmp_path / "late.toml"

    def at(seconds: float) -> None:
        user.write_text(
            '[user]\nname = "late"\npersona = "careful"\n[intent]\nkind = "steps"\nsteps = '
            f'[{{ at_s = 0.0, style = "medium-upright" }}, {{ at_s = {seconds}, style = '
            '"heavy-upright" }]\n',
            encoding="utf-8",
        )

    at(9000.0)
    with pytest.raises(AcordBenchError, match="first change of style is at 9000 s") as err:
        plan(["tracer"], ["heart"], [str(user)], [0])
    assert str(user) in str(err.value) and "heart under 'paper'" in str(err.value)
    at(5.0)
    assert len(plan(["tracer"], ["heart", "house"], [str(user)], [0])) == 2
    at(14.0)  # after heart's 12.6 s, within the house's 15.5
    with pytest.raises(AcordBenchError, match="first change"):
        plan(["tracer"], ["heart"], [str(user)], [0])
    assert len(plan(["tracer"], ["heart", "house"], [str(user)], [0])) == 2


def test_an_edited_plug_in_runs_its_episodes_again(tmp_path: Path, plugin: str):
    """A plug-in's key held its version and fingerprint, not its code: an edited act() got
    its old scores back from the store. Its source is in the key now (its package's files:
    a helper module it imports too); the built-ins' keys hold no source."""
    helper = tmp_path / "sweep_helpers"
    helper.mkdir()
    (helper / "__init__.py").write_text("", encoding="utf-8")
    (helper / "gain.py").write_text("GAIN = 1.0\n", encoding="utf-8")
    (helper / "ctrl.py").write_text(
        "from acord_bench.controllers.tracer import TracerController\n"
        "class Mine(TracerController):\n    name = 'mine'\n",
        encoding="utf-8",
    )

    def key(spec: str) -> str:
        return next(iter(plan([spec], ["house"], ["steady"], [0]))).key

    first = {s: key(s) for s in (f"{plugin}:Skippy", "sweep_helpers.ctrl:Mine", "tracer")}
    assert key(f"{plugin}:Skippy") == first[f"{plugin}:Skippy"]  # the same code, the same key
    module = tmp_path / f"{plugin}.py"
    module.write_text(module.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
    (helper / "gain.py").write_text("GAIN = 2.0\n", encoding="utf-8")
    assert key(f"{plugin}:Skippy") != first[f"{plugin}:Skippy"]
    assert key("sweep_helpers.ctrl:Mine") != first["sweep_helpers.ctrl:Mine"]
    assert key("tracer") == first["tracer"]


def test_a_broken_installed_plug_in_is_left_out_of_the_default_controllers(
    monkeypatch, capsys, plugin: str
):
    # one package's broken entry point stopped the default leaderboard of every controller
    import acord_bench.controllers.registry as registry
    from acord_bench.sweep.leaderboard_run import default_controllers

    monkeypatch.setattr(
        registry,
        "_entry_points",
        lambda: {"broken": "no_such_module:Thing", "skippy": f"{plugin}:Skippy"},
    )
    got = default_controllers()
    assert "broken" not in got and set(registry.BUILTIN) <= set(got)
    note = capsys.readouterr().err
    assert "controller 'broken'" in note and "left out of the default controllers" in note


def test_a_plug_in_named_as_a_built_in_is_said_to_be_shadowed(monkeypatch, capsys, plugin: str):
    # an entry point named 'acord' ran the built-in ACORD without a word: the plug-in's
    # author read the built-in's scores as their own
    import acord_bench.controllers.registry as registry
    from acord_bench.cli import main
    from acord_bench.sweep.leaderboard_run import default_controllers

    monkeypatch.setattr(
        registry,
        "_entry_points",
        lambda: {"acord": f"{plugin}:Skippy", "tracer": registry.BUILTIN["tracer"]},
    )
    assert registry.shadowed() == {"acord": f"{plugin}:Skippy"}  # its own class: no shadow
    assert registry.controller_class("acord").__name__ == "AcordController"
    assert default_controllers().count("acord") == 1
    note = capsys.readouterr().err
    assert f"run the plug-in as '{plugin}:Skippy'" in note and "'acord'" in note
    assert main(["list"]) == 0
    assert f"run it as '{plugin}:Skippy'" in capsys.readouterr().out


def test_bad_plugins_are_recorded_and_good_results_kept(tmp_path: Path, plugin: str):
    controllers = ["tracer", f"{plugin}:Raises", f"{plugin}:Nan", f"{plugin}:Crashes"]
    jobs = plan(controllers, ["heart"], ["steady"], [0])
    with ResultsStore(tmp_path / "r.sqlite") as store:
        counts = run_sweep(jobs, store, workers=2, progress=False)
        rows = {r.controller: r for r in select_rows(store, jobs)}
    assert counts["ran"] == 4
    assert rows["tracer"].status == "ok" and rows["tracer"].scores["success"]
    assert "plug-in bug" in (rows[f"{plugin}:Raises"].failure or "")
    assert "not finite" in (rows[f"{plugin}:Nan"].failure or "")
    assert rows[f"{plugin}:Crashes"].status == "failed"  # its controller ended it: kept
    assert "crashed" in (rows[f"{plugin}:Crashes"].failure or "")


def test_a_plug_in_that_patches_the_scoring_gets_no_numbers(tmp_path: Path, plugin: str):
    """A plug-in that replaces the scoring in its process (scores missing, or one outside
    its range) is its own failure, kept; no row of it is stored damaged (the store refused
    to read it back, and the whole sweep ended), and the tracer's scores are untouched."""
    jobs = plan(["tracer", f"{plugin}:PatchesScoring", f"{plugin}:FakesScores"], ["house"],
                ["steady"], [0])  # fmt: skip
    with ResultsStore(tmp_path / "r.sqlite") as store:
        run_sweep(jobs, store, workers=1, progress=False)
        rows = {r.controller: r for r in select_rows(store, jobs)}
    clean = plan(["tracer"], ["house"], ["steady"], [0])
    with ResultsStore(tmp_path / "clean.sqlite") as store:
        run_sweep(clean, store, workers=1, progress=False)
        (alone,) = select_rows(store, clean)

    def timeless(scores: dict) -> dict:
        return {k: v for k, v in scores.items() if k != "wall_time_s"}

    assert timeless(rows["tracer"].scores) == timeless(alone.scores)
    for name, said in (("PatchesScoring", "no success"), ("FakesScores", "consistency = 9.0")):
        row = rows[f"{plugin}:{name}"]
        assert row.status == "failed" and said in (row.failure or ""), row.failure
        assert row.scores == {"success": False, "failure": row.failure}


def test_a_built_in_worker_killed_from_outside_is_no_result_and_runs_again(tmp_path: Path):
    """SIGKILL of a built-in controller's worker (the OOM killer, an admin's kill -9) is not
    the controller's doing: its episode is an error row, which the next run of the sweep
    runs again (it used to be stored as the controller's failure, for good). A plug-in's
    death stays its own result (test_bad_plugins_are_recorded_and_good_results_kept)."""
    import multiprocessing

    jobs = plan(["tracer"], ["house"], ["steady"], [0, 1, 2, 3])
    killed: list[int] = []

    def kill_the_worker_once(row: EpisodeRow) -> None:
        for child in multiprocessing.active_children():
            if not killed and child.pid is not None:
                killed.append(child.pid)
                os.kill(child.pid, signal.SIGKILL)

    with ResultsStore(tmp_path / "r.sqlite") as store:
        first = run_sweep(jobs, store, workers=1, progress=False, on_row=kill_the_worker_once)
        rows = select_rows(store, jobs)
        again = run_sweep(jobs, store, workers=1, progress=False)
        after = select_rows(store, jobs)
    errors = [r for r in rows if r.status == "error"]
    assert killed and first["errors"] == len(errors) >= 1, [(r.status, r.failure) for r in rows]
    assert all("SIGKILL" in (r.failure or "") and "retries it" in (r.failure or "") for r in errors)
    assert again["ran"] == len(errors) and all(r.status == "ok" for r in after)


def test_rerunning_a_finished_sweep_runs_nothing_and_records_nothing_twice(tmp_path: Path):
    jobs = plan(["tracer"], ["house"], ["steady", "dots"], [0, 1])
    with ResultsStore(tmp_path / "r.sqlite") as store:
        first = run_sweep(jobs, store, workers=1, progress=False)
        second = run_sweep(jobs, store, workers=1, progress=False)
        assert first["ran"] == 4 and second == {
            "planned": 4,
            "skipped": 4,
            "ran": 0,
            "errors": 0,
            "retried": 0,
            "failed": 0,
        }
        assert store.count() == 4


def _count(db: Path) -> int:
    """The rows in the store at ``db`` once no sweep holds it. Opened for writing but never
    created (``mode=rw``: a plain connect would make an empty file there, which the store
    refuses): a sweep killed during a commit leaves a hot journal, which the next opener
    rolls back (the store does so on resume), and a read-only reader cannot ("attempt to
    write a readonly database", seen in CI once in a while)."""
    if not db.exists():
        return 0
    with sqlite3.connect(f"file:{db}?mode=rw", uri=True, timeout=10) as con:
        return int(con.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])


def _wait_for_progress(
    proc: subprocess.Popen[bytes], done: int, *, of: int, deadline: float
) -> None:
    """Read ``proc``'s progress bar (stderr) until it shows ``done`` of ``of`` episodes."""
    import re
    import threading

    seen = bytearray()
    stderr = proc.stderr
    assert isinstance(stderr, io.BufferedReader), "start proc with stderr=subprocess.PIPE"

    def read() -> None:
        while chunk := stderr.read1(256):
            seen.extend(chunk)

    threading.Thread(target=read, daemon=True).start()
    pattern = re.compile(rb"(\d+)/" + str(of).encode())
    while time.time() < deadline:
        counts = [int(m) for m in pattern.findall(bytes(seen))]
        if counts and max(counts) >= done:
            return
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    # Not a timing check: the sweep never got that far (it failed, or a fresh clone's
    # first compile of every kernel outlasted the deadline), so there is nothing to test.
    tail = bytes(seen)[-2000:]
    raise AssertionError(f"the sweep never showed {done}/{of} episodes; its stderr ends {tail!r}")


def test_sigkill_half_way_then_resume_equals_uninterrupted(tmp_path: Path):
    args = [
        "--controllers",
        "tracer,shared_autonomy",
        "--scenarios",
        "heart",
        "--users",
        "steady,steps",
        "--seeds",
        "3",
        "--workers",
        "1",
        "--no-report",
    ]
    killed, clean = tmp_path / "killed", tmp_path / "clean"
    cmd = [sys.executable, "-m", "acord_bench.cli", "run", *args]
    proc = subprocess.Popen(
        [*cmd, "--out", str(killed)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    # The sweep holds its store exclusively while its workers live (no plug-in can write to
    # it), so its progress is read from the progress bar, not the store.
    _wait_for_progress(proc, 4, of=12, deadline=time.time() + 600)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = _count(killed / "results.sqlite")
    assert 4 <= partial < 12, partial
    subprocess.run([*cmd, "--out", str(killed)], check=True, capture_output=True)
    subprocess.run([*cmd, "--out", str(clean)], check=True, capture_output=True)
    assert _count(killed / "results.sqlite") == 12
    with ResultsStore(killed / "results.sqlite") as a, ResultsStore(clean / "results.sqlite") as b:
        assert _table(list(a.rows())) == _table(list(b.rows()))
    assert (killed / "results.csv").read_text(encoding="utf-8") == (
        clean / "results.csv"
    ).read_text(encoding="utf-8")


def test_ray_and_local_backends_give_identical_scores(tmp_path: Path):
    pytest.importorskip("ray", reason="the ray backend needs Ray: pip install 'acord-bench[ray]'")
    jobs = plan(["shared_autonomy"], ["heart"], ["noisy-sweep"], [0, 1])
    with ResultsStore(tmp_path / "local.sqlite") as a, ResultsStore(tmp_path / "ray.sqlite") as b:
        run_sweep(jobs, a, workers=2, progress=False)
        run_sweep(jobs, b, backend="ray", progress=False)
        local = {r.key: r.scores for r in a.rows()}
        remote = {r.key: r.scores for r in b.rows()}
    assert local.keys() == remote.keys()
    for key in local:
        for metric in ("coverage", "consistency", "intent_error", "effort", "steps"):
            assert local[key][metric] == remote[key][metric]


def test_check_passes_on_the_same_controller_and_fails_on_a_worse_one(tmp_path: Path, plugin: str):
    path = tmp_path / "baseline.json"
    make_baseline(
        path, controllers=["tracer"], scenarios=["heart"], users=["steady"], seeds=[0], workers=1
    )
    passed, table = check(path, workers=1)
    assert passed and "WORSE" not in table
    passed, table = check(path, workers=1, substitute={"tracer": f"{plugin}:Skippy"})
    assert not passed
    assert "WORSE" in table and "consistency" in table
    # the table names what ran against whose baseline, not the baseline's name alone
    assert f"tracer: ran {plugin}:Skippy, held to tracer's baseline" in table


def test_check_cli_exit_codes_and_bad_baselines(tmp_path: Path):
    missing = tmp_path / "missing.json"
    with pytest.raises(AcordBenchError, match="does not exist"):
        load_baseline(missing)
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text("{not json", encoding="utf-8")
    with pytest.raises(AcordBenchError, match="not valid JSON"):
        load_baseline(corrupt)
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"kind": "something else"}), encoding="utf-8")
    with pytest.raises(AcordBenchError, match="not an acord-bench consistency baseline"):
        load_baseline(wrong)
    out = subprocess.run(
        [sys.executable, "-m", "acord_bench.cli", "check", "--baseline", str(corrupt)],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2 and "not valid JSON" in out.stderr


def test_a_reused_world_gives_the_same_episodes_as_a_fresh_one() -> None:
    """Sweep workers lend one PaintingWorld to all their episodes; scores and paintings must
    be those of an episode that builds its own (across controllers, shapes and protocols)."""
    import numpy as np

    from acord_bench.scenarios.world import PaintingWorld
    from acord_bench.sweep.engine import run_job

    jobs = list(
        plan(
            ["tracer", "acord", "shared_autonomy"],
            ["heart", "zigzag"],
            ["steps"],
            [0],
            protocols=["paper", "open"],
        )
    )
    with PaintingWorld() as world:
        for job in jobs:
            fresh, reused = run_job(job), run_job(job, world)
            assert fresh.status == reused.status == "ok", job.key
            fresh_scores = {k: v for k, v in fresh.scores.items() if k != "wall_time_s"}
            reused_scores = {k: v for k, v in reused.scores.items() if k != "wall_time_s"}
            assert fresh_scores == reused_scores, job.key
            fresh_paint, reused_paint = fresh.paint(), reused.paint()
            assert fresh_paint is not None and reused_paint is not None, job.key
            assert np.array_equal(fresh_paint, reused_paint)
        assert not world.closed and world.template_bodies == []


def test_a_store_killed_during_a_commit_keeps_every_row_committed_before(tmp_path: Path):
    """SIGKILL while a row is being written (its pages already in the file, the journal
    hot): the next opener rolls the half-written row back and finds every committed one."""
    db = tmp_path / "r.sqlite"
    jobs = plan(["tracer"], ["house"], ["steady", "dots"], [0, 1])
    with ResultsStore(db) as store:
        run_sweep(jobs, store, workers=1, progress=False)
    script = (
        "import os, signal, sqlite3, sys\n"
        "con = sqlite3.connect(sys.argv[1])\n"
        "con.execute('PRAGMA locking_mode = EXCLUSIVE')\n"
        "con.execute('PRAGMA cache_size = 2')\n"  # the write spills to the file before commit
        "for i in range(200):\n"
        "    con.execute('INSERT INTO meta VALUES (?, ?)', (f'junk{i}', 'x' * 5000))\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    subprocess.run([sys.executable, "-c", script, str(db)], check=False)
    assert db.with_name(db.name + "-journal").exists()  # hot: the kill came mid-write
    assert _count(db) == 4
    with ResultsStore(db) as store:
        assert store.count() == 4 and store.keys() == {job.key for job in jobs}


def test_a_plan_refuses_one_protocol_or_shape_given_twice_under_two_spellings(tmp_path: Path):
    """A copy of ``paper`` under its own name (or of a built-in shape) made the same keys:
    the sweep said 16 episodes ran and stored 12."""
    from acord_bench.protocol import _root

    copy = tmp_path / "copy.toml"
    copy.write_text((_root() / "paper.toml").read_text(encoding="utf-8"), encoding="utf-8")
    with pytest.raises(
        AcordBenchError, match=r"--protocol: 'paper' and '.*copy.toml' are the same"
    ):
        plan(["tracer"], ["heart"], ["steady"], [0], protocols=["paper", str(copy)])
    from acord_bench.scenarios.shapes import _data as shapes_root

    twin = tmp_path / "house.toml"  # the built-in's file, copied
    twin.write_text((shapes_root() / "house.toml").read_text(encoding="utf-8"), "utf-8")
    with pytest.raises(AcordBenchError, match=r"--scenarios: 'house' and '.*house.toml' are"):
        plan(["tracer"], ["house", str(twin)], ["steady"], [0])
    renamed = tmp_path / "mine.toml"
    renamed.write_text(twin.read_text(encoding="utf-8").replace('"house"', '"mine"'), "utf-8")
    assert len(plan(["tracer"], ["house", str(renamed)], ["steady"], [0])) == 2  # its own name
