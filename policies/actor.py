"""The actor of a shipped policy and its loading: the one part of serving that needs torch.

:mod:`acord_bench.policies.serving` finds and checks policies without torch (a sweep's
parent process plans and fingerprints every learned controller without importing it) and
comes here to load one.
"""

from __future__ import annotations

import os
import pickle
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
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


@dataclass(frozen=True)
class _PlainActor:
    """The actor's weights as :meth:`DeterministicActor.act` runs them: detached views (of
    the parameters ``source`` stands for), each hidden layer with its activation, and the
    action bounds (``low``, ``span = high - low``) as float32 numpy."""

    source: torch.Tensor
    device: torch.device
    layers: tuple[tuple[torch.Tensor, torch.Tensor, Callable[[torch.Tensor], torch.Tensor]], ...]
    mu_weight: torch.Tensor
    mu_bias: torch.Tensor
    low: np.ndarray
    span: np.ndarray

    @property
    def on_cpu(self) -> bool:
        return self.device.type == "cpu"

    def squashed(self, h: torch.Tensor) -> torch.Tensor:
        """``tanh(mu(latent(h)))`` of a batch on the weights' device."""
        for weight, bias, activation in self.layers:
            h = activation(F.linear(h, weight, bias))
        return F.linear(h, self.mu_weight, self.mu_bias).tanh_()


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
        self._plain: _PlainActor | None = None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        squashed = torch.tanh(self.mu(self.latent(obs)))
        low, high = self._bound("action_low"), self._bound("action_high")
        return low + (0.5 * (squashed + 1.0) * (high - low))

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action(s) for one observation (obs_dim,) or a batch (B, obs_dim), as numpy.

        The same operations as :meth:`forward`, bit for bit, on detached views of the
        weights: the layers and the tanh in torch (numpy's float32 matmul and tanh round
        differently), the squashed output's affine map to the action bounds in numpy (the
        same float32 operations, elementwise, in the same order). Without the module call,
        autograd's machinery and four small torch operations a step's action costs about a
        third as much (a sweep calls this once per control step)."""
        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        plain = self._plain
        if plain is None or plain.source is not self._mu_weight():
            plain = self._plain = self._detached()
        h = torch.from_numpy(x.reshape(1, -1) if single else x)  # shares x, as as_tensor
        if plain.on_cpu:
            squashed = plain.squashed(h).numpy()
        else:
            squashed = plain.squashed(h.to(plain.device)).cpu().numpy()
        action = plain.low + 0.5 * (squashed + 1.0) * plain.span
        return action[0] if single else action

    def _mu_weight(self) -> object:
        # self.mu.weight without two nn.Module.__getattr__ calls (a few us a step): whether
        # the cache still holds this actor's parameters (a .to() makes new ones).
        mu = self._modules["mu"]
        assert mu is not None  # set in __init__
        return mu._parameters["weight"]

    def _detached(self) -> _PlainActor:
        # Detached views share the parameters' storage, so a later load_state_dict (an
        # in-place copy) shows through; a .to() makes new parameters and a new cache.
        layers: list[tuple[torch.Tensor, torch.Tensor, Callable[[torch.Tensor], torch.Tensor]]]
        layers = []
        modules = list(self.latent)
        for linear, activation in zip(modules[::2], modules[1::2], strict=True):
            assert isinstance(linear, nn.Linear)
            act = torch.Tensor.relu_ if isinstance(activation, nn.ReLU) else activation
            layers.append((linear.weight.detach(), linear.bias.detach(), act))
        low, high = self._bound("action_low"), self._bound("action_high")
        # float32, as forward's (high - low) and its sums are
        span = (high - low).detach().cpu().numpy()
        return _PlainActor(
            source=self.mu.weight,
            device=self.mu.weight.device,
            layers=tuple(layers),
            mu_weight=self.mu.weight.detach(),
            mu_bias=self.mu.bias.detach(),
            low=low.detach().cpu().numpy(),
            span=span,
        )

    def _bound(self, name: str) -> torch.Tensor:
        return self.get_buffer(name)  # typed, where the attribute reads as Tensor | Module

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
