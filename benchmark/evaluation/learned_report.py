"""The report half of the learned-controller evaluation: its plots and ``results/acord.md``.

:func:`evaluate_all` measures (through :mod:`acord_bench.evaluation.learned`) and calls
these; they draw the plots in ``results/acord/`` and render the markdown from
``figures.json``'s contents.
"""

from __future__ import annotations

import json
import math
import platform
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.controllers.base import Controller
from acord_bench.evaluation.formatting import percent
from acord_bench.evaluation.learned import (
    WARMUP_STEPS,
    acord_completion,
    acord_maps,
    drive,
    library_scores,
    painting_throughput,
    step_response,
)
from acord_bench.evaluation.learned_benchmark import runner_episodes, training_costs
from acord_bench.jsonable import to_jsonable

__all__ = ["SECTIONS", "evaluate_all", "plot_maps", "plot_step", "render_markdown"]


# -- plots ----------------------------------------------------------------------------------


def plot_maps(maps: dict[str, Any], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    levels = np.asarray(maps["levels"])
    for shape, data in maps["shapes"].items():
        means = np.asarray(data["means"])
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for o, other in enumerate(maps["others"]):
            axes[0].plot(levels, 1000 * means[0, o], marker="o", label=f"k2 = {other:g}")
            axes[1].plot(levels, np.degrees(means[1, o]), marker="o", label=f"k1 = {other:g}")
        axes[0].set(xlabel="k1 (slider)", ylabel="press (mm)", title=f"press vs k1 ({shape})")
        axes[1].set(xlabel="k2 (slider)", ylabel="pitch (deg)", title=f"pitch vs k2 ({shape})")
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.tight_layout()
        path = out / f"map_{shape}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_step(controller: Controller, out: Path, seed: int = 3000, protocol: str = "paper") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    for j, (name, unit, factor) in enumerate(
        (("press", "mm", 1000.0), ("pitch", "deg", math.degrees(1.0)))
    ):

        def inputs(t: float, j: int = j) -> np.ndarray:
            k = np.full(2, 0.5)
            k[j] = 0.2 if t < 3.0 else (0.8 if t < 7.0 else 0.2)
            return k

        r = drive(controller, "heart", seed, inputs, protocol=protocol)
        t = np.arange(r["steps"]) * r["dt"]
        axes[j].plot(t, factor * r[name], label=name)
        ax2 = axes[j].twinx()
        ax2.step(t, r["k"][:, j], color="gray", alpha=0.6, where="post", label=f"k{j + 1}")
        ax2.set_ylabel(f"k{j + 1}")
        axes[j].set(xlabel="t (s)", ylabel=f"{name} ({unit})", title=f"slider steps, {name}")
    fig.tight_layout()
    path = out / "step_response.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- markdown -----------------------------------------------------------------------------


def _f(value: Any, fmt: str = ".2f") -> str:
    return (
        "n/a"
        if value is None or (isinstance(value, float) and math.isnan(value))
        else format(value, fmt)
    )


def _smoothness_lines(sm: dict[str, float] | None) -> list[str]:
    if not sm:
        return []
    return [
        "## Smoothness (the same random-schedule episodes)",
        "",
        "| path length / shape length | across-path chatter (flips/s) | press-action sign "
        "flips/s | pitch-action sign flips/s | mean abs(a_t - a_t-1), style axes | "
        "mean press rate (mm/s) |",
        "|---|---|---|---|---|---|",
        f"| {_f(sm.get('path_ratio'))} | {_f(sm.get('chatter'), '.1f')} | "
        f"{_f(sm.get('press_flips_per_s'), '.1f')} | {_f(sm.get('pitch_flips_per_s'), '.1f')} "
        f"| {_f(sm.get('style_action_rate'), '.3f')} | {_f(sm.get('press_rate_mm_s'), '.1f')} |",
        "",
        "Under `paper` the path's x-y are the env's (its ratio and chatter are the reference "
        "follower's plus bristle-free tip motion); the style columns are the policy's own.",
        "",
    ]


