"""``acord-bench trace``: the scripted tracer at a fixed style, painted and scored."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

from acord_bench.scenarios.render import painting_image, save_png
from acord_bench.scoring import best_alignment, coverage


def trace(scenario: str, *, press: float = 0.004, pitch: float = 0.0, speed: float = 0.04,
          seed: int = 0, drag: bool = True, gui: bool = False,
          out: str | Path | None = None) -> dict[str, Any]:
    """Trace ``scenario`` holding ``press`` (m) and ``pitch`` (rad); return the scores.

    With ``out``, writes ``painting.png`` and ``scores.json`` there.
    """
    from acord_bench.controllers.tracer import ScriptedTracer
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv(scenario, render_mode="human" if gui else None,
                      brush_kwargs={"drag": drag})
    try:
        tracer = ScriptedTracer(press=press, pitch=pitch, speed=speed,
                                action_scale=env.action_scale, lookahead=env.lookahead)
        started = time.perf_counter()
        obs, info = env.reset(seed=seed)
        tracer.reset()
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(tracer.act(obs))
        wall = time.perf_counter() - started
        alignment = best_alignment(env.canvas.paint, env.template,
                                   resolution=env.canvas.resolution)
        result: dict[str, Any] = {
            "scenario": env.scenario.name,
            "coverage": coverage(env.canvas.paint, env.template),
            "consistency": alignment.consistency,
            "success": bool(info["success"]),
            "failure": info["failure"] if info["failure"] else
                       (None if info["success"] else "timeout"),
            "steps": env.steps,
            "sim_time_s": env.steps * env.control_dt,
            "wall_time_s": wall,
            "alignment": {"shift_mm": [1000 * s for s in alignment.shift_m],
                          "angle_deg": alignment.angle_deg},
            "style": {"height_mm": press * 1000, "pitch_deg": math.degrees(pitch)},
            "drag": drag,
            "seed": seed,
        }
        if out is not None:
            out = Path(out)
            out.mkdir(parents=True, exist_ok=True)
            save_png(painting_image(env.canvas.paint, env.template), out / "painting.png")
            (out / "scores.json").write_text(json.dumps(result, indent=2) + "\n")
        return result
    finally:
        env.close()
