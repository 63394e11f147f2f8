"""A shipped policy's files and their checks, with no torch and no training code: the manifest
format (:data:`POLICY_KIND`, :data:`FORMAT_VERSION`), the paths of a policy's two files
(:func:`policy_paths`), and :func:`read_manifest` (kind, version, sha256 of the weights, before
any tensor is read); anything missing, corrupt or tampered with raises
:class:`~acord_bench.errors.CheckpointError`. :mod:`acord_bench.policies.serving` (which
re-exports these names) and :mod:`acord_bench.policies.actor` both read policies through it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from acord_bench.errors import CheckpointError

POLICY_KIND = "acord-bench/policy"
FORMAT_VERSION = 1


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


def read_manifest(path: str | Path, kind: str = POLICY_KIND) -> tuple[dict[str, Any], Path]:
    """Read and check a manifest; return it and the path of its weights file.

    Raises :class:`CheckpointError` for a missing or unreadable manifest, the wrong kind or
    format version, and a weights file that is missing or whose sha256 does not match.
    """
    _, manifest_path = policy_paths(path)
    if not manifest_path.is_file() and Path(path).is_dir():  # a training's --out, say
        found = sorted(p.name for p in Path(path).glob("*.json"))[:5]
        within = f" (it holds {', '.join(found)})" if found else ""
        raise CheckpointError(
            f"{path} is a folder, not a policy: give the policy's .pt or .json file, or its "
            f"path without the suffix{within}"
        )
    if not manifest_path.is_file():
        raise CheckpointError(
            f"policy manifest {manifest_path} not found (a policy is a .pt file with a .json "
            "manifest of the same name next to it)"
        )
    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as error:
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
        name = manifest["weights"]["file"]
        expected = manifest["weights"]["sha256"]
    except (KeyError, TypeError) as error:
        raise CheckpointError(f"{manifest_path} lacks its weights entry: {error}") from error
    # a file name next to the manifest, never a path: a data file does not point elsewhere
    if not isinstance(name, str) or name in ("", ".", "..") or Path(name).name != name:
        raise CheckpointError(
            f"{manifest_path}: weights.file must be the name of a file next to the manifest "
            f"(such as 'acord.pt'), got {name!r}"
        )
    weights_path = manifest_path.with_name(name)
    if not weights_path.is_file():
        raise CheckpointError(f"weights file {weights_path} (named in {manifest_path}) not found")
    actual = sha256_file(weights_path)
    # hex digits in either case are one digest (an editor or a tool may write them upper)
    if actual != (expected.lower() if isinstance(expected, str) else expected):
        raise CheckpointError(
            f"weights file {weights_path} does not match its manifest (sha256 {actual[:12]}..., "
            f"expected {str(expected)[:12]}...): it was modified, truncated or replaced; "
            "refusing to load it"
        )
    return manifest, weights_path


#: The most parameters a manifest's actor may have (a shipped one has about 74,000): its
#: numbers are read before its tensors, and a data file does not choose what is allocated.
MAX_ACTOR_PARAMETERS = 10_000_000


def layer_sizes(path: str | Path, spec: dict[str, Any]) -> list[int]:
    """The actor's layer widths (observation, hidden..., action) from its manifest entry:
    whole numbers from 1, the network no larger than :data:`MAX_ACTOR_PARAMETERS`."""
    sizes = [spec["obs_dim"], *spec["hidden_sizes"], spec["action_dim"]]
    if not all(type(n) is int and n >= 1 for n in sizes):
        raise CheckpointError(
            f"{path}: manifest architecture's obs_dim, hidden_sizes and action_dim must be "
            f"whole numbers from 1, got {sizes!r}"
        )
    count = sum((a + 1) * b for a, b in zip(sizes, sizes[1:], strict=False))
    if count > MAX_ACTOR_PARAMETERS:
        raise CheckpointError(
            f"{path}: manifest architecture {sizes} has {count:,} parameters, more than the "
            f"{MAX_ACTOR_PARAMETERS:,} a policy here may have; it is not a policy of this tool"
        )
    return sizes
