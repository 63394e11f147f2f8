"""The env's waypoint pass rule at corners (``results/acord-open/notes.md``).

``PaintingEnv`` moves on from a waypoint the tip passes within 2.5 tolerances of it, "passed"
meaning past the line through the waypoint perpendicular to the *next* segment. At a 90 deg
corner that line is the incoming segment itself, so a tip a little inside it counts as past the
corner before it got there. This runs an open-protocol ACORD policy on heart and house, five
held k each (seed 0), under that rule and under the same rule with the *incoming* segment's
direction, and prints completions and missed waypoints. It changes the rule only inside this
process (the benchmark's env is untouched).

    python docs/experiments/open_pass_rule.py runs/acord-open-k160/policy.json
"""

from __future__ import annotations

import math
import sys

import numpy as np

from acord_bench.controllers.acord import AcordController
from acord_bench.controllers.base import TaskInfo
from acord_bench.scenarios.env import PaintingEnv

HELD_K = ((0.5, 0.5), (0.1, 0.9), (0.9, 0.1), (0.3, 0.3), (0.7, 0.7))


def advance_on_incoming(env: PaintingEnv, tip_xy: np.ndarray) -> None:
    """``PaintingEnv._advance_waypoints`` with "passed" judged along the incoming segment."""
    while env.waypoint_index < len(env.waypoints):
        wp = env.waypoints[env.waypoint_index]
        offset = tip_xy - wp
        dist = math.sqrt(offset.dot(offset))
        if dist <= env._tolerance:
            env.waypoint_index += 1
            continue
        if (0 < env.waypoint_index < len(env.waypoints) - 1
                and dist <= env.pass_radius_factor * env._tolerance
                and float(offset @ (wp - env.waypoints[env.waypoint_index - 1])) > 0.0):
            env.waypoint_index += 1
            continue
        break


def run(controller: AcordController, incoming: bool) -> None:
    done, missed = 0, []
    for shape in ("heart", "house"):
        for k in HELD_K:
            env = PaintingEnv(shape, paint=False)
            if incoming:
                env._advance_waypoints = lambda tip, env=env: advance_on_incoming(env, tip)
            try:
                obs, info = env.reset(seed=0)
                controller.reset(TaskInfo.from_env(env), seed=0)
                while True:
                    obs, _, terminated, truncated, info = env.step(
                        controller.act(obs, np.array(k)))
                    if terminated or truncated:
                        break
                done += bool(info["success"])
                missed.append(int(info["missed_waypoints"]))
            finally:
                env.close()
    rule = "incoming segment" if incoming else "next segment (the benchmark's)"
    print(f"{rule}: completed {done} of {len(missed)}; missed per episode "
          f"(heart x5, house x5): {missed}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    policy = sys.argv[1]
    agent = AcordController(policy=policy, paper_policy=policy)
    run(agent, incoming=False)
    run(agent, incoming=True)
