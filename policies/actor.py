"""The actor of a shipped policy and its loading: the one part of serving that needs torch.

:mod:`acord_bench.policies.serving` finds and checks policies without torch (a sweep's
parent process plans and fingerprints every learned controller without importing it) and
comes here to load one.
"""

from __future__ import annotations

import os
import pickle
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from gymnasium import spaces
from torch import nn
from torch.nn import functional as F

from acord_bench.errors import CheckpointError
from acord_bench.policies.manifest import _box_from_json, layer_sizes, policy_paths, read_manifest

if TYPE_CHECKING:
    from acord_bench.policies.actor_kernels import CompiledPass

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


class ActorRun:
    """:meth:`DeterministicActor.act` of one observation, on buffers of its own: write the
    network input into :attr:`x` (float32, ``obs_dim`` entries; what is not rewritten stays),
    then call it for the action (a new float32 array).

    The same kernels as :meth:`DeterministicActor.act`, bit for bit: each layer is
    ``torch.addmm(bias, h, weight.t())``, which is what ``F.linear`` runs for a batch of one
    with a bias, here with ``out=`` into a buffer made once (no tensor is allocated, no numpy
    array is wrapped per step); the activations in place as there; the affine map to the
    bounds in numpy as there. The buffers are this object's alone: one per caller (a
    controller makes its own), never shared. It reads the weights it was made from (detached
    views: an in-place ``load_state_dict`` shows through; after a ``.to()`` make a new one).
    A policy on another device than the CPU runs through :meth:`DeterministicActor.act`.
    """

    def __init__(self, plain: _PlainActor, obs_dim: int) -> None:
        self._plain = plain
        self.input = torch.zeros((1, obs_dim), dtype=torch.float32)
        #: The network input: a view of the input buffer.
        self.x: np.ndarray = self.input.numpy()[0]
        steps: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]] = []
        activations: list[Callable[[torch.Tensor], object]] = []
        h = self.input
        layers = [*plain.layers, (plain.mu_weight, plain.mu_bias, torch.Tensor.tanh_)]
        for weight, bias, activation in layers:
            out = torch.empty((1, weight.shape[0]), dtype=torch.float32)
            steps.append((bias, h, weight.t(), out))
            activations.append(_in_place(activation))
            h = out
        self._steps = tuple(zip(steps, activations, strict=True))
        self._squashed = h.numpy()[0]
        self._low, self._span = plain.low, plain.span
        self._on_cpu = plain.on_cpu
        #: The pass as one compiled call (:mod:`.actor_kernels`), where it gives torch's bits.
        self._compiled = _compiled_pass(self)

    def restart(self) -> None:
        """As made: the network input zeroed (the layers' buffers are written by every pass
        before they are read)."""
        self.x.fill(0.0)

    def __call__(self) -> np.ndarray:
        compiled = self._compiled
        return compiled() if compiled is not None else self._torch_pass()

    def _torch_pass(self) -> np.ndarray:
        if not self._on_cpu:
            x = torch.from_numpy(self.x.reshape(1, -1)).to(self._plain.device)
            squashed = self._plain.squashed(x).cpu().numpy()[0]
            return self._low + 0.5 * (squashed + 1.0) * self._span
        addmm = torch.addmm
        for (bias, h, weight_t, out), activation in self._steps:
            addmm(bias, h, weight_t, out=out)
            activation(out)
        return self._low + 0.5 * (self._squashed + 1.0) * self._span


def _compiled_pass(run: ActorRun) -> CompiledPass | None:
    """The compiled pass of ``run`` (:func:`.actor_kernels.compiled_pass`), or None where
    numba is not installed or ``ACORD_BENCH_NUMPY_KERNELS`` asks for torch's pass."""
    if not run._on_cpu or os.environ.get("ACORD_BENCH_NUMPY_KERNELS", "") not in ("", "0"):
        return None
    try:
        from acord_bench.policies import actor_kernels
    except ImportError:
        return None
    return actor_kernels.compiled_pass(run._steps, run._low, run._span, run.x, run._torch_pass)


def _in_place(
    activation: Callable[[torch.Tensor], torch.Tensor],
) -> Callable[[torch.Tensor], object]:
    """``activation`` applied to a buffer, the result left in it: ReLU and tanh in place (the
    same kernels, as :meth:`_PlainActor.squashed` runs them), any other module's result
    copied back (its own operation)."""
    if activation is torch.Tensor.relu_ or activation is torch.Tensor.tanh_:
        return activation

    def apply(buffer: torch.Tensor) -> object:
        return buffer.copy_(activation(buffer))

    return apply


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
        #: the manifest file it was loaded from ("" for an actor made in code)
        self.manifest_file = ""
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

    def run(self) -> ActorRun:
        """A forward pass of one observation at a time on buffers of the caller's own
        (:class:`ActorRun`): what a controller calls every control step."""
        plain = self._plain
        if plain is None or plain.source is not self._mu_weight():
            plain = self._plain = self._detached()
        return ActorRun(plain, self.obs_dim)

    def serves(self, run: ActorRun) -> bool:
        """Whether ``run`` (one of this actor's :meth:`run`) reads the weights :meth:`run`
        would give a new run now (none made since, or after, a ``.to()``)."""
        plain = self._plain
        return plain is not None and run._plain is plain and plain.source is self._mu_weight()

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


