"""Writing policies, and the one training-checkpoint scheme (for every trainer).

This module saves and resumes a run; beside it, :mod:`~acord_bench.policies.policy_export`
writes a shipped policy, :mod:`~acord_bench.policies.checkpoint_files` holds the checkpoint's
file names and ``state.json``'s schema, and :mod:`~acord_bench.policies.checkpoint_checks`
reads its tensors and arrays back, checked. The names below are importable from here.

**Shipped policies** (:func:`save_policy`) are *weights only*: a ``policy.pt`` holding a flat
dict of tensors (``torch.save``) and a ``policy.json`` manifest next to it with everything
needed to rebuild and trust the actor: the architecture, observation and action spaces,
behaviour features, the sha256 of the weights file, how it was trained (command, seed, steps,
wall time), its evaluation scores and package versions. Reading them back (checked before a
tensor is read) is :mod:`acord_bench.policies.serving`'s job, which needs no
stable-baselines3; :func:`load_discriminators` here reads an ACORD policy's W_j for
inspection.

**Training checkpoints** (:func:`save_training_checkpoint`, :func:`load_training_checkpoint`,
:class:`~acord_bench.policies.resumable.TrainingCheckpointCallback`) are the local files
of one user's run, for resuming it, in ``<run_dir>/checkpoint/``. The same scheme serves ACORD
(:class:`~acord_bench.policies.acord_algorithm.Acord`) and plain SAC runs such as a style
library policy (anything shaped like :class:`SacRun`). They are never shipped, and they hold
data only, never code: a checkpoint folder is a file a user can be handed, and unpickling one
(SB3's own ``SAC.load`` and ``load_replay_buffer``) would run whatever it holds. Format
version :data:`TRAINING_FORMAT_VERSION`:

* ``model.pt``: the SAC networks (actor, critics, target critics) and the optimisers' state
  as state dicts of tensors, with the entropy coefficient's log and its optimiser when it is
  tuned (``torch.save``; read with ``torch.load(weights_only=True)``);
* ``replay_buffer.npz``: every array of the replay buffer (SB3's ``observations``,
  ``next_observations``, ``actions``, ``rewards``, ``dones``, ``timeouts`` and those of a
  subclass, such as ACORD's feature values, k, failure flags, env rewards, progress and
  penalties), only the rows written so far, with ``pos`` and ``full``
  (``np.load(allow_pickle=False)``);
* ``discriminators.pt`` (ACORD): the discriminators' weights and their optimiser's state;
* ``state.json``: the numbers SB3 keeps between ``learn`` calls (steps, gradient updates,
  episodes, learning-rate progress, the recent episodes' returns for its logs), the
  generator states (the action space's, for random warm-up actions; the base env's; the
  k-wrapper's), the seed, the wall time, the evaluation history, what the run must match
  (``fingerprint``) and each file's sha256 (against accidental damage: whoever can write the
  files can write the hashes).

Resuming never rebuilds anything from the files: the trainer builds the run from its own
command (the same constructor settings), and :func:`load_training_checkpoint` checks every
array and tensor against that run's spaces, buffer size and networks (names, shapes, dtypes,
finite values) before loading it in place. Anything that does not fit is a
:class:`~acord_bench.errors.CheckpointError`. A checkpoint of format version 1 (SB3's
pickle-based ``model.zip`` and ``replay_buffer.pkl``, written by acord-bench before the
change) is refused unread.
"""

from __future__ import annotations

import json
import os
import shutil
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.utils import set_random_seed

from acord_bench.errors import CheckpointError, ConfigFileError
from acord_bench.jsonable import to_jsonable
from acord_bench.policies.acord_algorithm import Acord
from acord_bench.policies.acord_evaluation import BehaviorEvaluation
from acord_bench.policies.checkpoint_checks import (
    _buffer_arrays,
    _buffer_rows,
    _entropy_tuning,
    _generator,
    _model_state,
    _module_state,
    _optimizer_state,
    _read_buffer,
    _read_tensors,
    _replay,
    _set_pcg64,
)
from acord_bench.policies.checkpoint_files import (
    _BUFFER,
    _CHECKPOINT,
    _DISCRIMINATORS,
    _FILES,
    _INCOMING,
    _MODEL,
    _PREVIOUS,
    _SAC_FILES,
    _STATE,
    TRAINING_FORMAT_VERSION,
    TRAINING_KIND,
    _cannot_resume,
    _checkpoint_directories,
    _Evaluation,
    _is_pickle_format,
    _pickle_format_error,
    _read_state,
    _State,
    checkpoint_steps,
    has_training_checkpoint,
)
from acord_bench.policies.policy_export import export_actor, load_discriminators, save_policy
from acord_bench.policies.serving import sha256_file
from acord_bench.tomlfile import validate

