"""docs/architecture.md's claims that an import contract cannot check, checked here: every
module has its place in the layers, the page's layer list is the contract's, and its
subcommand table, its table of the files that step an env and the test it names are true."""

from __future__ import annotations

import argparse
import ast
import re
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PAGE = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
#: The import name of each source folder (pyproject's package-dir).
FOLDERS = {
    "benchmark": "acord_bench",
    "controllers": "acord_bench.controllers",
    "policies": "acord_bench.policies",
    "scenarios": "acord_bench.scenarios",
}


def _contracts() -> list[dict]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    return config["tool"]["importlinter"]["contracts"]


def _contract(kind: str, name_starts: str = "") -> dict:
    found = [c for c in _contracts() if c["type"] == kind and c["name"].startswith(name_starts)]
    assert len(found) == 1, f"one {kind} contract named {name_starts!r}..., found {len(found)}"
    return found[0]


def _layer_modules() -> list[str]:
    return [m.strip() for layer in _contract("layers")["layers"] for m in re.split(r"[|:]", layer)]


def _modules() -> dict[str, Path]:
    """Every module of the package, by import name, from the source folders."""
    out = {}
    for folder, package in FOLDERS.items():
        for path in (ROOT / folder).rglob("*.py"):
            parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
            if folder == "benchmark" and parts[0] in FOLDERS:
                continue  # not part of the acord_bench folder's own tree
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([package, *parts])] = path
    return out


def _under(module: str, roots: list[str]) -> bool:
    return any(module == r or module.startswith(r + ".") for r in roots)


def test_every_module_has_its_place_in_the_layers() -> None:
    """A new module lands in a layer of the contract, in learning (its own contracts), or
    among the base modules; one that lands nowhere would be under no rule at all."""
    base = _contract("forbidden", "The base modules")["source_modules"]
    tomlfile = _contract("forbidden", "tomlfile")["source_modules"]
    placed = _layer_modules() + ["acord_bench.policies"] + base + tomlfile
    # The package itself: its __init__ only names the version.
    homeless = sorted(m for m in _modules() if m != "acord_bench" and not _under(m, placed))
    assert not homeless, (
        f"{homeless} are in no layer of pyproject's [tool.importlinter]: "
        "add each to its layer (or to the base modules' contract)"
    )


def test_the_pages_layer_list_is_the_contracts() -> None:
    block = PAGE.split("<!-- layers:", 1)[1].split("```", 2)[1]
    assert block.strip().splitlines() == _contract("layers")["layers"]


def test_the_cycle_contract_covers_the_whole_package_and_names_its_exceptions() -> None:
    contract = _contract("acyclic_siblings")
    assert contract["ancestors"] == ["acord_bench"]
    for ignored in contract.get("ignored_imports", []):
        importer, imported = (s.strip() for s in ignored.split("->"))
        if importer.endswith(".**"):
            importer = importer[:-3]
        short = [m.removeprefix("acord_bench.") for m in (importer, imported)]
        assert all(f"`{s}" in PAGE or f" {s} " in PAGE for s in short), (
            f"the page does not name the cycle contract's exception {ignored!r}"
        )


def _subcommands() -> dict[str, set[str]]:
    from acord_bench.cli import build_parser

    def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                return dict(action.choices)
        return {}

    out = {}
    for name, parser in subparsers(build_parser()).items():
        func = parser.get_default("func")
        inner = (
            [func]
            if func is not None
            else [p.get_default("func") for p in subparsers(parser).values()]
        )
        out[name] = {f.__module__ for f in inner}
    return out


def test_the_subcommand_table_is_the_command_line() -> None:
    table = {}
    for cells in re.findall(r"^\| (`[^|]+`) \| `(benchmark/cli/\w+\.py)` \|$", PAGE, re.M):
        module = "acord_bench.cli." + Path(cells[1]).stem
        for name in re.findall(r"`([^`]+)`", cells[0]):
            table[name] = {module}
    assert table == _subcommands()
    modules = {m for ms in table.values() for m in ms}
    assert f"{len(table)} subcommands in {len(modules)} modules" in PAGE


def _steps_an_env(node: ast.AST) -> bool:
    """``env.step(...)`` or ``<anything>.env.step(...)``: a gymnasium env stepped."""
    if not (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and node.func.attr == "step"
    ):
        return False
    owner = node.func.value
    return (isinstance(owner, ast.Name) and owner.id == "env") or (
        isinstance(owner, ast.Attribute) and owner.attr == "env"
    )


def test_the_pages_env_step_table_lists_every_file_that_steps_an_env() -> None:
    found = set()
    for path in _modules().values():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        if any(_steps_an_env(n) for n in ast.walk(tree)):
            found.add(path.relative_to(ROOT).as_posix())
    section = PAGE.split("## The one rollout", 1)[1].split("\nA seed goes", 1)[0]
    listed = set(re.findall(r"^\| `([\w/]+\.py)` \|", section, re.M))
    assert listed == found


@pytest.mark.parametrize(
    "path",
    sorted(
        set(
            re.findall(
                r"`((?:benchmark|controllers|policies|scenarios|tests)/[\w/]+\.py)(?:::\w+)?`", PAGE
            )
        )
    ),
)
def test_every_file_the_page_names_exists(path: str) -> None:
    assert (ROOT / path).is_file(), f"docs/architecture.md names {path}, which does not exist"


@pytest.mark.parametrize("path, test", re.findall(r"`(tests/[\w/]+\.py)::(\w+)`", PAGE))
def test_every_test_the_page_names_exists(path: str, test: str) -> None:
    tree = ast.parse((ROOT / path).read_text(encoding="utf-8"))
    assert test in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}


#: A module one person can hold in their head (docs/architecture.md says so): counted after
#: `ruff format`, which CI checks, so the count cannot be lowered by packing lines.
MAX_MODULE_LINES = 500


def test_no_module_is_longer_than_the_page_allows() -> None:
    long = {
        str(path.relative_to(ROOT)): n
        for folder in FOLDERS
        for path in (ROOT / folder).rglob("*.py")
        if "__pycache__" not in path.parts
        and (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    }
    assert not long, f"split these by job (lines > {MAX_MODULE_LINES}): {long}"
    assert f"{MAX_MODULE_LINES} lines" in PAGE, "docs/architecture.md states the limit"
