"""Re-make ``reference_scores.json`` (after a change of behaviour on purpose; say why in the
commit): ``python tests/data/make_reference_scores.py``."""

from __future__ import annotations

import json
from pathlib import Path

from acord_bench.provenance import capture_provenance
from acord_bench.rollout import run_episode

KEYS = (
    "coverage",
    "consistency",
    "intent_error",
    "input_activity",
    "corrections",
    "effort",
    "style_range",
    "steps",
    "success",
    "failure",
)
MATRIX = [
    (c, s, u)
    for c in ("tracer", "shared_autonomy", "acord", "library")
    for s in ("heart", "house")
    for u in ("steps", "noisy-sweep")
]


def main(out: Path | None = None) -> None:
    """Run :data:`MATRIX` and write the file (``out``: default the committed one); its
    ``made_by`` names the code of this run's start."""
    provenance = capture_provenance()  # the code of this run's start
    episodes = []
    for controller, scenario, user in MATRIX:
        scores = run_episode(controller, scenario, user, seed=3).scores
        episodes.append(
            {
                "controller": controller,
                "scenario": scenario,
                "user": user,
                "seed": 3,
                "protocol": "paper",
                **{k: scores[k] for k in KEYS},
            }
        )
    out = Path(__file__).with_name("reference_scores.json") if out is None else out
    made_by = f"tests/data/make_reference_scores.py at git {provenance.git_commit}"
    out.write_text(
        json.dumps({"made_by": made_by, "episodes": episodes}, indent=1) + "\n", encoding="utf-8"
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
