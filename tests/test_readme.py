"""The README and docs say what is true: every dependency is listed with its reason, every
link resolves, every command named exists, and the quick start's test command is CI's."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from acord_bench.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md", ROOT / "results" / "README.md"]


def _section(text: str, title: str) -> str:
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 3)
    return text[start : end if end != -1 else len(text)]


def _requirement_name(requirement: str) -> str:
    return re.split(r"[\s\[<>=!~;]", requirement.strip(), maxsplit=1)[0].lower()


def test_every_declared_dependency_is_in_the_readme_list() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    requirements = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        requirements += extra
    names = {_requirement_name(r) for r in requirements} - {"acord-bench"}
    listed = {
        n.lower() for n in re.findall(r"`([A-Za-z0-9_.-]+)`", _section(README, "Dependencies"))
    }
    missing = sorted(names - listed)
    assert not missing, f"add these to the README's dependency list, with why: {missing}"


@pytest.mark.parametrize("page", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        path = target.split("#", 1)[0]
        if not (page.parent / path).exists():
            broken.append(target)
    assert not broken, f"{page.name} links to missing files: {broken}"


def test_every_command_the_readme_names_exists() -> None:
    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    known = set(subparsers.choices)
    named = set(re.findall(r"`acord-bench ([a-z][a-z-]*)", README))
    assert named, "the README names no command"
    assert named <= known, f"the README names commands that do not exist: {sorted(named - known)}"


def test_the_quick_start_test_command_is_what_ci_runs() -> None:
    block = _section(README, "Quick start")
    commands = re.findall(r"^python3 -m venv .*$", block, flags=re.M)
    assert len(commands) == 2, "the quick start is two commands"
    test_command = commands[1].rsplit("&&", 1)[1].strip()
    ci_lines = [
        line.strip() for line in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    ]
    assert test_command in ci_lines, f"CI does not run the README's test command {test_command!r}"
    assert commands[0].rstrip().endswith("acord-bench run")