__all__ = [
    "TRAINING_FORMAT_VERSION",
    "TRAINING_KIND",
    "SacRun",
    "export_actor",
    "checkpoint_steps",
    "has_training_checkpoint",
    "load_discriminators",
    "load_training_checkpoint",
    "refuse_existing_checkpoint",
    "save_policy",
    "save_training_checkpoint",
]


class SacRun(Protocol):
    """A plain SAC run that the checkpoint scheme saves and resumes (e.g. a library policy).

    ``evaluations`` is a JSON-able history; ``fingerprint()`` what must match for a resume
    to make sense (set-up and spaces). To resume, the trainer builds the run (``model`` with
    the command's own SAC settings, on ``env``) and hands it to
    :func:`load_training_checkpoint`, which loads the checkpoint's state into it.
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
        return to_jsonable(dict(run.fingerprint()))
    # What must match for a resume to make sense: the behaviour features and the spaces.
    return {
        "features": [[f.name, f.direction] for f in run.features],
        "observation_shape": list(_box_shape(run.env.observation_space)),
        "action_shape": list(_box_shape(run.env.action_space)),
    }


def _box_shape(space: gym.Space[Any]) -> tuple[int, ...]:
    # ACORD runs on a Box observation and a Box action (Acord's constructor checks both).
    assert space.shape is not None, "a Box space has a shape"
    return space.shape


def _rng_state(generator: np.random.Generator) -> Mapping[str, object] | None:
    if not isinstance(generator.bit_generator, np.random.PCG64):
        return None
    return generator.bit_generator.state


def _model_tensors(model: SAC) -> dict[str, Any]:
    """What ``model.pt`` holds: state dicts and tensors only."""
    tensors: dict[str, Any] = {
        "policy": model.policy.state_dict(),
        "actor_optimizer": model.actor.optimizer.state_dict(),
        "critic_optimizer": model.critic.optimizer.state_dict(),
    }
    tuning = _entropy_tuning(model)
    if tuning is not None:
        log_ent_coef, optimizer = tuning
        tensors["log_ent_coef"] = log_ent_coef.detach().clone()
        tensors["ent_coef_optimizer"] = optimizer.state_dict()
    return tensors


def _sac_numbers(model: SAC) -> dict[str, Any]:
    return to_jsonable(
        {
            "n_updates": int(model._n_updates),
            "episode_num": int(model._episode_num),
            "progress_remaining": float(model._current_progress_remaining),
            "episode_infos": [dict(info) for info in model.ep_info_buffer or ()],
            "episode_successes": list(model.ep_success_buffer or ()),
            "action_space_rng": _rng_state(model.action_space.np_random),
            "entropy": "fixed" if model.ent_coef_optimizer is None else "auto",
        }
    )


def _save_buffer(buffer: ReplayBuffer, path: Path) -> None:
    rows = _buffer_rows(buffer, buffer.pos, buffer.full)
    # Each entry becomes a member of the .npz, named by its key (numpy before 2.1 has no
    # allow_pickle keyword, so none is passed: a buffer's arrays are never objects).
    contents: dict[str, Any] = {"pos": np.int64(buffer.pos), "full": np.bool_(buffer.full)}
    contents |= {name: value[:rows] for name, value in _buffer_arrays(buffer).items()}
    with open(path, "wb") as handle:
        np.savez(handle, **contents)


def save_training_checkpoint(run: Run, run_dir: str | Path) -> Path:
    """Save everything needed to resume ``run`` into ``<run_dir>/checkpoint/``.

    ``run`` is an :class:`Acord` or a plain :class:`SacRun`. The new checkpoint is written
    beside the old one and swapped in, so an interruption leaves either the old or the new
    checkpoint complete. Its files hold tensors, arrays and JSON, never pickled objects.
    """
    run_dir = Path(run_dir)
    incoming, current, previous = run_dir / _INCOMING, run_dir / _CHECKPOINT, run_dir / _PREVIOUS
    shutil.rmtree(incoming, ignore_errors=True)
    incoming.mkdir(parents=True)
    model = run.model
    torch.save(_model_tensors(model), incoming / _MODEL)
    _save_buffer(_replay(model), incoming / _BUFFER)
    state: dict[str, Any] = {
        "kind": TRAINING_KIND,
        "format_version": TRAINING_FORMAT_VERSION,
        "num_timesteps": int(model.num_timesteps),
        "seed": run.seed,
        "wall_time_s": run.wall_time_s,
        "fingerprint": _fingerprint(run),
        "sac": _sac_numbers(model),
        "base_env_rng": _rng_state(run.env.unwrapped.np_random),
    }
    if isinstance(run, Acord):
        torch.save(run.discriminators.training_state(), incoming / _DISCRIMINATORS)
        state["wrapper"] = run.env.get_state()
        state["evaluations"] = [e.to_dict() for e in run.evaluations]
    else:
        state["evaluations"] = list(run.evaluations)
    state["sha256"] = {name: sha256_file(incoming / name) for name in _files(run)}
    text = json.dumps(to_jsonable(state), indent=1, allow_nan=False)
    (incoming / _STATE).write_text(text, encoding="utf-8")
    shutil.rmtree(previous, ignore_errors=True)
    if current.exists():
        os.replace(current, previous)
    os.replace(incoming, current)
    shutil.rmtree(previous, ignore_errors=True)
    return current


def _evaluations(run: Run, state: _State, path: Path) -> list[Any]:
    if not isinstance(run, Acord):
        return list(state.evaluations)
    try:
        checked = [
            validate(_Evaluation, e, path, at=("evaluations", i))
            for i, e in enumerate(state.evaluations)
        ]
    except ConfigFileError as error:
        raise CheckpointError(str(error)) from error
    return [BehaviorEvaluation.from_dict(e.model_dump()) for e in checked]


def _restore_model(
    model: SAC,
    env: gym.Env,
    loaded: dict[str, Any],
    state: _State,
    buffer: tuple[int, bool, dict[str, np.ndarray]],
) -> None:
    """Load checked state into ``model``, the run's own SAC, as ``SAC.load`` would have."""
    # A fresh Monitor and VecEnv around the run's env, as SAC.load(env=...) made: no seed is
    # pending for the next reset (the constructor's would replay the run's first episodes),
    # and training starts with a reset (the interrupted episode is not resumed).
    model.set_env(env)
    model.policy.load_state_dict(loaded["policy"])
    model.actor.optimizer.load_state_dict(loaded["actor_optimizer"])
    model.critic.optimizer.load_state_dict(loaded["critic_optimizer"])
    tuning = _entropy_tuning(model)
    if "log_ent_coef" in loaded:  # only where the run tunes it too (_model_state)
        assert tuning is not None, "a tuned coefficient loads only into a run that tunes it"
        log_ent_coef, optimizer = tuning
        with torch.no_grad():
            log_ent_coef.copy_(loaded["log_ent_coef"])
        optimizer.load_state_dict(loaded["ent_coef_optimizer"])
    replay = _replay(model)
    pos, full, arrays = buffer
    for name, array in arrays.items():
        getattr(replay, name)[: len(array)] = array
    replay.pos, replay.full = pos, full
    sac = state.sac
    model.num_timesteps = state.num_timesteps
    model._n_updates = sac.n_updates
    model._episode_num = sac.episode_num
    model._current_progress_remaining = sac.progress_remaining
    window = model._stats_window_size
    model.ep_info_buffer = deque(
        (
            {k: float("nan") if v is None else v for k, v in info.items()}
            for info in sac.episode_infos
        ),
        maxlen=window,
    )
    model.ep_success_buffer = deque(sac.episode_successes, maxlen=window)
    if sac.action_space_rng is not None:
        generator = model.action_space.np_random
        if isinstance(generator.bit_generator, np.random.PCG64):
            _set_pcg64(generator.bit_generator, sac.action_space_rng)
    model.seed = state.seed


