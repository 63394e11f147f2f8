"""How much of an open consistency verdict is the controllers' x-y tracing
(``results/validity/notes.md``).

Under ``open`` each controller moves the brush itself, so "RL above ACORD" compares two
paths as well as two ways of choosing the style. For each episode of ``results/validity.md``'s
open sweep on the paper's shapes (heart and house, its nine users, seeds 0-2) this runs the
library and ACORD, and for each one what its path costs: its own tip path replayed with its
mean style held still (``controllers.replay.PathReplayController``), less the scripted tracer
painting the same shape at that style. The difference RL - ACORD then splits into the
difference of those path costs and the rest (the style chosen, and how it moves).

    python docs/experiments/open_path_confound.py [SEEDS]
"""

from __future__ import annotations

import sys

import numpy as np

from acord_bench.controllers.replay import PathReplayController
from acord_bench.controllers.tracer import TracerController
from acord_bench.evaluation.validity import PAPER_SHAPES
from acord_bench.rollout import run_episode
from acord_bench.scenarios.users import builtin_users
from acord_bench.stats import paired_comparison

WARMUP_STEPS = 20


def _path_cost(controller: str, shape: str, user: str, seed: int) -> tuple[float, float]:
    """(consistency, path cost) of one open episode."""
    record = run_episode(controller, shape, user, seed, protocol="open")
    trace = record.trace
    xy = np.stack([trace["tip_x"], trace["tip_y"]], axis=1)
    style = np.stack([trace["press"], trace["pitch"]], axis=1)
    keep = slice(WARMUP_STEPS, None) if len(style) > WARMUP_STEPS + 10 else slice(None)
    press, pitch = (float(v) for v in style[keep].mean(axis=0))
    held = np.repeat([[press, pitch]], len(style), axis=0)
    still = run_episode(PathReplayController(xy, held), shape, user, seed, protocol="open")
    tracer = run_episode(TracerController(press=max(press, 0.0005), pitch=pitch), shape, user,
                         seed, protocol="open")
    return (float(record.scores["consistency"]),
            float(still.scores["consistency"]) - float(tracer.scores["consistency"]))


def main(seeds: int = 3) -> None:
    print("| shape | pairs | RL - ACORD consistency (BF10) | of which the paths | the rest "
          "(style; BF10) | path cost RL | path cost ACORD |")
    print("|---|---|---|---|---|---|---|")
    for shape in PAPER_SHAPES:
        rows = []
        for user in builtin_users():
            for seed in range(seeds):
                lib, lib_path = _path_cost("library", shape, user, seed)
                acord, acord_path = _path_cost("acord", shape, user, seed)
                rows.append((lib - acord, lib_path - acord_path, lib_path, acord_path))
        data = np.asarray(rows)
        m = data.mean(axis=0)
        whole = paired_comparison("library", "acord", "consistency", data[:, 0])
        rest = paired_comparison("library", "acord", "consistency less the paths",
                                 data[:, 0] - data[:, 1])
        print(f"| {shape} | {len(rows)} | {m[0]:+.4f} ({whole.bf10:.3g}) | {m[1]:+.4f} | "
              f"{m[0] - m[1]:+.4f} ({rest.bf10:.3g}) | {m[2]:+.4f} | {m[3]:+.4f} |")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
