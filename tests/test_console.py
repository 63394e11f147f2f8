"""A calm console: what a newcomer sees when running acord-bench.

PyBullet's banner ("pybullet build time: ...") is printed from C when PyBullet is first
imported; the command line and every sweep worker import it quietly
(:mod:`acord_bench.quiet`). Training's progress bar is not broken by SB3's log tables, while
SB3's TensorBoard log is kept.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

BANNER = "pybullet build time"


def _cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """``acord-bench ARGS`` in a fresh process, stdout and stderr captured apart."""
    script = "import sys; from acord_bench.cli import main; sys.exit(main(sys.argv[1:]))"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run(
        [sys.executable, "-c", script, *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=env,
        check=False,
    )


def test_pybullet_prints_its_banner_when_imported_plainly(tmp_path: Path) -> None:
    # What the quiet import hides: PyBullet does print it (on one descriptor or the other).
    done = subprocess.run(
        [sys.executable, "-c", "import pybullet"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        check=True,
    )
    assert BANNER in done.stdout + done.stderr


@pytest.mark.parametrize("args", [("--help",), ("list",), ("run", "--help")])
def test_commands_print_no_pybullet_banner(args: tuple[str, ...], tmp_path: Path) -> None:
    done = _cli(*args, cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    assert BANNER not in done.stdout and BANNER not in done.stderr
    first = done.stdout.splitlines()[0]
    assert first.startswith("usage: acord-bench") or first == "controllers:", first


def test_quiet_import_leaves_both_streams_working_and_errors_visible(tmp_path: Path) -> None:
    script = (
        "import sys\nfrom acord_bench.quiet import import_pybullet_quietly\n"
        "print('before', flush=True)\nimport_pybullet_quietly()\n"
        "import pybullet\nprint('after')\nprint('to stderr', file=sys.stderr)\n"
        "import_pybullet_quietly()\n"
    )  # a second call: already imported, a no-op
    done = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        check=True,
    )
    assert done.stdout == "before\nafter\n" and done.stderr == "to stderr\n"
    # An import that fails still says why, on standard error.
    broken = tmp_path / "pybullet.py"
    broken.write_text("raise ImportError('this pybullet is broken')\n", encoding="utf-8")
    done = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        check=False,
    )
    assert done.returncode == 1 and done.stdout == "before\n"
    assert "ImportError: this pybullet is broken" in done.stderr


def test_run_prints_the_headline_table_no_banner_from_its_workers(tmp_path: Path) -> None:
    out = tmp_path / "lb"
    done = _cli(
        "run",
        "--controllers",
        "tracer",
        "--scenarios",
        "heart",
        "--users",
        "steady",
        "--seeds",
        "2",
        "--workers",
        "2",
        "--no-report",
        "--out",
        str(out),
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert BANNER not in done.stdout and BANNER not in done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) < 10, done.stdout  # the headline table and where the rest went
    assert any(line.startswith("| *tracer* | 2 |") for line in lines), done.stdout
    assert f"per scenario and paired comparisons: {out / 'leaderboard.md'}" in done.stdout
    assert "acord-bench export" in done.stdout


# -- training's console ------------------------------------------------------------------------


class LineEnv(gym.Env):
    """A point on a line that the action moves; the behaviour feature is its position."""

    observation_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.x, self.t = float(self.np_random.uniform(-0.2, 0.2)), 0
        return np.array([self.x, 0.0], dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        v = 0.1 * float(np.clip(action[0], -1.0, 1.0))
        self.x, self.t = float(np.clip(self.x + v, -1.0, 1.0)), self.t + 1
        return np.array([self.x, v], dtype=np.float32), -abs(self.x), False, self.t >= 20, {}


def test_training_prints_its_bar_and_evaluations_never_sb3_tables(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("stable_baselines3")
    import torch
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from acord_bench.policies.acord_algorithm import Acord
    from acord_bench.policies.acord_reward import BehaviorFeature

    torch.set_num_threads(1)
    acord = Acord(
        LineEnv,
        [BehaviorFeature("x", extract=0, low=-1.0, high=1.0, direction=1)],
        resample_every=20,
        seed=0,
        verbose=1,
        tensorboard_log=tmp_path / "tb",
        sac_kwargs={
            "learning_starts": 40,
            "batch_size": 32,
            "buffer_size": 1_000,
            "policy_kwargs": {"net_arch": [16, 16]},
        },
        discriminator_kwargs={"update_every": 25, "batch_size": 32},
        eval_kwargs={"eval_freq": 100, "levels": 3, "rollout_steps": 10, "warmup_steps": 2},
    )
    acord.learn(200, progress_bar=True)
    printed = capsys.readouterr()
    # each evaluation, one line; SB3's tables ("| train/ | ...") and device notes never
    assert [line.split(":")[0] for line in printed.out.splitlines()] == [
        "[ACORD] t=100",
        "[ACORD] t=200",
    ], printed.out
    both = printed.out + printed.err
    assert "| train/" not in both and "| time/" not in both and "Using cpu device" not in both
    assert "200/200" in printed.err  # the progress bar, whole
    # SB3's own log still goes to TensorBoard, beside ACORD's
    (run,) = (tmp_path / "tb").iterdir()
    events = EventAccumulator(str(run))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert "acord/rho/x" in tags and "train/actor_loss" in tags, sorted(tags)
