"""Saving and loading ACORD policies.

Two kinds of file, for two purposes:

**Shipped policies** (:func:`save_policy`, :func:`load_policy`) are *weights only*: a
``policy.pt`` holding a flat dict of tensors (``torch.save``; read back with
``torch.load(..., weights_only=True)``, so loading never runs pickled code) and a
``policy.json`` manifest next to it with everything needed to rebuild and trust the actor: the
architecture, observation and action spaces, behaviour features, the sha256 of the weights file,
how it was trained (command, seed, steps, wall time), its evaluation scores and package
versions. :func:`load_policy` checks the manifest's kind and the sha256 *before* it reads a
tensor, and returns a small :class:`DeterministicActor` (observation -> action) that needs no
stable-baselines3 zip.

**Training checkpoints** (:func:`save_training_checkpoint`, :func:`load_training_checkpoint`,
:class:`TrainingCheckpointCallback`) are the local files of one user's run, for resuming it:
SB3's model zip, the replay buffer, the discriminators and the k-wrapper's generator state, in
``<run_dir>/checkpoint/``. They use SB3's own (pickle-based) save/load and are never shipped.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import set_random_seed
from torch import nn

from acord_bench.errors import CheckpointError
from acord_bench.jsonable import to_jsonable
from acord_bench.policies.acord import Acord, BehaviorEvaluation
from acord_bench.policies.discriminator import DiscriminatorSet
from acord_bench.provenance import code_versions

__all__ = [
    "FORMAT_VERSION",
    "POLICY_KIND",
    "TRAINING_KIND",
    "DeterministicActor",
    "TrainingCheckpointCallback",
    "has_training_checkpoint",
    "load_discriminators",
    "load_policy",
    "load_training_checkpoint",
    "read_manifest",
    "save_policy",
    "save_training_checkpoint",
    "sha256_file",
]

POLICY_KIND = "acord-bench/policy"
TRAINING_KIND = "acord-bench/training-checkpoint"
FORMAT_VERSION = 1

_ACTIVATIONS: dict[str, type[nn.Module]] = {
    "relu": nn.ReLU,
    "tanh": nn.Tanh,
    "elu": nn.ELU,
    "leaky_relu": nn.LeakyReLU,
    "silu": nn.SiLU,
    "gelu": nn.GELU,
}


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()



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


def _box_from_json(data: Mapping[str, Any]) -> spaces.Box:
    shape = tuple(int(n) for n in data["shape"])
    low = np.array([float(v) for v in data["low"]], dtype=data["dtype"]).reshape(shape)
    high = np.array([float(v) for v in data["high"]], dtype=data["dtype"]).reshape(shape)
    return spaces.Box(low=low, high=high, shape=shape, dtype=data["dtype"])


def _write_atomic(path: Path, write: Any) -> None:
    # Write next to the target and rename, so a crash never leaves half a file under the name.
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)


class DeterministicActor(nn.Module):
    """SB3's SAC actor, deterministic: ``obs -> low + (tanh(mu(mlp(obs))) + 1) / 2 * span``.

    Built from a manifest's ``architecture["actor"]``; it reproduces
    ``SAC.predict(obs, deterministic=True)`` for an MLP policy. ``manifest`` holds the whole
    manifest once loaded; ``observation_space`` and ``action_space`` are rebuilt Box spaces.

    :param obs_dim: Observation size (base observation plus k).
    :param action_dim: Action size.
    :param hidden_sizes: Widths of the hidden layers.
    :param activation: Name of the hidden activation (SB3's SAC default: ``relu``).
    :param action_low: Lower bounds of the action space.
    :param action_high: Upper bounds of the action space.
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        hidden_sizes: Sequence[int] = (256, 256),
        activation: str = "relu",
        action_low: Sequence[float] | np.ndarray | None = None,
        action_high: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        super().__init__()
        if activation not in _ACTIVATIONS:
            known = sorted(_ACTIVATIONS)
            raise CheckpointError(f"unknown activation {activation!r}; known: {known}")
        layers: list[nn.Module] = []
        width = obs_dim
        for size in hidden_sizes:
            layers += [nn.Linear(width, int(size)), _ACTIVATIONS[activation]()]
            width = int(size)
        self.latent = nn.Sequential(*layers)
        self.mu = nn.Linear(width, action_dim)
        low = -np.ones(action_dim) if action_low is None else np.asarray(action_low)
        high = np.ones(action_dim) if action_high is None else np.asarray(action_high)
        self.register_buffer("action_low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("action_high", torch.as_tensor(high, dtype=torch.float32))
        self.obs_dim, self.action_dim = int(obs_dim), int(action_dim)
        self.hidden_sizes, self.activation = tuple(int(h) for h in hidden_sizes), activation
        self.manifest: dict[str, Any] = {}
        self.observation_space: spaces.Box | None = None
        self.action_space: spaces.Box | None = None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        squashed = torch.tanh(self.mu(self.latent(obs)))
        return self.action_low + (0.5 * (squashed + 1.0) * (self.action_high - self.action_low))

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action(s) for one observation (obs_dim,) or a batch (B, obs_dim), as numpy."""
        tensor = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.action_low.device)
        single = tensor.ndim == 1
        action = self(tensor.unsqueeze(0) if single else tensor).cpu().numpy()
        return action[0] if single else action

    def architecture(self) -> dict[str, Any]:
        return {
            "type": "sb3-sac-mlp-deterministic",
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "hidden_sizes": list(self.hidden_sizes),
            "activation": self.activation,
        }

    @classmethod
    def from_sb3(cls, model: SAC) -> DeterministicActor:
        """Copy the deterministic part of an SB3 SAC MLP actor."""
        actor = model.policy.actor
        if model.use_sde:
            raise CheckpointError("exporting a gSDE actor is not supported")
        if not isinstance(actor.mu, nn.Linear):
            raise CheckpointError("only SAC actors with a plain linear mean head can be exported")
        if not isinstance(model.action_space, spaces.Box):
            raise CheckpointError("only Box action spaces can be exported")
        names = {cls_: name for name, cls_ in _ACTIVATIONS.items()}
        if actor.activation_fn not in names:
            raise CheckpointError(f"cannot export activation {actor.activation_fn}")
        obs_dim = int(np.prod(model.observation_space.shape))
        exported = cls(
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


def _paths(path: str | Path) -> tuple[Path, Path]:
    """(weights, manifest) for ``x.pt``, ``x.json`` or ``x``."""
    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".pt", ".json") else path
    return stem.with_name(stem.name + ".pt"), stem.with_name(stem.name + ".json")


def save_policy(
    source: Acord | SAC,
    path: str | Path,
    *,
    command: str | None = None,
    seed: int | None = None,
    scores: Mapping[str, Any] | None = None,
    wall_time_s: float | None = None,
    extra: Mapping[str, Any] | None = None,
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
    """
    weights_path, manifest_path = _paths(path)
    weights_path.parent.mkdir(parents=True, exist_ok=True)
    acord = source if isinstance(source, Acord) else None
    model: SAC = source.model if acord is not None else source
    actor = DeterministicActor.from_sb3(model)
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
        },
        "evaluation": {"history": evaluations, "scores": dict(scores or {})},
        "versions": code_versions(),
        "extra": dict(extra or {}),
    }
    text = json.dumps(to_jsonable(manifest), indent=2, allow_nan=False)
    _write_atomic(manifest_path, lambda tmp: tmp.write_text(text + "\n"))
    return manifest_path



