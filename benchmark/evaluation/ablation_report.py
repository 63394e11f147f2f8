"""The report half of the ACORD ablation page: its map figures and the markdown.

:func:`acord_bench.evaluation.ablation.write_ablation_report` measures and calls these; they
only read what it measured (``figures.json``'s contents).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.evaluation.formatting import percent

__all__ = ["addition_effects", "plot_maps", "render_markdown"]

DEFAULT_TITLE = "ACORD ablations: what the anchor term, the soft clip and the smoothness term buy"
PRESS_MM = 1000.0
PITCH_DEG = 180.0 / math.pi


def plot_maps(runs: list[dict[str, Any]], out: Path) -> list[Path]:
    """Per shape, one PNG: the press map (top) and pitch map (bottom) of every run, side by
    side on shared axes, one line per level of the other k."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    shapes = list(runs[0]["maps"]["shapes"])
    for shape in shapes:
        fig, axes = plt.subplots(
            2, len(runs), figsize=(3.2 * len(runs), 6.4), sharey="row", squeeze=False
        )
        for i, run in enumerate(runs):
            maps = run["maps"]
            levels = np.asarray(maps["levels"])
            means = np.asarray(maps["shapes"][shape]["means"])
            for o, other in enumerate(maps["others"]):
                axes[0, i].plot(levels, PRESS_MM * means[0, o], marker=".", label=f"k2={other:g}")
                axes[1, i].plot(levels, PITCH_DEG * means[1, o], marker=".", label=f"k1={other:g}")
            # The style axes the slider should span: press 0-10 mm, pitch 0-40 deg.
            for ax, (lo, hi) in ((axes[0, i], (0.0, 10.0)), (axes[1, i], (0.0, 40.0))):
                ax.axhspan(lo, hi, color="green", alpha=0.07)
                ax.grid(alpha=0.3)
            axes[0, i].set_title(run["name"], fontsize=9)
            axes[1, i].set_xlabel("k (slider)")
        axes[0, 0].set_ylabel("press (mm) vs k1")
        axes[1, 0].set_ylabel("pitch (deg) vs k2")
        axes[0, -1].legend(fontsize=7)
        axes[1, -1].legend(fontsize=7)
        fig.suptitle(f"learned k -> style maps, {shape} (green: the style axis)", fontsize=10)
        fig.tight_layout()
        path = out / f"maps_{shape}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def _f(value: Any, fmt: str = ".2f", scale: float = 1.0) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return format(scale * value, fmt)


#: The dotted configuration keys the pairing of :func:`addition_effects` reads.
ANCHOR, CLIP, SMOOTHNESS, SLOPE = (
    "acord.anchor_weight",
    "acord.soft_clip",
    "reward.smoothness",
    "acord.min_slope",
)


def _recorded(row: dict[str, Any]) -> dict[str, Any]:
    """A row's configuration keys (dotted: ``reward.smoothness``)."""
    return {key: value for key, value in row.items() if "." in key}


def varying_keys(rows: list[dict[str, Any]]) -> list[str]:
    """The configuration keys whose values differ between the page's runs; with one run, those
    where it differs from the defaults of its protocol (the configurations, diffed)."""
    recorded = [_recorded(row) for row in rows if _recorded(row)]
    if len(recorded) == 1:
        from acord_bench.policies.config_files import flat_recipe
        from acord_bench.policies.training_config import TaskSection, TrainingConfig

        protocol = next(row for row in rows if _recorded(row))["protocol"]
        default = flat_recipe(
            TrainingConfig(learner="acord", steps=1, task=TaskSection(protocol=protocol)).recipe()
        )
        recorded.append(default)
    keys = sorted({key for r in recorded for key in r})
    return [key for key in keys if len({repr(r.get(key)) for r in recorded}) > 1]


def _switches(row: dict[str, Any], keys: list[str]) -> str:
    recorded = _recorded(row)
    if not recorded:
        # Policies trained before the manifest recorded its switches.
        return "not recorded in the manifest"
    shown = [f"{key}={_value(recorded.get(key))}" for key in keys]
    return ", ".join(shown) if shown else "as the other runs"


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return format(value, "g")
    return "unset" if value is None else str(value)


def _find(
    rows: list[dict[str, Any]], anchor: bool, clip: bool, smoothness: float, slope: bool = False
) -> dict[str, Any] | None:
    for row in rows:
        if (
            ((row.get(ANCHOR) or 0) > 0) == anchor
            and bool(row.get(CLIP)) == clip
            and row.get(SMOOTHNESS) == smoothness
            and ((row.get(SLOPE) or 0) > 0) == slope
        ):
            return row
    return None


