"""ACORD on shapes it never trained on, against the scripted tracer at the same style
(``acord-bench unseen-report``).

For every shape (the heart, the house and :func:`~acord_bench.scenarios.shapes.unseen_scenarios`:
sharp-cornered stars, open zigzags, spirals) and every held k of :data:`K_LEVELS`, ACORD
paints one episode with its sliders held at k; the tracer then paints the same shape with
the same env seed at the style ACORD actually held (its mean press and pitch after the
first 2 s). The difference in consistency (and coverage) is then what ACORD's own control
costs the painting, with the style held equal. Target (issue 10): within 0.02 of the
tracer's consistency.

Where ACORD moves the brush in x-y itself (``open``), the gap is split in two by replaying
ACORD's own tip path step for step
(:class:`~acord_bench.controllers.replay.PathReplayController`): once at ACORD's press and pitch of
each step (``replay-own``, which checks that the replay repeats ACORD's painting), once at
its mean style held still (``replay-held``). ``replay-held - tracer`` is then what ACORD's
path costs, ``replay-own - replay-held`` what the wobble of its style costs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.provenance import Provenance, capture_provenance

#: Held slider settings (k1 press, k2 pitch) of the comparison.
K_LEVELS: tuple[tuple[float, float], ...] = (
    (0.2, 0.2),
    (0.5, 0.5),
    (0.8, 0.2),
    (0.2, 0.8),
    (0.8, 0.8),
)
#: Steps before a held style is judged (2 s: the brush settles onto the paper first).
WARMUP_STEPS = 40
TARGET = 0.02


def line_miss_mm(
    trace: dict[str, np.ndarray], waypoints: np.ndarray, step_mm: float = 0.5
) -> float:
    """The 95th percentile of how far points every ``step_mm`` along the waypoints' polyline
    lie from the nearest tip position on the paper (mm): how closely the path follows the
    shape's line, whatever the style."""
    pieces = [waypoints[:1]]
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        n = max(int(np.linalg.norm(b - a) * 1000 / step_mm), 1)
        pieces.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    line = np.concatenate(pieces)
    tip = np.stack([trace["tip_x"], trace["tip_y"]], axis=1)[
        np.asarray(trace["in_contact"], dtype=bool)
    ]
    if len(tip) == 0:
        return math.inf
    d = np.sqrt(((line[:, None, :] - tip[None, :, :]) ** 2).sum(-1)).min(axis=1)
    return float(np.percentile(d, 95) * 1000)


def _episode(
    controller: Any, scenario: Any, seed: int, protocol: str, k: np.ndarray | None
) -> dict[str, Any]:
    from acord_bench.protocol import load_protocol
    from acord_bench.rollout import EpisodeSeeds, ScriptedInput, rollout, score
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv(scenario, **load_protocol(protocol).env_kwargs())
    try:
        user = None if k is None else ScriptedInput(lambda t: k)
        record = rollout(env, controller, user, seeds=EpisodeSeeds(env=seed, controller=seed))
        scores = score(record, env)
        keep = slice(WARMUP_STEPS, None) if record.steps > WARMUP_STEPS + 10 else slice(None)
        return {
            "consistency": float(scores["consistency"]),
            "coverage": float(scores["coverage"]),
            "success": bool(scores["success"]),
            "failure": scores.get("failure"),
            "press": float(np.mean(record.trace["press"][keep])),
            "pitch": float(np.mean(record.trace["pitch"][keep])),
            "line_miss_mm": line_miss_mm(record.trace, env.waypoints),
            "xy": np.stack([record.trace["tip_x"], record.trace["tip_y"]], axis=1),
            "style": np.stack([record.trace["press"], record.trace["pitch"]], axis=1),
            "paint": record.paint,
            "template": record.template,
        }
    finally:
        env.close()


