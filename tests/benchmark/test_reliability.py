"""The store never reuses a wrong result; sweeps survive any plug-in; bad input is one line."""

from __future__ import annotations

import json
import os
import textwrap
from pathlib import Path

import pytest

from acord_bench.cli import main
from acord_bench.errors import AcordBenchError, StoreError
from acord_bench.store import EpisodeRow, ResultsStore, lock_store
from acord_bench.sweep.engine import Job, plan, run_sweep

PLUGIN = textwrap.dedent("""
    import sys
    import time
    from acord_bench.controllers.tracer import TracerController

    class Hangs(TracerController):
        name = "hangs"
        def act(self, obs, user_input):
            time.sleep(3600)

    class Exits(TracerController):
        name = "exits"
        def act(self, obs, user_input):
            sys.exit(4)

    class BadInit(TracerController):
        name = "badinit"
        def __init__(self):
            raise RuntimeError("no such device")
""")


@pytest.fixture()
def plugin(tmp_path: Path, monkeypatch) -> str:
    (tmp_path / "rel_plugin.py").write_text(PLUGIN, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return "rel_plugin"


def _heart_copy(tmp_path: Path) -> Path:
    from importlib import resources

    src = resources.files("acord_bench.scenarios") / "data" / "scenarios" / "heart.toml"
    path = tmp_path / "my_heart.toml"
    path.write_text(src.read_text(encoding="utf-8"), encoding="utf-8")
    return path


def test_key_holds_scenario_content_and_a_same_named_custom_scenario_gets_its_own_label(
    tmp_path: Path,
):
    builtin = plan(["tracer"], ["heart"], ["steady"], [0])[0]
    same = _heart_copy(tmp_path)
    copy = plan(["tracer"], [str(same)], ["steady"], [0])[0]
    assert copy.scenario_digest == builtin.scenario_digest  # same content, other path
    text = same.read_text(encoding="utf-8").replace(
        "points_mm = [", "points_mm = [[0.0, -60.0], ", 1
    )
    other = tmp_path / "other_heart.toml"
    other.write_text(text, encoding="utf-8")
    changed = plan(["tracer"], [str(other)], ["steady"], [0])[0]
    assert changed.scenario_digest != builtin.scenario_digest
    assert changed.key != builtin.key
    assert changed.scenario_label.startswith("heart#") and builtin.scenario_label == "heart"


def test_key_holds_the_learned_weights_and_the_scoring_version():
    job = plan(["acord", "tracer"], ["heart"], ["steady"], [0])
    acord, tracer = job[0], job[1]
    assert acord.controller_fingerprint.startswith("sha256:")
    assert tracer.controller_fingerprint == ""
    assert acord.controller_identity == "acord_bench.controllers.acord:AcordController"
    assert acord.scoring_version
    bumped = Job(**{**acord.__dict__, "scoring_version": "999"})
    assert bumped.key != acord.key


def test_plan_is_lazy_and_a_huge_one_asks_for_yes():
    with pytest.raises(AcordBenchError, match="--yes"):
        plan(["tracer"], ["heart"], ["steady"], range(100_001))
    jobs = plan(["tracer"], ["heart"], ["steady"], range(100_001), yes=True)
    assert len(jobs) == 100_001 and jobs[-1].seed == 100_000
    with pytest.raises(AcordBenchError, match="from 0 to"):
        plan(["tracer"], ["heart"], ["steady"], [-1])
    # past what the store keeps a seed as (an SQLite INTEGER): refused before any episode
    # (its row could not be written, and the sweep lost the rows of the others with it)
    with pytest.raises(AcordBenchError, match="from 0 to 9223372036854775807"):
        plan(["tracer"], ["heart"], ["steady"], [0, 2**63])


def test_error_rows_are_retried_and_replaced(tmp_path: Path):
    jobs = plan(["tracer"], ["house"], ["steady"], [0])
    with ResultsStore(tmp_path / "r.sqlite") as store:
        j = jobs[0]
        store.add(
            EpisodeRow(
                j.key,
                j.controller,
                j.scenario,
                j.user,
                j.seed,
                "error",
                "OSError: disk full",
                {},
                {},
                {},
                "1",
                None,
            )
        )
        counts = run_sweep(jobs, store, workers=1, progress=False)
        assert counts["retried"] == 1 and counts["ran"] == 1
        (row,) = list(store.rows())
        assert row.status == "ok"
        assert run_sweep(jobs, store, workers=1, progress=False)["ran"] == 0


def test_a_hung_or_exiting_plugin_fails_its_own_episode_only(tmp_path: Path, plugin: str):
    jobs = plan([f"{plugin}:Hangs", f"{plugin}:Exits", "tracer"], ["house"], ["steady"], [0])
    with ResultsStore(tmp_path / "r.sqlite") as store:
        run_sweep(jobs, store, workers=1, progress=False, episode_timeout=20)
        rows = {r.controller: r for r in store.rows()}
    hung, exited = rows[f"{plugin}:Hangs"], rows[f"{plugin}:Exits"]
    assert hung.status == "failed"
    assert hung.failure is not None and hung.failure.startswith("timeout")
    assert exited.status == "failed"
    assert exited.failure is not None and "sys.exit(4)" in exited.failure
    assert rows["tracer"].status == "ok"


@pytest.mark.parametrize(
    "content",
    [b"", b"not a database at all" * 40, b"SQLite format 3\x00" + b"\x10\x00" + b"\x00" * 600],
)
def test_a_damaged_store_is_refused_not_replaced(tmp_path: Path, content: bytes):
    path = tmp_path / "results.sqlite"
    path.write_bytes(content)
    with pytest.raises(StoreError, match="move it aside"):
        ResultsStore(path)
    assert path.read_bytes() == content


def test_a_truncated_store_is_refused(tmp_path: Path):
    jobs = plan(["tracer"], ["house"], ["steady"], [0, 1])
    path = tmp_path / "results.sqlite"
    with ResultsStore(path) as store:
        run_sweep(jobs, store, workers=1, progress=False)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(StoreError, match="truncated|damaged"):
        ResultsStore(path)


def test_one_sweep_per_store(tmp_path: Path, capsys):
    (tmp_path / "out").mkdir()
    lock = lock_store(tmp_path / "out" / "results.sqlite")
    try:
        code = main(
            [
                "run",
                "--controllers",
                "tracer",
                "--scenarios",
                "heart",
                "--users",
                "steady",
                "--seeds",
                "1",
                "--no-report",
                "--out",
                str(tmp_path / "out"),
            ]
        )
    finally:
        lock.release()
    assert code == 2 and "in use" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["trace", "--press", "nan"], "--press must be a finite number"),
        (["trace", "--pitch", "80"], "--pitch must be in [-45, 45]"),
        (["trace", "--speed", "0"], "--speed must be in (0, 500]"),
        (["episode", "--controller", "tracer", "--seed", "-1"], "--seed must be from 0 to"),
        (["run", "--seeds", "0,1,1"], "seed 1 is given twice"),
        (["run", "--seeds", "-3"], "count must be 1 or more"),
        (["run", "--workers", "0"], "--workers must be from 1"),
        (["train", "acord", "--steps", "0"], "--steps must be 1 or more"),
    ],
)
def test_bad_numbers_are_refused_up_front(argv: list[str], message: str, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_plugin_errors_and_bad_out_are_one_line(tmp_path: Path, plugin: str, capsys):
    code = main(["episode", "--controller", f"{plugin}:BadInit", "--out", str(tmp_path / "e")])
    err = capsys.readouterr().err
    assert code == 2 and "constructor raised RuntimeError: no such device" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    (tmp_path / "afile").write_text("x", encoding="utf-8")
    code = main(
        [
            "run",
            "--controllers",
            "tracer",
            "--scenarios",
            "heart",
            "--users",
            "steady",
            "--seeds",
            "1",
            "--out",
            str(tmp_path / "afile"),
        ]
    )
    assert code == 2 and "is an existing file" in capsys.readouterr().err


def _baseline(tmp_path: Path, **change) -> Path:
    data = {
        "kind": "acord-bench/consistency-baseline",
        "matrix": {
            "protocol": "paper",
            "controllers": ["tracer"],
            "scenarios": ["heart"],
            "users": ["steady"],
            "seeds": [0],
        },
        "tolerance": {"consistency": 0.02, "coverage": 0.02},
        "scores": {
            "tracer": {
                "heart": {"consistency": 0.9, "coverage": 0.9, "episodes": 1, "failures": []}
            }
        },
    }
    data.update(change)
    path = tmp_path / "b.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    "change, extra, message",
    [
        ({"scores": {}}, [], "field 'scores': is empty"),
        ({"tolerance": {"consistency": -1, "coverage": 0.02}}, [], "'tolerance.consistency'"),
        (
            {
                "scores": {
                    "tracer": {
                        "heart": {
                            "consistency": "high",
                            "coverage": 1,
                            "episodes": 1,
                            "failures": [],
                        }
                    }
                }
            },
            [],
            "must be a number",
        ),
        ({}, ["--substitute", "acord=tracer"], "has no controller 'acord'"),
    ],
)
def test_check_never_passes_vacuously(tmp_path: Path, change, extra, message, capsys):
    code = main(["check", "--baseline", str(_baseline(tmp_path, **change)), *extra])
    assert code == 2 and message in capsys.readouterr().err


