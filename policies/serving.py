"""Serving shipped policies: find them, check them, and run their actors. No training code.

What the controllers need at run time, and nothing that pulls in a training library
(stable-baselines3 is never imported here, nor by anything this imports):

* where the shipped policies live (:func:`shipped_policy_path`, ``policies/trained/``) and
  their names (:data:`ACORD_POLICY_NAME`, :func:`library_policy_name`);
* the manifest format (:data:`POLICY_KIND`, :data:`FORMAT_VERSION`) and its checks
  (:func:`read_manifest`: kind, version, sha256 of the weights, before any tensor is read);
  anything missing, corrupt or tampered with raises :class:`~acord_bench.errors.CheckpointError`
  (from :mod:`acord_bench.policies.manifest`, which the actor reads policies through too);
* the policy head (:class:`~acord_bench.policies.head.PolicyHead`, from
  :mod:`acord_bench.policies.head`): what a painting policy sees and what its output becomes,
  read from its manifest (:func:`painting_head`);
* the actor's forward pass (:class:`DeterministicActor`, loaded by :func:`load_policy`),
  from :mod:`acord_bench.policies.actor`, the one part that imports torch, and only when a
  policy is loaded (planning a sweep reads manifests alone).

Writing policies (``save_policy``) and training checkpoints live in
:mod:`acord_bench.policies.checkpoint`.
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
import weakref
from collections.abc import Callable
from functools import cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from acord_bench.errors import CheckpointError
from acord_bench.policies.head import (
    ACTION_FRAMES,
    CORNER_TURNS,
    LOOKAHEAD,
    MAX_ACTION_REPEAT,
    HeadRun,
    HeldDecision,
    NetworkRun,
    PolicyCommand,
    PolicyHead,
    TracingRules,
    cap_speed,
    low_pass,
    observation_scale,
    previous_action,
    scale_observation,
    waypoint_direction,
    waypoint_frame_to_world,
)
from acord_bench.policies.manifest import (
    FORMAT_VERSION,
    POLICY_KIND,
    policy_paths,
    read_manifest,
    sha256_file,
)

if TYPE_CHECKING:
    from acord_bench.policies.actor import (
        ACTIVATIONS,
        ActorRun,
        DeterministicActor,
        load_tensors,
        tensor_section,
    )
    from acord_bench.policies.actor_kernels import PlainStep
    from acord_bench.policies.head_step_kernels import HeadStep

__all__ = [
    "ACORD_PAPER_POLICY_NAME",
    "ACORD_POLICY_NAME",
    "ACTION_FRAMES",
    "ACTIVATIONS",
    "CORNER_TURNS",
    "FORMAT_VERSION",
    "LOOKAHEAD",
    "MAX_ACTION_REPEAT",
    "POLICY_KIND",
    "ActorRun",
    "DeterministicActor",
    "HeadRun",
    "HeadStep",
    "HeldDecision",
    "NetworkRun",
    "PolicyCommand",
    "PolicyHead",
    "PlainStep",
    "PolicyStep",
    "TracingRules",
    "acord_policy_name",
    "cap_speed",
    "lend_step",
    "library_policy_name",
    "load_painting_policy",
    "load_policy",
    "load_tensors",
    "low_pass",
    "observation_scale",
    "painting_head",
    "policy_fingerprint",
    "policy_manifest_path",
    "policy_paths",
    "previous_action",
    "read_manifest",
    "scale_observation",
    "sha256_file",
    "shipped_policy_path",
    "tensor_section",
    "verified_painting_policy",
    "waypoint_direction",
    "waypoint_frame_to_world",
]

#: The shipped ACORD policy's name in ``policies/trained/`` (the ``open`` protocol).
ACORD_POLICY_NAME = "acord"
#: The ``paper`` protocol's ACORD policy (trained to command press and pitch only).
ACORD_PAPER_POLICY_NAME = "acord-paper"

# -- where the shipped policies are -----------------------------------------------------------


@cache
def shipped_policy_path(name: str) -> Path:
    """``policies/trained/<name>`` (no suffix) inside the installed package."""
    return _trained() / name


def policy_manifest_path(path: str | Path) -> Path:
    """The manifest's path of the policy ``path`` names (``policy_paths(path)[1]``),
    remembered per path: a sweep worker's every episode asks it of the same few policies."""
    found = _MANIFEST_PATHS.get(path)
    if found is None:
        if len(_MANIFEST_PATHS) >= 256:
            _MANIFEST_PATHS.clear()
        found = _MANIFEST_PATHS[path] = policy_paths(path)[1]
    return found


_MANIFEST_PATHS: dict[str | Path, Path] = {}


@cache
def _trained() -> Path:
    # Where the installed package's policies are does not change in a process; asking
    # importlib.resources every time cost a third of building the style library's twelve.
    return Path(str(resources.files("acord_bench.policies").joinpath("trained")))