def compare(
    protocol: str = "paper",
    seed: int = 5000,
    k_levels: Sequence[tuple[float, float]] = K_LEVELS,
    shapes: Sequence[Any] | None = None,
    policy: str | Path | None = None,
) -> dict[str, Any]:
    """Every shape x held k: ACORD's and the tracer's scores at ACORD's achieved style;
    ACORD serves ``policy`` (a manifest trained for ``protocol``) instead of the shipped one
    when given."""
    from acord_bench.controllers.acord import AcordController
    from acord_bench.controllers.replay import PathReplayController
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.protocol import load_protocol
    from acord_bench.scenarios.shapes import load_scenario, unseen_scenarios

    if shapes is None:
        shapes = [load_scenario("heart"), load_scenario("house"), *unseen_scenarios()]
    if policy is not None:
        from acord_bench.errors import BadArgumentError
        from acord_bench.policies.serving import read_manifest

        trained_for = read_manifest(policy)[0].get("extra", {}).get("protocol")
        if trained_for != protocol:
            raise BadArgumentError(
                f"{policy} was trained for the {trained_for!r} protocol, "
                f"not {protocol!r}: pass --protocol {trained_for}"
            )
    acord = AcordController() if policy is None else AcordController(policy=policy)
    controls_xy = load_protocol(protocol).xy == "controller"
    rows, pictures = [], {}
    for shape in shapes:
        for k1, k2 in k_levels:
            k = np.array([k1, k2], dtype=np.float32)
            a = _episode(acord, shape, seed, protocol, k)
            # A brush held above the paper (a negative press) paints nothing at any tilt:
            # the tracer is held at the lightest press that still paints instead.
            tracer = TracerController(press=max(a["press"], 0.0005), pitch=a["pitch"])
            t = _episode(tracer, shape, seed, protocol, None)
            rows.append(
                {
                    "shape": shape.name,
                    "k": [k1, k2],
                    "press_mm": 1000 * a["press"],
                    "pitch_deg": math.degrees(a["pitch"]),
                    "tracer_press_mm": 1000 * t["press"],
                    "tracer_pitch_deg": math.degrees(t["pitch"]),
                    "acord_consistency": a["consistency"],
                    "tracer_consistency": t["consistency"],
                    "difference": a["consistency"] - t["consistency"],
                    "acord_coverage": a["coverage"],
                    "tracer_coverage": t["coverage"],
                    "acord_completed": a["success"] and a["failure"] is None,
                    "tracer_completed": t["success"] and t["failure"] is None,
                    "acord_line_miss_mm": a["line_miss_mm"],
                    "tracer_line_miss_mm": t["line_miss_mm"],
                }
            )
            if controls_xy:
                held = np.repeat([[a["press"], a["pitch"]]], len(a["style"]), axis=0)
                own = _episode(
                    PathReplayController(a["xy"], a["style"]), shape, seed, protocol, None
                )
                still = _episode(PathReplayController(a["xy"], held), shape, seed, protocol, None)
                rows[-1].update(
                    {
                        "replay_own_consistency": own["consistency"],
                        "replay_held_consistency": still["consistency"],
                        "path_part": still["consistency"] - t["consistency"],
                        "wobble_part": own["consistency"] - still["consistency"],
                    }
                )
            if (k1, k2) == (0.5, 0.5):
                pictures[shape.name] = (a["paint"], a["template"], t["paint"])
    worst = min(r["difference"] for r in rows)
    return {
        "protocol": protocol,
        "seed": seed,
        "policy": None if policy is None else str(policy),
        "k_levels": [list(k) for k in k_levels],
        "rows": rows,
        "pictures": pictures,
        "worst_difference": worst,
        "largest_gap": max(abs(r["difference"]) for r in rows),
        "met": all(abs(r["difference"]) <= TARGET for r in rows),
    }


