"""The env's waypoint pass rule at corners (``results/acord-open/notes.md``).

``Painting-v0`` moved on from a waypoint the tip passed within 2.5 tolerances of it, "passed"
meaning past the line through the waypoint perpendicular to the *next* segment. At a 90 deg
corner that line is the incoming segment itself, so a tip a little inside it counted as past
the corner before it got there. ``Painting-v1`` judges "passed" by the bisector of the incoming
and outgoing directions (``PaintingEnv(pass_rule=...)``). This runs an open-protocol ACORD
policy on heart and house, five held k each (seed 0), under both rules and prints completions
and missed waypoints.

    python docs/experiments/open_pass_rule.py runs/acord-open-k160/policy.json
"""

from __future__ import annotations

import sys

import numpy as np

from acord_bench.controllers.acord import AcordController
from acord_bench.controllers.base import TaskInfo
from acord_bench.scenarios.env import PASS_RULES, PaintingEnv

HELD_K = ((0.5, 0.5), (0.1, 0.9), (0.9, 0.1), (0.3, 0.3), (0.7, 0.7))


def run(controller: AcordController, rule: str) -> None:
    done, missed = 0, []
    for shape in ("heart", "house"):
        for k in HELD_K:
            env = PaintingEnv(shape, paint=False, pass_rule=rule)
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
    print(f"pass rule {rule!r}: completed {done} of {len(missed)}; missed per episode "
          f"(heart x5, house x5): {missed}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    policy = sys.argv[1]
    agent = AcordController(policy=policy, paper_policy=policy)
    for rule in PASS_RULES:
        run(agent, rule)
