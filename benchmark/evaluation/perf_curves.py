"""How cost grows (``acord-bench perf --curves DIR``): an episode's time and memory as the
canvas resolution and the shape's length grow, a sweep's episodes/s as its matrix grows,
with 1 and 2 workers and on Ray, and a simulated study's cost with workers, backends,
participants, replications and arms (:mod:`~acord_bench.evaluation.perf_study_curves`).
Each curve is a table in ``DIR/curves.md``, a PNG beside it and every number in
``DIR/curves.json``.

An episode here is ``run_job`` as a sweep worker runs it (a reused world, the policies
loaded once), timed by part (see :func:`acord_bench.rollout.run_episode`); its memory is
the peak of Python and NumPy allocations during one more run of it (``tracemalloc``, which
slows what it traces, so that run is not timed), over what was allocated before it.
"""

from __future__ import annotations

import json
import math
import time
import tracemalloc
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.provenance import Provenance, capture_provenance

#: Canvas resolutions (mm per pixel) of the resolution curve; 0.5 is the default.
RESOLUTIONS_MM = (1.0, 0.75, 0.5, 0.35, 0.25)
#: Teeth of the zigzag whose path length the length curve grows.
TEETH = (1, 2, 4, 8, 12)
#: Seeds per cell of the sweep curve's matrix sizes.
SWEEP_SEEDS = (1, 2, 4, 8)


def zigzag(teeth: int, width_mm: float = 200.0, height_mm: float = 80.0) -> Any:
    """An open zigzag of ``teeth`` teeth across ``width_mm``: a path that grows about
    ``2 * height_mm`` per tooth on the same paper, with a sharp corner at every tip."""
    from acord_bench.scenarios.shapes import Scenario

    if teeth < 1:
        raise ValueError(f"teeth must be 1 or more, got {teeth}")
    xs = np.linspace(-width_mm / 2, width_mm / 2, 2 * teeth + 1)
    ys = np.where(np.arange(len(xs)) % 2 == 0, -height_mm / 2, height_mm / 2)
    points = np.stack([xs, ys], axis=1)
    length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    # 40 mm/s at 20 steps/s is 2 mm a step; twice that, plus the settle, is room enough.
    return Scenario(
        name=f"zigzag-{teeth}",
        points_mm=points,
        closed=False,
        max_steps=int(length / 2.0 * 2) + 200,
    )


def _episode_cost(
    controller: str, scenario: Any, *, env_kwargs: dict[str, Any] | None, world: Any, repeats: int
) -> dict[str, Any]:
    from acord_bench.rollout import run_episode
    from acord_bench.sweep.worker import freeze_what_is_loaded

    run_episode(controller, scenario, "steps", 0, env_kwargs=env_kwargs, world=world)  # warm
    freeze_what_is_loaded()  # as a worker does after its episodes
    times, parts, peaks = [], [], []
    steps, pixels = 0, 0
    for _ in range(repeats):
        timings: dict[str, float] = {}
        start = time.perf_counter()
        record = run_episode(
            controller, scenario, "steps", 0, env_kwargs=env_kwargs, world=world, timings=timings
        )
        times.append(time.perf_counter() - start)
        parts.append(timings)
        steps = record.steps
        assert record.paint is not None
        pixels = int(record.paint.size)
    # Memory in a run of its own: tracing every allocation slows an episode several-fold.
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    run_episode(controller, scenario, "steps", 0, env_kwargs=env_kwargs, world=world)
    peaks.append(tracemalloc.get_traced_memory()[1] - base)
    tracemalloc.stop()
    return {
        "episode_ms": 1000 * float(np.median(times)),
        "ms_per_step": 1000 * float(np.median(times)) / max(steps, 1),
        "steps": steps,
        "canvas_px": pixels,
        "peak_mb": float(np.median(peaks)) / 2**20,
        "parts_ms": {
            k: 1000 * float(np.median([p.get(k, 0.0) for p in parts]))
            for k in sorted({k for p in parts for k in p})
        },
    }


def resolution_curve(
    controller: str = "acord",
    scenario: str = "heart",
    resolutions_mm: Sequence[float] = RESOLUTIONS_MM,
    repeats: int = 3,
) -> list[dict[str, Any]]:
    """An episode's cost at each canvas resolution (the same shape, user and seed)."""
    from acord_bench.scenarios.world import PaintingWorld

    out = []
    with PaintingWorld() as world:
        for mm in resolutions_mm:
            cost = _episode_cost(
                controller,
                scenario,
                env_kwargs={"canvas_resolution": mm / 1000.0},
                world=world,
                repeats=repeats,
            )
            out.append({"resolution_mm": float(mm), **cost})
    return out