#: The main table's columns, in the order :func:`render_markdown` fills them.
COLUMNS = (
    "run",
    "switches",
    "completion (episodes)",
    "held-k completion",
    "press on-axis",
    "press rho (0.5)",
    "press worst rho",
    "press lowest..highest (mm)",
    "pitch on-axis",
    "pitch rho (0.5)",
    "pitch worst rho",
    "pitch lowest..highest (deg)",
    "t90 worst / median (s)",
    "t90 not reached",
    "press / pitch flips/s",
    "mean abs(da)",
    "path / shape",
    "chatter (flips/s)",
    "steps",
    "wall (min)",
    "steps/s",
)

#: The columns whose change an addition is judged by: (key, label, scale, format).
EFFECT_COLUMNS = (
    ("completion", "completion (pp)", 100.0, "+.0f"),
    ("press_on_axis", "press on-axis span (pp)", 100.0, "+.0f"),
    ("pitch_on_axis", "pitch on-axis span (pp)", 100.0, "+.0f"),
    ("press_worst_rho", "press worst rho", 1.0, "+.2f"),
    ("pitch_worst_rho", "pitch worst rho", 1.0, "+.2f"),
    ("t90_worst_s", "t90 worst (s)", 1.0, "+.2f"),
    ("press_flips_per_s", "press flips/s", 1.0, "+.1f"),
    ("style_action_rate", "mean abs(da)", 1.0, "+.3f"),
)


def addition_effects(
    rows: list[dict[str, Any]],
) -> list[tuple[str, dict[str, Any], dict[str, Any]]]:
    """The pairs of runs that isolate one addition, found by their recorded switches:
    (what is added, without it, with it). Only runs of the same protocol, seed and budget are
    paired (a longer-trained reference run is never the other half of a pair)."""
    pairs = []
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["protocol"], row["seed"], row["steps"]), []).append(row)
    for group in groups.values():
        w = max(row.get(SMOOTHNESS) or 0.0 for row in group)
        plain, anchor = _find(group, False, False, w), _find(group, True, False, w)
        clip, both = _find(group, False, True, w), _find(group, True, True, w)
        slope, all_three = _find(group, False, False, w, True), _find(group, True, True, w, True)
        for label, a, b in (
            ("anchor, alone (vs plain Eq. 1)", plain, anchor),
            ("soft clip, alone (vs plain Eq. 1)", plain, clip),
            ("slope floor, alone (vs plain Eq. 1)", plain, slope),
            ("anchor, given soft clip", clip, both),
            ("soft clip, given anchor", anchor, both),
            ("slope floor, given anchor and soft clip", both, all_three),
        ):
            if a is not None and b is not None:
                pairs.append((label, a, b))
        for row in group:
            if (
                both is not None
                and row.get(SMOOTHNESS) != w
                and _find([row], True, True, row.get(SMOOTHNESS) or 0.0) is row
            ):
                pairs.append(
                    (f"smoothness {w:g} (vs {row.get(SMOOTHNESS) or 0.0:g}), given both", row, both)
                )
    return pairs


def effects_across_seeds(
    pairs: list[tuple[str, dict[str, Any], dict[str, Any]]],
) -> list[tuple[str, list[int], dict[str, list[float]]]]:
    """For each addition measured on more than one seed: (label, seeds, per effect column
    the differences, one per seed), in the order the additions first appear."""
    by_label: dict[str, list[tuple[dict[str, Any], dict[str, Any]]]] = {}
    for label, a, b in pairs:
        by_label.setdefault(label, []).append((a, b))
    out = []
    for label, found in by_label.items():
        seeds = [a["seed"] for a, _ in found]
        if len(set(seeds)) < 2:
            continue
        diffs = {
            key: [
                scale * (b[key] - a[key])
                for a, b in found
                if a.get(key) is not None and b.get(key) is not None
            ]
            for key, _, scale, _ in EFFECT_COLUMNS
        }
        out.append((label, seeds, diffs))
    return out


def _spread(values: list[float], fmt: str) -> str:
    if not values:
        return "n/a"
    mean = format(float(np.mean(values)), fmt)
    return (
        mean
        if len(values) == 1
        else f"{mean} ({format(min(values), fmt)}..{format(max(values), fmt)})"
    )


