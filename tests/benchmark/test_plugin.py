"""The example plug-in, installed through its entry point, is found without editing the repo."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).parents[2] / "examples" / "acord-bench-example"


def _install(target: Path) -> dict[str, str]:
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--target",
            str(target),
            str(EXAMPLE),
        ],
        check=True,
        capture_output=True,
    )
    env = dict(os.environ)
    env["PYTHONPATH"] = f"{target}{os.pathsep}{env.get('PYTHONPATH', '')}"
    return env


def test_installed_plugin_is_listed_and_on_the_leaderboard(tmp_path: Path):
    env = _install(tmp_path / "site")
    listed = subprocess.run(
        [sys.executable, "-m", "acord_bench.cli", "list"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "direct_joystick" in listed and "acord_bench_example:DirectJoystick" in listed
    out = tmp_path / "lb"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "acord_bench.cli",
            "run",
            "--scenarios",
            "heart",
            "--users",
            "steps",
            "--seeds",
            "1",
            "--workers",
            "1",
            "--no-report",
            "--out",
            str(out),
        ],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    board = (out / "leaderboard.md").read_text(encoding="utf-8")
    assert "| direct_joystick |" in board and "| shared_autonomy |" in board


def test_without_the_plugin_it_is_absent(tmp_path: Path):
    listed = subprocess.run(
        [sys.executable, "-m", "acord_bench.cli", "list"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "direct_joystick" not in listed
