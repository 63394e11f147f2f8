"""The actor of a shipped policy and its loading: the one part of serving that needs torch.

:mod:`acord_bench.policies.serving` finds and checks policies without torch (a sweep's
parent process plans and fingerprints every learned controller without importing it) and
comes here to load one.
"""

from __future__ import annotations

import os
import pickle
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from torch import nn
from torch.nn import functional as F

from acord_bench.errors import CheckpointError
from acord_bench.policies.manifest import _box_from_json, read_manifest

#: Hidden activations an exported actor may use, by manifest name.
ACTIVATIONS: dict[str, type[nn.Module]] = {
    "relu": nn.ReLU,
    "tanh": nn.Tanh,
    "elu": nn.ELU,
    "leaky_relu": nn.LeakyReLU,
    "silu": nn.SiLU,
    "gelu": nn.GELU,
}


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
            act = torch.Tensor.relu_ if isinstance(activation, nn.ReLU) else activation
            layers.append((linear.weight.detach(), linear.bias.detach(), act))
        low = self.action_low.detach()
        span = (self.action_high - self.action_low).detach()
        return (self.mu.weight, layers, self.mu.weight.detach(), self.mu.bias.detach(), low, span)

    def architecture(self) -> dict[str, Any]:
        return {
            "type": "sb3-sac-mlp-deterministic",
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "hidden_sizes": list(self.hidden_sizes),
            "activation": self.activation,
        }


def load_tensors(weights_path: Path) -> dict[str, torch.Tensor]:
    """The tensors of a weights file, read without running anything it holds: a file that is
    not plain tensors is a :class:`CheckpointError` in one line (torch's own message would
    advise loading it with ``weights_only=False``, which runs its code)."""
    try:
        with warnings.catch_warnings():  # torch warns of a pickle protocol it does not expect
            warnings.simplefilter("ignore", UserWarning)
            tensors = torch.load(weights_path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:  # also weights_only refusing an object unbuilt
        raise CheckpointError(
            f"cannot read weights file {weights_path}: it is damaged, or holds objects other "
            "than tensors (code, perhaps), which are never loaded; use a policy written by "
            "acord-bench train"
        ) from error
    except Exception as error:  # torch raises many types for a bad file
        first = (str(error).strip().splitlines() or [""])[0][:300]
        raise CheckpointError(
            f"cannot read weights file {weights_path} ({type(error).__name__}: {first})"
        ) from error
    if not isinstance(tensors, dict):
        raise CheckpointError(f"{weights_path} does not hold a dict of tensors")
    return tensors


def tensor_section(tensors: Mapping[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {key[len(prefix) :]: value for key, value in tensors.items() if key.startswith(prefix)}


def load_actor(path: str | Path, device: str | torch.device = "cpu") -> DeterministicActor:
    """Load a shipped policy as a :class:`DeterministicActor` (verified before reading).

    :param path: ``name``, ``name.pt`` or ``name.json``.
    :raises CheckpointError: missing, truncated, corrupt, tampered or wrong-kind files.
    """
    manifest, weights_path = read_manifest(path)
    key = (os.path.abspath(weights_path), str(manifest["weights"]["sha256"]), str(device))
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


def _build_actor(
    path: str | Path, manifest: dict[str, Any], weights_path: Path
) -> DeterministicActor:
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