def load_tensors(
    path: Path,
    *,
    device: torch.device | str = "cpu",
    subject: str | None = None,
    holds: str = "tensors",
    advice: str = "use a policy written by acord-bench train",
) -> dict[Any, Any]:
    """The dict of tensors a ``torch.save`` file holds, read without running anything in it
    (``weights_only``; the one reader of policy weights and training checkpoints). A file
    that is not such a dict is a :class:`CheckpointError` in one line (torch's own message
    would advise loading it with ``weights_only=False``, which runs its code).

    :param device: where the tensors are put (a checkpoint's: the resuming run's device).
    :param subject: how the error opens (default ``cannot read weights file PATH``).
    :param holds: what such a file holds besides nothing runnable (a checkpoint's optimiser
        state holds numbers too), as the error names it.
    :param advice: what the error ends with (how to get a good file; none when empty).
    """
    opening = f"cannot read weights file {path}" if subject is None else subject
    try:
        with warnings.catch_warnings():  # torch warns of a pickle protocol it does not expect
            warnings.simplefilter("ignore", UserWarning)
            data = torch.load(path, map_location=device, weights_only=True)
    except Exception as error:  # torch raises many types for a bad file
        # weights_only refusing an object unbuilt, or a format it cannot read safely (an
        # old tar file): torch's message would advise weights_only=False, which runs code
        if isinstance(error, pickle.UnpicklingError) or "weights_only" in str(error):
            raise CheckpointError(
                f"{opening}: it is damaged, or holds objects other than {holds} (code, "
                "perhaps), which are never loaded" + (f"; {advice}" if advice else "")
            ) from error
        raise CheckpointError(f"{opening} ({type(error).__name__}: {first_line(error)})") from error
    if not isinstance(data, dict):
        raise CheckpointError(f"{path} holds {describe_value(data)}, not a dict of tensors")
    return data


def first_line(error: BaseException) -> str:
    """An error's first line, at most 300 characters (a reader's own message can run on)."""
    lines = str(error).strip().splitlines()
    return lines[0][:300] if lines else ""


def describe_value(value: object) -> str:
    """A value as an error names it: a tensor by dtype and shape, anything else by type."""
    if isinstance(value, torch.Tensor):
        return f"a {value.dtype} tensor of shape {list(value.shape)}"
    return f"a {type(value).__name__}"


