"""Writing policies, and the one training-checkpoint scheme (for every trainer).

**Shipped policies** (:func:`save_policy`) are *weights only*: a ``policy.pt`` holding a flat
dict of tensors (``torch.save``) and a ``policy.json`` manifest next to it with everything
needed to rebuild and trust the actor: the architecture, observation and action spaces,
behaviour features, the sha256 of the weights file, how it was trained (command, seed, steps,
wall time), its evaluation scores and package versions. Reading them back (checked before a
tensor is read) is :mod:`acord_bench.policies.serving`'s job, which needs no
stable-baselines3; :func:`load_discriminators` here reads an ACORD policy's W_j for
inspection.

**Training checkpoints** (:func:`save_training_checkpoint`, :func:`load_training_checkpoint`,
:class:`TrainingCheckpointCallback`) are the local files of one user's run, for resuming it:
SB3's model zip and replay buffer, plus, for an ACORD run, the discriminators and the
k-wrapper's generator state, in ``<run_dir>/checkpoint/``. The same scheme serves ACORD
(:class:`~acord_bench.policies.acord_algorithm.Acord`) and plain SAC runs such as a style
library policy (anything shaped like :class:`SacRun`). They use SB3's own (pickle-based)
save/load and are never shipped.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import set_random_seed
from torch import nn

from acord_bench.errors import CheckpointError
from acord_bench.jsonable import to_jsonable
from acord_bench.policies.acord_algorithm import Acord
from acord_bench.policies.acord_evaluation import BehaviorEvaluation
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
from acord_bench.policies.training_phases import finish_phase, start_phase
from acord_bench.provenance import code_versions

__all__ = [
    "TRAINING_KIND",
    "SacRun",
    "TrainingCheckpointCallback",
    "export_actor",
    "has_training_checkpoint",
    "load_discriminators",
    "load_training_checkpoint",
    "refuse_existing_checkpoint",
    "save_policy",
    "save_training_checkpoint",
    "train_resumably",
]

TRAINING_KIND = "acord-bench/training-checkpoint"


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


def _write_atomic(path: Path, write: Any) -> None:
    # Write next to the target and rename, so a crash never leaves half a file under the name.
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)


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
    obs_dim = int(np.prod(model.observation_space.shape))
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
    """
    weights_path, manifest_path = policy_paths(path)
    weights_path.parent.mkdir(parents=True, exist_ok=True)
    acord = source if isinstance(source, Acord) else None
    model: SAC = source.model if acord is not None else source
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
    _write_atomic(weights_path, lambda tmp: torch.save(tensors, tmp))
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
        "versions": code_versions(),
        "extra": dict(extra or {}),
    }
    text = json.dumps(to_jsonable(manifest), indent=2, allow_nan=False)
    _write_atomic(manifest_path, lambda tmp: tmp.write_text(text + "\n"))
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
        discriminators.load_state_dict(tensor_section(
            load_tensors(weights_path), "discriminators."
        ))
    except RuntimeError as error:
        raise CheckpointError(f"{weights_path} does not fit its manifest: {error}") from error
    return discriminators.eval()


# -- training checkpoints ------------------------------------------------------------------

_CHECKPOINT, _PREVIOUS, _INCOMING = "checkpoint", "checkpoint.previous", "checkpoint.incoming"
_SAC_FILES = ("model.zip", "replay_buffer.pkl")
_FILES = (*_SAC_FILES, "discriminators.pt")


class SacRun(Protocol):
    """A plain SAC run that the checkpoint scheme saves and resumes (e.g. a library policy).

    ``evaluations`` is a JSON-able history; ``fingerprint()`` what must match for a resume
    to make sense (set-up and spaces).
    """

    model: SAC
    env: gym.Env
    seed: int | None
    wall_time_s: float
    evaluations: list[dict[str, Any]]

    def fingerprint(self) -> dict[str, Any]: ...


Run = Acord | SacRun


def _files(run: Run) -> tuple[str, ...]:
    return _FILES if isinstance(run, Acord) else _SAC_FILES


def _fingerprint(run: Run) -> dict[str, Any]:
    if not isinstance(run, Acord):
        return dict(run.fingerprint())
    # What must match for a resume to make sense: the behaviour features and the spaces.
    return {
        "features": [[f.name, f.direction] for f in run.features],
        "observation_shape": list(run.env.observation_space.shape),
        "action_shape": list(run.env.action_space.shape),
    }


