"""The ACORD ablation page: trained runs side by side, each measured on the heart and house.

Writes ``results/acord-ablation.md``, ``results/acord-ablation/figures.json`` and the map
figures there::

    acord-bench ablation-report runs/abl-* --out results/acord-ablation.md

Each run (a ``train acord`` run directory or a policy manifest) is loaded through
:mod:`acord_bench.policies.serving` (via :class:`~acord_bench.controllers.acord.AcordController`)
and measured with the learned-controller evaluation's own functions
(:func:`~acord_bench.evaluation.learned.acord_completion`,
:func:`~acord_bench.evaluation.learned.acord_maps`,
:func:`~acord_bench.evaluation.learned.step_response`), so every number here means what the
same column means in ``results/acord.md``. The training configuration (diffed across the
page's runs), steps and wall time come from each manifest. The plots and markdown are in
:mod:`acord_bench.evaluation.ablation_report`.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from acord_bench.jsonable import to_jsonable
from acord_bench.stable_float import left_sum

__all__ = [
    "check_run",
    "evaluate_run",
    "open_gate",
    "policy_manifest",
    "render_ablation_report",
    "summarise",
    "tracer_reference",
    "write_ablation_report",
]

#: Issue 10's smooth-motion target under ``open``: the brush path within 10 % of the shape's
#: length (shorter is cut corners, longer is detours and zigzag), and the across-path chatter
#: at most the scripted tracer's plus this margin (flips/s; one extra flip every 2 s, which a
#: person watching the arm would not see as shaking).
OPEN_PATH_RATIO_TOLERANCE = 0.10
OPEN_CHATTER_MARGIN = 0.5
#: The completion target results/acord.md sets for random k schedules.
MIN_COMPLETION = 0.95


def policy_manifest(path: str | Path) -> Path:
    """A run directory's ``policy.json``, or ``path`` itself when it is a manifest."""
    path = Path(path)
    return path / "policy.json" if path.is_dir() else path


def check_run(path: str | Path) -> None:
    """Refuse, in one line, a RUN that holds no readable ACORD policy: no such folder or
    file, a folder without ``policy.json``, or a policy that does not load (checksums,
    shapes, kind: :func:`acord_bench.policies.serving.load_policy`'s checks)."""
    from acord_bench.errors import BadArgumentError
    from acord_bench.policies.serving import load_policy

    manifest = policy_manifest(path)
    if not manifest.is_file():
        where = f"{path} holds no policy.json" if Path(path).is_dir() else f"no such file {path}"
        raise BadArgumentError(
            f"RUN {path}: {where}; give a training run's folder (`acord-bench train "
            "--out DIR`) or its policy.json"
        )
    load_policy(manifest)


def _run_name(path: str | Path) -> str:
    """A run's name in the tables: its directory's, or its manifest's stem."""
    return Path(path).name if Path(path).is_dir() else policy_manifest(path).stem


def _training(manifest: dict[str, Any]) -> dict[str, Any]:
    """What the manifest says of the training: its configuration as dotted keys
    (:func:`~acord_bench.policies.config_files.flat_recipe`; an older manifest's switches as
    the configuration they stand for; ``{}`` when it records neither), steps and time."""
    from acord_bench.policies.config_files import flat_recipe, manifest_recipe

    training = manifest["training"]
    extra = manifest.get("extra", {})
    recipe = manifest_recipe(manifest)
    wall = training.get("wall_time_s")
    steps = int(training["steps"])
    return {
        "protocol": extra.get("protocol", "open"),
        "switches": {} if recipe is None else flat_recipe(recipe),
        "steps": steps,
        "seed": training.get("seed"),
        "command": training.get("command"),
        "wall_time_s": wall,
        "steps_per_s": steps / wall if wall else None,
    }


def evaluate_run(
    path: str | Path,
    episodes: int,
    levels: int = 11,
    others: Sequence[float] = (0.0, 0.25, 0.5, 0.75, 1.0),
) -> dict[str, Any]:
    """Measure one trained policy: completion and smoothness under ``episodes`` random k
    schedules per shape, the k -> feature maps (``levels`` per k, each ``others`` level of the
    other k) and the step response, under the protocol it was trained for."""
    from acord_bench.controllers.acord import AcordController
    from acord_bench.evaluation.learned import acord_completion, acord_maps, step_response

    manifest_path = policy_manifest(path)
    # The controller sha256-checks the weights against the manifest while loading.
    controller = AcordController(policy=manifest_path)
    training = _training(controller.actor.manifest)
    protocol = training["protocol"]
    seconds: dict[str, float] = {}
    begun = time.perf_counter()
    completion = acord_completion(controller, episodes, protocol=protocol)
    seconds["completion"] = time.perf_counter() - begun
    begun = time.perf_counter()
    maps = acord_maps(controller, levels=levels, others=others, protocol=protocol)
    seconds["maps"] = time.perf_counter() - begun
    begun = time.perf_counter()
    steps = step_response(controller, protocol=protocol)
    seconds["step_response"] = time.perf_counter() - begun
    return to_jsonable(
        {
            "name": _run_name(path),
            "path": str(path),
            "training": training,
            "completion": completion,
            "maps": maps,
            "step_response": steps,
            "eval_seconds": seconds,
        }
    )