def read_manifest(path: str | Path, kind: str = POLICY_KIND) -> tuple[dict[str, Any], Path]:
    """Read and check a manifest; return it and the path of its weights file.

    Raises :class:`CheckpointError` for a missing or unreadable manifest, the wrong kind or
    format version, and a weights file that is missing or whose sha256 does not match.
    """
    _, manifest_path = _paths(path)
    if not manifest_path.is_file():
        raise CheckpointError(
            f"policy manifest {manifest_path} not found (a policy is a .pt file with a .json "
            "manifest of the same name next to it)"
        )
    try:
        manifest = json.loads(manifest_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(
            f"policy manifest {manifest_path} is unreadable (truncated or corrupt?): {error}"
        ) from error
    if not isinstance(manifest, dict) or manifest.get("kind") != kind:
        found = manifest.get("kind") if isinstance(manifest, dict) else type(manifest).__name__
        raise CheckpointError(f"{manifest_path} is a manifest of kind {found!r}, not {kind!r}")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{manifest_path} has format version {manifest.get('format_version')!r}; this "
            f"acord-bench reads version {FORMAT_VERSION}"
        )
    try:
        weights_path = manifest_path.with_name(manifest["weights"]["file"])
        expected = manifest["weights"]["sha256"]
    except (KeyError, TypeError) as error:
        raise CheckpointError(f"{manifest_path} lacks its weights entry: {error}") from error
    if not weights_path.is_file():
        raise CheckpointError(f"weights file {weights_path} (named in {manifest_path}) not found")
    actual = sha256_file(weights_path)
    if actual != expected:
        raise CheckpointError(
            f"weights file {weights_path} does not match its manifest (sha256 {actual[:12]}..., "
            f"expected {str(expected)[:12]}...): it was modified, truncated or replaced; "
            "refusing to load it"
        )
    return manifest, weights_path


