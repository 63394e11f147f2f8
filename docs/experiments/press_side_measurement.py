"""The side measurement of ``results/validity/notes.md``: press painted against press asked.

Heart, seed 0, every default user, ``paper``; over the steps after the 1 s settle: the mean
press while the brush touches the paper, the mean requested press, the share of steps with
the brush lifted, the mean press rate and the mean number of corrections.

    python docs/experiments/press_side_measurement.py        # about a minute
"""

from __future__ import annotations

import numpy as np

from acord_bench.rollout import run_episode
from acord_bench.sweep.leaderboard_run import default_users

SETTLE_STEPS = 20  # the paper protocol's 1 s settle at 20 Hz


def main() -> None:
    print("| controller | mean press while painting | requested (mean) | share of the path "
          "with the brush lifted | mean press rate | corrections (mean) |")
    print("|---|---|---|---|---|---|")
    for controller in ("library", "shared_autonomy", "acord", "tracer"):
        press, asked, lifted, rate, corrections = [], [], [], [], []
        for user in default_users():
            record = run_episode(controller, "heart", user, seed=0)
            trace = record.trace
            after = slice(SETTLE_STEPS, None)
            p = trace["press"][after]
            touching = trace["in_contact"][after].astype(bool)
            press.append(p[touching].mean())
            asked.append(trace["intended_press"][after].mean())
            lifted.append(1.0 - touching.mean())
            rate.append(np.mean(np.abs(np.diff(p))) / 0.05)
            corrections.append(record.scores["corrections"])
        print(f"| {controller} | {1000 * np.mean(press):.2f} mm | {1000 * np.mean(asked):.2f} mm "
              f"| {np.mean(lifted):.3f} | {1000 * np.mean(rate):.1f} mm/s | "
              f"{np.mean(corrections):.1f} |")


if __name__ == "__main__":
    main()
