"""Where an open-protocol ACORD policy misses waypoints (``results/acord-open/notes.md``).

For each shape and each held k, one episode (seed 0) of ``AcordController`` under ``open``:
whether it completed, and for every waypoint it missed, how close the tip came to it, the
turn of the path there, the two segments' lengths, and h of Eq. 2 (the policy's training
progress condition, from its manifest, on the command the env applied) on the step the env
moved past it: where h <= 0, Eq. 2 gave that step -c, not the miss penalty.

    python docs/experiments/open_misses.py runs/acord-open-k160/policy.json heart house
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from acord_bench.controllers.acord import AcordController
from acord_bench.controllers.base import TaskInfo
from acord_bench.policies.painting_task import MissPenalty, TrainingOptions
from acord_bench.scenarios.env import PaintingEnv

HELD_K = ((0.5, 0.5), (0.1, 0.9), (0.9, 0.1))


def turn_deg(before: np.ndarray, at: np.ndarray, after: np.ndarray) -> float:
    u, v = at - before, after - at
    cos = u @ v / max(float(np.linalg.norm(u) * np.linalg.norm(v)), 1e-12)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def training_options(policy: str) -> TrainingOptions:
    recorded = json.loads(Path(policy).read_text())["extra"]["training_options"]
    fields = {f.name for f in dataclasses.fields(TrainingOptions)}
    return TrainingOptions(**{k: v for k, v in recorded.items() if k in fields})


def main(policy: str, shapes: list[str]) -> None:
    controller = AcordController(policy=policy, paper_policy=policy)
    progress = training_options(policy).progress()
    for shape in shapes:
        for k in HELD_K:
            env = MissPenalty(PaintingEnv(shape, paint=False))  # for its info["missed_now"]
            base = env.unwrapped
            try:
                obs, info = env.reset(seed=0)
                controller.reset(TaskInfo.from_env(base), seed=0)
                tips, h_at_miss = [info["tip_xy"]], []
                while True:
                    action = controller.act(obs, np.array(k))
                    next_obs, _, terminated, truncated, info = env.step(action)
                    tips.append(info["tip_xy"])
                    if info["missed_now"]:
                        h_at_miss.append(progress(obs, action, next_obs, info))
                    obs = next_obs
                    if terminated or truncated:
                        break
                wp = base.waypoints
                closest = np.linalg.norm(
                    np.array(tips)[None, :, :] - wp[:, None, :], axis=2).min(axis=1)
                missed = np.flatnonzero(~base.reached)
                print(f"{shape} k={k}: success {info['success']}, failure {info['failure']}, "
                      f"missed {len(missed)} of {len(wp)} (tolerance "
                      f"{base.scenario.reach_tolerance_mm:.1f} mm); h on the steps that moved "
                      f"past a waypoint unreached: "
                      + ", ".join(f"{h:+.2f}" for h in h_at_miss))
                for i in missed:
                    a, b = wp[max(i - 1, 0)], wp[min(i + 1, len(wp) - 1)]
                    print(f"  waypoint {i}: closest {1000 * closest[i]:.1f} mm, turn "
                          f"{turn_deg(a, wp[i], b):.0f} deg, segments "
                          f"{1000 * np.linalg.norm(wp[i] - a):.1f} / "
                          f"{1000 * np.linalg.norm(b - wp[i]):.1f} mm")
            finally:
                env.close()


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2:] or ["heart", "house"])
