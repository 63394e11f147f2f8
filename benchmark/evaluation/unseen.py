"""ACORD on shapes it never trained on, against the scripted tracer at the same style
(``acord-bench unseen-report``).

For every shape (the heart, the house and :func:`~acord_bench.scenarios.shapes.unseen_scenarios`:
sharp-cornered stars, open zigzags, spirals) and every held k of :data:`K_LEVELS`, ACORD
paints one episode with its sliders held at k; the tracer then paints the same shape with
the same env seed at the style ACORD actually held (its mean press and pitch after the
first 2 s). The difference in consistency (and coverage) is then what ACORD's own control
costs the painting, with the style held equal. Target (issue 10): within 0.02 of the
tracer's consistency.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Held slider settings (k1 press, k2 pitch) of the comparison.
K_LEVELS: tuple[tuple[float, float], ...] = ((0.2, 0.2), (0.5, 0.5), (0.8, 0.2), (0.2, 0.8),
                                             (0.8, 0.8))
#: Steps before a held style is judged (2 s: the brush settles onto the paper first).
WARMUP_STEPS = 40
TARGET = 0.02


def _episode(controller: Any, scenario: Any, seed: int, protocol: str,
             k: np.ndarray | None) -> dict[str, Any]:
    from acord_bench.protocol import load_protocol
    from acord_bench.rollout import EpisodeSeeds, ScriptedInput, rollout, score
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv(scenario, **load_protocol(protocol).env_kwargs())
    try:
        user = None if k is None else ScriptedInput(lambda t: k)
        record = rollout(env, controller, user, seeds=EpisodeSeeds(env=seed, controller=seed))
        scores = score(record, env)
        keep = slice(WARMUP_STEPS, None) if record.steps > WARMUP_STEPS + 10 else slice(None)
        return {"consistency": float(scores["consistency"]),
                "coverage": float(scores["coverage"]),
                "success": bool(scores["success"]), "failure": scores.get("failure"),
                "press": float(np.mean(record.trace["press"][keep])),
                "pitch": float(np.mean(record.trace["pitch"][keep])),
                "paint": record.paint, "template": record.template}
    finally:
        env.close()


def compare(protocol: str = "paper", seed: int = 5000,
            k_levels: Sequence[tuple[float, float]] = K_LEVELS,
            shapes: Sequence[Any] | None = None) -> dict[str, Any]:
    """Every shape x held k: ACORD's and the tracer's scores at ACORD's achieved style."""
    from acord_bench.controllers.acord import AcordController
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.scenarios.shapes import load_scenario, unseen_scenarios

    if shapes is None:
        shapes = [load_scenario("heart"), load_scenario("house"), *unseen_scenarios()]
    acord = AcordController()
    rows, pictures = [], {}
    for shape in shapes:
        for k1, k2 in k_levels:
            k = np.array([k1, k2], dtype=np.float32)
            a = _episode(acord, shape, seed, protocol, k)
            # A brush held above the paper (a negative press) paints nothing at any tilt:
            # the tracer is held at the lightest press that still paints instead.
            tracer = TracerController(press=max(a["press"], 0.0005), pitch=a["pitch"])
            t = _episode(tracer, shape, seed, protocol, None)
            rows.append({"shape": shape.name, "k": [k1, k2],
                         "press_mm": 1000 * a["press"], "pitch_deg": math.degrees(a["pitch"]),
                         "tracer_press_mm": 1000 * t["press"],
                         "tracer_pitch_deg": math.degrees(t["pitch"]),
                         "acord_consistency": a["consistency"],
                         "tracer_consistency": t["consistency"],
                         "difference": a["consistency"] - t["consistency"],
                         "acord_coverage": a["coverage"], "tracer_coverage": t["coverage"],
                         "acord_completed": a["success"] and a["failure"] is None,
                         "tracer_completed": t["success"] and t["failure"] is None})
            if (k1, k2) == (0.5, 0.5):
                pictures[shape.name] = (a["paint"], a["template"], t["paint"])
    worst = min(r["difference"] for r in rows)
    return {"protocol": protocol, "seed": seed, "k_levels": [list(k) for k in k_levels],
            "rows": rows, "pictures": pictures, "worst_difference": worst,
            "largest_gap": max(abs(r["difference"]) for r in rows),
            "met": all(abs(r["difference"]) <= TARGET for r in rows)}


