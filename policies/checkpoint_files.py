"""A training checkpoint's folder and its ``state.json``: the file names, the format version,
the schema every field of ``state.json`` is checked against (a file a user can write), and
reading it back (:func:`checkpoint_steps`, without torch or stable-baselines3). The scheme is
described in :mod:`acord_bench.policies.checkpoint`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, Strict

from acord_bench.errors import CheckpointError, ConfigFileError
from acord_bench.tomlfile import Between, FileModel, Number, validate

TRAINING_KIND = "acord-bench/training-checkpoint"

_CHECKPOINT, _PREVIOUS, _INCOMING = "checkpoint", "checkpoint.previous", "checkpoint.incoming"
#: The training-checkpoint format (tensors, arrays and JSON; see the module docstring).
TRAINING_FORMAT_VERSION = 2
#: Version 1 was SB3's own pickles; such a checkpoint is refused, never read.
_PICKLE_FORMAT_VERSION = 1
_PICKLE_FILES = ("model.zip", "replay_buffer.pkl")
_STATE, _MODEL, _BUFFER = "state.json", "model.pt", "replay_buffer.npz"
_DISCRIMINATORS = "discriminators.pt"
_SAC_FILES = (_MODEL, _BUFFER)
_FILES = (*_SAC_FILES, _DISCRIMINATORS)
#: The buffer's position and fill flag, stored beside its arrays.
_BUFFER_SCALARS = {"pos": np.dtype(np.int64), "full": np.dtype(np.bool_)}
#: Buffer arrays that hold flags (0 or 1) as floats; anything else would scale a target.
_BINARY_ARRAYS = ("dones", "timeouts")

# ---- state.json's schema (a file a user can write: every field checked) ------------------

_Count = Annotated[int, Strict(), Field(ge=0)]
_Word = Annotated[int, Strict(), Field(ge=0, lt=2**128)]
_Share = Annotated[float, Between(0.0, 1.0)]
_MaybeNumber = Number | None  # None: NaN (see acord_bench.jsonable)


class _Pcg64Words(FileModel):
    state: _Word
    inc: _Word


class _RngState(FileModel):
    """A numpy PCG64 generator's ``bit_generator.state``."""

    bit_generator: Literal["PCG64"]
    state: _Pcg64Words
    has_uint32: Annotated[int, Strict(), Field(ge=0, le=1)]
    uinteger: Annotated[int, Strict(), Field(ge=0, lt=2**32)]


class _WrapperState(FileModel):
    """:meth:`BehaviorParameterWrapper.get_state`."""

    k: list[_Share]
    steps_since_draw: _Count
    resample: bool
    rng: _RngState | None


class _SacState(FileModel):
    """The numbers SB3's SAC keeps between ``learn`` calls (its ``save`` pickled them), but
    for ``num_timesteps`` (at the top of state.json)."""

    n_updates: _Count
    episode_num: _Count
    progress_remaining: _Share
    #: The recent episodes' Monitor records and success flags (SB3's rollout/ep_* logs).
    episode_infos: list[dict[str, _MaybeNumber]]
    episode_successes: list[bool | _MaybeNumber]
    #: The action space's generator: SB3 samples random actions from it before learning
    #: starts.
    action_space_rng: _RngState | None
    #: "auto": the coefficient is tuned (its log and optimiser are in model.pt).
    entropy: Literal["auto", "fixed"]


class _Evaluation(FileModel):
    """:meth:`BehaviorEvaluation.to_dict` (NaN written as None)."""

    timesteps: _Count
    feature_names: list[str]
    levels: list[_MaybeNumber]
    means: list[list[_MaybeNumber]]
    rho: list[_MaybeNumber]
    spread: list[_MaybeNumber]
    failure_rate: _MaybeNumber
    mean_return: _MaybeNumber
    rollouts: _Count = 0
    base_k: list[_MaybeNumber] = [0.5]
    rho_by_base: list[list[_MaybeNumber]] = []
    spread_by_base: list[list[_MaybeNumber]] = []


class _State(FileModel):
    """``state.json`` of format :data:`TRAINING_FORMAT_VERSION`."""

    kind: str
    format_version: int
    num_timesteps: _Count
    seed: int | None
    wall_time_s: Annotated[float, Strict(), Field(ge=0)]
    fingerprint: dict[str, Any]
    sha256: dict[str, str]
    sac: _SacState
    base_env_rng: _RngState | None
    wrapper: _WrapperState | None = None  # ACORD's k-wrapper
    evaluations: list[dict[str, Any]]


def has_training_checkpoint(run_dir: str | Path) -> bool:
    run_dir = Path(run_dir)
    return any((run_dir / name / _STATE).is_file() for name in (_CHECKPOINT, _PREVIOUS))


def checkpoint_steps(run_dir: str | Path) -> int:
    """The env steps ``run_dir``'s checkpoint holds (0 without a readable one; resuming it
    checks it in full)."""
    for name in (_CHECKPOINT, _PREVIOUS):
        try:
            steps = json.loads((Path(run_dir) / name / _STATE).read_text(encoding="utf-8"))[
                "num_timesteps"
            ]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if isinstance(steps, int) and not isinstance(steps, bool) and steps >= 0:
            return steps
    return 0


def _checkpoint_directories(run_dir: Path) -> list[Path]:
    return [run_dir / name for name in (_CHECKPOINT, _PREVIOUS) if (run_dir / name).exists()]


def _cannot_resume(directory: Path, problem: str) -> CheckpointError:
    return CheckpointError(
        f"{directory} cannot be resumed: {problem}. Delete {directory} to train the run "
        "again from the start (or resume from a copy of the checkpoint you trust)"
    )


def _pickle_format_error(run_dir: Path) -> CheckpointError:
    folders = " and ".join(str(p) for p in _checkpoint_directories(run_dir)) or str(run_dir)
    return CheckpointError(
        f"{run_dir} was checkpointed by an older acord-bench in SB3's pickle format "
        f"({', '.join(_PICKLE_FILES)}), which is no longer read for safety: unpickling a "
        "file runs any code it holds. Start the run again: delete "
        f"{folders} and run the same command without --resume, or train into a new --out"
    )


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows")


def _is_pickle_format(directory: Path) -> bool:
    """A checkpoint written by an older acord-bench (SB3's pickles), told without reading them."""
    try:
        state = json.loads((directory / _STATE).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        state = None
    if isinstance(state, dict) and state.get("kind") == TRAINING_KIND:
        return state.get("format_version") == _PICKLE_FORMAT_VERSION
    return any((directory / name).exists() for name in _PICKLE_FILES)


def _read_state(directory: Path, run_dir: Path) -> _State:
    path = directory / _STATE
    try:
        data = json.loads(path.read_text(encoding="utf-8"), parse_constant=_no_constant)
    except (OSError, ValueError, RecursionError) as error:  # UnicodeDecodeError is a ValueError
        raise _cannot_resume(directory, f"{path} is unreadable ({error})") from error
    if not isinstance(data, dict) or data.get("kind") != TRAINING_KIND:
        raise _cannot_resume(directory, "it is not an acord-bench training checkpoint")
    version = data.get("format_version")
    if version == _PICKLE_FORMAT_VERSION:
        raise _pickle_format_error(run_dir)
    if version != TRAINING_FORMAT_VERSION:
        raise _cannot_resume(
            directory,
            f"unsupported format {version!r} (this acord-bench "
            f"reads version {TRAINING_FORMAT_VERSION})",
        )
    try:
        return validate(_State, data, path)
    except ConfigFileError as error:
        raise _cannot_resume(directory, str(error)) from error
