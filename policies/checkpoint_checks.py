"""Reading a training checkpoint's tensors and arrays back, each checked against the run that
resumes it (names, shapes, dtypes, finite values, optimiser state) before anything is loaded:
anything that does not fit is a :class:`~acord_bench.errors.CheckpointError`. Nothing is
unpickled (``torch.load(weights_only=True)``, ``np.load(allow_pickle=False)``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.lib.npyio import NpzFile
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from torch import nn

from acord_bench.errors import CheckpointError
from acord_bench.policies.actor import describe_value, first_line, load_tensors
from acord_bench.policies.checkpoint_files import _BINARY_ARRAYS, _BUFFER_SCALARS, _RngState


def _buffer_arrays(buffer: ReplayBuffer) -> dict[str, np.ndarray]:
    """Every array a replay buffer keeps: SB3's and a subclass's own (ACORD's features, k...)."""
    return {name: value for name, value in vars(buffer).items() if isinstance(value, np.ndarray)}


def _buffer_rows(buffer: ReplayBuffer, pos: int, full: bool) -> int:
    # A buffer fills from row 0, so only the rows written so far are kept; a memory-saving
    # buffer keeps a transition's next observation in the following row, so it is kept whole.
    return buffer.buffer_size if full or buffer.optimize_memory_usage else pos


def _entropy_tuning(model: SAC) -> tuple[torch.Tensor, torch.optim.Optimizer] | None:
    """The tuned entropy coefficient's log and its optimiser, or None where the coefficient
    is fixed (SB3's SAC makes both or neither)."""
    if model.ent_coef_optimizer is None:
        return None
    assert model.log_ent_coef is not None, "SB3 makes log_ent_coef with its optimiser"
    return model.log_ent_coef, model.ent_coef_optimizer


def _tensor_problem(value: Any, shape: tuple[int, ...], dtype: torch.dtype | None) -> str:
    """What is wrong with ``value`` as a finite dense tensor of ``shape`` (and ``dtype``)."""
    if (
        not isinstance(value, torch.Tensor)
        or value.layout is not torch.strided
        or value.is_meta
        or tuple(value.shape) != shape
        or (dtype is not None and value.dtype != dtype)
        or (dtype is None and not value.is_floating_point())
    ):
        wanted = "floating-point" if dtype is None else str(dtype)
        return f"is {describe_value(value)}, the run needs a {wanted} tensor of shape {list(shape)}"
    if value.is_floating_point() and not bool(torch.isfinite(value).all()):
        return "holds values that are not finite"
    return ""


def _module_state(module: nn.Module, saved: Any, where: str) -> dict[str, torch.Tensor]:
    """``saved`` checked to be exactly ``module``'s state dict in names, shapes and dtypes."""
    current = module.state_dict()
    if not isinstance(saved, dict):
        raise CheckpointError(f"{where} is {describe_value(saved)}, not a state dict")
    # Sorted as text: a file's keys need not all be strings.
    missing = sorted(set(current) - set(saved))
    unknown = sorted(map(str, set(saved) - set(current)))
    if missing or unknown:
        raise CheckpointError(
            f"{where} does not fit the run's networks (missing "
            f"{missing[:3]}, unknown {unknown[:3]})"
        )
    for key, value in current.items():
        problem = _tensor_problem(saved[key], tuple(value.shape), value.dtype)
        if problem:
            raise CheckpointError(f"{where}: {key} {problem}")
    return saved


def _adam_problem(entry: dict[str, Any], param: torch.Tensor, group: dict[str, Any]) -> str:
    keys = {"step", "exp_avg", "exp_avg_sq"} | ({"max_exp_avg_sq"} if group["amsgrad"] else set())
    if set(entry) != keys:
        return f"holds {sorted(map(str, entry))}, Adam keeps {sorted(keys)}"
    for key, value in entry.items():
        problem = _tensor_problem(value, () if key == "step" else tuple(param.shape), None)
        if not problem and key != "exp_avg" and bool((value < 0).any()):
            problem = "is negative"
        if problem:
            return f"{key} {problem}"
    return ""


def _entry_problem(
    optimizer: torch.optim.Optimizer, entry: Any, param: torch.Tensor, group: dict[str, Any]
) -> str:
    if not isinstance(entry, dict):
        return f"is {describe_value(entry)}, not a table of tensors"
    if isinstance(optimizer, torch.optim.Adam):
        return _adam_problem(entry, param, group)
    # Another optimiser: per-parameter tensors shaped like the parameter, or scalars.
    for key, value in entry.items():
        shape = () if isinstance(value, torch.Tensor) and value.dim() == 0 else tuple(param.shape)
        problem = _tensor_problem(value, shape, None)
        if problem:
            return f"{key} {problem}"
    return ""


def _param_ids(groups: Any) -> list[list[int]] | None:
    """The parameter ids of each of a saved optimiser's ``param_groups``, or None where they
    are not lists of plain ints (a tensor there would be compared elementwise, and an empty one
    cannot even say whether it equals)."""
    if not isinstance(groups, list):
        return None
    out = []
    for group in groups:
        ids = group.get("params") if isinstance(group, dict) else None
        if type(ids) is not list or any(type(i) is not int for i in ids):
            return None
        out.append(ids)
    return out


def _optimizer_state(optimizer: torch.optim.Optimizer, saved: Any, where: str) -> dict[str, Any]:
    """``saved`` checked against ``optimizer``: the same parameters, and per parameter the
    tensors its update reads, of the parameter's shape. The hyperparameters stay the run's."""
    current = optimizer.state_dict()
    if not isinstance(saved, dict) or set(saved) != {"state", "param_groups"}:
        raise CheckpointError(f"{where} is not an optimiser's state dict")
    groups, state = saved["param_groups"], saved["state"]
    wanted = [group["params"] for group in current["param_groups"]]
    if _param_ids(groups) != wanted:
        raise CheckpointError(f"{where}: its parameter groups do not fit the run's optimiser")
    params: dict[int, tuple[torch.Tensor, dict[str, Any]]] = {}
    for ids, group in zip(wanted, optimizer.param_groups, strict=True):
        params.update({i: (param, group) for i, param in zip(ids, group["params"], strict=True)})
    if not isinstance(state, dict) or not set(state) <= set(params):
        raise CheckpointError(f"{where} holds state for parameters the run's optimiser lacks")
    for index, entry in state.items():
        problem = _entry_problem(optimizer, entry, *params[index])
        if problem:
            raise CheckpointError(f"{where}: the state of parameter {index} {problem}")
    return {"state": state, "param_groups": current["param_groups"]}


def _read_tensors(path: Path, device: torch.device | str) -> dict[Any, Any]:
    return load_tensors(
        path,
        device=device,
        subject=f"{path} cannot be read as tensors",
        holds="tensors and numbers",
        advice="",
    )


def _model_state(model: SAC, tensors: dict[Any, Any], entropy: str, path: Path) -> dict[str, Any]:
    """``model.pt``'s contents checked against ``model``; what to load, by part."""
    tuned = entropy == "auto"
    keys = {"policy", "actor_optimizer", "critic_optimizer"}
    keys |= {"log_ent_coef", "ent_coef_optimizer"} if tuned else set()
    if set(tensors) != keys:
        raise CheckpointError(
            f"{path} holds {sorted(map(str, tensors))}, a SAC checkpoint holds {sorted(keys)}"
        )
    where = f"{path}:"
    loaded: dict[str, Any] = {
        "policy": _module_state(model.policy, tensors["policy"], f"{where} policy"),
        "actor_optimizer": _optimizer_state(
            model.actor.optimizer, tensors["actor_optimizer"], f"{where} actor_optimizer"
        ),
        "critic_optimizer": _optimizer_state(
            model.critic.optimizer, tensors["critic_optimizer"], f"{where} critic_optimizer"
        ),
    }
    # A tuned coefficient is restored only into a run that tunes it too: with --fine-tune
    # and another --ent-coef, the run's own setting holds from here on.
    tuning = _entropy_tuning(model)
    if tuned and tuning is not None:
        log_ent_coef, optimizer = tuning
        problem = _tensor_problem(
            tensors["log_ent_coef"], tuple(log_ent_coef.shape), log_ent_coef.dtype
        )
        if problem:
            raise CheckpointError(f"{where} log_ent_coef {problem}")
        loaded["log_ent_coef"] = tensors["log_ent_coef"]
        loaded["ent_coef_optimizer"] = _optimizer_state(
            optimizer, tensors["ent_coef_optimizer"], f"{where} ent_coef_optimizer"
        )
    return loaded


def _npy_header(npz: NpzFile, name: str) -> tuple[tuple[int, ...], np.dtype]:
    assert npz.zip is not None, "an NpzFile's zip is None only once it is closed"
    with npz.zip.open(f"{name}.npy") as member:
        version = np.lib.format.read_magic(member)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(member)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(member)
        else:
            raise ValueError(f"npy format version {version} is not one numpy writes here")
    return tuple(shape), np.dtype(dtype)


def _npz_array(
    npz: NpzFile, name: str, shape: tuple[int, ...], dtype: np.dtype, path: Path
) -> np.ndarray:
    """``npz[name]``, read only once its header says ``shape`` and ``dtype``: a file can make
    this allocate no more than the run's own buffer."""
    try:
        header = _npy_header(npz, name)
    except Exception as error:  # zipfile, zlib and numpy raise many types for a bad file
        raise CheckpointError(
            f"{path}: {name!r} cannot be read ({type(error).__name__}: {first_line(error)})"
        ) from error
    if header != (shape, dtype):
        raise CheckpointError(
            f"{path}: {name!r} is {header[1]} of shape {list(header[0])}, "
            f"the run's buffer needs {dtype} of shape {list(shape)}"
        )
    try:
        array = npz[name]
    except Exception as error:  # as above
        raise CheckpointError(
            f"{path}: {name!r} cannot be read ({type(error).__name__}: {first_line(error)})"
        ) from error
    if array.shape != shape or array.dtype != dtype:
        raise CheckpointError(f"{path}: {name!r} does not hold what its header says")
    return array


def _values_problem(name: str, array: np.ndarray) -> str:
    if np.issubdtype(array.dtype, np.floating) and not np.isfinite(array).all():
        return "holds values that are not finite"
    if name in _BINARY_ARRAYS and not np.isin(array, (0.0, 1.0)).all():
        return "holds values other than 0 and 1"
    return ""


def _buffer_contents(
    npz: NpzFile, buffer: ReplayBuffer, path: Path
) -> tuple[int, bool, dict[str, np.ndarray]]:
    fresh = _buffer_arrays(buffer)
    names, wanted = set(npz.files), set(fresh) | set(_BUFFER_SCALARS)
    if names != wanted:
        raise CheckpointError(
            f"{path} does not fit the run's replay buffer (missing "
            f"{sorted(wanted - names)}, unknown {sorted(names - wanted)})"
        )
    pos = int(_npz_array(npz, "pos", (), _BUFFER_SCALARS["pos"], path))
    full = bool(_npz_array(npz, "full", (), _BUFFER_SCALARS["full"], path))
    if not 0 <= pos < buffer.buffer_size:
        raise CheckpointError(
            f"{path}: pos {pos} lies outside the run's buffer of {buffer.buffer_size} transitions"
        )
    rows = _buffer_rows(buffer, pos, full)
    arrays: dict[str, np.ndarray] = {}
    for name, target in fresh.items():
        array = _npz_array(npz, name, (rows, *target.shape[1:]), target.dtype, path)
        problem = _values_problem(name, array)
        if problem:
            raise CheckpointError(f"{path}: {name!r} {problem}")
        arrays[name] = array
    return pos, full, arrays


def _read_buffer(path: Path, buffer: ReplayBuffer) -> tuple[int, bool, dict[str, np.ndarray]]:
    """The replay buffer's position, fill flag and arrays, checked against ``buffer``."""
    try:
        loaded = np.load(path, allow_pickle=False)
    except Exception as error:  # numpy and zipfile raise many types for a bad file
        raise CheckpointError(
            f"{path} cannot be read as .npz ({type(error).__name__}: {first_line(error)})"
        ) from error
    if not isinstance(loaded, NpzFile):
        raise CheckpointError(f"{path} is not an .npz archive of arrays")
    with loaded as npz:
        return _buffer_contents(npz, buffer, path)


def _replay(model: SAC) -> ReplayBuffer:
    """The run's replay buffer (SAC's constructor makes it; only SB3's own save drops it)."""
    assert model.replay_buffer is not None, "SAC makes its replay buffer in its constructor"
    return model.replay_buffer


def _set_pcg64(bits: np.random.PCG64, state: _RngState) -> None:
    """Put a checked generator state into ``bits``."""
    bits.state = {
        "bit_generator": state.bit_generator,
        "state": {"state": state.state.state, "inc": state.state.inc},
        "has_uint32": state.has_uint32,
        "uinteger": state.uinteger,
    }


def _generator(state: _RngState, where: str) -> np.random.Generator:
    bits = np.random.PCG64()
    generator = np.random.Generator(bits)
    try:
        _set_pcg64(bits, state)
    except (ValueError, TypeError, OverflowError) as error:
        raise CheckpointError(f"{where} is not a generator state numpy accepts: {error}") from error
    return generator
