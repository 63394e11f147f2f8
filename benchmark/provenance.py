"""Provenance, collected in one place: the machine and the code versions recorded with every
result, figure and shipped policy.

A run (``run``, ``simulate-study``, a person's ``study`` or ``play`` session) takes its
provenance once, when it starts (:func:`capture_provenance`), and passes that
:class:`Provenance` to whatever writes its files: the code a run ran is the code of its start,
so a commit made (or a file edited) while it runs is not the one its outputs name.
"""

from __future__ import annotations

import os
import platform
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass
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
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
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
    """Python and package versions and the git commit of the code, read once per process (a
    sweep worker's rows); a run's own provenance is :func:`capture_provenance`'s."""
    return read_versions()


def read_versions() -> dict[str, str]:
    """Python and package versions and the git commit of the code, as they are now."""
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
            encoding="utf-8",
            errors="replace",
            timeout=5,
            check=False,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--", "."],
            capture_output=True,
            text=True,
            encoding="utf-8",
            errors="replace",
            timeout=5,
            check=False,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (sha + ("-dirty" if dirty else "")) if sha else "unknown"


@dataclass(frozen=True)
class Provenance:
    """Where and from what code a run ran, as :func:`capture_provenance` found it when the run
    started: ``machine`` (:func:`describe_machine`) and ``versions`` (Python, the packages of
    :data:`PACKAGES`, ``git_commit``: the commit, ``-dirty`` with local changes)."""

    machine: str
    versions: Mapping[str, str]

    @property
    def git_commit(self) -> str:
        return self.versions.get("git_commit", "unknown")

    def versions_line(self) -> str:
        """The versions as one line of text: ``python 3.11.7, acord-bench 0.1.0, ...``."""
        return ", ".join(f"{k} {v}" for k, v in self.versions.items())


def capture_provenance() -> Provenance:
    """The provenance now (git read afresh, not an earlier call's): call it when a run
    starts, and pass what it returns to the code that writes the run's files."""
    return Provenance(describe_machine(), read_versions())