def _figure(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from acord_bench.scenarios.render import painting_image

    names = list(result["pictures"])
    fig, axes = plt.subplots(2, len(names), figsize=(2.0 * len(names), 4.4), dpi=110, squeeze=False)
    for col, name in enumerate(names):
        paint, template, tracer_paint = result["pictures"][name]
        for row, (img, who) in enumerate(((paint, "ACORD"), (tracer_paint, "tracer"))):
            ax = axes[row, col]
            ys, xs = np.nonzero(template)
            pad = 20
            box = (
                slice(max(ys.min() - pad, 0), ys.max() + pad),
                slice(max(xs.min() - pad, 0), xs.max() + pad),
            )
            ax.imshow(painting_image(img[box], template[box]))
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(name, fontsize=8)
            if col == 0:
                ax.set_ylabel(who, fontsize=8)
    fig.suptitle(
        f"k = (0.5, 0.5), protocol {result['protocol']}: ACORD (top) and the tracer "
        "at ACORD's held style (bottom)",
        fontsize=8,
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _split_table(rows: list[dict[str, Any]]) -> list[str]:
    """Where the gap comes from (only where the controller moved x-y and was replayed)."""
    if not rows or "path_part" not in rows[0]:
        return []

    def mean(key: str, mine: list[dict[str, Any]]) -> float:
        return float(np.mean([r[key] for r in mine]))

    replay_error = max(abs(r["replay_own_consistency"] - r["acord_consistency"]) for r in rows)
    gap, path, wobble = (mean(key, rows) for key in ("difference", "path_part", "wobble_part"))
    lines = [
        "",
        f"Where the gap comes from (mean over all pairs): {gap:+.3f} = ACORD's path "
        f"{path:+.3f} + the wobble of its style {wobble:+.3f} + the replay's own error "
        f"{gap - path - wobble:+.3f} (largest |ACORD - replay-own| {replay_error:.3f}). "
        "Path part: ACORD's tip path replayed at its mean style held still, less the "
        "tracer; wobble part: the same path at ACORD's press and pitch of each step, less "
        "the path held still. Line miss: 95 % of the points along the shape's line lie "
        "within this distance of the tip's path on the paper.",
        "",
        "| shape | mean gap | path part | wobble part | line miss, ACORD (mm) | line miss, "
        "tracer (mm) |",
        "|---|---|---|---|---|---|",
    ]
    for name in dict.fromkeys(r["shape"] for r in rows):
        mine = [r for r in rows if r["shape"] == name]
        lines.append(
            f"| {name} | {mean('difference', mine):+.3f} | "
            f"{mean('path_part', mine):+.3f} | {mean('wobble_part', mine):+.3f} | "
            f"{mean('acord_line_miss_mm', mine):.1f} | "
            f"{mean('tracer_line_miss_mm', mine):.1f} |"
        )
    return lines


def write_report(
    results: Sequence[dict[str, Any]],
    out: Path,
    command: str,
    *,
    provenance: Provenance | None = None,
) -> Path:
    """``out`` (markdown) and one PNG per protocol beside it, in ``out``'s stem folder.
    ``provenance``: the run's, taken before ``results`` were measured (default: taken now)."""
    from acord_bench.jsonable import to_jsonable

    provenance = provenance or capture_provenance()

    folder = out.with_suffix("")
    folder.mkdir(parents=True, exist_ok=True)
    lines = [
        "# ACORD on shapes it never trained on, against the tracer at the same style",
        "",
        f"Made by `{command}` on {provenance.machine} (git `{provenance.git_commit[:7]}`).",
        "",
        "Shapes: the heart, the house, and generated shapes no training run draws "
        "(`unseen_scenarios(seed=2026)`: `corners` = stars of 5-7 acute points, "
        "`strokes` = open zigzags of 3-6 sharp turns, `spiral` = open spirals of "
        "1.5-2.5 turns). For each held k, ACORD paints one episode; the tracer then "
        "paints the same shape with the same env seed at the press and pitch ACORD "
        "actually held (mean after the first 2 s). Target: ACORD's consistency within "
        f"{TARGET} of the tracer's.",
        "",
    ]
    for result in results:
        rows = result["rows"]
        lines += [
            f"## Protocol `{result['protocol']}`",
            "",
            *(
                [f"ACORD serves `{result['policy']}`, not the shipped policy.", ""]
                if result.get("policy")
                else []
            ),
            f"Largest gap {result['largest_gap']:.3f} (worst ACORD - tracer "
            f"{result['worst_difference']:+.3f}): target "
            f"{'met' if result['met'] else 'missed'} over {len(rows)} pairs.",
            "",
            "| shape | pairs | ACORD consistency | tracer consistency | mean diff | worst "
            "diff | ACORD coverage | tracer coverage | ACORD completed |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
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
                f"{sum(r['acord_completed'] for r in mine)}/{len(mine)} |"
            )
        lines += _split_table(rows)
        if result["pictures"]:  # the paintings at k = (0.5, 0.5), when that k was held
            png = folder / f"paintings_{result['protocol']}.png"
            _figure(result, png)
            lines += ["", f"![paintings]({folder.name}/{png.name})", ""]
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    import json

    data = [{k: v for k, v in r.items() if k != "pictures"} for r in results]
    (folder / "figures.json").write_text(
        json.dumps(to_jsonable(data), indent=2) + "\n", encoding="utf-8"
    )
    return out