def test_ship_refuses_a_worse_policy_unless_forced(tmp_path: Path):
    from acord_bench.policies.shipping import ShipRefused, library_gate, ship_policy

    def policy(folder: Path, completion: float) -> Path:
        folder.mkdir()
        (folder / "policy.pt").write_bytes(b"w" + str(completion).encode())
        manifest = {
            "weights": {"file": "policy.pt", "sha256": "x"},
            "evaluation": {"scores": {"completion": completion, "style_error": 0.05}},
        }
        (folder / "policy.json").write_text(json.dumps(manifest), encoding="utf-8")
        return folder / "policy.json"

    shipped = tmp_path / "trained"
    ship_policy(policy(tmp_path / "a", 1.0), shipped / "library-x", library_gate)
    bad = policy(tmp_path / "b", 0.2)
    with pytest.raises(ShipRefused, match="completion 0.20"):
        ship_policy(bad, shipped / "library-x", library_gate)
    assert (shipped / "library-x.pt").read_bytes() == b"w1.0"
    ship_policy(bad, shipped / "library-x", library_gate, force=True)
    assert (shipped / "library-x.pt").read_bytes() == b"w0.2"
    assert [p.name for p in shipped.glob("library-x.pt.bak-*")]


def test_the_library_gate_refuses_a_policy_that_does_not_hold_its_preset():
    # Issue 10's tolerance (0.5 mm, 2 deg after the first second): a policy that finishes
    # every shape with a small mean style error but leaves the band on a tenth of its steps
    # is refused; a manifest from before the held share was measured is not held to it.
    from acord_bench.policies.shipping import LIBRARY_GATE, library_gate

    def gate(**scores: float) -> list[str]:
        return library_gate(
            {"evaluation": {"scores": {"completion": 1.0, "style_error": 0.01, **scores}}}
        )

    assert gate() == [] and gate(**{"within_0.5mm_2deg": 0.995}) == []
    assert gate(**{"within_0.5mm_2deg": LIBRARY_GATE["min_held_share"]}) == []
    (problem,) = gate(**{"within_0.5mm_2deg": 0.9})
    assert "90.0% of the steps" in problem
    assert gate(**{"within_0.5mm_2deg": float("nan")})  # unmeasured is not passed


def test_env_passes_check_env_and_refuses_steps_after_the_end():
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import acord_bench.scenarios  # noqa: F401 - registers the env
    from acord_bench.scenarios.env import PaintingEnv

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make("acord_bench/Painting-v0").unwrapped
        check_env(env)
    assert isinstance(env, PaintingEnv)
    env.reset(seed=0)
    env._ended = "truncated"
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())
    env.close()
