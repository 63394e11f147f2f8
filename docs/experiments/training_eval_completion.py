"""Completion on training's own evaluation shapes, over more of them
(``results/acord-open/notes.md``).

Training's evaluation of an open-protocol library policy runs 4 episodes (2 at the periodic
ones) on its eval env (:meth:`TrainingOptions.eval_env`: generated shapes, a random starting
style, the benchmark's waypoint rule, the policy's own filter and speed cap), seeds 54321 on.
A completion of 0.5 or 0.75 there is one or two shapes. This runs the same env over seeds
``FIRST`` to ``LAST - 1`` and prints, per episode, success, failure, steps and the steps on
which the env moved past a waypoint unreached, and for each waypoint left unreached the
tip's closest approach and the turn of the path there.

    python docs/experiments/training_eval_completion.py \
        runs/library-open-qa/light-upright/policy.json 54321 54333 [PASS_RULE]

Each move past an unreached waypoint also says where the tip was then, relative to that
waypoint: how far short of it along the incoming segment and how far beside that segment.
``PASS_RULE`` (``bisector``: ``Painting-v1``'s) runs the episodes under another of the env's
pass rules (:data:`acord_bench.scenarios.env.PASS_RULES`); default: the env's own.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from acord_bench.policies.painting_task import MissPenalty, TrainingOptions
from acord_bench.policies.serving import load_policy


def main(policy: str, seeds: range, pass_rule: str | None = None) -> None:
    recorded = json.loads(Path(policy).read_text())["extra"]["training_options"]
    fields = {f.name for f in dataclasses.fields(TrainingOptions)}
    options = TrainingOptions(**{k: v for k, v in recorded.items() if k in fields})
    actor = load_policy(policy)
    env = MissPenalty(options.eval_env(), 1.0)  # for its info["missed_now"]; reward unused
    base = env.unwrapped
    if pass_rule is not None:  # an experiment's override: each reset builds its pass lines
        base.pass_rule = pass_rule
    completed = 0
    try:
        for seed in seeds:
            obs, info = env.reset(seed=seed)
            wp = base.waypoints
            tips, miss_steps, where = [info["tip_xy"]], [], []
            while True:
                before = int(base.waypoint_index)
                obs, _, terminated, truncated, info = env.step(actor.act(obs))
                tips.append(info["tip_xy"])
                if info["missed_now"]:
                    miss_steps.append(base.steps)
                    where.append(_short_and_beside(wp, before, info["tip_xy"]))
                if terminated or truncated:
                    break
            completed += bool(info["success"])
            print(f"seed {seed}: success {info['success']}, failure {info['failure']}, "
                  f"{base.steps} steps, moved past unreached on steps {miss_steps}")
            for step, (i, short, beside) in zip(miss_steps, where, strict=True):
                print(f"  step {step}: moved past waypoint {i} with the tip {short:.1f} mm "
                      f"short of it along the incoming segment, {beside:.2f} mm beside it")
            closest = np.linalg.norm(np.array(tips)[None] - wp[:, None], axis=2).min(axis=1)
            for i in np.flatnonzero(~base.reached):
                u, v = wp[i] - wp[max(i - 1, 0)], wp[min(i + 1, len(wp) - 1)] - wp[i]
                cos = u @ v / max(float(np.linalg.norm(u) * np.linalg.norm(v)), 1e-12)
                print(f"  waypoint {i} of {len(wp)}: closest {1000 * closest[i]:.1f} mm, turn "
                      f"{np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))):.0f} deg")
    finally:
        env.close()
    print(f"completion {completed} / {len(seeds)}")


def _short_and_beside(wp: np.ndarray, i: int, tip: np.ndarray) -> tuple[int, float, float]:
    """(i, mm short of waypoint i along its incoming segment, mm beside that segment)."""
    along = (wp[i] - wp[i - 1]) / np.linalg.norm(wp[i] - wp[i - 1])
    offset = np.asarray(tip) - wp[i]
    beside = offset @ np.array([-along[1], along[0]])
    return i, -1000 * float(offset @ along), 1000 * abs(float(beside))


if __name__ == "__main__":
    if len(sys.argv) not in (4, 5):
        raise SystemExit(__doc__)
    main(sys.argv[1], range(int(sys.argv[2]), int(sys.argv[3])),
         sys.argv[4] if len(sys.argv) == 5 else None)