def _base_rng_state(env: gym.Env) -> dict[str, Any] | None:
    generator = env.unwrapped.np_random
    if not isinstance(generator.bit_generator, np.random.PCG64):
        return None
    return generator.bit_generator.state


def save_training_checkpoint(run: Run, run_dir: str | Path) -> Path:
    """Save everything needed to resume ``run`` into ``<run_dir>/checkpoint/``.

    ``run`` is an :class:`Acord` or a plain :class:`SacRun`. The new checkpoint is written
    beside the old one and swapped in, so an interruption leaves either the old or the new
    checkpoint complete.
    """
    run_dir = Path(run_dir)
    incoming, current, previous = run_dir / _INCOMING, run_dir / _CHECKPOINT, run_dir / _PREVIOUS
    shutil.rmtree(incoming, ignore_errors=True)
    incoming.mkdir(parents=True)
    run.model.save(incoming / "model.zip")
    run.model.save_replay_buffer(incoming / "replay_buffer.pkl")
    state: dict[str, Any] = {
        "kind": TRAINING_KIND,
        "format_version": FORMAT_VERSION,
        "num_timesteps": int(run.model.num_timesteps),
        "seed": run.seed,
        "wall_time_s": run.wall_time_s,
        "fingerprint": _fingerprint(run),
        "base_env_rng": _base_rng_state(run.env),
    }
    if isinstance(run, Acord):
        torch.save(run.discriminators.training_state(), incoming / "discriminators.pt")
        state["wrapper"] = run.env.get_state()
        state["evaluations"] = [e.to_dict() for e in run.evaluations]
    else:
        state["evaluations"] = to_jsonable(list(run.evaluations))
    state["sha256"] = {name: sha256_file(incoming / name) for name in _files(run)}
    (incoming / "state.json").write_text(json.dumps(state, indent=1, allow_nan=False))
    shutil.rmtree(previous, ignore_errors=True)
    if current.exists():
        os.replace(current, previous)
    os.replace(incoming, current)
    shutil.rmtree(previous, ignore_errors=True)
    return current


def has_training_checkpoint(run_dir: str | Path) -> bool:
    run_dir = Path(run_dir)
    return any((run_dir / name / "state.json").is_file() for name in (_CHECKPOINT, _PREVIOUS))


