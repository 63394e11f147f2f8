"""Serving shipped policies: find them, check them, and run their actors. No training code.

What the controllers need at run time, and nothing that pulls in a training library
(stable-baselines3 is never imported here, nor by anything this imports):

* where the shipped policies live (:func:`shipped_policy_path`, ``policies/trained/``) and
  their names (:data:`ACORD_POLICY_NAME`, :func:`library_policy_name`);
* the manifest format (:data:`POLICY_KIND`, :data:`FORMAT_VERSION`) and its checks
  (:func:`read_manifest`: kind, version, sha256 of the weights, before any tensor is read);
  anything missing, corrupt or tampered with raises :class:`~acord_bench.errors.CheckpointError`;
* the painting observation scaling (:func:`observation_scale`, :func:`scale_observation`,
  and :func:`policy_observation_scale`, the scale a manifest records);
* the actor's forward pass (:class:`DeterministicActor`, loaded by :func:`load_policy`).

Writing policies (``save_policy``) and training checkpoints live in
:mod:`acord_bench.policies.checkpoint`.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from torch import nn
from torch.nn import functional as F

from acord_bench.errors import CheckpointError
from acord_bench.scenarios.env import observation_layout

__all__ = [
    "ACORD_PAPER_POLICY_NAME",
    "ACORD_POLICY_NAME",
    "ACTIVATIONS",
    "FORMAT_VERSION",
    "LOOKAHEAD",
    "POLICY_KIND",
    "DeterministicActor",
    "acord_policy_name",
    "library_policy_name",
    "load_painting_policy",
    "load_policy",
    "load_tensors",
    "observation_scale",
    "policy_observation_scale",
    "policy_paths",
    "read_manifest",
    "scale_observation",
    "sha256_file",
    "shipped_policy_path",
    "tensor_section",
]

POLICY_KIND = "acord-bench/policy"
FORMAT_VERSION = 1

#: The shipped ACORD policy's name in ``policies/trained/`` (the ``open`` protocol).
ACORD_POLICY_NAME = "acord"
#: The ``paper`` protocol's ACORD policy (trained to command press and pitch only).
ACORD_PAPER_POLICY_NAME = "acord-paper"
#: Waypoints ahead in the painting policies' observation.
LOOKAHEAD = 2

#: Hidden activations an exported actor may use, by manifest name.
ACTIVATIONS: dict[str, type[nn.Module]] = {
    "relu": nn.ReLU,
    "tanh": nn.Tanh,
    "elu": nn.ELU,
    "leaky_relu": nn.LeakyReLU,
    "silu": nn.SiLU,
    "gelu": nn.GELU,
}


# -- where the shipped policies are -----------------------------------------------------------


def shipped_policy_path(name: str) -> Path:
    """``policies/trained/<name>`` (no suffix) inside the installed package."""
    return Path(str(resources.files("acord_bench.policies").joinpath("trained", name)))


def acord_policy_name(protocol: str = "open") -> str:
    """The shipped ACORD policy for a protocol: ``acord-paper`` under ``paper``, else
    ``acord``."""
    return ACORD_PAPER_POLICY_NAME if protocol == "paper" else ACORD_POLICY_NAME


def library_policy_name(style: str, protocol: str = "open") -> str:
    """``library-paper-<style>`` under ``paper``, ``library-<style>`` under ``open``."""
    return f"library-paper-{style}" if protocol == "paper" else f"library-{style}"


def policy_paths(path: str | Path) -> tuple[Path, Path]:
    """(weights, manifest) for ``x.pt``, ``x.json`` or ``x``."""
    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".pt", ".json") else path
    return stem.with_name(stem.name + ".pt"), stem.with_name(stem.name + ".json")


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _box_from_json(data: Mapping[str, Any]) -> spaces.Box:
    shape = tuple(int(n) for n in data["shape"])
    low = np.array([float(v) for v in data["low"]], dtype=data["dtype"]).reshape(shape)
    high = np.array([float(v) for v in data["high"]], dtype=data["dtype"]).reshape(shape)
    return spaces.Box(low=low, high=high, shape=shape, dtype=data["dtype"])


# -- observation scaling ------------------------------------------------------------------


def observation_scale(lookahead: int = LOOKAHEAD) -> np.ndarray:
    """Per-entry factors that bring the painting observation to order-one numbers.

    Tip height and waypoint offsets are millimetres that matter; velocities are a few cm/s.
    """
    layout = observation_layout(lookahead)
    scale = np.ones(layout["progress"].stop, dtype=np.float32)
    scale[layout["tip_position"]] = [1.0, 1.0, 100.0]  # height: 1 cm -> 1
    scale[layout["tip_velocity"]] = [10.0, 10.0, 50.0]
    scale[layout["waypoints"]] = 50.0  # 2 cm -> 1
    return scale


def scale_observation(obs: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """The network input for a raw :class:`PaintingEnv` observation."""
    factors = observation_scale() if scale is None else scale
    return (np.asarray(obs, dtype=np.float32) * factors).astype(np.float32)


# -- the actor ------------------------------------------------------------------------------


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
        if activation not in ACTIVATIONS:
            known = sorted(ACTIVATIONS)
            raise CheckpointError(f"unknown activation {activation!r}; known: {known}")
        layers: list[nn.Module] = []
        width = obs_dim
        for size in hidden_sizes:
            layers += [nn.Linear(width, int(size)), ACTIVATIONS[activation]()]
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
        self._plain: tuple[Any, ...] | None = None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        squashed = torch.tanh(self.mu(self.latent(obs)))
        return self.action_low + (0.5 * (squashed + 1.0) * (self.action_high - self.action_low))

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action(s) for one observation (obs_dim,) or a batch (B, obs_dim), as numpy.

        The same operations as :meth:`forward`, bit for bit, on detached views of the
        weights: without the module call and autograd machinery a step's action costs
        about half as much (a sweep calls this once per control step)."""
        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        if self._plain is None or self._plain[0] is not self.mu.weight:
            self._plain = self._detached()
        _, layers, mu_w, mu_b, low, span = self._plain
        h = torch.as_tensor(x.reshape(1, -1) if single else x, device=low.device)
        for weight, bias, activation in layers:
            h = F.linear(h, weight, bias)
            h = activation(h)
        squashed = F.linear(h, mu_w, mu_b).tanh_()
        action = (low + (0.5 * (squashed + 1.0) * span)).cpu().numpy()
        return action[0] if single else action

    def _detached(self) -> tuple[Any, ...]:
        # Detached views share the parameters' storage, so a later load_state_dict (an
        # in-place copy) shows through; a .to() makes new parameters and a new cache.
        layers = []
        modules = list(self.latent)
        for linear, activation in zip(modules[::2], modules[1::2], strict=True):
            assert isinstance(linear, nn.Linear)
            act = (torch.Tensor.relu_ if isinstance(activation, nn.ReLU)
                   else activation)
            layers.append((linear.weight.detach(), linear.bias.detach(), act))
        low = self.action_low.detach()
        span = (self.action_high - self.action_low).detach()
        return (self.mu.weight, layers, self.mu.weight.detach(), self.mu.bias.detach(), low,
                span)

    def architecture(self) -> dict[str, Any]:
        return {
            "type": "sb3-sac-mlp-deterministic",
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "hidden_sizes": list(self.hidden_sizes),
            "activation": self.activation,
        }