def acord_policy_name(protocol: str = "open") -> str:
    """The shipped ACORD policy for a protocol: ``acord-paper`` under ``paper``, else
    ``acord``."""
    return ACORD_PAPER_POLICY_NAME if protocol == "paper" else ACORD_POLICY_NAME


def library_policy_name(style: str, protocol: str = "open") -> str:
    """``library-paper-<style>`` under ``paper``, ``library-<style>`` under ``open``."""
    return f"library-paper-{style}" if protocol == "paper" else f"library-{style}"


def load_policy(path: str | Path, device: Any = "cpu") -> DeterministicActor:
    """Load a shipped policy as a :class:`DeterministicActor` (verified before reading;
    see :func:`acord_bench.policies.actor.load_actor`).

    :param path: ``name``, ``name.pt`` or ``name.json``.
    :raises CheckpointError: missing, truncated, corrupt, tampered or wrong-kind files.
    """
    return _actor_loaders()[0](path, device)


@cache
def _actor_loaders() -> tuple[
    Callable[[str | Path, Any], DeterministicActor],
    Callable[[str | Path], DeterministicActor | None],
]:
    # The actor's loaders, imported (with torch) on the first load; an import statement in
    # the loaders themselves cost more than their lookup, and a controller makes up to 12
    # lookups an episode.
    from acord_bench.policies.actor import load_actor, verified_actor

    return load_actor, verified_actor


_TORCH_NAMES = ("ACTIVATIONS", "ActorRun", "DeterministicActor", "load_tensors", "tensor_section")


def __getattr__(name: str) -> Any:
    # The actor's names, from the module that imports torch, only when asked for; the
    # compiled steps' types, from the modules that import numba, likewise.
    if name in _TORCH_NAMES:
        from acord_bench.policies import actor

        return getattr(actor, name)
    if name == "PlainStep":
        from acord_bench.policies.actor_kernels import PlainStep

        return PlainStep
    if name == "HeadStep":
        from acord_bench.policies.head_step_kernels import HeadStep

        return HeadStep
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# -- painting policies, as the controllers load them ----------------------------------------


def painting_head(actor: DeterministicActor, base_dim: int | None = None) -> PolicyHead:
    """The :class:`PolicyHead` a loaded painting policy's manifest records, checked against
    the actor: the network must take as many inputs as the head gives it (``base_dim``: the
    raw observation's size, ``None``: any). Raises :class:`CheckpointError`."""
    manifest = actor.manifest
    known = _HEADS.get((id(actor), base_dim))
    if known is not None and known[0] is actor and known[1] is manifest:
        return known[2]
    try:
        head = PolicyHead.from_manifest(manifest, base_dim)
    except CheckpointError as exc:  # which file: the controller may load several
        source = getattr(actor, "manifest_file", "") or manifest.get("weights", {}).get("file")
        raise CheckpointError(f"{source}: {exc}") from None
    if base_dim is None and head.input_size != actor.obs_dim:
        raise CheckpointError(
            f"policy {manifest.get('weights', {}).get('file')!r} takes "
            f"{actor.obs_dim} inputs, its manifest names {head.input_size}"
        )
    if len(_HEADS) >= 64:
        _HEADS.clear()
    _HEADS[(id(actor), base_dim)] = (actor, manifest, head)
    return head


#: The heads already read, by actor and ``base_dim``: an actor is loaded once per process
#: (:func:`load_policy`) and its manifest read once, and reading the head again cost a
#: tenth of building the style library. A :class:`PolicyHead` is immutable; an entry holds
#: its actor (so the id is not reused) and the very manifest read (another one is read again).
_HEADS: dict[tuple[int, int | None], tuple[Any, Any, PolicyHead]] = {}


_F32 = np.dtype(np.float32)


class PolicyStep:
    """A running head (``head``) serving a policy's forward pass (``run``, the actor's
    ``run()``), one command a step: :meth:`__call__` gives the float32 four-axis command for
    a raw observation, :meth:`.HeadRun.serve`'s to the bit. On a flat float32 observation a
    plain head's step is one compiled call (:func:`.actor_kernels.plain_step`), and any
    other head deciding every step is its tracing rules then one compiled call
    (:func:`.head_step_kernels.head_step`), where the pass is compiled and the step gives
    the head's bits on its probe; any other goes through the head."""

    def __init__(self, head: HeadRun, run: ActorRun) -> None:
        self.head, self.run = head, run
        self._plain: PlainStep | None = None
        self._ruled: HeadStep | None = None
        if run._compiled is not None:  # then the kernels are imported, numba is here
            from acord_bench.policies.actor_kernels import plain_step

            self._plain = plain_step(head, run)
            if self._plain is None:
                from acord_bench.policies.head_step_kernels import head_step

                self._ruled = head_step(head, run)

    def __call__(self, raw: np.ndarray) -> np.ndarray:
        plain = self._plain
        if (
            plain is not None
            and type(raw) is np.ndarray
            and raw.dtype is _F32
            and raw.shape == plain.shape
        ):
            command = np.empty(4, np.float32)
            if plain(raw, command):
                self.head.rules.touched = True
            return command
        ruled = self._ruled
        if (
            ruled is not None
            and type(raw) is np.ndarray
            and raw.dtype is _F32
            and raw.shape == ruled.shape
        ):
            rules = self.head.rules
            shown = rules.show(raw)  # raw itself where the rules change nothing
            command = np.empty(4, np.float32)
            ruled.serve(
                ruled.plan,
                ruled.head,
                ruled.factors,
                ruled.low,
                ruled.span,
                ruled.floats,
                shown,
                command,
                rules.settle_first and not rules.touched,  # rules.holds_xy
            )
            return command
        return np.array(self.head.serve(raw, self.run), dtype=np.float32)