def _effect_table(
    heading: str, intro: str, leading: list[str], cells: list[list[str]]
) -> list[str]:
    """A section with a table of :data:`EFFECT_COLUMNS` after the ``leading`` columns."""
    header = [*leading, *(c[1] for c in EFFECT_COLUMNS)]
    return [
        "",
        f"## {heading}",
        "",
        intro,
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(row) + " |" for row in cells),
    ]


def _effect(a: dict[str, Any], b: dict[str, Any], key: str, scale: float, fmt: str) -> str:
    if a.get(key) is None or b.get(key) is None:
        return "n/a"
    return format(scale * (b[key] - a[key]), fmt)


def _open_lines(fig: dict[str, Any]) -> list[str]:
    """Under ``open``: each run's path and chatter against the scripted tracer's, and issue
    10's smooth-motion target."""
    tracer = fig.get("tracer_open")
    rows = [r for r in fig["rows"] if r["protocol"] == "open"]
    if not tracer or not rows:
        return []
    target = fig["open_target"]
    lines = [
        "",
        "## Under `open`: against the scripted tracer",
        "",
        f"Target (issue 10): completion >= {target['min_completion']:.0%}, path / shape "
        f"within 1 +- {target['path_ratio_tolerance']:g}, chatter <= the tracer's + "
        f"{target['chatter_margin']:g} flips/s, on the same random-schedule episodes "
        "(means over heart and house; the tracer holds `medium-upright` and takes no "
        "input).",
        "",
        "| run | completion | path / shape | chatter (flips/s) | mean abs(da) | target |",
        "|---|---|---|---|---|---|",
        f"| scripted tracer | {percent(tracer['completion'])} % ({tracer['episodes']}) | "
        f"{_f(tracer['path_ratio'])} | {_f(tracer['chatter'], '.1f')} | "
        f"{_f(tracer['style_action_rate'], '.3f')} | (reference) |",
    ]
    for r in rows:
        verdict = "met" if not r.get("open_gate") else "not met: " + "; ".join(r["open_gate"])
        lines.append(
            f"| {r['name']} | {percent(r['completion'])} % ({r['episodes']}) | "
            f"{_f(r['path_ratio'])} | {_f(r['chatter'], '.1f')} | "
            f"{_f(r['style_action_rate'], '.3f')} | {verdict} |"
        )
    return lines