def tensor_section(tensors: Mapping[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    """The tensors under ``prefix`` (their names without it); a name that is not text is a
    :class:`CheckpointError` (a file written by hand, not by this tool)."""
    odd = [key for key in tensors if not isinstance(key, str)]
    if odd:
        raise CheckpointError(f"a weights file's tensors are named by text, not by {odd[0]!r}")
    return {key[len(prefix) :]: value for key, value in tensors.items() if key.startswith(prefix)}


def load_actor(path: str | Path, device: str | torch.device = "cpu") -> DeterministicActor:
    """Load a shipped policy as a :class:`DeterministicActor` (verified before reading).

    A policy this process has verified and whose two files are as they were then (same
    file, size, modification and change times: :data:`_VERIFIED`) is served from memory;
    any change to either file, or a file that was still fresh when verified, has it read
    and checked again.

    :param path: ``name``, ``name.pt`` or ``name.json``.
    :raises CheckpointError: missing, truncated, corrupt, tampered or wrong-kind files.
    """
    where = _where(path, device)
    known = _VERIFIED.get(where)
    if known is not None:
        if known.files == (_file_state(known.manifest_file), _file_state(known.weights_file)):
            return known.actor
        del _VERIFIED[where]  # changed: verified again below, or refused
    started = _clock()
    manifest, weights_path = read_manifest(path)
    manifest_path, weights_file = Path(where[0]), Path(os.path.abspath(weights_path))
    files = (_file_state(manifest_path), _file_state(weights_file))
    key = (str(weights_file), str(manifest["weights"]["sha256"]), str(device))
    actor = _LOADED.get(key)
    if actor is None or actor.manifest != manifest:
        actor = _build_actor(path, manifest, weights_path).to(device).eval()
        _remember(_LOADED, key, actor)
    actor.manifest_file = str(manifest_path)  # what errors about its manifest name
    if _settled(files, started):
        _remember(_VERIFIED, where, _Verified(files, manifest_path, weights_file, actor))
    return actor


def verified_actor(
    path: str | Path, device: str | torch.device = "cpu"
) -> DeterministicActor | None:
    """The actor :func:`load_actor` would serve from memory for ``path``: one this process
    verified whose two files are as they were then; else None (nothing is read, nothing is
    refused: :func:`load_actor` does that). Where a policy's manifest may be missing, it
    answers in the two looks at its files :func:`load_actor` takes, no third."""
    known = _VERIFIED.get(_where(path, device))
    if known is not None and known.files == (
        _file_state(known.manifest_file),
        _file_state(known.weights_file),
    ):
        return known.actor
    return None


def _where(path: str | Path, device: str | torch.device) -> tuple[str, str]:
    """The key of ``path``'s entry in :data:`_VERIFIED`: its manifest's absolute path and
    the device (remembered per absolute path asked, in :data:`_WHERE`)."""
    asked = (path, str(device))
    where = _WHERE.get(asked)
    if where is None:
        manifest_path = policy_paths(path)[1]
        where = (os.path.abspath(manifest_path), str(device))
        if manifest_path.is_absolute():  # a relative one depends on the working directory
            if len(_WHERE) >= 256:
                _WHERE.clear()
            _WHERE[asked] = where
    return where


#: Actors already loaded in this process, by weights file, verified sha256 and device: a
#: sweep worker builds its controllers afresh for every episode, and reading the weights
#: again (torch.load) cost more than the rest of the construction. Serving only ever calls
#: ``act`` (or ``run``); treat an actor and its ``manifest`` as read-only.
_LOADED: dict[tuple[str, str, str], DeterministicActor] = {}
_LOADED_MAX = 32

#: How long before its verification began both of a policy's files must have last changed
#: for :data:`_VERIFIED` to keep it: a file system stamps a change with a coarse clock (a
#: few ms; FAT 2 s), so a file changed again within that tick of its verification could look
#: unchanged; one settled this long cannot, as any later change stamps a later time.
_SETTLED_NS = 5_000_000_000
#: The wall clock a verification starts by (the clock file systems stamp changes with).
_clock = time.time_ns

#: What identifies a file's content without reading it: device, inode, size, modification
#: and change time (ns). A rewrite, a replacement, a ``touch`` or an ``os.utime`` back to the
#: old time (which still sets the change time) each give another.
_FileState = tuple[int, int, int, int, int]


@dataclass(frozen=True)
class _Verified:
    """A policy this process verified (:func:`read_manifest`: kind, version, the weights'
    sha256) and loaded, and the state of its files (manifest, weights) then."""

    files: tuple[_FileState | None, _FileState | None]
    manifest_path: Path
    weights_path: Path
    actor: DeterministicActor
    # the two paths as strings (what os.stat takes without a conversion)
    manifest_file: str = field(init=False, repr=False, compare=False)
    weights_file: str = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "manifest_file", str(self.manifest_path))
        object.__setattr__(self, "weights_file", str(self.weights_path))


#: Verified policies by manifest path and device: a sweep worker's every episode builds its
#: controllers afresh, and the style library's twelve policies cost about 10 ms an episode
#: to read and hash again. A policy is served from here only while both its files are as
#: they were when it was verified (:func:`_file_state`), so a changed or tampered file is
#: always read and checked again (and refused).
_VERIFIED: dict[tuple[str, str], _Verified] = {}

#: Where an absolute path given to :func:`load_actor` (and a device) finds its entry of
#: :data:`_VERIFIED` (the manifest's absolute path), remembered per path.
_WHERE: dict[tuple[str | Path, str], tuple[str, str]] = {}


def _file_state(path: str | Path) -> _FileState | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


def _settled(files: tuple[_FileState | None, _FileState | None], started_ns: int) -> bool:
    """Whether both files exist and had last changed :data:`_SETTLED_NS` before
    ``started_ns``."""
    latest = started_ns - _SETTLED_NS
    return all(f is not None and max(f[3], f[4]) <= latest for f in files)


def _remember(cache: dict[Any, Any], key: Any, value: Any) -> None:
    if key not in cache and len(cache) >= _LOADED_MAX:
        cache.pop(next(iter(cache)))
    cache[key] = value


def _build_actor(
    path: str | Path, manifest: dict[str, Any], weights_path: Path
) -> DeterministicActor:
    try:
        spec = manifest["architecture"]["actor"]
        action_space = _box_from_json(manifest["action_space"])
        observation_space = _box_from_json(manifest["observation_space"])
        sizes = layer_sizes(path, spec)
        low, high = action_space.low, action_space.high
        actor = DeterministicActor(sizes[0], sizes[-1], sizes[1:-1], spec["activation"], low, high)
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
