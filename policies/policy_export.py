"""Writing a shipped policy: the actor's weights (``policy.pt``, a flat dict of tensors) and its
``policy.json`` manifest (:func:`save_policy`), and reading an ACORD policy's discriminators
back for inspection (:func:`load_discriminators`). Reading a shipped policy to serve it is
:mod:`acord_bench.policies.serving`'s job; the format is described in
:mod:`acord_bench.policies.checkpoint`."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from torch import nn

from acord_bench.errors import CheckpointError
from acord_bench.jsonable import to_jsonable
from acord_bench.outputs import write_atomic, write_text_atomic
from acord_bench.policies.acord_algorithm import Acord
from acord_bench.policies.discriminator import DiscriminatorSet
from acord_bench.policies.serving import (
    ACTIVATIONS,
    FORMAT_VERSION,
    POLICY_KIND,
    DeterministicActor,
    load_tensors,
    policy_paths,
    read_manifest,
    sha256_file,
    tensor_section,
)
from acord_bench.provenance import Provenance, capture_provenance


def _json_numbers(values: np.ndarray) -> list[float | str]:
    # JSON has no infinity; unbounded Box sides are common (BipedalWalker), so spell them.
    return [float(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf") for v in values.flat]


def _box_to_json(space: spaces.Space) -> dict[str, Any]:
    if not isinstance(space, spaces.Box):
        raise CheckpointError(f"only Box spaces can be exported, got {space}")
    return {
        "type": "Box",
        "shape": list(space.shape),
        "dtype": str(space.dtype),
        "low": _json_numbers(space.low),
        "high": _json_numbers(space.high),
    }


def export_actor(model: SAC) -> DeterministicActor:
    """Copy the deterministic part of an SB3 SAC MLP actor into a :class:`DeterministicActor`."""
    actor = model.policy.actor
    if model.use_sde:
        raise CheckpointError("exporting a gSDE actor is not supported")
    if not isinstance(actor.mu, nn.Linear):
        raise CheckpointError("only SAC actors with a plain linear mean head can be exported")
    if not isinstance(model.action_space, spaces.Box):
        raise CheckpointError("only Box action spaces can be exported")
    names = {cls_: name for name, cls_ in ACTIVATIONS.items()}
    if actor.activation_fn not in names:
        raise CheckpointError(f"cannot export activation {actor.activation_fn}")
    shape = model.observation_space.shape
    if shape is None:
        raise CheckpointError("only observation spaces with a shape can be exported")
    obs_dim = int(np.prod(shape))
    exported = DeterministicActor(
        obs_dim,
        int(np.prod(model.action_space.shape)),
        actor.net_arch,
        names[actor.activation_fn],
        model.action_space.low,
        model.action_space.high,
    )
    linear = [layer for layer in actor.latent_pi if isinstance(layer, nn.Linear)]
    ours = [layer for layer in exported.latent if isinstance(layer, nn.Linear)]
    with torch.no_grad():
        for source, target in zip([*linear, actor.mu], [*ours, exported.mu], strict=True):
            target.weight.copy_(source.weight.detach().cpu())
            target.bias.copy_(source.bias.detach().cpu())
    return exported.eval()


def save_policy(
    source: Acord | SAC,
    path: str | Path,
    *,
    command: str | None = None,
    seed: int | None = None,
    scores: Mapping[str, Any] | None = None,
    wall_time_s: float | None = None,
    extra: Mapping[str, Any] | None = None,
    phases: list[dict[str, Any]] | None = None,
    provenance: Provenance | None = None,
) -> Path:
    """Write ``<path>.pt`` (weights only) and ``<path>.json`` (manifest); return the manifest path.

    :param source: A trained :class:`~acord_bench.policies.acord.Acord` (its discriminators,
        features and evaluations are saved too) or a plain SB3 ``SAC`` model.
    :param path: ``dir/name``, ``dir/name.pt`` or ``dir/name.json``.
    :param command: The command that trained it, to rerun.
    :param seed: The training seed (default: the Acord's or model's seed).
    :param scores: Extra evaluation scores to record (JSON-able).
    :param wall_time_s: Training wall time (default: the Acord's accumulated time).
    :param extra: Anything else JSON-able to store under ``"extra"``.
    :param phases: Which command trained which steps
        (:mod:`~acord_bench.policies.training_phases`); recorded under ``training``.
    :param provenance: The code that trained it, as
        :func:`~acord_bench.provenance.capture_provenance` found it when training started
        (recorded under ``versions``); the training functions pass theirs. Default: the code
        now, for a model trained some other way.
    """
    provenance = capture_provenance() if provenance is None else provenance
    weights_path, manifest_path = policy_paths(path)
    weights_path.parent.mkdir(parents=True, exist_ok=True)
    acord: Acord | None = None
    if isinstance(source, Acord):
        acord, model = source, source.model
    else:
        model = source
    actor = export_actor(model)
    tensors = {f"actor.{key}": value.cpu().clone() for key, value in actor.state_dict().items()}
    architecture: dict[str, Any] = {"actor": actor.architecture()}
    behaviour: dict[str, Any] = {}
    if acord is not None:
        for key, value in acord.discriminators.state_dict().items():
            tensors[f"discriminators.{key}"] = value.detach().cpu().clone()
        architecture["discriminators"] = acord.discriminators.architecture()
        m = len(acord.features)
        behaviour = {
            "features": [f.to_dict() for f in acord.features],
            # k sits at the end of the observation, in feature order.
            "k_slice": [actor.obs_dim - m, actor.obs_dim],
            "config": acord.config(),
        }
    # Whole or not at all, so a crash never leaves half a file under the name. Saved into an
    # open file, torch names the archive inside it "archive" (saved to a path, it would name
    # it after the file).
    write_atomic(weights_path, lambda fh: torch.save(tensors, fh))
    evaluations = [e.to_dict() for e in acord.evaluations] if acord is not None else []
    manifest = {
        "kind": POLICY_KIND,
        "format_version": FORMAT_VERSION,
        "algorithm": "acord-sac" if acord is not None else "sac",
        "weights": {"file": weights_path.name, "sha256": sha256_file(weights_path)},
        "architecture": architecture,
        "observation_space": _box_to_json(model.observation_space),
        "action_space": _box_to_json(model.action_space),
        "behavior": behaviour,
        "training": {
            "command": command,
            "seed": seed if seed is not None else model.seed,
            "steps": int(model.num_timesteps),
            "wall_time_s": (
                wall_time_s
                if wall_time_s is not None
                else (acord.wall_time_s if acord is not None else None)
            ),
            "created_unix": time.time(),
            **({"phases": phases} if phases else {}),
        },
        "evaluation": {"history": evaluations, "scores": dict(scores or {})},
        "versions": dict(provenance.versions),
        "extra": dict(extra or {}),
    }
    text = json.dumps(to_jsonable(manifest), indent=2, allow_nan=False)
    write_text_atomic(manifest_path, text + "\n")
    return manifest_path


def load_discriminators(path: str | Path) -> DiscriminatorSet:
    """The learned discriminators W_j of a shipped ACORD policy (for inspecting its maps)."""
    manifest, weights_path = read_manifest(path)
    spec = manifest.get("architecture", {}).get("discriminators")
    if spec is None:
        raise CheckpointError(f"{path} is not an ACORD policy: it has no discriminators")
    discriminators = DiscriminatorSet(
        ranges=[tuple(r) for r in spec["ranges"]],
        directions=spec["directions"],
        hidden_sizes=spec["hidden_sizes"],
        range_eps=spec["range_eps"],
    )
    try:
        discriminators.load_state_dict(
            tensor_section(load_tensors(weights_path), "discriminators.")
        )
    except RuntimeError as error:
        raise CheckpointError(f"{weights_path} does not fit its manifest: {error}") from error
    return discriminators.eval()
