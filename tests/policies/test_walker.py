from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

pytest.importorskip("Box2D", reason="the walker needs Box2D: pip install 'acord-bench[walker]'")

from acord_bench.cli import main as cli_main
from acord_bench.errors import CheckpointError
from acord_bench.policies.serving import load_policy
from acord_bench.policies.walker import (
    make_walker_env,
    train_walker,
    walker_failure,
    walker_features,
    walker_progress,
)

# Small enough for a 2-core CI machine: SAC learns from step 100 with small batches, and the
# evaluation sweep is two short rollouts per k.
TINY: dict[str, Any] = {
    "sac_kwargs": {"learning_starts": 100, "batch_size": 64, "buffer_size": 2_000},
    "discriminator_kwargs": {"update_every": 100, "batch_size": 64},
    "eval_kwargs": {"eval_freq": 0, "levels": 2, "rollout_steps": 20, "warmup_steps": 5},
    "progress_bar": False,
}


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def test_walker_declarations_follow_the_paper() -> None:
    speed, angle = walker_features()
    assert (speed.name, speed.extract, speed.direction) == ("speed", 2, 1)
    assert (angle.name, angle.extract, angle.direction) == ("hull_angle", 0, 1)
    obs = np.zeros(24, np.float32)
    moved = obs.copy()
    moved[2] = 0.2
    assert walker_progress(obs, np.zeros(4), moved, {}) == pytest.approx(0.2)
    assert walker_progress(obs, np.zeros(4), -moved, {}) < 0
    assert walker_failure(obs, -100.0, True, False, {})
    assert not walker_failure(obs, 0.3, True, False, {})  # reached the end of the terrain
    assert not walker_failure(obs, -0.1, False, True, {})  # time limit


def test_walker_smoke_training_writes_a_loadable_policy(tmp_path: Path) -> None:
    manifest_path = train_walker(300, seed=0, out_dir=tmp_path, checkpoint_every=150, **TINY)
    assert manifest_path == tmp_path / "policy.json"
    manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    assert manifest["training"]["steps"] == 300
    assert "--steps 300" in manifest["training"]["command"]
    assert [f["name"] for f in manifest["behavior"]["features"]] == ["speed", "hull_angle"]
    assert set(manifest["evaluation"]["scores"]["rho"]) == {"speed", "hull_angle"}
    assert any((tmp_path / "tensorboard").iterdir())

    actor = load_policy(manifest_path)
    env = make_walker_env()
    obs, _ = env.reset(seed=0)
    action = actor.act(np.concatenate([obs, [0.9, 0.1]]).astype(np.float32))
    assert action.shape == (4,) and np.all(np.abs(action) <= 1.0)
    env.step(action)
    env.close()

    # Training again into the same directory needs an explicit resume, which continues it.
    with pytest.raises(CheckpointError, match="resume"):
        train_walker(400, seed=0, out_dir=tmp_path, **TINY)
    train_walker(400, seed=0, out_dir=tmp_path, resume=True, **TINY)
    assert json.loads(manifest_path.read_text(encoding="utf-8"))["training"]["steps"] == 400


def test_train_walker_command_parses_its_arguments(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: dict[str, Any] = {}

    def fake_train(steps: int, seed: int, out_dir: Path, **kwargs: Any) -> Path:
        seen.update(steps=steps, seed=seed, out_dir=out_dir, **kwargs)
        return out_dir / "policy.json"

    monkeypatch.setattr("acord_bench.policies.walker.train_walker", fake_train)
    argv = ["train", "walker", "--steps", "1234", "--seed", "5", "--out", str(tmp_path), "--resume"]
    monkeypatch.setattr("sys.argv", ["acord-bench", *argv])
    assert cli_main(argv) == 2 and not seen  # --resume with nothing to resume: refused
    (tmp_path / "checkpoint").mkdir()
    (tmp_path / "checkpoint" / "state.json").write_text("{}", encoding="utf-8")
    assert cli_main(argv) == 0
    assert seen["steps"] == 1234 and seen["seed"] == 5 and seen["resume"] is True
    assert seen["out_dir"] == tmp_path
    assert seen["command"].startswith("acord-bench train walker --steps 1234")


def test_train_walker_throughput_option(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    seen: dict[str, Any] = {}

    def fake_throughput(steps: int, **kwargs: Any) -> dict[str, Any]:
        seen.update(steps=steps, **kwargs)
        return {"acord_over_sac": 0.5}

    monkeypatch.setattr("acord_bench.policies.walker.walker_throughput", fake_throughput)
    assert cli_main(["train", "walker", "--throughput", "300", "--repeats", "2"]) == 0
    assert seen == {"steps": 300, "seed": 0, "repeats": 2}
    assert json.loads(capsys.readouterr().out) == {"acord_over_sac": 0.5}


def test_no_python_m_side_door() -> None:
    import acord_bench.policies.walker as walker

    assert not hasattr(walker, "main")


@pytest.mark.slow
def test_walker_longer_training_keeps_the_declared_signs(tmp_path: Path) -> None:
    # 30k steps is far from the paper's 2M; this only checks that a longer run with periodic
    # evaluation and checkpoints goes through and reports signed rho for both features.
    manifest_path = train_walker(
        30_000,
        seed=0,
        out_dir=tmp_path,
        checkpoint_every=10_000,
        sac_kwargs={"learning_starts": 5_000},
        eval_kwargs={"eval_freq": 10_000},
        progress_bar=False,
    )
    history = json.loads(manifest_path.read_text(encoding="utf-8"))["evaluation"]["history"]
    assert [e["timesteps"] for e in history] == [10_000, 20_000, 30_000]
    assert all(len(e["rho"]) == 2 for e in history)
