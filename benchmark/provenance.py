"""Provenance, collected in one place: the machine and the code versions recorded with every
result, figure and shipped policy."""

from __future__ import annotations

import os
import platform
import subprocess
from functools import lru_cache
from pathlib import Path

#: Distributions whose versions every result records.
PACKAGES = (
    "acord-bench",
    "numpy",
    "scipy",
    "pybullet",
    "torch",
    "stable-baselines3",
    "gymnasium",
    "filterpy",
)


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def describe_machine() -> str:
    """A one-line description of the machine, for every figure written to results/."""
    return (
        f"{cpu_model()}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}, "
        f"Python {platform.python_version()}"
    )


@lru_cache(maxsize=1)
def code_versions() -> dict[str, str]:
    """Python and package versions and the git commit of the code."""
    import importlib.metadata as md

    out: dict[str, str] = {"python": platform.python_version()}
    for dist in PACKAGES:
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = "not installed"
    out["git_commit"] = git_commit()
    return out


def git_commit() -> str:
    """The commit of the checkout this package runs from (``-dirty`` with local changes)."""
    root = Path(__file__).resolve().parent.parent
    try:
        sha = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--", "."],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (sha + ("-dirty" if dirty else "")) if sha else "unknown"
