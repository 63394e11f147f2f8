"""The same seeds give the same scores: a fixed matrix against stored scores
(``tests/data/reference_scores.json``).

The file was first made on main before the one-rollout refactor, which left every score
unchanged; it was re-made when the paper protocol and the new simulated users changed the
scores on purpose. A change that alters any of these on purpose re-makes it
(``python tests/data/make_reference_scores.py``) and says why in its commit.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from acord_bench.rollout import run_episode

REFERENCE = json.loads(
    (Path(__file__).parents[1] / "data" / "reference_scores.json").read_text(encoding="utf-8")
)["episodes"]


@pytest.mark.parametrize(
    "ref", REFERENCE, ids=[f"{r['controller']}-{r['scenario']}-{r['user']}" for r in REFERENCE]
)
def test_scores_match_the_stored_reference(ref: dict) -> None:
    scores = run_episode(
        ref["controller"],
        ref["scenario"],
        ref["user"],
        seed=ref["seed"],
        protocol=ref.get("protocol", "paper"),
    ).scores
    for key in ("steps", "success", "failure"):
        assert scores[key] == ref[key], key
    for key in (
        "coverage",
        "consistency",
        "intent_error",
        "input_activity",
        "corrections",
        "effort",
        "style_range",
    ):
        if key not in ref:
            continue
        want, got = ref[key], scores[key]
        if want is None or (isinstance(want, float) and math.isnan(want)):
            assert got is None or math.isnan(got), key
        else:
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12), key
