"""The scripted tracer at one fixed style, painted and scored (``acord-bench trace``)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from acord_bench.jsonable import to_jsonable


def trace(
    scenario: str,
    *,
    press: float = 0.004,
    pitch: float = 0.0,
    speed: float = 0.04,
    seed: int = 0,
    drag: bool = True,
    gui: bool = False,
    out: str | Path | None = None,
) -> dict[str, Any]:
    """Trace ``scenario`` holding ``press`` (m) and ``pitch`` (rad); return the scores.

    The env is reset with ``seed`` itself. With ``out``, writes ``painting.png`` and
    ``scores.json`` there.
    """
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.rollout import EpisodeSeeds, rollout, score
    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scenarios.render import painting_image, save_png

    env = PaintingEnv(scenario, render_mode="human" if gui else None, brush_kwargs={"drag": drag})
    try:
        tracer = TracerController(press=press, pitch=pitch, speed=speed)
        record = rollout(env, tracer, seeds=EpisodeSeeds(env=seed))
        scores = score(record, env)
        result: dict[str, Any] = {
            "scenario": record.scenario,
            "coverage": scores["coverage"],
            "consistency": scores["consistency"],
            **{
                k: scores[k]
                for k in (
                    "centreline_error_mm",
                    "centreline_offset_mm",
                    "centreline_error_p95_mm",
                    "centreline_gap",
                )
            },
            "success": record.success,
            "failure": record.failure,
            "steps": record.steps,
            "sim_time_s": scores["time_s"],
            "wall_time_s": record.wall_time_s,
            "alignment": {
                "shift_mm": scores["alignment_shift_mm"],
                "angle_deg": scores["alignment_angle_deg"],
            },
            "style": {"press_mm": press * 1000, "pitch_deg": math.degrees(pitch)},
            "drag": drag,
            "seed": seed,
        }
        if out is not None:
            out = Path(out)
            out.mkdir(parents=True, exist_ok=True)
            assert record.paint is not None and record.template is not None
            save_png(painting_image(record.paint, record.template), out / "painting.png")
            (out / "scores.json").write_text(
                json.dumps(to_jsonable(result), indent=2) + "\n", encoding="utf-8"
            )
        return result
    finally:
        env.close()
