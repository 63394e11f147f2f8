"""Where an open-protocol ACORD policy misses waypoints (``results/acord-open/notes.md``).

For each shape and each held k, one episode (seed 0) of ``AcordController`` under ``open``:
whether it completed, and for every waypoint it missed, how close the tip came to it, the
turn of the path there and the two segments' lengths.

    python docs/experiments/open_misses.py runs/acord-open-k160/policy.json heart house
"""

from __future__ import annotations

import sys

import numpy as np

from acord_bench.controllers.acord import AcordController
from acord_bench.controllers.base import TaskInfo
from acord_bench.scenarios.env import PaintingEnv

HELD_K = ((0.5, 0.5), (0.1, 0.9), (0.9, 0.1))


def turn_deg(before: np.ndarray, at: np.ndarray, after: np.ndarray) -> float:
    u, v = at - before, after - at
    cos = u @ v / max(float(np.linalg.norm(u) * np.linalg.norm(v)), 1e-12)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def main(policy: str, shapes: list[str]) -> None:
    controller = AcordController(policy=policy, paper_policy=policy)
    for shape in shapes:
        for k in HELD_K:
            env = PaintingEnv(shape, paint=False)
            try:
                obs, info = env.reset(seed=0)
                controller.reset(TaskInfo.from_env(env), seed=0)
                tips = [info["tip_xy"]]
                while True:
                    obs, _, terminated, truncated, info = env.step(
                        controller.act(obs, np.array(k)))
                    tips.append(info["tip_xy"])
                    if terminated or truncated:
                        break
                wp = env.waypoints
                closest = np.linalg.norm(
                    np.array(tips)[None, :, :] - wp[:, None, :], axis=2).min(axis=1)
                missed = np.flatnonzero(~env.reached)
                print(f"{shape} k={k}: success {info['success']}, failure {info['failure']}, "
                      f"missed {len(missed)} of {len(wp)} (tolerance "
                      f"{env.scenario.reach_tolerance_mm:.1f} mm)")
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
