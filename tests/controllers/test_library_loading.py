"""The style library built again (a sweep worker's every episode) serves the policies verified
before without a third look at their files (issue 38), and is never stale: a paper-protocol
policy taken away has the open one serve its style, and one put back serves again."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

from acord_bench.controllers.library import StyleLibraryController
from acord_bench.policies.serving import ACORD_POLICY_NAME, library_policy_name, shipped_policy_path
from acord_bench.scenarios.styles import load_styles

HOUR_NS = 3600 * 10**9


def _trained(tmp_path: Path) -> Path:
    """A copy of the shipped policies whose files last changed an hour ago (as shipped)."""
    trained = tmp_path / "trained"
    shutil.copytree(shipped_policy_path(ACORD_POLICY_NAME).parent, trained)
    old = time.time_ns() - HOUR_NS
    for path in trained.iterdir():
        os.utime(path, ns=(old, old))
    return trained


def test_a_paper_policy_taken_away_and_put_back_is_seen_each_time(tmp_path: Path) -> None:
    trained = _trained(tmp_path)
    name = library_policy_name(load_styles().presets[1].name, "paper")
    assert StyleLibraryController(trained).policy_protocol[False] == ["paper"] * 6
    assert StyleLibraryController(trained).policy_protocol[False] == ["paper"] * 6
    away = tmp_path / "away"
    away.mkdir()
    for suffix in (".pt", ".json"):
        (trained / f"{name}{suffix}").rename(away / f"{name}{suffix}")
    for _ in range(2):  # built again with the policy gone: the open one serves its style
        library = StyleLibraryController(trained)
        assert library.policy_protocol[False] == ["paper", "open"] + ["paper"] * 4
        assert library._sets[False][0][1] is library._sets[True][0][1]  # the open actor
    for suffix in (".pt", ".json"):
        (away / f"{name}{suffix}").rename(trained / f"{name}{suffix}")
    library = StyleLibraryController(trained)
    assert library.policy_protocol[False] == ["paper"] * 6
    assert library._sets[False][0][1] is not library._sets[True][0][1]