def _related_lines(fig_dir: Path, shipped: str) -> list[str]:
    """The ablation table (from ``acord-ablation/figures.json`` beside this page, the shipped
    policy's own row left out: its figures are this page's) and links to the pages on unseen
    shapes and the smooth open-protocol try."""
    import json

    root = fig_dir.parent
    lines: list[str] = []
    ablation = root / "acord-ablation" / "figures.json"
    if ablation.is_file():
        data = json.loads(ablation.read_text(encoding="utf-8"))
        rows = [r for r in data["rows"] if r["name"] != shipped]
        lines += [
            "",
            "## Ablations (what the anchor term, the soft clip, the slope floor and "
            "the smoothness term buy)",
            "",
            f"From [`acord-ablation.md`](acord-ablation.md) (`{data['command']}`; its "
            "reading, the maps and every column are there): the same seed and budget "
            "per run, on heart and house, the worse of the two; the shipped policy's "
            "figures are the ones above.",
            "",
            "| run | anchor | soft clip | min slope | smoothness | steps | completion | "
            "press on-axis | press worst rho | pitch on-axis | pitch worst rho | t90 worst "
            "(s) | press flips/s | mean abs(da) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            lines.append(
                f"| {r['name']} | {_f(r['anchor_weight'], 'g')} | "
                f"{'on' if r['soft_clip'] else 'off'} | {_f(r.get('min_slope') or 0.0, 'g')} | "
                f"{_f(r['smoothness'], 'g')} | "
                f"{r['steps']} | {percent(r['completion'])} % | {percent(r['press_on_axis'])} %"
                f" | {_f(r['press_worst_rho'])} | {percent(r['pitch_on_axis'])} % | "
                f"{_f(r['pitch_worst_rho'])} | {_f(r['t90_worst_s'])} | "
                f"{_f(r['press_flips_per_s'], '.1f')} | {_f(r['style_action_rate'], '.3f')} |"
            )
    for page, what in (
        (
            "acord-unseen.md",
            "ACORD on generated stars, zigzags and spirals "
            "against the tracer at the style ACORD held",
        ),
        (
            "acord-slope.md",
            "the paper-protocol ACORD with and without the "
            "discriminators' slope floor (`--min-slope`)",
        ),
        (
            "acord-open-smooth.md",
            "one smooth open-protocol ACORD try "
            "(`--smoothness 1 --smooth-xy`) beside the shipped `acord`",
        ),
        (
            "acord-open.md",
            "open-protocol ACORD tries with the action filter and "
            "the speed, heading and reach conditions on progress",
        ),
    ):
        if (root / page).is_file():
            lines += ["", f"See also [`{page}`]({page}): {what}."]
    return lines