def load_training_checkpoint(run: Run, run_dir: str | Path, *, same_seed: bool = False) -> bool:
    """Restore ``run`` from ``<run_dir>/checkpoint/``; False if there is none.

    ``run`` is built afresh by its trainer from the command's own settings; the checkpoint's
    state is checked against it (spaces, buffer size, networks) and loaded into it in place:
    the SAC networks and optimisers (the entropy coefficient too where both tune it), the
    replay buffer, SB3's counters, the action space's and the base env's generators, the
    evaluation history and, for an :class:`Acord`, the discriminators and their optimiser
    and the k-wrapper's generator. The episode that was running when the checkpoint was
    written is not resumed: training restarts with a reset. No file is unpickled.
    ``same_seed``: refuse a ``run`` built with another seed than the checkpoint's (a resume
    goes on with the run's own; the command's would only be misrecorded).

    :raises CheckpointError: for a damaged checkpoint, one of a different set-up, or one in
        the pickle format of older acord-bench versions (refused unread).
    """
    run_dir = Path(run_dir)
    directory = next(
        (run_dir / n for n in (_CHECKPOINT, _PREVIOUS) if (run_dir / n / _STATE).is_file()), None
    )
    if directory is None:
        return False
    state = _read_state(directory, run_dir)
    fingerprint = _fingerprint(run)
    if state.fingerprint != fingerprint:
        raise CheckpointError(
            f"{directory} was written by a run with a different set-up "
            f"({state.fingerprint} vs {fingerprint}); use a fresh run directory"
        )
    seeds = (state.seed, run.seed)
    if same_seed and None not in seeds and int(state.seed or 0) != int(run.seed or 0):
        # the resumed run would go on under its own seed while its manifest said this one
        raise CheckpointError(
            f"{directory} was trained with seed {state.seed}, and this command gives seed "
            f"{run.seed}: a resume goes on with the run's own seed; repeat it (--seed "
            f"{state.seed}) or train another seed in a fresh run directory"
        )
    for name in _files(run):
        file = directory / name
        if not file.is_file() or sha256_file(file) != state.sha256.get(name):
            raise _cannot_resume(directory, f"{file} is missing or damaged (sha256 mismatch)")
    acord = run if isinstance(run, Acord) else None
    model = run.model
    try:
        loaded = _model_state(
            model,
            _read_tensors(directory / _MODEL, model.device),
            state.sac.entropy,
            directory / _MODEL,
        )
        buffer = _read_buffer(directory / _BUFFER, _replay(model))
        evaluations = _evaluations(run, state, directory / _STATE)
        base_rng = (
            None
            if state.base_env_rng is None
            else _generator(state.base_env_rng, f"{directory / _STATE}: base_env_rng")
        )
        discriminators: dict[str, Any] = {}
        if acord is not None:
            discriminators = _discriminator_state(acord, directory, state)
    except CheckpointError as error:
        raise _cannot_resume(directory, str(error)) from error
    _restore_model(model, run.env, loaded, state, buffer)
    # Fresh but reproducible global streams for the rest of the run.
    set_random_seed((int(state.seed or 0) + state.num_timesteps) % (2**32))
    if acord is not None:
        acord.discriminators.load_state_dict(discriminators["model"])
        acord.discriminators.optimizer.load_state_dict(discriminators["optimizer"])
        acord.env.set_state(discriminators["wrapper"])
        acord.evaluations = evaluations
    else:
        run.evaluations = evaluations
    if base_rng is not None:
        run.env.unwrapped.np_random = base_rng
    run.wall_time_s = float(state.wall_time_s)
    return True