def length_curve(
    controller: str = "acord", teeth: Sequence[int] = TEETH, repeats: int = 3
) -> list[dict[str, Any]]:
    """An episode's cost as the shape's path grows (zigzags of more teeth)."""
    from acord_bench.scenarios.world import PaintingWorld

    out = []
    with PaintingWorld() as world:
        for n in teeth:
            shape = zigzag(n)
            length = float(np.linalg.norm(np.diff(shape.points_mm, axis=0), axis=1).sum())
            cost = _episode_cost(controller, shape, env_kwargs=None, world=world, repeats=repeats)
            out.append({"teeth": int(n), "shape_length_mm": length, **cost})
    return out


def sweep_curve(
    out_root: Path, *, seeds: Sequence[int] = SWEEP_SEEDS, ray: bool = True
) -> list[dict[str, Any]]:
    """Episodes/s of the sweep as its matrix grows (more seeds per cell), each run into a
    fresh store: one worker, two, and Ray on the same cores. Each time includes starting
    the workers (or Ray), as a user's run does."""
    from acord_bench.sweep.leaderboard_run import run_leaderboard

    matrix = {
        "controllers": ["tracer", "shared_autonomy", "acord", "library"],
        "scenarios": ["heart", "house"],
        "users": ["steps", "sweep"],
    }
    cells = 4 * 2 * 2
    backends: list[tuple[str, dict[str, Any]]] = [
        ("1 worker", {"workers": 1}),
        ("2 workers", {"workers": 2}),
    ]
    if ray:
        backends.append(("ray", {"workers": 2, "backend": "ray"}))
    rows = []
    for n in seeds:
        row: dict[str, Any] = {"seeds": int(n), "episodes": cells * int(n)}
        for name, kwargs in backends:
            folder = out_root / f"sweep-{n}-{name.replace(' ', '_')}"
            start = time.perf_counter()
            try:
                run_leaderboard(
                    out=folder,
                    report=False,
                    progress=False,
                    quiet=True,
                    seeds=list(range(n)),
                    **matrix,
                    **kwargs,
                )
            except Exception as exc:  # Ray missing: the table says so
                row[name] = math.nan
                row[f"{name} error"] = f"{type(exc).__name__}: {exc}"
                continue
            row[name] = row["episodes"] / (time.perf_counter() - start)
        rows.append(row)
    return rows


def measure_curves(
    out_root: Path, *, ray: bool = True, quick: bool = False, provenance: Provenance | None = None
) -> dict[str, Any]:
    """Every curve (``quick``: each at its smallest, a check that they run, not figures).
    ``provenance``: the run's, taken when it started (default: taken as this starts)."""
    from acord_bench.evaluation.perf_study_curves import (
        QUICK_STUDY_CURVES,
        StudyCurveSizes,
        study_growth,
        study_scaling,
    )

    provenance = provenance or capture_provenance()
    studies = QUICK_STUDY_CURVES if quick else StudyCurveSizes()
    repeats = 1 if quick else 3
    return {
        "machine": provenance.machine,
        "git": provenance.git_commit,
        "resolution": resolution_curve(
            resolutions_mm=(1.0, 0.5) if quick else RESOLUTIONS_MM, repeats=repeats
        ),
        "length": length_curve(teeth=(1, 2) if quick else TEETH, repeats=repeats),
        "sweep": sweep_curve(out_root, seeds=(1,) if quick else SWEEP_SEEDS, ray=ray),
        "study_scaling": study_scaling(out_root, studies, ray=ray),
        "study_growth": study_growth(out_root, studies),
    }


