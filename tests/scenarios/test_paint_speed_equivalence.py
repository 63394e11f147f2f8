"""The faster paint deposit and env step (issue 38) paint exactly what the code before them
painted: the same bits of every painting, observation, reward and info entry, and the same
scores, on full episodes recorded by ``tests/data/make_paint_digests.py`` before that work.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

DATA = Path(__file__).resolve().parents[1] / "data"


def _maker() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "make_paint_digests", DATA / "make_paint_digests.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MAKER = _maker()
RECORDED: list[dict[str, Any]] = json.loads(
    (DATA / "paint_digests.json").read_text(encoding="utf-8")
)["episodes"]


def _label(e: dict[str, Any]) -> str:
    return f"{e['controller']}-{e['scenario']}-{e['protocol']}-{e['seed']}"


def test_the_recording_covers_what_the_issue_names() -> None:
    kinds = {(e["controller"], e["scenario"], e["protocol"]) for e in RECORDED}
    assert ("tracer", "heart", "paper") in kinds and ("acord", "heart", "paper") in kinds
    assert any(p == "open" for _, _, p in kinds)
    assert any(p.endswith("dynamic") for _, _, p in kinds)
    # Real paintings: thousands of pixels each, every one a finished episode.
    assert all(e["painted_px"] > 5000 and e["scores"]["success"] for e in RECORDED)


@pytest.mark.parametrize("stamps", ["compiled", "numpy"])
@pytest.mark.parametrize("episode", RECORDED, ids=_label)
def test_replayed_actions_give_the_same_bits(
    episode: dict[str, Any], stamps: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from acord_bench.scenarios import raster

    if stamps == "numpy":
        monkeypatch.setattr(raster, "_kernels", lambda: None)
    elif raster._kernels() is None:
        pytest.skip("numba is not installed: the numpy stamps are the ones in use")
    painting, template, steps = MAKER.replay(
        episode["actions"], episode["scenario"], episode["protocol"], episode["env_seed"]
    )
    assert template == episode["template"]
    assert painting == episode["painting"]
    assert steps == episode["steps_digest"]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return a == b


#: What the painting decides (the user model's own scores are left to its tests).
PAINTING_SCORES = ("coverage", "consistency", "style_range", "steps", "success", "failure")


# The tracer ignores its user, so its whole episode (rollout, scoring) is held to the
# recording; the others' actions depend on the simulated user, whose perception has its
# own issue, and the replay above already holds the env and the paint to them.
@pytest.mark.parametrize(
    "episode", [e for e in RECORDED if e["controller"] == "tracer"], ids=_label
)
def test_full_episodes_paint_and_score_the_same(episode: dict[str, Any]) -> None:
    from acord_bench.rollout import run_episode

    record = run_episode(
        episode["controller"],
        episode["scenario"],
        episode["user"],
        episode["seed"],
        protocol=episode["protocol"],
    )
    assert record.paint is not None
    assert MAKER.raster_digest(record.paint) == episode["painting"]
    differ = {
        k: (record.scores[k], episode["scores"][k])
        for k in PAINTING_SCORES
        if not _same(record.scores[k], episode["scores"][k])
    }
    assert not differ