def lend_step(owner: object, actor: DeterministicActor, head: PolicyHead) -> PolicyStep:
    """``PolicyStep(head.start(), actor.run())`` for ``owner`` (a controller) alone, in the
    state it would be made in: where a step of this very actor and head was lent to an owner
    that no longer exists (a sweep worker's controller of the episode before), that one, its
    running head reset and its network input zeroed (:meth:`.actor.ActorRun.restart`); else
    a new one. A worker builds its controllers afresh every episode, and making a run and
    its compiled step cost a quarter of a millisecond or more each time. A step is never lent
    to two living owners, nor once its actor has moved to new weights (a ``.to()``), nor
    under another ``ACORD_BENCH_NUMPY_KERNELS`` than it was made under. At most
    :data:`_LENT_PER_KEY` steps are kept per actor and head, for :data:`_LENT_KEYS` of them.
    """
    key = (id(actor), id(head), os.environ.get("ACORD_BENCH_NUMPY_KERNELS", ""))
    step: PolicyStep | None = None
    with _LENDING:
        entries = _LENT.get(key)
        if entries is None:
            if len(_LENT) >= _LENT_KEYS:
                _LENT.pop(next(iter(_LENT)))
            entries = _LENT[key] = []
        for entry in entries:
            if entry.owner() is None:  # free
                if actor.serves(entry.step.run):
                    entry.owner = weakref.ref(owner)
                    step = entry.step
                    break
                entries.remove(entry)  # its actor moved to new weights since: dropped
                break
    if step is not None:
        step.head.reset()
        step.run.restart()
        return step
    step = PolicyStep(head.start(), actor.run())
    with _LENDING:
        if len(entries) < _LENT_PER_KEY:
            entries.append(_Lent(weakref.ref(owner), actor, head, step))
    return step


class _Lent:
    """A step :func:`lend_step` keeps: its owner now (a weak reference), and the actor and
    head it serves (held, so their ids are not reused while it is kept)."""

    __slots__ = ("actor", "head", "owner", "step")

    def __init__(
        self,
        owner: weakref.ref[object],
        actor: DeterministicActor,
        head: PolicyHead,
        step: PolicyStep,
    ) -> None:
        self.owner, self.actor, self.head, self.step = owner, actor, head, step


#: The steps :func:`lend_step` lends, by actor, head and ``ACORD_BENCH_NUMPY_KERNELS``.
_LENT: dict[tuple[int, int, str], list[_Lent]] = {}
_LENT_KEYS, _LENT_PER_KEY = 64, 4
_LENDING = threading.Lock()


def policy_fingerprint(path: str | Path | None, default_name: str) -> str:
    """What decides a painting policy's episodes: the sha256 of its weights (checked against
    its manifest) and of its whole manifest, whose ``extra`` says how the controller serves
    it (the filter, the action frame, the tracing rules...): an edited setting is a new
    fingerprint, so a store never serves a row made under the old one. ``None`` means the
    shipped one. Raises :class:`CheckpointError` like :func:`read_manifest`."""

    manifest, _ = read_manifest(shipped_policy_path(default_name) if path is None else path)
    text = json.dumps(manifest, sort_keys=True, separators=(",", ":"), allow_nan=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    return f"{manifest['weights']['sha256']}+manifest:{digest}"


def load_painting_policy(path: str | Path | None, default_name: str) -> DeterministicActor:
    """Load (and sha256-check) a painting policy; ``None`` means the shipped one."""
    return load_policy(shipped_policy_path(default_name) if path is None else path)


def verified_painting_policy(
    path: str | Path | None, default_name: str
) -> DeterministicActor | None:
    """The painting policy :func:`load_painting_policy` would serve from memory now (this
    process verified it and its files are as they were then), else None: nothing read,
    nothing refused (see :func:`.actor.verified_actor`)."""
    return _actor_loaders()[1](shipped_policy_path(default_name) if path is None else path)