def render_markdown(fig: dict[str, Any], fig_dir: Path) -> str:
    from acord_bench.policies.painting_reward import PRESS_ANCHOR_LOW
    from acord_bench.scenarios.styles import load_styles

    press_low, press_high = PRESS_ANCHOR_LOW, load_styles().press_range[1]
    c = fig["completion"]
    protocol = fig.get("protocol", "open")
    who = (
        "the env's painting policy moves x-y along the path (40 mm/s after a 1 s "
        "settle); the controllers command press and pitch only, each through its "
        "paper-protocol policy where one ships (the training-cost table says which)"
        if protocol == "paper"
        else "each policy commands all four axes (x, y, press, pitch)"
    )
    lines = [
        "# ACORD and the RL style library: measured on shapes never seen in training",
        "",
        f"Protocol: **{protocol}**: {who}. Every figure below is from this protocol.",
        "",
        f"Generated by `acord-bench learned-report --protocol {protocol} --out results` from "
        "`results/acord/figures.json`; notes below the tables are from "
        "`results/acord/notes.md`. Measuring time per section (s): "
        + ", ".join(f"{k} {v:.0f}" for k, v in fig.get("eval_seconds", {}).items())
        + ".",
        f"Machine: {fig['machine']['platform']}, 2-core CPU, one torch thread, no GPU.",
        "Every policy was trained on generated shapes only (`PaintingEnv('random')`); the "
        "heart and the house below are unseen.",
        "",
        "## ACORD completion under random k schedules",
        "",
        "k redrawn uniformly in [0, 1]^2 after holds of 1-3 s (piecewise constant), heart and "
        f"house, {c['episodes']} episodes: **{c['completed']}/{c['episodes']} = "
        f"{percent(c['completion'])} %** completed without failure (target >= 95 %). "
        f"Not completed, by cause: {c['not_completed_by_cause'] or 'none'}; "
        f"mean episode length {c['mean_steps']:.0f} steps.",
        "",
        *_smoothness_lines(c.get("smoothness")),
        "## The k -> feature maps",
        "",
        "Each k swept over 11 levels with the other k held (0.5 for rho and range); feature = "
        f"mean over the episode after {WARMUP_STEPS} steps (2 s). Range share: achieved span "
        "over the style axis (press 0-10 mm, pitch 0-40 deg). Usable axis: the press axis "
        f"from the lightest touch that still paints ({1000 * press_low:g} mm, where k1 = 0 "
        f"is anchored) to {1000 * press_high:g} mm, the pitch axis unchanged; a perfect "
        f"press map spans {100 * (1 - press_low / press_high):.0f} % of the style axis and "
        "100 % of this one.",
        "",
        "| shape | feature | rho (other k = 0.5) | rho, other k = 0 / .25 / .5 / .75 / 1 |"
        " span (other 0.5) | span / axis | on-axis span / axis | on-axis span / usable axis | "
        "smallest span / axis over other k | lowest..highest |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for shape, data in fig["maps"]["shapes"].items():
        for f in data["features"]:
            unit, factor = ("mm", 1000.0) if f["feature"] == "press" else ("deg", 180 / math.pi)
            rhos = " / ".join(_f(r) for r in f["rho_all_others"])
            lines.append(
                f"| {shape} | {f['feature']} | {_f(f['rho_other_0.5'])} | {rhos} | "
                f"{factor * f['range_other_0.5']:.1f} {unit} | "
                f"{percent(f['range_share_other_0.5'])} % | "
                f"{percent(f.get('in_axis_share_other_0.5'))} % | "
                f"{percent(f.get('usable_axis_share_other_0.5'))} % | "
                f"{percent(f['min_range_share'])} % |"
                f" {factor * f['lowest']:.1f}..{factor * f['highest']:.1f} {unit} |"
            )
    held = [
        f"{shape} {percent(d['held_k_completion'])} % of {d['held_k_episodes']}"
        for shape, d in fig["maps"]["shapes"].items()
        if "held_k_completion" in d
    ]
    if held:
        lines += [
            "",
            "Completion without failure in these sweep episodes (k held constant "
            "for the whole episode): " + ", ".join(held) + ".",
        ]
    lines += [
        "",
        "![learned map, heart](acord/map_heart.png)",
        "![learned map, house](acord/map_house.png)",
        "",
        "## Step response",
        "",
        "Slider step 0.2 <-> 0.8 at t = 3 s (other k at 0.5); time from the step to 90 % "
        "of the feature's change (final level = mean over the 0.5 s ending 2 s after the "
        "step).",
        "",
        "| shape | feature | step | before | after | t90 (s) |",
        "|---|---|---|---|---|---|",
    ]
    for r in fig["step_response"]["steps"]:
        factor = 1000.0 if r["feature"] == "press" else 180 / math.pi
        before = _f(None if r.get("before") is None else factor * r["before"], ".1f")
        after = _f(None if r.get("after") is None else factor * r["after"], ".1f")
        lines.append(
            f"| {r['shape']} | {r['feature']} | {r['from']} -> {r['to']} | "
            f"{before} | {after} | {_f(r.get('t90_s'))} |"
        )
    sr = fig["step_response"]
    lines += [
        "",
        f"Median t90 {_f(sr['median_t90_s'])} s, worst {_f(sr['max_t90_s'])} s "
        "(target: about 1 s). Physical floor: the action scale allows 20 mm/s of height "
        "and 0.5 rad/s (29 deg/s) of pitch.",
        "",
        "![step response](acord/step_response.png)",
        "",
        "## Style library",
        "",
        f"Tolerance: mean |press error| <= {fig['library']['tolerance']['press_mm']:.0f} mm"
        f" and mean |pitch error| <= {fig['library']['tolerance']['pitch_deg']:.0f} deg, "
        f"after the first {WARMUP_STEPS} steps; heart and house.",
        "",
        "Hold: share of steps after the first "
        f"{fig['library'].get('hold', {}).get('after_s', 1.0):g} s within "
        f"{fig['library'].get('hold', {}).get('press_mm', 0.5):g} mm and "
        f"{fig['library'].get('hold', {}).get('pitch_deg', 2.0):g} deg of the preset "
        "(target: all of them), and the largest deviation there.",
    ]
    motion = fig.get("protocol", "open") == "open" and all(
        "speed_mm_s" in s for s in fig["library"]["styles"]
    )
    if motion:
        lines += [
            "",
            "Under `open` the policies trace x-y too: path / shape is the brush path's "
            "length over the shape's, chatter the across-path velocity's sign changes "
            "per second, speed the mean x-y speed (the protocol's painting speed is "
            "40 mm/s). Target (issue 10): what the scripted tracer does on the same "
            "episodes, within the ACORD tolerances (path / shape within 1 +- 0.1, "
            "chatter at most the tracer's + 0.5 flips/s, every waypoint reached).",
        ]
    lines += [
        "",
        "| style | target | achieved | press error | pitch error | within tolerance |"
        " held | max deviation | completion | episodes |"
        + (" path / shape | chatter (flips/s) | speed (mm/s) |" if motion else ""),
        "|---|---|---|---|---|---|---|---|---|---|" + ("---|---|---|" if motion else ""),
    ]
    for s in fig["library"]["styles"]:
        held = percent(s.get("held_share"))
        dev = (
            f"{_f(s.get('max_press_dev_mm'))} mm, {_f(s.get('max_pitch_dev_deg'), '.1f')} deg"
            if "max_press_dev_mm" in s
            else "n/a"
        )
        lines.append(
            f"| {s['style']} | {s['press_mm']:.0f} mm, {s['pitch_deg']:.0f} deg | "
            f"{s['achieved_press_mm']:.1f} mm, {s['achieved_pitch_deg']:.1f} deg | "
            f"{s['press_error_mm']:.2f} mm | {s['pitch_error_deg']:.1f} deg | "
            f"{'yes' if s['within_tolerance'] else 'no'} | {held} % | {dev} | "
            f"{percent(s['completion'])} % | {s['episodes']} |"
            + (
                f" {_f(s['path_ratio'])} | {_f(s['chatter'], '.1f')} | "
                f"{_f(s['speed_mm_s'], '.0f')} |"
                if motion
                else ""
            )
        )
    tracer = fig["library"].get("tracer")
    if motion and tracer:
        lines.append(
            f"| scripted tracer (reference) | medium-upright | | | | | | | "
            f"{percent(tracer['completion'])} % | {tracer['episodes']} | "
            f"{_f(tracer['path_ratio'])} | {_f(tracer['chatter'], '.1f')} | "
            f"{_f(tracer['speed_mm_s'], '.0f')} |"
        )
    lines += [
        "",
        "## Through the episode runner (simulated users, paint model, scoring)",
        "",
        "| controller | shape | user | seeds | completed | coverage | consistency | intent error |",
        "|---|---|---|---|---|---|---|---|",
    ]
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in fig["runner"]:
        groups.setdefault((r["controller"], r["shape"], r["user"]), []).append(r)
    for (controller, shape, user), rows in groups.items():
        lines.append(
            f"| {controller} | {shape} | {user} | {len(rows)} | "
            f"{sum(bool(r['success']) for r in rows)}/{len(rows)} | "
            f"{np.mean([r['coverage'] for r in rows]):.2f} | "
            f"{np.mean([r['consistency'] for r in rows]):.2f} | "
            f"{np.mean([r['intent_error'] for r in rows]):.3f} |"
        )
    lines += [
        "",
        "## Training cost",
        "",
        "One torch thread on the 2-core CPU (shared with other work); CPU minutes = wall "
        "minutes of the one training process.",
        "",
        "| policy | protocol | env steps | CPU minutes | steps/s | command |",
        "|---|---|---|---|---|---|",
    ]
    for t in fig["training"]:
        lines.append(
            f"| {t['policy']} | {t.get('protocol', 'open')} | {t['steps']} | "
            f"{t['cpu_minutes']:.1f} | {t['steps_per_s']:.0f} | `{t['command']}` |"
        )
    if "throughput" in fig:
        th = fig["throughput"]
        lines += [
            "",
            f"ACORD vs plain SAC on the painting env, measured in one run "
            f"({th['measured_steps']} learning steps each, nets {th['net_arch']}, "
            "alternating): ACORD "
            + ", ".join(f"{v:.0f}" for v in th["acord_steps_per_s"])
            + " steps/s, SAC "
            + ", ".join(f"{v:.0f}" for v in th["sac_steps_per_s"])
            + f" steps/s (ratio {th['acord_over_sac']:.2f}).",
        ]
    shipped = "acord-paper" if fig.get("protocol", "paper") == "paper" else "acord"
    lines += _related_lines(fig_dir, shipped)
    notes = fig_dir / "notes.md"
    if notes.is_file():
        lines += ["", notes.read_text(encoding="utf-8").rstrip()]
    return "\n".join(lines) + "\n"


# -- report ---------------------------------------------------------------------------------


SECTIONS = ("completion", "maps", "step_response", "library", "runner", "training", "throughput")


def evaluate_all(
    out: Path,
    episodes: int = 50,
    library_episodes: int = 10,
    runner_seeds: Sequence[int] = (0, 1),
    throughput: bool = True,
    sections: Sequence[str] | None = None,
    protocol: str = "paper",
) -> Path:
    """Measure ``sections`` (default: all) and write the report; sections not measured are
    taken from an earlier ``figures.json`` in ``out/acord``."""
    from acord_bench.controllers.acord import AcordController
    from acord_bench.errors import BadArgumentError

    started = time.perf_counter()
    out = Path(out)
    fig_dir = out / "acord"
    wanted = set(SECTIONS if sections is None else sections)
    unknown = wanted - set(SECTIONS)
    if unknown:  # checked before anything is made
        raise BadArgumentError(
            f"--sections: unknown {sorted(unknown)}; known: {', '.join(SECTIONS)}"
        )
    if not throughput:
        wanted.discard("throughput")
    previous = fig_dir / "figures.json"
    figures: dict[str, Any] = (
        json.loads(previous.read_text(encoding="utf-8")) if previous.is_file() else {}
    )
    if figures.get("protocol", "open") != protocol:
        figures = {}  # never mix sections measured under two protocols
    figures["protocol"] = protocol
    missing = set(SECTIONS[:-1]) - wanted - set(figures)
    if missing:
        raise BadArgumentError(
            f"--sections: no earlier figures for {sorted(missing)} in {previous}: measure them too"
        )
    fig_dir.mkdir(parents=True, exist_ok=True)
    acord = AcordController()
    figures["machine"] = {
        "platform": platform.platform(),
        "processor": platform.processor(),
        "python": platform.python_version(),
        "torch_threads": 1,
    }
    measure: dict[str, Callable[[], Any]] = {
        "completion": lambda: acord_completion(acord, episodes, protocol=protocol),
        "maps": lambda: acord_maps(acord, protocol=protocol),
        "step_response": lambda: step_response(acord, protocol=protocol),
        "library": lambda: library_scores(library_episodes, protocol=protocol),
        "runner": lambda: runner_episodes(
            ["steady", "steps", "sweep"], ["steady", "between"], runner_seeds, protocol=protocol
        ),
        "training": lambda: training_costs(protocol),
        "throughput": painting_throughput,
    }
    seconds = dict(figures.get("eval_seconds", {}))
    for name in SECTIONS:
        if name in wanted:
            begun = time.perf_counter()
            figures[name] = measure[name]()
            seconds[name] = time.perf_counter() - begun
    figures["eval_seconds"] = seconds
    figures = to_jsonable(figures)
    if "maps" in wanted:
        plot_maps(figures["maps"], fig_dir)
    if "step_response" in wanted:
        plot_step(acord, fig_dir, protocol=protocol)
    figures["eval_wall_time_s"] = time.perf_counter() - started
    (fig_dir / "figures.json").write_text(
        json.dumps(to_jsonable(figures), indent=1) + "\n", encoding="utf-8"
    )
    path = out / "acord.md"
    path.write_text(render_markdown(figures, fig_dir), encoding="utf-8")
    return path