def render_markdown(fig: dict[str, Any], fig_dir: Path) -> str:
    """The page: the table, the effect of each addition, the maps, per-shape detail and
    ``fig_dir/notes.md`` (the written reading) when there is one."""
    rows = fig["rows"]
    runs = fig["runs"]
    protocols = sorted({run["training"]["protocol"] for run in runs})
    lines = [
        "# " + (fig.get("title") or DEFAULT_TITLE),
        "",
        f"Generated by `{fig.get('command') or 'acord-bench ablation-report ...'}`; "
        f"machine: {fig['machine']}, one torch thread; measuring took "
        f"{fig.get('eval_wall_time_s', float('nan')) / 60:.1f} min"
        + (
            f" ({fig['reused_runs']} of the {len(fig['runs'])} runs taken from an earlier "
            "measurement of the same manifests)"
            if fig.get("reused_runs")
            else ""
        )
        + ". Protocol(s): "
        f"{', '.join(protocols)}. Every policy was trained on generated shapes only; the heart "
        "and the house are unseen. The measurements are those of `results/acord.md` "
        "(`acord_bench.evaluation.learned`), on fewer episodes: completion and smoothness "
        f"over {fig['episodes_per_shape']} random k schedules per shape (k redrawn in "
        "[0, 1]^2 after holds of 1-3 s), maps over "
        f"{fig['levels']} levels of each k at other k = "
        + " / ".join(f"{o:g}" for o in fig["others"])
        + " (feature = its mean after the first "
        "2 s of an episode with k held), step response 0.2 <-> 0.8 at other k = 0.5.",
        "",
        "Each figure is the worse of the two shapes. On-axis span: the part of the press (or "
        "pitch) range at other k = 0.5 that lies on the style axis (0-10 mm, 0-40 deg), as a "
        "share of the axis (issue 10 asks >= 95 %); rho: signed Spearman rho of the map (asks "
        ">= 0.98 at every other-k level); t90: time to 90 % of a slider step's change (asks "
        "<= 1.0 s), with the count of steps that never got there; flips/s: sign changes of "
        "the style action per second (|a| > 0.05); mean abs(da): mean |a_t - a_t-1| over the "
        "style axes; path / shape and chatter: the brush path's length over the shape's and "
        "the across-path velocity's sign changes per second (under `paper` the env moves x-y, "
        "so these two are the reference follower's, not the policy's). The switches column "
        "is the runs' training configurations diffed: the keys whose values differ between "
        "them (`docs/training.md` says what each means).",
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "|" + "---|" * len(COLUMNS),
    ]
    keys = varying_keys(rows)
    for r in rows:
        lines.append(
            f"| {r['name']} | {_switches(r, keys)} | {percent(r['completion'])} % "
            f"({r['episodes']}) | {percent(r['held_k_completion'])} % | "
            f"{percent(r['press_on_axis'])} % | {_f(r['press_rho'])} | "
            f"{_f(r['press_worst_rho'])} | {_f(r['press_lowest'], '.1f', PRESS_MM)}.."
            f"{_f(r['press_highest'], '.1f', PRESS_MM)} | {percent(r['pitch_on_axis'])} % | "
            f"{_f(r['pitch_rho'])} | {_f(r['pitch_worst_rho'])} | "
            f"{_f(r['pitch_lowest'], '.0f', PITCH_DEG)}..{_f(r['pitch_highest'], '.0f', PITCH_DEG)}"
            f" | {_f(r['t90_worst_s'])} / {_f(r['t90_median_s'])} | {r['t90_missing']} | "
            f"{_f(r['press_flips_per_s'], '.1f')} / {_f(r['pitch_flips_per_s'], '.1f')} | "
            f"{_f(r['style_action_rate'], '.3f')} | {_f(r['path_ratio'])} | "
            f"{_f(r['chatter'], '.1f')} | {r['steps']} | "
            f"{_f(r['wall_time_s'], '.1f', 1 / 60)} | {_f(r['steps_per_s'], '.0f')} |"
        )
    effects = addition_effects(rows)
    if effects:
        lines += _effect_table(
            "What each addition changes",
            "The same columns as differences, with the addition minus without it (pairs found "
            "by the switches each manifest records; for t90, flips and abs(da) lower is "
            "better).",
            ["addition"],
            [
                [
                    f"{label} ({a['name']} -> {b['name']})",
                    *(_effect(a, b, key, scale, fmt) for key, _, scale, fmt in EFFECT_COLUMNS),
                ]
                for label, a, b in effects
            ],
        )
    repeated = effects_across_seeds(effects)
    if repeated:
        lines += _effect_table(
            "Across seeds",
            "Each addition measured on more than one training seed: the mean difference and, "
            "in brackets, the smallest and largest of the seeds'.",
            ["addition", "seeds"],
            [
                [
                    label,
                    ", ".join(str(x) for x in seeds),
                    *(_spread(diffs[key], fmt) for key, _, _, fmt in EFFECT_COLUMNS),
                ]
                for label, seeds, diffs in repeated
            ],
        )
    lines += _open_lines(fig)
    lines += ["", "## The maps", ""]
    lines += [f"![{name}]({fig_dir.name}/{name})" for name in fig.get("figures", [])]
    lines += [
        "",
        "## Per shape",
        "",
        "| run | shape | feature | rho, other k = "
        + " / ".join(f"{o:g}" for o in fig["others"])
        + " | span / axis (0.5) | on-axis (0.5) | "
        "lowest..highest | held-k completion |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        for shape, data in run["maps"]["shapes"].items():
            for f in data["features"]:
                scale, unit = (PRESS_MM, "mm") if f["feature"] == "press" else (PITCH_DEG, "deg")
                lines.append(
                    f"| {run['name']} | {shape} | {f['feature']} | "
                    + " / ".join(_f(v) for v in f["rho_all_others"])
                    + f" | {percent(f['range_share_other_0.5'])} % | "
                    f"{percent(f['in_axis_share_other_0.5'])} % | "
                    f"{_f(f['lowest'], '.1f', scale)}..{_f(f['highest'], '.1f', scale)} {unit} | "
                    f"{percent(data['held_k_completion'])} % |"
                )
    lines += ["", "## Training commands", ""]
    lines += [f"- {run['name']}: `{run['training']['command']}`" for run in runs]
    # The reading is a person's, kept apart from the measured tables so a re-run keeps it.
    notes = fig_dir / "notes.md"
    if notes.is_file():
        lines += ["", notes.read_text(encoding="utf-8").rstrip()]
    return "\n".join(lines) + "\n"
