"""Where the open ACORD's consistency gap on unseen shapes comes from: its x-y path or its
style's wobble (``results/acord-open/notes.md``).

For each shape and held k of ``acord-bench unseen-report``, ACORD paints one episode under
``open``; then a replay controller drives the brush tip along ACORD's own x-y trace, step for
step, twice: once at ACORD's own press and pitch of each step (``replay-own``: how faithfully
the replay repeats ACORD's painting), once at ACORD's mean style held still (``replay-held``:
ACORD's path, the tracer's steadiness). The tracer paints at the same mean style as in the
report. So, in consistency,

- ``ACORD - tracer`` is the report's gap,
- ``replay-held - tracer`` is what ACORD's x-y path costs (where it goes),
- ``replay-own - replay-held`` is what the wobble of its press and pitch costs.

    python docs/experiments/unseen_gap.py [POLICY]   # a manifest; default the shipped acord
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from acord_bench.controllers.base import Controller, InputKind, TaskInfo, UserInput
from acord_bench.controllers.tracer import ScriptedTracer


class Replay(Controller):
    """Drives the tip through ``xy[i]`` at step i, at ``style[i]`` (press m, pitch rad)."""

    name = "replay"
    input_kind = InputKind.NONE

    def __init__(self, xy: np.ndarray, style: np.ndarray) -> None:
        super().__init__()
        self.xy, self.style = xy, style
        self._i = 0
        self._tracer: ScriptedTracer | None = None

    def reset(self, task: TaskInfo, seed: int, choice: int | None = None) -> None:
        super().reset(task, seed, choice)
        self._i = 0
        self._tracer = ScriptedTracer(action_scale=task.action_scale, lookahead=task.lookahead,
                                      control_dt=task.control_dt)

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        assert self._tracer is not None and self.task is not None
        i = min(self._i, len(self.xy) - 1)
        self._i += 1
        tip = obs[self.task.layout["tip_position"]][:2].astype(float)
        xy = (self.xy[i] - tip) / self.task.control_dt
        press, pitch = self.style[i]
        velocity = np.concatenate([xy, self._tracer.style_velocity(obs, press, pitch)])
        return np.clip(velocity / self.task.action_scale.as_array(), -1, 1).astype(np.float32)


def _run(controller: Any, scenario: Any, seed: int, k: np.ndarray | None) -> Any:
    from acord_bench.protocol import load_protocol
    from acord_bench.rollout import EpisodeSeeds, ScriptedInput, rollout, score
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv(scenario, **load_protocol("open").env_kwargs())
    try:
        user = None if k is None else ScriptedInput(lambda t: k)
        record = rollout(env, controller, user, seeds=EpisodeSeeds(env=seed, controller=seed))
        record.scores = score(record, env)
        record.final_info["waypoints"] = env.unwrapped.waypoints.copy()
        return record
    finally:
        env.close()


def path_miss(record: Any, step_mm: float = 0.5) -> tuple[float, float]:
    """How far the shape's line gets from where the brush painted (mm): the 95th percentile
    and the largest distance of points every ``step_mm`` along the waypoints' polyline to the
    nearest tip position on the paper."""
    wps = record.final_info["waypoints"]
    pts = [wps[:1]]
    for a, b in zip(wps[:-1], wps[1:], strict=True):
        n = max(int(np.linalg.norm(b - a) * 1000 / step_mm), 1)
        pts.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    line = np.concatenate(pts)
    on = np.asarray(record.trace["in_contact"], dtype=bool)
    tip = np.stack([record.trace["tip_x"], record.trace["tip_y"]], axis=1)[on]
    d = np.sqrt(((line[:, None, :] - tip[None, :, :]) ** 2).sum(-1)).min(axis=1) * 1000
    return float(np.percentile(d, 95)), float(d.max())


def main(policy: str | None) -> None:
    from acord_bench.controllers.acord import AcordController
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.evaluation.unseen import K_LEVELS, WARMUP_STEPS
    from acord_bench.scenarios.shapes import load_scenario, unseen_scenarios

    seed = 5000  # the report's
    acord = AcordController() if policy is None else AcordController(policy=policy)
    shapes = [load_scenario("heart"), load_scenario("house"), *unseen_scenarios()]
    print("| shape | k | ACORD | replay-own | replay-held | tracer | gap | x-y part | wobble "
          "part | press sd (mm) | pitch sd (deg) | line miss p95 / max, ACORD (mm) | tracer (mm) |")
    print("|---" * 13 + "|")
    parts = []
    for shape in shapes:
        for k1, k2 in K_LEVELS:
            a = _run(acord, shape, seed, np.array([k1, k2], dtype=np.float32))
            xy = np.stack([a.trace["tip_x"], a.trace["tip_y"]], axis=1)
            own = np.stack([a.trace["press"], a.trace["pitch"]], axis=1)
            keep = slice(WARMUP_STEPS, None) if a.steps > WARMUP_STEPS + 10 else slice(None)
            mean = own[keep].mean(axis=0)
            held = np.repeat(mean[None], len(own), axis=0)
            r_own = _run(Replay(xy, own), shape, seed, None)
            r_held = _run(Replay(xy, held), shape, seed, None)
            t = _run(TracerController(press=max(float(mean[0]), 0.0005), pitch=float(mean[1])),
                     shape, seed, None)
            c = [float(r.scores["consistency"]) for r in (a, r_own, r_held, t)]
            sd = own[keep].std(axis=0)
            parts.append((c[0] - c[3], c[2] - c[3], c[1] - c[2]))
            print(f"| {shape.name} | {k1:g}, {k2:g} | " + " | ".join(f"{v:.3f}" for v in c)
                  + f" | {c[0] - c[3]:+.3f} | {c[2] - c[3]:+.3f} | {c[1] - c[2]:+.3f} | "
                  f"{1000 * sd[0]:.2f} | {np.degrees(sd[1]):.1f} | "
                  "{:.1f} / {:.1f} | {:.1f} / {:.1f} |".format(*path_miss(a), *path_miss(t)),
                  flush=True)
    p = np.array(parts)
    print(f"\nmean gap {p[:, 0].mean():+.3f}: x-y part {p[:, 1].mean():+.3f}, wobble part "
          f"{p[:, 2].mean():+.3f}; worst gap {p[:, 0].min():+.3f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
