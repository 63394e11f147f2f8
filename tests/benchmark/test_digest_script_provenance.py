"""The scripts that re-make the digest files of ``tests/data/`` name, in ``made_by``, the code
of their start: git moves to a later, dirty commit as their first episode begins, and the file
still names the commit they started from (not an earlier read the process cached, nor the
later one). Each runs one short episode here and writes to a temporary file: the committed
digests are never re-made by a test."""

from __future__ import annotations

import importlib.util
import json
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from acord_bench import provenance, rollout

DATA = Path(__file__).resolve().parents[1] / "data"
LINE = str(Path(__file__).with_name("data") / "line.toml")
EARLIER = "e" * 40
AT_START = "a" * 40
LATER = "b" * 40 + "-dirty"


def _script(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, DATA / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _one_episode(module: ModuleType, monkeypatch: pytest.MonkeyPatch, protocol: str) -> None:
    if hasattr(module, "MATRIX"):  # make_reference_scores: (controller, scenario, user)
        monkeypatch.setattr(module, "MATRIX", [("tracer", LINE, "steps")])
    else:
        monkeypatch.setattr(module, "EPISODES", [("tracer", LINE, "steps", 0, protocol)])


@pytest.mark.parametrize(
    ("script", "protocol"),
    [
        ("make_episode_digests", "paper"),
        ("make_dynamic_episode_digests", "paper-dynamic"),
        ("make_paint_digests", "paper"),
        ("make_reference_scores", "paper"),
    ],
)
def test_a_digest_script_names_the_commit_of_its_start(
    script: str, protocol: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    now = [EARLIER]
    monkeypatch.setattr(provenance, "git_commit", lambda: now[0])
    provenance.code_versions.cache_clear()
    assert provenance.code_versions()["git_commit"] == EARLIER  # read, and cached, before
    now[0] = AT_START

    module = _script(script)
    _one_episode(module, monkeypatch, protocol)
    run_episode = rollout.run_episode

    def moved(*args: Any, **kwargs: Any) -> Any:
        now[0] = LATER
        return run_episode(*args, **kwargs)

    monkeypatch.setattr(rollout, "run_episode", moved)  # the scripts that import it as they run
    if hasattr(module, "run_episode"):  # and the one that imports it with itself
        monkeypatch.setattr(module, "run_episode", moved)
    out = tmp_path / "digests.json"
    main: Callable[[Path], None] = module.main
    try:
        main(out)
    finally:
        provenance.code_versions.cache_clear()
    assert provenance.read_versions()["git_commit"] == LATER  # git moved on as it ran
    written = json.loads(out.read_text(encoding="utf-8"))
    assert written["made_by"] == f"tests/data/{script}.py at git {AT_START}"
    assert len(written["episodes"]) == 1
