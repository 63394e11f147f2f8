"""How an open-protocol ACORD policy moves, beside the shipped one
(``results/acord-open/notes.md``).

Runs the ``acord`` controller under ``open`` on heart and house with the users steps, sweep,
noisy-sweep and between, seeds 0-2, serving the shipped policy and then each POLICY (a
manifest), and prints each one's mean success, chatter, path / shape, consistency and intent
error over those 24 episodes. A quicker look than ``acord-bench ablation-report``, for a try
the gate already refuses.

    python docs/experiments/open_acord_motion.py runs/acord-open-s/policy.json
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

from acord_bench.sweep.engine import plan, run_sweep, select_rows
from acord_bench.sweep.store import ResultsStore

USERS = ("steps", "sweep", "noisy-sweep", "between")
SCORES = ("success", "chatter", "path_ratio", "consistency", "intent_error")


def main(policies: list[str]) -> None:
    jobs = list(plan(["acord"], ["heart", "house"], list(USERS), [0, 1, 2],
                     protocols=["open"]))
    print("| policy | episodes | " + " | ".join(SCORES) + " |")
    print("|---" * (len(SCORES) + 2) + "|")
    with tempfile.TemporaryDirectory() as tmp, ResultsStore(Path(tmp) / "s.sqlite") as store:
        for policy in [None, *policies]:
            chosen = jobs if policy is None else [
                dataclasses.replace(j, controller_kwargs={"policy": policy}) for j in jobs]
            run_sweep(chosen, store, workers=2)
            rows = [r for r in select_rows(store, chosen) if r.status == "ok"]
            means = [float(np.mean([r.scores[k] for r in rows])) for k in SCORES]
            print(f"| {policy or 'shipped acord'} | {len(rows)} | "
                  + " | ".join(f"{m:.3f}" for m in means) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