def _discriminator_state(acord: Acord, directory: Path, state: _State) -> dict[str, Any]:
    """``discriminators.pt`` and the k-wrapper's state, checked against ``acord``."""
    path = directory / _DISCRIMINATORS
    saved = _read_tensors(path, acord.discriminators.device)
    if set(saved) != {"model", "optimizer"}:
        raise CheckpointError(
            f"{path} holds {sorted(map(str, saved))}, not the discriminators' model and optimizer"
        )
    wrapper = state.wrapper
    if wrapper is None or len(wrapper.k) != acord.env.n_features:
        raise CheckpointError(
            f"{directory / _STATE}: wrapper does not hold the k of "
            f"{acord.env.n_features} behaviour parameters"
        )
    if wrapper.rng is not None:
        _generator(wrapper.rng, f"{directory / _STATE}: wrapper.rng")  # checked, set below
    return {
        "model": _module_state(acord.discriminators, saved["model"], f"{path}: model"),
        "optimizer": _optimizer_state(
            acord.discriminators.optimizer, saved["optimizer"], f"{path}: optimizer"
        ),
        "wrapper": wrapper.model_dump(),
    }


def refuse_existing_checkpoint(out_dir: Path, resume: bool) -> None:
    """Raise unless ``out_dir`` is free for a new run (or ``resume`` asks to continue it)."""
    if not resume and has_training_checkpoint(out_dir):
        if any(_is_pickle_format(d) for d in _checkpoint_directories(Path(out_dir))):
            raise _pickle_format_error(Path(out_dir))
        raise CheckpointError(
            f"{out_dir} already holds a training checkpoint: pass --resume to continue it "
            "(from Python: resume=True), or choose another directory"
        )