# -- reading and checking a shipped policy ------------------------------------------------


def read_manifest(path: str | Path, kind: str = POLICY_KIND) -> tuple[dict[str, Any], Path]:
    """Read and check a manifest; return it and the path of its weights file.

    Raises :class:`CheckpointError` for a missing or unreadable manifest, the wrong kind or
    format version, and a weights file that is missing or whose sha256 does not match.
    """
    _, manifest_path = policy_paths(path)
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


def load_tensors(weights_path: Path) -> dict[str, torch.Tensor]:
    try:
        tensors = torch.load(weights_path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many types for a bad file
        raise CheckpointError(f"cannot read weights file {weights_path}: {error}") from error
    if not isinstance(tensors, dict):
        raise CheckpointError(f"{weights_path} does not hold a dict of tensors")
    return tensors


def tensor_section(tensors: Mapping[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {key[len(prefix) :]: value for key, value in tensors.items() if key.startswith(prefix)}


def load_policy(path: str | Path, device: str | torch.device = "cpu") -> DeterministicActor:
    """Load a shipped policy as a :class:`DeterministicActor` (verified before reading).

    :param path: ``name``, ``name.pt`` or ``name.json``.
    :raises CheckpointError: missing, truncated, corrupt, tampered or wrong-kind files.
    """
    manifest, weights_path = read_manifest(path)
    key = (str(weights_path.resolve()), str(manifest["weights"]["sha256"]), str(device))
    cached = _LOADED.get(key)
    if cached is not None and cached.manifest == manifest:
        return cached
    actor = _build_actor(path, manifest, weights_path).to(device).eval()
    if len(_LOADED) >= _LOADED_MAX:
        _LOADED.pop(next(iter(_LOADED)))
    _LOADED[key] = actor
    return actor


#: Actors already loaded in this process, by weights file, verified sha256 and device: a
#: sweep worker builds its controllers afresh for every episode, and reading the weights
#: again (torch.load) cost more than the rest of the construction. The files are still
#: checked against their manifests at every load; serving only ever calls ``act``.
_LOADED: dict[tuple[str, str, str], DeterministicActor] = {}
_LOADED_MAX = 32


def _build_actor(path: str | Path, manifest: dict[str, Any],
                 weights_path: Path) -> DeterministicActor:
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
        actor.load_state_dict(tensor_section(load_tensors(weights_path), "actor."))
    except RuntimeError as error:
        raise CheckpointError(f"{weights_path} does not fit its manifest: {error}") from error
    actor.manifest = manifest
    actor.observation_space = observation_space
    actor.action_space = action_space
    return actor


# -- painting policies, as the controllers load them ----------------------------------------


def policy_observation_scale(actor: DeterministicActor, base_dim: int) -> np.ndarray:
    """The observation scale a shipped painting policy was trained with (from its manifest)."""
    extra = actor.manifest.get("extra", {})
    scale = extra.get("observation_scale")
    if scale is None or len(scale) != base_dim:
        raise CheckpointError(
            f"policy manifest lacks an observation_scale of {base_dim} entries: it was not "
            "written by acord-bench's painting training"
        )
    return np.asarray(scale, dtype=np.float32)


def policy_fingerprint(path: str | Path | None, default_name: str) -> str:
    """The sha256 of a painting policy's weights (checked against its manifest); ``None``
    means the shipped one. Raises :class:`CheckpointError` like :func:`read_manifest`."""
    manifest, _ = read_manifest(shipped_policy_path(default_name) if path is None else path)
    return str(manifest["weights"]["sha256"])


def load_painting_policy(path: str | Path | None, default_name: str) -> DeterministicActor:
    """Load (and sha256-check) a painting policy; ``None`` means the shipped one."""
    return load_policy(shipped_policy_path(default_name) if path is None else path)