def _load_tensors(weights_path: Path) -> dict[str, torch.Tensor]:
    try:
        tensors = torch.load(weights_path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many types for a bad file
        raise CheckpointError(f"cannot read weights file {weights_path}: {error}") from error
    if not isinstance(tensors, dict):
        raise CheckpointError(f"{weights_path} does not hold a dict of tensors")
    return tensors


def _section(tensors: Mapping[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {key[len(prefix) :]: value for key, value in tensors.items() if key.startswith(prefix)}


def load_policy(path: str | Path, device: str | torch.device = "cpu") -> DeterministicActor:
    """Load a shipped policy as a :class:`DeterministicActor` (verified before reading).

    :param path: ``name``, ``name.pt`` or ``name.json``.
    :raises CheckpointError: missing, truncated, corrupt, tampered or wrong-kind files.
    """
    manifest, weights_path = read_manifest(path)
    try:
        spec = manifest["architecture"]["actor"]
        action_space = _box_from_json(manifest["action_space"])
        observation_space = _box_from_json(manifest["observation_space"])
        actor = DeterministicActor(
            int(spec["obs_dim"]),
            int(spec["action_dim"]),
            spec["hidden_sizes"],
            spec["activation"],
            action_space.low,
            action_space.high,
        )
    except (KeyError, TypeError, ValueError) as error:
        raise CheckpointError(f"{path}: manifest architecture is incomplete: {error}") from error
    try:
        actor.load_state_dict(_section(_load_tensors(weights_path), "actor."))
    except RuntimeError as error:
        raise CheckpointError(f"{weights_path} does not fit its manifest: {error}") from error
    actor.manifest = manifest
    actor.observation_space = observation_space
    actor.action_space = action_space
    return actor.to(device).eval()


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
        discriminators.load_state_dict(_section(_load_tensors(weights_path), "discriminators."))
    except RuntimeError as error:
        raise CheckpointError(f"{weights_path} does not fit its manifest: {error}") from error
    return discriminators.eval()


# -- training checkpoints ------------------------------------------------------------------

_CHECKPOINT, _PREVIOUS, _INCOMING = "checkpoint", "checkpoint.previous", "checkpoint.incoming"
_FILES = ("model.zip", "replay_buffer.pkl", "discriminators.pt")


def _fingerprint(acord: Acord) -> dict[str, Any]:
    # What must match for a resume to make sense: the behaviour features and the spaces.
    return {
        "features": [[f.name, f.direction] for f in acord.features],
        "observation_shape": list(acord.env.observation_space.shape),
        "action_shape": list(acord.env.action_space.shape),
    }


def _base_rng_state(acord: Acord) -> dict[str, Any] | None:
    generator = acord.env.unwrapped.np_random
    if not isinstance(generator.bit_generator, np.random.PCG64):
        return None
    return generator.bit_generator.state


def save_training_checkpoint(acord: Acord, run_dir: str | Path) -> Path:
    """Save everything needed to resume ``acord`` into ``<run_dir>/checkpoint/``.

    The new checkpoint is written beside the old one and swapped in, so an interruption
    leaves either the old or the new checkpoint complete.
    """
    run_dir = Path(run_dir)
    incoming, current, previous = run_dir / _INCOMING, run_dir / _CHECKPOINT, run_dir / _PREVIOUS
    shutil.rmtree(incoming, ignore_errors=True)
    incoming.mkdir(parents=True)
    acord.model.save(incoming / "model.zip")
    acord.model.save_replay_buffer(incoming / "replay_buffer.pkl")
    torch.save(acord.discriminators.training_state(), incoming / "discriminators.pt")
    state = {
        "kind": TRAINING_KIND,
        "format_version": FORMAT_VERSION,
        "num_timesteps": acord.num_timesteps,
        "seed": acord.seed,
        "wall_time_s": acord.wall_time_s,
        "fingerprint": _fingerprint(acord),
        "wrapper": acord.env.get_state(),
        "base_env_rng": _base_rng_state(acord),
        "evaluations": [e.to_dict() for e in acord.evaluations],
        "sha256": {name: sha256_file(incoming / name) for name in _FILES},
    }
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


def load_training_checkpoint(acord: Acord, run_dir: str | Path) -> bool:
    """Restore ``acord`` from ``<run_dir>/checkpoint/``; False if there is none.

    Restores the SAC model and optimisers, the replay buffer, the discriminators and their
    optimiser, the k-wrapper's generator and the evaluation history. The episode that was
    running when the checkpoint was written is not resumed: training restarts with a reset.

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
    if state["fingerprint"] != _fingerprint(acord):
        raise CheckpointError(
            f"{directory} was written by a run with a different set-up "
            f"({state['fingerprint']} vs {_fingerprint(acord)}); use a fresh run directory"
        )
    for name in _FILES:
        file = directory / name
        if not file.is_file() or sha256_file(file) != state["sha256"][name]:
            raise CheckpointError(f"{file} is missing or damaged (sha256 mismatch)")
    device = acord.discriminators.device
    # seed=None: SB3 would otherwise re-seed the env at the next reset and replay the same
    # terrain and k stream as at the start of the run.
    model = SAC.load(directory / "model.zip", env=acord.env, device=device, seed=None)
    model.load_replay_buffer(directory / "replay_buffer.pkl")
    model.seed = state["seed"]
    # Fresh but reproducible global streams for the rest of the run.
    set_random_seed((int(state["seed"] or 0) + int(state["num_timesteps"])) % (2**32))
    acord.replace_model(model)
    try:
        discriminator_state = torch.load(
            directory / "discriminators.pt", map_location=device, weights_only=True
        )
        acord.discriminators.load_training_state(discriminator_state)
    except Exception as error:
        raise CheckpointError(f"{directory}/discriminators.pt cannot be loaded: {error}") from error
    acord.env.set_state(state["wrapper"])
    if state.get("base_env_rng") is not None:
        generator = np.random.Generator(np.random.PCG64())
        generator.bit_generator.state = state["base_env_rng"]
        acord.env.unwrapped.np_random = generator
    acord.evaluations = [BehaviorEvaluation.from_dict(e) for e in state["evaluations"]]
    acord.wall_time_s = float(state["wall_time_s"])
    return True


class TrainingCheckpointCallback(BaseCallback):
    """Writes a training checkpoint every ``save_freq`` env steps (and at the end of training).

    :param acord: The run to checkpoint.
    :param run_dir: Its run directory.
    :param save_freq: Env steps between checkpoints.
    :param save_on_end: Also save when ``learn`` returns (off when the caller saves anyway).
    """

    def __init__(
        self,
        acord: Acord,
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
                    checkpoint_every: int, progress_bar: bool, tb_log_name: str) -> Any:
    """Train ``acord`` to ``steps`` env steps in all, resuming ``out_dir``'s checkpoint when
    asked; checkpoint every ``checkpoint_every`` steps and once more after a final
    evaluation, which it returns (a ``BehaviorEvaluation``)."""
    resumed = resume and load_training_checkpoint(acord, out_dir)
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
    return acord.evaluations[-1]