def tracer_reference(episodes: int, protocol: str = "open", seed: int = 1000) -> dict[str, Any]:
    """The scripted tracer (preset ``medium-upright``) on the episodes
    :func:`~acord_bench.evaluation.learned.acord_completion` draws (same shapes and seeds):
    completion and the same smoothness means, the reference for the open-protocol target."""
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.evaluation.learned import SHAPES, drive, smoothness

    tracer = TracerController()
    ok, smooth = [], []
    for shape in SHAPES:
        for e in range(episodes):
            result = drive(tracer, shape, seed + e, lambda t: None, protocol=protocol)
            ok.append(bool(result["success"]) and result["failure"] is None)
            smooth.append(smoothness(result))
    return {
        "episodes": len(ok),
        "completion": sum(ok) / len(ok),
        **{
            key: float(left_sum(x[key] for x in smooth) / len(smooth))
            for key in ("path_ratio", "chatter", "style_action_rate")
        },
    }


def open_gate(row: dict[str, Any], tracer: dict[str, Any]) -> list[str]:
    """What keeps an open-protocol run from issue 10's smooth-motion target: [] if none."""
    problems = []
    if not row["completion"] >= MIN_COMPLETION:
        problems.append(f"completion {row['completion']:.0%} < {MIN_COMPLETION:.0%}")
    # A missing or nan figure fails its test (every comparison with nan is False).
    ratio = math.nan if row["path_ratio"] is None else row["path_ratio"]
    if not abs(ratio - 1.0) <= OPEN_PATH_RATIO_TOLERANCE:
        problems.append(f"path / shape {ratio:.2f} outside 1 +- {OPEN_PATH_RATIO_TOLERANCE:g}")
    limit = tracer["chatter"] + OPEN_CHATTER_MARGIN
    if not (math.nan if row["chatter"] is None else row["chatter"]) <= limit:
        problems.append(
            f"chatter {row['chatter']:.1f}/s > the tracer's + "
            f"{OPEN_CHATTER_MARGIN:g} = {limit:.1f}/s"
        )
    return problems


def _worst(values: list[float | None]) -> float | None:
    """The lowest of per-shape values; a missing one is the worst (``None``)."""
    present = [v for v in values if v is not None]
    return min(present) if present and len(present) == len(values) else None


def summarise(run: dict[str, Any]) -> dict[str, Any]:
    """One table row: each figure as its worst over the two shapes (the gate is per shape)."""
    training = run["training"]
    row: dict[str, Any] = {
        "name": run["name"],
        "protocol": training["protocol"],
        "seed": training["seed"],
        **training["switches"],
    }
    c = run["completion"]
    row["completion"] = c["completion"]
    row["episodes"] = c["episodes"]
    for key in (
        "press_flips_per_s",
        "pitch_flips_per_s",
        "style_action_rate",
        "path_ratio",
        "chatter",
    ):
        row[key] = c.get("smoothness", {}).get(key)
    shapes = run["maps"]["shapes"]
    for j, feature in enumerate(("press", "pitch")):
        per_shape = [data["features"][j] for data in shapes.values()]
        row[f"{feature}_on_axis"] = _worst([f["in_axis_share_other_0.5"] for f in per_shape])
        row[f"{feature}_rho"] = _worst([f["rho_other_0.5"] for f in per_shape])
        row[f"{feature}_worst_rho"] = _worst([min(f["rho_all_others"]) for f in per_shape])
        row[f"{feature}_lowest"] = min(f["lowest"] for f in per_shape)
        row[f"{feature}_highest"] = max(f["highest"] for f in per_shape)
    row["held_k_completion"] = min(d["held_k_completion"] for d in shapes.values())
    sr = run["step_response"]
    row["t90_worst_s"] = sr["max_t90_s"]
    row["t90_median_s"] = sr["median_t90_s"]
    # A step whose feature never reached 90 % has no t90; the worst alone would hide it.
    row["t90_missing"] = sum(1 for s in sr["steps"] if s.get("t90_s") is None)
    row["steps"] = run["training"]["steps"]
    row["wall_time_s"] = run["training"]["wall_time_s"]
    row["steps_per_s"] = run["training"]["steps_per_s"]
    return row


