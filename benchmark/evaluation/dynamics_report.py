"""``acord-bench dynamics-report``: ``results/dynamics.md``, its plots and ``figures.json``.

What the dynamic arm does to the tracing (:mod:`acord_bench.evaluation.dynamics` measures
it): tip tracking error against press, against pitch-change rate and against path
curvature; coverage and consistency on both arms, paired; the paintings of the same episode
under both arms side by side; and the shipped learned policies' transfer.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.evaluation import dynamics as dyn

CURVATURE_EDGES = (0.0, 5.0, 20.0, 60.0, 150.0, 400.0, 5000.0)  # 1/m
PITCH_RATE_EDGES = (0.0, 1.0, 5.0, 15.0, 40.0, 100.0, 1000.0)  # deg/s
PRESS_EDGES = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 13.0)  # mm
#: the episodes painted side by side (controller, scenario, user, seed)
SIDE_BY_SIDE = (
    ("tracer-8mm", "heart", "steady", 0),
    ("acord", "heart", "steps", 0),
    ("shared_autonomy", "house", "sweep", 0),
    ("library", "house", "steps", 0),
)


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _press_figure(tracer: Sequence[dict[str, Any]], path: Path) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for proto, style in ((dyn.KINEMATIC, "--"), (dyn.DYNAMIC, "-")):
        for pitch, colour in zip(dyn.TRACER_PITCHES_DEG, ("tab:blue", "tab:orange"), strict=True):
            rows = [r for r in tracer if r["protocol"] == proto and r["pitch_deg"] == pitch]
            xs = sorted({r["press_mm"] for r in rows})
            means = [np.mean([r["tracking_mm"] for r in rows if r["press_mm"] == x]) for x in xs]
            p95 = [np.mean([r["tracking_p95_mm"] for r in rows if r["press_mm"] == x]) for x in xs]
            label = f"{'dynamic' if proto == dyn.DYNAMIC else 'kinematic'}, pitch {pitch:g} deg"
            ax.plot(
                xs,
                means,
                style,
                color=colour,
                marker="o" if proto == dyn.DYNAMIC else "x",
                label=label + " (mean)",
            )
            if proto == dyn.DYNAMIC:
                ax.fill_between(xs, means, p95, color=colour, alpha=0.15)
    ax.set_xlabel("tracer's press (mm)")
    ax.set_ylabel("tip tracking error (mm)")
    ax.set_title("Tracking error against press (band: up to the 95th percentile)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _binned_figure(
    series: dict[str, list[dict[str, float]]],
    xlabel: str,
    ylabel: str,
    title: str,
    path: Path,
    logx: bool = False,
) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for label, bins in series.items():
        if not bins:
            continue
        x = [b["x"] for b in bins]
        y = np.array([b["mean"] for b in bins])
        ci = np.array([b["ci95"] for b in bins])
        ax.errorbar(x, y, yerr=ci, marker="o", capsize=3, label=label)
    if logx:
        ax.set_xscale("symlog", linthresh=1.0)
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _cropped(image: np.ndarray, ink: np.ndarray, margin: int = 12) -> np.ndarray:
    """``image`` cut to the box around ``ink`` (the shape and both paintings) and a margin."""
    rows, cols = np.nonzero(ink)
    if not len(rows):
        return image
    r0, r1 = max(0, rows.min() - margin), min(ink.shape[0], rows.max() + margin + 1)
    c0, c1 = max(0, cols.min() - margin), min(ink.shape[1], cols.max() + margin + 1)
    return image[r0:r1, c0:c1]


def _pitch_step_figure(result: dict[str, Any], path: Path) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    dt = result["dt"]
    for label, values in result["series"].items():
        t = (np.arange(len(values)) + 1) * dt
        ax.plot(t, values, "-" if "step" in label else ":", marker=".", label=label)
    ax.axvline(result["start_step"] * dt, color="grey", lw=0.8)
    ax.set_xlabel("time (s); the tilt starts at the grey line")
    ax.set_ylabel("dynamic tip - kinematic tip (mm)")
    ax.set_title(
        f"A {math.degrees(result['tilt_rad']):.0f} deg tilt about the tip, as fast as the joints go"
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _paintings_figure(
    pairs: Sequence[tuple[str, dict[str, Any], dict[str, Any]]], path: Path
) -> None:
    from acord_bench.scenarios.render import painting_image

    plt = _plt()
    fig, axes = plt.subplots(len(pairs), 2, figsize=(7.0, 3.4 * len(pairs)))
    axes = np.atleast_2d(axes)
    for row, (label, kin, dy) in enumerate(pairs):
        for col, (arm, ep) in enumerate((("kinematic", kin), ("dynamic", dy))):
            ax = axes[row, col]
            ax.imshow(
                _cropped(
                    painting_image(ep["paint"], ep["template"]),
                    kin["template"] | kin["paint"] | dy["paint"],
                )
            )
            s = ep["scores"]
            ax.set_title(
                f"{label}, {arm}\ncoverage {s['coverage']:.3f}, consistency "
                f"{s['consistency']:.3f}, tracking {ep['tracking_mm']:.2f} mm",
                fontsize=7,
            )
            ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _curvature_series(tracer: Sequence[dict[str, Any]], key: str) -> dict[str, Any]:
    out = {}
    for press in (2.0, 8.0):
        for proto in (dyn.KINEMATIC, dyn.DYNAMIC):
            rows = [r for r in tracer if r["protocol"] == proto and r["press_mm"] == press]
            arm = "dynamic" if proto == dyn.DYNAMIC else "kinematic"
            out[f"tracer {press:g} mm, {arm}"] = dyn.binned(rows, "curvature", key, CURVATURE_EDGES)
    return out


def _controller_series(
    users: Sequence[dict[str, Any]], x_key: str, edges: Sequence[float]
) -> dict[str, Any]:
    """Per controller, on the dynamic arm over every user: per-step tracking error binned by
    ``x_key``."""
    out = {}
    for c in dyn.CONTROLLERS:
        rows = [r for r in users if r["controller"] == c and r["protocol"] == dyn.DYNAMIC]
        if rows:
            out[c] = dyn.binned(rows, x_key, "tracking_mm", edges)
    return out


def _side_by_side(
    tracer: Sequence[dict[str, Any]], users: Sequence[dict[str, Any]]
) -> list[tuple[str, dict[str, Any], dict[str, Any]]]:
    pairs = []
    for name, shape, user, seed in SIDE_BY_SIDE:
        if name == "tracer-8mm":
            pool = [r for r in tracer if r["press_mm"] == 8.0 and r["pitch_deg"] == 0.0]
            label = "tracer at 8 mm"
        else:
            pool = [r for r in users if r["controller"] == name and r["user"] == user]
            label = f"{name}, {user}"
        found = {r["protocol"]: r for r in pool if r["scenario"] == shape and r["seed"] == seed}
        if dyn.KINEMATIC in found and dyn.DYNAMIC in found:
            pairs.append((f"{label}, {shape}", found[dyn.KINEMATIC], found[dyn.DYNAMIC]))
    return pairs


def _fmt_pair(cell: dict[str, float], digits: int = 3) -> str:
    bf = cell.get("bf10", math.nan)
    bf_text = "n/a" if not math.isfinite(bf) else (f"{bf:.3g}" if bf < 10000 else "> 10000")
    return (
        f"{cell['kinematic']:.{digits}f} | {cell['dynamic']:.{digits}f} | "
        f"{cell['difference']:+.{digits}f} [{cell['ci_low']:+.{digits}f}, "
        f"{cell['ci_high']:+.{digits}f}] | {bf_text}"
    )


def _transfer_lines(rows: Sequence[dict[str, Any]]) -> list[str]:
    lines = [
        "| protocol | arm | ACORD completion | press rho (heart / house) | pitch rho "
        "(heart / house) | press range share | t90 median / worst (s) | library: "
        "held share (worst preset) | library completion |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        m = r["maps"]
        shapes = list(m)

        def rho(feature: str, m: dict[str, Any] = m, shapes: list[str] = shapes) -> str:
            return " / ".join(f"{m[s][feature]['rho']:.2f}" for s in shapes)

        share = np.mean([m[s]["press"]["range_share"] for s in shapes])
        sr = r["step_response"]
        lib = r["library"]["styles"]
        worst = min(lib, key=lambda s: s["held_share"])
        t90 = (
            f"{sr['median_t90_s']:.2f} / {sr['max_t90_s']:.2f}"
            if sr["median_t90_s"] is not None
            else "n/a"
        )
        lines.append(
            f"| `{r['protocol']}` | {r['arm']} | {r['completion']['completion']:.2f} | "
            f"{rho('press')} | {rho('pitch')} | {share:.2f} | {t90} | "
            f"{min(s['held_share'] for s in lib):.3f} ({worst['style']}) | "
            f"{np.mean([s['completion'] for s in lib]):.2f} |"
        )
    return lines


def _sensitivity_lines(rows: Sequence[dict[str, Any]]) -> list[str]:
    presses = sorted({r["press_mm"] for r in rows})
    head = (
        "| constant | factor | value | "
        + " | ".join(f"tracking / coverage / consistency at {p:g} mm" for p in presses)
        + " |"
    )
    lines = [head, "|---|---|---|" + "---|" * len(presses)]
    from acord_bench.scenarios.arm_dynamics import ArmDynamics

    shipped = ArmDynamics().as_dict()
    seen = []
    for r in rows:
        key = (r["constant"], r["factor"])
        if key in seen:
            continue
        seen.append(key)
        cells = []
        for p in presses:
            mine = [x for x in rows if (x["constant"], x["factor"]) == key and x["press_mm"] == p]
            cells.append(
                " / ".join(
                    f"{np.mean([x[k] for x in mine]):.{d}f}"
                    for k, d in (("tracking_mm", 2), ("coverage", 3), ("consistency", 3))
                )
            )
        value = "" if key[0] == "as shipped" else f"{shipped[key[0]] * key[1]:g}"
        lines.append(f"| {key[0]} | {key[1]:g} | {value} | " + " | ".join(cells) + " |")
    return lines


def write_dynamics(
    out_md: Path,
    *,
    seeds: Sequence[int] = (0, 1),
    users: Sequence[str] | None = None,
    transfer: bool = True,
    command: str = "acord-bench dynamics-report",
    progress: bool = True,
) -> Path:
    """Measure and write the page; figures in ``out_md``'s stem folder."""
    from acord_bench.jsonable import to_jsonable
    from acord_bench.provenance import capture_provenance
    from acord_bench.scenarios.users import builtin_users

    users = list(users or builtin_users())
    provenance = capture_provenance()  # the code this report runs is the code of its start
    folder = out_md.parent / out_md.stem
    folder.mkdir(parents=True, exist_ok=True)
    protocols = (dyn.KINEMATIC, dyn.DYNAMIC)
    tracer = dyn.tracer_styles(seeds, protocols, show=progress)
    with_users = dyn.controllers_with_users(users, seeds, protocols, show=progress)
    sensitivity = dyn.sensitivity(seeds, show=progress)
    moved = (
        dyn.transfer([(dyn.KINEMATIC, dyn.DYNAMIC), ("open", "open-dynamic")]) if transfer else []
    )

    _press_figure(tracer, folder / "error_vs_press.png")
    curvature = _curvature_series(tracer, "tracking_mm")
    inside = _curvature_series(tracer, "inside_mm")
    _binned_figure(
        curvature,
        "commanded path curvature (1/m)",
        "tip tracking error (mm)",
        "Tracking error against curvature (tracer, upright)",
        folder / "error_vs_curvature.png",
        logx=True,
    )
    _binned_figure(
        inside,
        "commanded path curvature (1/m)",
        "offset toward the inside of the turn (mm)",
        "Does the tip cut inside curves? (tracer, upright)",
        folder / "inside_vs_curvature.png",
        logx=True,
    )
    pitch_rate = _controller_series(with_users, "pitch_rate", PITCH_RATE_EDGES)
    press = _controller_series(with_users, "press_mm", PRESS_EDGES)
    _binned_figure(
        press,
        "press at that step (mm)",
        "tip tracking error (mm)",
        "Tracking error against press (dynamic arm, every user)",
        folder / "error_vs_press_controllers.png",
    )
    _binned_figure(
        pitch_rate,
        "tip pitch rate (deg/s)",
        "tip tracking error (mm)",
        "Tracking error against pitch-change rate (dynamic arm, every user)",
        folder / "error_vs_pitch_rate.png",
        logx=True,
    )
    step = dyn.pitch_step()
    _pitch_step_figure(step, folder / "pitch_step.png")
    pairs = _side_by_side(tracer, with_users)
    _paintings_figure(pairs, folder / "paintings.png")

    metrics = ("tracking_mm", "coverage", "consistency")
    table = {m: dyn.paired(with_users, m, dyn.KINEMATIC, dyn.DYNAMIC) for m in metrics}
    success = {
        c: float(
            np.mean(
                [
                    bool(r["scores"]["success"])
                    for r in with_users
                    if r["controller"] == c and r["protocol"] == dyn.DYNAMIC
                ]
            )
        )
        for c in dyn.CONTROLLERS
    }
    figures = {
        "tracer": [
            {
                k: r[k]
                for k in (
                    "scenario",
                    "seed",
                    "protocol",
                    "press_mm",
                    "pitch_deg",
                    "tracking_mm",
                    "tracking_p95_mm",
                    "lag_mm",
                )
            }
            | {"coverage": r["scores"]["coverage"], "consistency": r["scores"]["consistency"]}
            for r in tracer
        ],
        "curvature": curvature,
        "inside": inside,
        "pitch_rate": pitch_rate,
        "press_controllers": press,
        "pitch_step": step,
        "paired": table,
        "dynamic_success": success,
        "transfer": moved,
        "sensitivity": sensitivity,
        "seeds": list(seeds),
        "users": users,
    }
    (folder / "figures.json").write_text(
        json.dumps(to_jsonable(figures), indent=1), encoding="utf-8"
    )

    dyn_rows = [r for r in tracer if r["protocol"] == dyn.DYNAMIC]

    def tracer_cell(press: float, pitch: float, key: str) -> float:
        return float(
            np.mean(
                [r[key] for r in dyn_rows if r["press_mm"] == press and r["pitch_deg"] == pitch]
            )
        )

    lines = [
        "# The dynamic arm: what a style change does to the tracing",
        "",
        f"Made by `{command}` on {provenance.machine}; git {provenance.git_commit}. "
        f"Seeds {', '.join(map(str, seeds))}; shapes {', '.join(dyn.SHAPES)}; users "
        f"{', '.join(users)}. Each episode ran on both arms with the same scenario, user and "
        f"seed: `{dyn.KINEMATIC}` (the kinematic arm) and `{dyn.DYNAMIC}` (the paper's fixed "
        "painting policy on the dynamic arm: physics at 240 Hz, joint impedance servos at "
        "8 Hz under the published torque and velocity limits, the brush's spring and "
        "viscous friction on the tip; `acord_bench/scenarios/arm_dynamics.py`).",
        "",
        "*Tracking error*: the distance from the tip to where the commands put it, over the "
        "steps the brush paints while moving; *lag*: its part behind the motion.",
        "",
        "## Press: a firmer press makes the tip lag",
        "",
        "![error against press](dynamics/error_vs_press.png)",
        "",
        "| tracer press (mm) | " + " | ".join(f"{p:g}" for p in dyn.TRACER_PRESSES_MM) + " |",
        "|---|" + "---|" * len(dyn.TRACER_PRESSES_MM),
    ]
    for pitch in dyn.TRACER_PITCHES_DEG:
        for key, what in (("tracking_mm", "tracking error (mm)"), ("lag_mm", "lag (mm)")):
            cells = " | ".join(f"{tracer_cell(p, pitch, key):.2f}" for p in dyn.TRACER_PRESSES_MM)
            lines.append(f"| pitch {pitch:g} deg, {what} | {cells} |")
    lines += [
        "",
        "Every controller with its users, step by step (the press each step painted at):",
        "",
        "![error against press, controllers](dynamics/error_vs_press_controllers.png)",
        "",
        "## Curvature: lag along the path, little across it",
        "",
        "![error against curvature](dynamics/error_vs_curvature.png)",
        "",
        "![inside offset against curvature](dynamics/inside_vs_curvature.png)",
        "",
        "## Pitch-change rate: a tilt swings the wrist",
        "",
        "A tilt about the tip, pressed in and otherwise still, as fast as the joints go "
        "(0.4 rad at 4 rad/s asked; the joint limits spread it over more steps):",
        "",
        "![pitch step](dynamics/pitch_step.png)",
        "",
        "Every controller with its users, step by step (users who tilt fast also press "
        "harder, so this mixes both):",
        "",
        "![error against pitch rate](dynamics/error_vs_pitch_rate.png)",
        "",
        "## Every controller with every user, both arms",
        "",
        "Paired by scenario x user x seed (dynamic - kinematic, 95 % CI, BF10 of the "
        "Bayesian paired t-test).",
        "",
        "| controller | metric | kinematic | dynamic | difference [95 % CI] | BF10 |",
        "|---|---|---|---|---|---|",
    ]
    for c in dyn.CONTROLLERS:
        for m in metrics:
            if c in table[m]:
                lines.append(f"| {c} | {m} | {_fmt_pair(table[m][c])} |")
    lines += [
        "",
        "Success on the dynamic arm: "
        + ", ".join(f"{c} {v:.2f}" for c, v in success.items())
        + ".",
        "",
        "## The same episode under both arms",
        "",
        "![paintings](dynamics/paintings.png)",
        "",
        "## How much rests on the declared constants",
        "",
        "The tracer (upright, heart and house) on the dynamic arm with each constant halved "
        "and doubled, the others as shipped: tracking error (mm) / coverage / consistency.",
        "",
        *_sensitivity_lines(sensitivity),
        "",
    ]
    if moved:
        lines += [
            "## The shipped policies on the dynamic arm (a sim-to-sim transfer test)",
            "",
            "Trained on the kinematic arm, not retrained. ACORD: completion over random "
            "slider schedules, Spearman's rho of each map with the other slider at 0.5, "
            "the press map's share of its axis, time to 90 % of a slider step. Library: "
            "the worst preset's share of steps held within 0.5 mm and 2 deg.",
            "",
            *_transfer_lines(moved),
            "",
        ]
    notes = folder / "notes.md"
    if notes.is_file():
        lines += [notes.read_text(encoding="utf-8").rstrip(), ""]
    out_md.write_text("\n".join(lines), encoding="utf-8")
    return out_md
