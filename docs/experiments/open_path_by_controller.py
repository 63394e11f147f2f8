"""How closely each controller's brush follows the shape's line under ``open``
(``results/validity/notes.md``): the open consistency verdicts compare controllers that each
trace x-y themselves, so a gap in how they trace is a confound of those verdicts.

Runs every controller of ``results/validity.md`` under ``open`` on heart and house with the
users steps and sweep, seeds 0-2, and prints each one's mean line miss (the 95th percentile
of how far the shape's line lies from the painted tip path, mm; ``unseen.line_miss_mm``),
path / shape and chatter beside its consistency.

    python docs/experiments/open_path_by_controller.py
"""

from __future__ import annotations

import numpy as np

from acord_bench.evaluation.unseen import line_miss_mm
from acord_bench.evaluation.validity import CONTROLLERS
from acord_bench.rollout import run_episode
from acord_bench.scenarios.env import PaintingEnv

SHAPES = ("heart", "house")
USERS = ("steps", "sweep")
SEEDS = (0, 1, 2)


def main() -> None:
    print("| controller | episodes | line miss (mm) | path / shape | chatter (flips/s) | "
          "consistency |")
    print("|---|---|---|---|---|---|")
    for controller in CONTROLLERS:
        rows = []
        for shape in SHAPES:
            env = PaintingEnv(shape, paint=False)
            env.reset(seed=0)
            waypoints = np.asarray(env.waypoints, dtype=float)
            env.close()
            for user in USERS:
                for seed in SEEDS:
                    record = run_episode(controller, shape, user, seed, protocol="open")
                    rows.append((line_miss_mm(record.trace, waypoints[:, :2]),
                                 record.scores["path_ratio"], record.scores["chatter"],
                                 record.scores["consistency"]))
        m = np.mean(np.asarray(rows, dtype=float), axis=0)
        print(f"| {controller} | {len(rows)} | {m[0]:.2f} | {m[1]:.3f} | {m[2]:.2f} | "
              f"{m[3]:.3f} |")


if __name__ == "__main__":
    main()