def load_training_checkpoint(run: Run, run_dir: str | Path) -> bool:
    """Restore ``run`` from ``<run_dir>/checkpoint/``; False if there is none.

    Restores the SAC model and optimisers, the replay buffer, the base env's generator, the
    evaluation history and, for an :class:`Acord`, the discriminators and their optimiser
    and the k-wrapper's generator. The episode that was running when the checkpoint was
    written is not resumed: training restarts with a reset.

    :raises CheckpointError: for a damaged checkpoint or one of a different set-up.
    """
    run_dir = Path(run_dir)
    directory = next(
        (run_dir / n for n in (_CHECKPOINT, _PREVIOUS) if (run_dir / n / "state.json").is_file()),
        None,
    )
    if directory is None:
        return False
    try:
        state = json.loads((directory / "state.json").read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise CheckpointError(f"{directory}/state.json is unreadable: {error}") from error
    if not isinstance(state, dict) or state.get("kind") != TRAINING_KIND:
        raise CheckpointError(f"{directory} is not an acord-bench training checkpoint")
    if state.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{directory}: unsupported format {state.get('format_version')!r}")
    if state["fingerprint"] != _fingerprint(run):
        raise CheckpointError(
            f"{directory} was written by a run with a different set-up "
            f"({state['fingerprint']} vs {_fingerprint(run)}); use a fresh run directory"
        )
    for name in _files(run):
        file = directory / name
        if not file.is_file() or sha256_file(file) != state["sha256"].get(name):
            raise CheckpointError(f"{file} is missing or damaged (sha256 mismatch)")
    acord = run if isinstance(run, Acord) else None
    device = acord.discriminators.device if acord is not None else run.model.device
    # seed=None: SB3 would otherwise re-seed the env at the next reset and replay the same
    # terrain and k stream as at the start of the run.
    model = SAC.load(directory / "model.zip", env=run.env, device=device, seed=None)
    model.load_replay_buffer(directory / "replay_buffer.pkl")
    model.seed = state["seed"]
    # Fresh but reproducible global streams for the rest of the run.
    set_random_seed((int(state["seed"] or 0) + int(state["num_timesteps"])) % (2**32))
    if acord is not None:
        acord.replace_model(model)
        try:
            discriminator_state = torch.load(
                directory / "discriminators.pt", map_location=device, weights_only=True
            )
            acord.discriminators.load_training_state(discriminator_state)
        except Exception as error:
            raise CheckpointError(
                f"{directory}/discriminators.pt cannot be loaded: {error}"
            ) from error
        acord.env.set_state(state["wrapper"])
        acord.evaluations = [BehaviorEvaluation.from_dict(e) for e in state["evaluations"]]
    else:
        run.model = model
        run.evaluations = list(state["evaluations"])
    if state.get("base_env_rng") is not None:
        generator = np.random.Generator(np.random.PCG64())
        generator.bit_generator.state = state["base_env_rng"]
        run.env.unwrapped.np_random = generator
    run.wall_time_s = float(state["wall_time_s"])
    return True


class TrainingCheckpointCallback(BaseCallback):
    """Writes a training checkpoint every ``save_freq`` env steps (and at the end of training).

    :param acord: The run to checkpoint (an :class:`Acord` or a :class:`SacRun`).
    :param run_dir: Its run directory.
    :param save_freq: Env steps between checkpoints.
    :param save_on_end: Also save when ``learn`` returns (off when the caller saves anyway).
    """

    def __init__(
        self,
        acord: Run,
        run_dir: str | Path,
        save_freq: int = 50_000,
        save_on_end: bool = True,
    ) -> None:
        super().__init__()
        if save_freq < 1:
            raise ValueError(f"save_freq must be >= 1, got {save_freq}")
        self.acord, self.run_dir, self.save_freq = acord, Path(run_dir), int(save_freq)
        self.save_on_end = save_on_end

    def _on_step(self) -> bool:
        if self.num_timesteps % self.save_freq == 0:
            save_training_checkpoint(self.acord, self.run_dir)
        return True

    def _on_training_end(self) -> None:
        if self.save_on_end:
            save_training_checkpoint(self.acord, self.run_dir)


def refuse_existing_checkpoint(out_dir: Path, resume: bool) -> None:
    """Raise unless ``out_dir`` is free for a new run (or ``resume`` asks to continue it)."""
    if not resume and has_training_checkpoint(out_dir):
        raise CheckpointError(
            f"{out_dir} already holds a training checkpoint: pass --resume (resume=True) to "
            "continue it, or choose another directory"
        )


def train_resumably(acord: Any, out_dir: Path, steps: int, *, resume: bool,
                    checkpoint_every: int, progress_bar: bool, tb_log_name: str,
                    command: str | None, training_options: Mapping[str, Any],
                    fine_tune: bool = False, option_defaults: Mapping[str, Any] | None = None
                    ) -> tuple[Any, list[dict[str, Any]]]:
    """Train ``acord`` to ``steps`` env steps in all, resuming ``out_dir``'s checkpoint when
    asked; checkpoint every ``checkpoint_every`` steps and once more after a final
    evaluation. Return that evaluation (a ``BehaviorEvaluation``) and the run's phases
    (:mod:`~acord_bench.policies.training_phases`: which command trained which steps;
    ``fine_tune`` lets a resume change ``training_options``)."""
    resumed = resume and load_training_checkpoint(acord, out_dir)
    start_phase(out_dir, int(acord.num_timesteps), command=command,
                training_options=dict(training_options), fine_tune=fine_tune,
                defaults=option_defaults)
    remaining = steps - acord.num_timesteps
    if remaining > 0:
        acord.learn(
            remaining,
            # The final checkpoint is written below, after the final evaluation.
            callback=TrainingCheckpointCallback(acord, out_dir, checkpoint_every,
                                                save_on_end=False),
            progress_bar=progress_bar,
            reset_num_timesteps=not resumed,
            tb_log_name=tb_log_name,
        )
    if not acord.evaluations or acord.evaluations[-1].timesteps != acord.num_timesteps:
        acord.evaluate()
    save_training_checkpoint(acord, out_dir)
    return acord.evaluations[-1], finish_phase(out_dir, int(acord.num_timesteps))
