"""Where the open-protocol chatter metric's flips fall (``results/acord-open/notes.md``).

``metrics.path_scores`` counts sign flips of the brush's across-path speed, the path's
direction being the segment into the waypoint traced. A policy that runs a few mm inside a
curve changes side relative to each new segment at the waypoint switch without weaving. For
each controller this measures, on heart and house with the same random k schedules as
``results/acord-open.md``: the metric's flips per second; the share of them within one step
of a waypoint switch, beside the share of all its counted steps that are; and the brush's
turn reversals per second (sign flips of its heading change between steps, counted where
the lateral acceleration exceeds 0.04 m/s^2: the across-path metric's 2 mm/s deadband
turned round within one 0.05 s step), which do not depend on the path's segments.

    python docs/experiments/chatter_at_switches.py [EPISODES_PER_SHAPE] [POLICY ...]

POLICY: a run directory or manifest (default: the shipped ``acord``); the scripted tracer
is always measured.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from acord_bench.evaluation.learned import SHAPES, _random_schedule, drive
from acord_bench.metrics import CHATTER_DEADBAND, across_path_speed

#: Lateral accelerations below this (m/s^2) do not count as a turn (tracker noise).
TURN_DEADBAND = 0.04


def flips(result: dict) -> dict[str, float]:
    xy = np.stack([result["tip_x"], result["tip_y"]], axis=1)
    wps, dt = result["waypoints"], result["dt"]
    moves = np.diff(xy, axis=0)
    idx = np.clip(result["waypoint_index"][1:].astype(int), 1, len(wps) - 1)
    lateral = across_path_speed(result, wps, dt)
    kept = np.flatnonzero(np.abs(lateral) > CHATTER_DEADBAND)
    signs = np.sign(lateral[kept])
    at = kept[1:][signs[1:] != signs[:-1]]
    switches = np.flatnonzero(np.diff(idx) != 0) + 1
    def near_switch(steps: np.ndarray) -> float:
        return float(np.mean([np.any(np.abs(switches - i) <= 1) for i in steps])) \
            if len(steps) else 0.0

    velocity = moves / dt
    cross = velocity[:-1, 0] * velocity[1:, 1] - velocity[:-1, 1] * velocity[1:, 0]
    speed = np.linalg.norm(velocity[:-1], axis=1)
    lateral_accel = np.divide(cross, speed, out=np.zeros_like(cross), where=speed > 1e-6) / dt
    turns = np.sign(lateral_accel[np.abs(lateral_accel) > TURN_DEADBAND])
    duration = len(xy) * dt
    return {"flips": len(at) / duration, "near_switch": near_switch(at),
            # The same share for every counted step: waypoints lie 6-8 mm apart, a switch
            # every 3-4 steps at 40 mm/s, so most steps are near one anyway.
            "steps_near_switch": near_switch(kept),
            "turn_reversals": float(np.count_nonzero(turns[1:] != turns[:-1]) / duration)}


def measure(controller: object, episodes: int, seed: int = 1000) -> dict[str, float]:
    rows = []
    for shape in SHAPES:
        for e in range(episodes):
            rng = np.random.default_rng([seed, e, len(shape)])
            rows.append(flips(drive(controller, shape, seed + e, _random_schedule(rng),
                                    protocol="open")))
    return {key: float(np.mean([r[key] for r in rows])) for key in rows[0]}


def main(episodes: int, policies: list[str]) -> None:
    from acord_bench.controllers.acord import AcordController
    from acord_bench.controllers.tracer import TracerController

    named: list[tuple[str, object]] = [("scripted tracer", TracerController())]
    for policy in policies or [None]:
        path = None if policy is None else Path(policy)
        if path is not None and path.is_dir():
            path = path / "policy.json"
        named.append((policy or "acord (shipped)", AcordController(policy=path)))
    print("| controller | chatter (flips/s) | flips within a step of a waypoint switch "
          "| all counted steps within a step of one | turn reversals (/s) |")
    print("|---|---|---|---|---|")
    for name, controller in named:
        m = measure(controller, episodes)
        print(f"| {name} | {m['flips']:.1f} | {100 * m['near_switch']:.0f} % "
              f"| {100 * m['steps_near_switch']:.0f} % | {m['turn_reversals']:.1f} |")


if __name__ == "__main__":
    if len(sys.argv) > 1 and not sys.argv[1].isdigit():
        raise SystemExit(__doc__)
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3, sys.argv[2:])