def _figure(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from acord_bench.scenarios.render import painting_image

    names = list(result["pictures"])
    fig, axes = plt.subplots(2, len(names), figsize=(2.0 * len(names), 4.4), dpi=110,
                             squeeze=False)
    for col, name in enumerate(names):
        paint, template, tracer_paint = result["pictures"][name]
        for row, (img, who) in enumerate(((paint, "ACORD"), (tracer_paint, "tracer"))):
            ax = axes[row, col]
            ys, xs = np.nonzero(template)
            pad = 20
            box = (slice(max(ys.min() - pad, 0), ys.max() + pad),
                   slice(max(xs.min() - pad, 0), xs.max() + pad))
            ax.imshow(painting_image(img[box], template[box]))
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(name, fontsize=8)
            if col == 0:
                ax.set_ylabel(who, fontsize=8)
    fig.suptitle(f"k = (0.5, 0.5), protocol {result['protocol']}: ACORD (top) and the tracer "
                 "at ACORD's held style (bottom)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_report(results: Sequence[dict[str, Any]], out: Path, command: str) -> Path:
    """``out`` (markdown) and one PNG per protocol beside it, in ``out``'s stem folder."""
    from acord_bench.jsonable import to_jsonable
    from acord_bench.provenance import code_versions, describe_machine

    folder = out.with_suffix("")
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["# ACORD on shapes it never trained on, against the tracer at the same style", "",
             f"Made by `{command}` on {describe_machine()} (git "
             f"`{code_versions()['git_commit'][:7]}`).", "",
             "Shapes: the heart, the house, and generated shapes no training run draws "
             "(`unseen_scenarios(seed=2026)`: `corners` = stars of 5-7 acute points, "
             "`strokes` = open zigzags of 3-6 sharp turns, `spiral` = open spirals of "
             "1.5-2.5 turns). For each held k, ACORD paints one episode; the tracer then "
             "paints the same shape with the same env seed at the press and pitch ACORD "
             "actually held (mean after the first 2 s). Target: ACORD's consistency within "
             f"{TARGET} of the tracer's.", ""]
    for result in results:
        rows = result["rows"]
        lines += [f"## Protocol `{result['protocol']}`", "",
                  f"Largest gap {result['largest_gap']:.3f} (worst ACORD - tracer "
                  f"{result['worst_difference']:+.3f}): target "
                  f"{'met' if result['met'] else 'missed'} over {len(rows)} pairs.", "",
                  "| shape | pairs | ACORD consistency | tracer consistency | mean diff | worst "
                  "diff | ACORD coverage | tracer coverage | ACORD completed |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for name in dict.fromkeys(r["shape"] for r in rows):
            mine = [r for r in rows if r["shape"] == name]

            def mean(key: str, mine: list[dict[str, Any]] = mine) -> float:
                return float(np.mean([r[key] for r in mine]))

            worst = min(mine, key=lambda r: r["difference"])
            lines.append(
                f"| {name} | {len(mine)} | {mean('acord_consistency'):.3f} | "
                f"{mean('tracer_consistency'):.3f} | {mean('difference'):+.3f} | "
                f"{worst['difference']:+.3f} (k = {worst['k'][0]:g}, {worst['k'][1]:g}) | "
                f"{mean('acord_coverage'):.3f} | {mean('tracer_coverage'):.3f} | "
                f"{sum(r['acord_completed'] for r in mine)}/{len(mine)} |")
        png = folder / f"paintings_{result['protocol']}.png"
        _figure(result, png)
        lines += ["", f"![paintings]({folder.name}/{png.name})", ""]
    out.write_text("\n".join(lines) + "\n")
    import json

    data = [{k: v for k, v in r.items() if k != "pictures"} for r in results]
    (folder / "figures.json").write_text(json.dumps(to_jsonable(data), indent=2) + "\n")
    return out