def _plot(
    path: Path,
    title: str,
    xlabel: str,
    series: dict[str, tuple[list, list]],
    ylabel: str,
    right: dict[str, tuple[list, list]] | None = None,
    right_label: str = "",
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6), dpi=110)
    for label, (x, y) in series.items():
        ax.plot(x, y, marker="o", label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if right:
        ax2 = ax.twinx()
        for label, (x, y) in right.items():
            ax2.plot(x, y, marker="s", linestyle="--", color="black", label=label)
        ax2.set_ylabel(right_label)
        h2, l2 = ax2.get_legend_handles_labels()
        handles, labels = handles + h2, labels + l2
    # Below the axes, so no curve runs behind it.
    ax.legend(
        handles,
        labels,
        fontsize=8,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.16),
        ncol=4,
        frameon=False,
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _parts_series(points: list[dict[str, Any]], x: list[float]) -> dict[str, tuple[list, list]]:
    parts = ("env", "controller", "user", "scoring", "setup", "record", "packing")
    return {part: (x, [p["parts_ms"].get(part, 0.0) for p in points]) for part in parts}


def write_curves(curves: dict[str, Any], folder: Path) -> Path:
    """The PNGs, ``curves.json`` and ``curves.md`` (tables linking the PNGs) in ``folder``."""
    from acord_bench.jsonable import to_jsonable

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "curves.json").write_text(
        json.dumps(to_jsonable(curves), indent=2) + "\n", encoding="utf-8"
    )
    res, length, sweep = curves["resolution"], curves["length"], curves["sweep"]
    rx = [p["resolution_mm"] for p in res]
    _plot(
        folder / "cost_vs_resolution.png",
        "Episode cost vs canvas resolution (ACORD, heart)",
        "canvas resolution (mm per pixel; smaller = finer)",
        _parts_series(res, rx),
        "ms per episode, by part",
        {"peak memory (MB)": (rx, [p["peak_mb"] for p in res])},
        "peak memory (MB)",
    )
    lx = [p["shape_length_mm"] for p in length]
    _plot(
        folder / "cost_vs_length.png",
        "Episode cost vs shape length (ACORD, zigzags)",
        "shape path length (mm)",
        _parts_series(length, lx),
        "ms per episode, by part",
        {"peak memory (MB)": (lx, [p["peak_mb"] for p in length])},
        "peak memory (MB)",
    )
    sx = [p["episodes"] for p in sweep]
    names = [k for k in ("1 worker", "2 workers", "ray") if any(k in p for p in sweep)]
    _plot(
        folder / "sweep_rate.png",
        "Sweep throughput vs matrix size (16 cells x seeds)",
        "episodes in the sweep",
        {n: (sx, [p.get(n, math.nan) for p in sweep]) for n in names},
        "episodes per second (with start-up)",
    )

    lines = [
        f"Measured on {curves['machine']} (git `{curves['git'][:7]}`) by "
        "`acord-bench perf --curves DIR`.",
        "",
        "### An episode vs canvas resolution (ACORD, heart, user `steps`, seed 0)",
        "",
        "| mm/px | canvas px | steps | episode ms | env | scoring | peak MB |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in res:
        lines.append(
            f"| {p['resolution_mm']:g} | {p['canvas_px']:,} | {p['steps']} | "
            f"{p['episode_ms']:.0f} | {p['parts_ms'].get('env', 0):.0f} | "
            f"{p['parts_ms'].get('scoring', 0):.0f} | {p['peak_mb']:.1f} |"
        )
    lines += [
        "",
        "![cost vs resolution](cost_vs_resolution.png)",
        "",
        "### An episode vs shape length (ACORD, zigzags of 1-12 teeth, user `steps`)",
        "",
        "| teeth | path mm | steps | episode ms | ms/step | env | scoring | peak MB |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in length:
        lines.append(
            f"| {p['teeth']} | {p['shape_length_mm']:.0f} | {p['steps']} | "
            f"{p['episode_ms']:.0f} | {p['ms_per_step']:.2f} | "
            f"{p['parts_ms'].get('env', 0):.0f} | "
            f"{p['parts_ms'].get('scoring', 0):.0f} | {p['peak_mb']:.1f} |"
        )
    lines += [
        "",
        "![cost vs length](cost_vs_length.png)",
        "",
        "### Sweep episodes/s vs matrix size (4 controllers x 2 shapes x 2 users x "
        "seeds; start-up included)",
        "",
        "| seeds | episodes | " + " | ".join(names) + " |",
        "|---|---|" + "---|" * len(names),
    ]
    for p in sweep:
        lines.append(
            f"| {p['seeds']} | {p['episodes']} | "
            + " | ".join(f"{p.get(n, math.nan):.1f}" for n in names)
            + " |"
        )
    lines += ["", "![sweep rate](sweep_rate.png)", ""]
    from acord_bench.evaluation.perf_study_curves import write_study_curves

    lines += write_study_curves(curves, folder)
    path = folder / "curves.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