def _measured_before(
    fig_dir: Path, episodes: int, levels: int, others: Sequence[float]
) -> dict[str, Any]:
    """What ``fig_dir/figures.json`` measured with these parameters, which a re-run may
    reuse: ``runs`` by the sha256 of their manifest (which holds the weights' sha256) and
    ``tracer_open``, the scripted tracer's reference. Nothing of a page made under another
    scoring version (the env or the scoring changed since)."""
    from acord_bench.metrics import SCORING_VERSION

    path = fig_dir / "figures.json"
    if not path.is_file():
        return {}
    old = json.loads(path.read_text(encoding="utf-8"))
    if (
        old.get("episodes_per_shape"),
        old.get("levels"),
        old.get("others"),
        old.get("scoring_version"),
    ) != (episodes, levels, [float(o) for o in others], SCORING_VERSION):
        return {}
    return {
        "runs": {
            run["manifest_sha256"]: run for run in old.get("runs", []) if "manifest_sha256" in run
        },
        "tracer_open": old.get("tracer_open"),
    }


def write_ablation_report(
    runs: Sequence[str | Path],
    out: Path,
    episodes: int = 10,
    levels: int = 11,
    others: Sequence[float] = (0.0, 0.25, 0.5, 0.75, 1.0),
    command: str | None = None,
    title: str | None = None,
    fresh: bool = False,
) -> Path:
    """Measure every run and write ``out`` (markdown) with ``out``'s stem as the folder of
    its figures and ``figures.json``; return ``out``.

    A run that ``figures.json`` already holds, measured from the same manifest (sha256) with
    the same parameters, is taken from there rather than measured again (the measurements
    are seeded, so with the same measuring code they would come out the same), and so is
    the scripted tracer's reference, unless
    ``fresh``: adding one run to a page of ten costs one run's measuring. After a change to
    the measurements themselves (``acord_bench.evaluation.learned``), pass ``fresh``."""
    import torch

    from acord_bench.evaluation.ablation_report import plot_maps, render_markdown
    from acord_bench.metrics import SCORING_VERSION
    from acord_bench.provenance import capture_provenance

    if not runs:
        raise ValueError("give at least one run directory or policy manifest")
    for path in runs:  # every run readable before the first is measured (minutes each)
        check_run(path)
    provenance = capture_provenance()  # the code this report runs is the code of its start
    # One thread: the figures are then those of one core, as in results/acord.md.
    torch.set_num_threads(1)
    started = time.perf_counter()
    out = Path(out)
    fig_dir = out.with_suffix("")
    fig_dir.mkdir(parents=True, exist_ok=True)
    before = {} if fresh else _measured_before(fig_dir, episodes, levels, others)
    measured, reused = [], 0
    for path in runs:
        key = hashlib.sha256(policy_manifest(path).read_bytes()).hexdigest()
        if key in before.get("runs", {}):
            # The measurements are reused; what the manifest says of the training is read
            # again, so a switch this code has learned to name shows on the old rows too.
            manifest = json.loads(policy_manifest(path).read_text(encoding="utf-8"))
            run = {
                **before["runs"][key],
                "training": to_jsonable(_training(manifest)),
                "name": _run_name(path),
                "path": str(path),
            }
            reused += 1
        else:
            run = {**evaluate_run(path, episodes, levels, others), "manifest_sha256": key}
        measured.append(run)
    rows = [summarise(run) for run in measured]
    tracer = None
    if any(row["protocol"] == "open" for row in rows):
        tracer = before.get("tracer_open") or tracer_reference(episodes, "open")
        for row in rows:
            if row["protocol"] == "open":
                row["open_gate"] = open_gate(row, tracer)
    figures = to_jsonable(
        {
            "command": command,
            "title": title,
            "machine": provenance.machine,
            "versions": dict(provenance.versions),
            "episodes_per_shape": episodes,
            "levels": levels,
            "others": list(others),
            "scoring_version": SCORING_VERSION,
            "runs": measured,
            "rows": rows,
            "tracer_open": tracer,
            "open_target": {
                "path_ratio_tolerance": OPEN_PATH_RATIO_TOLERANCE,
                "chatter_margin": OPEN_CHATTER_MARGIN,
                "min_completion": MIN_COMPLETION,
            },
        }
    )
    figures["figures"] = [p.name for p in plot_maps(measured, fig_dir)]
    figures["eval_wall_time_s"] = time.perf_counter() - started
    figures["reused_runs"] = reused
    (fig_dir / "figures.json").write_text(json.dumps(figures, indent=1) + "\n", encoding="utf-8")
    out.write_text(render_markdown(figures, fig_dir), encoding="utf-8")
    return out


def render_ablation_report(out: Path) -> Path:
    """Write ``out`` again from its ``figures.json`` (after editing ``notes.md``), measuring
    nothing; return ``out``."""
    from acord_bench.evaluation.ablation_report import render_markdown

    out = Path(out)
    fig_dir = out.with_suffix("")
    figures = json.loads((fig_dir / "figures.json").read_text(encoding="utf-8"))
    out.write_text(render_markdown(figures, fig_dir), encoding="utf-8")
    return out
