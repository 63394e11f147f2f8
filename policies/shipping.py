"""Shipping a trained painting policy: the manifest extras it is written with, the evaluation
gates a policy must pass to replace a shipped one, and the copies into ``policies/trained/``.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from acord_bench.errors import AcordBenchError
from acord_bench.policies.serving import library_policy_name, shipped_policy_path
from acord_bench.policies.training_config import TrainingConfig
from acord_bench.scenarios import ENV_ID
from acord_bench.scenarios.styles import load_styles

__all__ = [
    "ACORD_GATE",
    "LIBRARY_GATE",
    "ShipRefused",
    "acord_gate",
    "copy_policy",
    "library_from_run",
    "library_gate",
    "policy_extra",
    "ship_policy",
]


def policy_extra(
    config: TrainingConfig | None = None, run: TrainingConfig | None = None
) -> dict[str, Any]:
    """What a painting policy's manifest records under ``extra``: the env, its head
    (:meth:`~acord_bench.policies.head.PolicyHead.extra`: the observation scale and every part
    of the head the controllers apply) of ``config`` (the last phase's configuration), the
    protocol, and as ``extra["config"]`` the resolved configuration of the whole ``run``
    (default: ``config``), its phases included."""
    from acord_bench.policies.head import LOOKAHEAD, observation_scale

    extra: dict[str, Any] = {
        "env": "acord_bench.scenarios.env:PaintingEnv",
        # The version says the pass rule it trained under (v0 before the bisector rule).
        "env_id": ENV_ID,
        "lookahead": LOOKAHEAD,
        "observation_scale": observation_scale().tolist(),
        "training_shapes": "generated (PaintingEnv('random')); never heart or house",
    }
    if config is not None:
        extra["protocol"] = config.task.protocol
        extra["config"] = (config if run is None else run).resolved()
        extra.update(config.policy_head().extra())
    return extra


def copy_policy(manifest: Path, destination: Path) -> Path:
    """Copy a policy (weights + manifest) to ``destination`` (a stem); return the manifest."""
    destination.parent.mkdir(parents=True, exist_ok=True)
    data = json.loads(manifest.read_text(encoding="utf-8"))
    weights = manifest.with_name(data["weights"]["file"])
    new_weights = destination.with_name(destination.name + ".pt")
    shutil.copyfile(weights, new_weights)
    data["weights"]["file"] = new_weights.name
    new_manifest = destination.with_name(destination.name + ".json")
    new_manifest.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return new_manifest


def library_from_run(run_dir: Path, destination: Path, protocol: str = "open") -> list[str]:
    """Lay a library training run out as a policy directory ``StyleLibraryController`` reads.

    Each preset's ``run_dir/<style>/policy.json`` (the ``--out`` of ``acord-bench train
    library``) is copied to ``destination/library[-paper]-<style>``; a style the run lacks
    is copied from the shipped policies instead (a run of some styles is measured beside the
    shipped rest). Returns the styles taken from the shipped policies.
    """
    if not run_dir.is_dir():
        raise FileNotFoundError(
            f"{run_dir} is not a directory: pass the --out of 'acord-bench train library'"
        )
    shipped = []
    for style in load_styles().presets:
        name = library_policy_name(style.name, protocol)
        trained = run_dir / style.name / "policy.json"
        if not trained.exists():
            trained = shipped_policy_path(name).with_suffix(".json")
            shipped.append(style.name)
        copy_policy(trained, destination / name)
    return shipped


class ShipRefused(AcordBenchError):
    """``--ship`` of a policy that fails the shipped policy's evaluation gate."""


#: The ACORD policy's evaluation gate, on the training evaluation's numbers (generated shapes):
#: at most this share of evaluation episodes may fail, every k must move its feature the right
#: way (signed Spearman rho at least this), over at least this share of the feature's range.
#: It must also finish this share of whole shapes (``completion``; manifests written before
#: it was measured carry none and are not held to it).
ACORD_GATE = {
    "max_failure_rate": 0.1,
    "min_rho": 0.8,
    "min_range_share": 0.5,
    "min_completion": 0.75,
}
#: A library policy's gate: completion, mean style error (normalised units) after warm-up, and
#: the share of steps after the first second within 0.5 mm and 2 deg of the preset (issue
#: 10's tolerance; manifests written before it was measured carry none and are not held to
#: it). The held share is a floor, not issue 10's "every step": the shipped policies hold
#: 99.0-100 % on training's evaluation shapes, and the same weights move by 0.3 points
#: between two sets of generated shapes (``results/acord-open/notes.md``).
LIBRARY_GATE = {"min_completion": 0.9, "max_style_error": 0.15, "min_held_share": 0.98}


def _number(value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        return math.nan
    return out


def acord_gate(manifest: dict[str, Any]) -> list[str]:
    """What keeps an ACORD policy (its manifest) from being shipped: [] if it passes."""
    scores = manifest.get("evaluation", {}).get("scores", {})
    problems = []
    failure = _number(scores.get("failure_rate"))
    if not failure <= ACORD_GATE["max_failure_rate"]:
        problems.append(
            f"failure-free rollouts {1 - failure:.2f} < {1 - ACORD_GATE['max_failure_rate']:.2f}"
        )
    if "completion" in scores:
        completion = _number(scores["completion"])
        if not completion >= ACORD_GATE["min_completion"]:
            problems.append(
                f"whole shapes finished {completion:.2f} < "
                f"{ACORD_GATE['min_completion']:.2f} (the policy does not trace "
                "the shape to its end)"
            )
    features = manifest.get("behavior", {}).get("features", [])
    for feature in features:
        name = feature.get("name")
        rho = _number(scores.get("rho", {}).get(name))
        if not rho >= ACORD_GATE["min_rho"]:
            problems.append(f"map rho for {name} {rho:.2f} < {ACORD_GATE['min_rho']:.2f}")
        span = _number(feature.get("high")) - _number(feature.get("low"))
        share = _number(scores.get("feature_range", {}).get(name)) / span if span else math.nan
        if not share >= ACORD_GATE["min_range_share"]:
            problems.append(
                f"range of {name} {share:.2f} of its axis < {ACORD_GATE['min_range_share']:.2f}"
            )
    if not features:
        problems.append("the manifest names no behaviour features")
    return problems


def library_gate(manifest: dict[str, Any]) -> list[str]:
    """What keeps a style-library policy (its manifest) from being shipped: [] if it passes."""
    scores = manifest.get("evaluation", {}).get("scores", {})
    problems = []
    completion = _number(scores.get("completion"))
    if not completion >= LIBRARY_GATE["min_completion"]:
        problems.append(f"completion {completion:.2f} < {LIBRARY_GATE['min_completion']:.2f}")
    error = _number(scores.get("style_error"))
    if not error <= LIBRARY_GATE["max_style_error"]:
        problems.append(
            f"style error {error:.3f} > {LIBRARY_GATE['max_style_error']:.3f} (style tolerance)"
        )
    if "within_0.5mm_2deg" in scores:
        held = _number(scores["within_0.5mm_2deg"])
        if not held >= LIBRARY_GATE["min_held_share"]:
            problems.append(
                f"style held within 0.5 mm and 2 deg on {held:.1%} of the steps "
                f"after the first second < {LIBRARY_GATE['min_held_share']:.0%}"
            )
    return problems


def ship_policy(
    manifest: Path,
    destination: Path,
    gate: Callable[[dict[str, Any]], list[str]],
    *,
    force: bool = False,
) -> Path:
    """Ship a trained policy to ``destination`` (a stem in ``policies/trained``).

    A shipped policy is replaced only if the new one passes ``gate`` (its evaluation gate),
    or with ``force``, which keeps the old files beside the new ones
    (``acord.pt.bak-<timestamp>``). Raises :class:`ShipRefused` otherwise.
    """
    old_weights = destination.with_name(destination.name + ".pt")
    old_manifest = destination.with_name(destination.name + ".json")
    if old_weights.exists() or old_manifest.exists():
        problems = gate(json.loads(manifest.read_text(encoding="utf-8")))
        if problems and not force:
            raise ShipRefused(
                f"not shipped: the new policy fails {destination.name}'s evaluation gate "
                f"({'; '.join(problems)}); the shipped {old_manifest.name} is unchanged and the "
                f"new policy is at {manifest}; pass --force to ship it anyway (the old files "
                "are kept beside it)"
            )
        if force:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            for old in (old_weights, old_manifest):
                if old.exists():
                    shutil.copy2(old, old.with_name(f"{old.name}.bak-{stamp}"))
    return copy_policy(manifest, destination)
