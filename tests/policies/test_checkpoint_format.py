"""The training checkpoint's format holds data, never code, and resumes as SB3's pickles did.

A checkpoint folder is a file a user can be handed: whatever its files hold must end as the
resumed run or as a :class:`CheckpointError`, and nothing in them is ever run.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import pickle
import shutil
import tempfile
import zipfile
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.utils import set_random_seed

from acord_bench.errors import CheckpointError
from acord_bench.policies.acord_algorithm import Acord
from acord_bench.policies.acord_evaluation import BehaviorEvaluation
from acord_bench.policies.acord_reward import BehaviorFeature
from acord_bench.policies.checkpoint import (
    TRAINING_KIND,
    load_training_checkpoint,
    refuse_existing_checkpoint,
    save_training_checkpoint,
)
from acord_bench.policies.serving import sha256_file

OMEGA = BehaviorFeature("omega", extract=2, low=-8.0, high=8.0, direction=-1)
FILES = ("model.pt", "replay_buffer.npz", "discriminators.pt")


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def _acord(seed: int = 0, temporal_smoothness: float = 0.0) -> Acord:
    return Acord(
        lambda: gym.make("Pendulum-v1"),
        [OMEGA],
        resample_every=100,
        sac_kwargs={
            "learning_starts": 50,
            "batch_size": 32,
            "buffer_size": 1_000,
            "policy_kwargs": {"net_arch": [32, 16]},
        },
        discriminator_kwargs={"update_every": 25, "batch_size": 64, "hidden_sizes": (8, 8)},
        eval_kwargs={"eval_freq": 100, "levels": 2, "rollout_steps": 10, "warmup_steps": 2},
        seed=seed,
        temporal_smoothness=temporal_smoothness,
    )


class _PlainRun:
    """A plain SAC run shaped like ``SacRun`` (what a style-library policy is)."""

    def __init__(self, seed: int, ent_coef: str | float, buffer_size: int = 100) -> None:
        self.env = gym.make("Pendulum-v1")
        self.model = SAC(
            "MlpPolicy",
            self.env,
            learning_starts=80,
            batch_size=16,
            buffer_size=buffer_size,
            policy_kwargs={"net_arch": [16]},
            ent_coef=ent_coef,
            seed=seed,
        )
        self.seed: int | None = seed
        self.wall_time_s = 0.0
        self.evaluations: list[dict[str, Any]] = [{"timesteps": 0, "completion": None}]

    def fingerprint(self) -> dict[str, Any]:
        return {"env": "Pendulum-v1"}


# -- the format before this one: SB3's pickles, written and read as acord-bench 1 did ------


def _save_the_pickle_way(run: Any, directory: Path) -> None:
    """What acord-bench wrote before format 2 (only ever read here, on this test's own files)."""
    directory.mkdir(parents=True)
    run.model.save(directory / "model.zip")
    run.model.save_replay_buffer(directory / "replay_buffer.pkl")
    generator = run.env.unwrapped.np_random
    state: dict[str, Any] = {
        "kind": TRAINING_KIND,
        "format_version": 1,
        "num_timesteps": int(run.model.num_timesteps),
        "seed": run.seed,
        "wall_time_s": run.wall_time_s,
        "base_env_rng": generator.bit_generator.state,
    }
    names = ["model.zip", "replay_buffer.pkl"]
    if isinstance(run, Acord):
        state["fingerprint"] = {
            "features": [["omega", -1]],
            "observation_shape": [4],
            "action_shape": [1],
        }
        torch.save(run.discriminators.training_state(), directory / "discriminators.pt")
        state["wrapper"] = run.env.get_state()
        state["evaluations"] = [e.to_dict() for e in run.evaluations]
        names.append("discriminators.pt")
    else:
        state["fingerprint"] = run.fingerprint()
        state["evaluations"] = list(run.evaluations)
    state["sha256"] = {name: sha256_file(directory / name) for name in names}
    (directory / "state.json").write_text(json.dumps(state), encoding="utf-8")


def _resume_the_pickle_way(run: Any, directory: Path) -> None:
    """acord-bench 1's load_training_checkpoint (SAC.load and load_replay_buffer)."""
    state = json.loads((directory / "state.json").read_text(encoding="utf-8"))
    model = SAC.load(directory / "model.zip", env=run.env, device="cpu", seed=None)
    model.load_replay_buffer(directory / "replay_buffer.pkl")
    model.seed = state["seed"]
    set_random_seed((int(state["seed"] or 0) + int(state["num_timesteps"])) % (2**32))
    if isinstance(run, Acord):
        run.replace_model(model)
        run.discriminators.load_training_state(
            torch.load(directory / "discriminators.pt", weights_only=True)
        )
        run.env.set_state(state["wrapper"])
        run.evaluations = [BehaviorEvaluation.from_dict(e) for e in state["evaluations"]]
    else:
        run.model = model
        run.evaluations = list(state["evaluations"])
    generator = np.random.Generator(np.random.PCG64())
    generator.bit_generator.state = state["base_env_rng"]
    run.env.unwrapped.np_random = generator
    run.wall_time_s = float(state["wall_time_s"])


def _assert_same_tensors(mine: Any, theirs: Any, where: str) -> None:
    if isinstance(mine, torch.Tensor):
        assert torch.equal(mine, theirs), where
    elif isinstance(mine, dict):
        assert mine.keys() == theirs.keys(), where
        for key in mine:
            _assert_same_tensors(mine[key], theirs[key], f"{where}.{key}")
    elif isinstance(mine, list | tuple):
        assert len(mine) == len(theirs), where
        for i, (a, b) in enumerate(zip(mine, theirs, strict=True)):
            _assert_same_tensors(a, b, f"{where}[{i}]")
    else:
        assert mine == theirs, where


def _buffer(model: SAC) -> ReplayBuffer:
    assert model.replay_buffer is not None, "SAC makes its buffer in its constructor"
    return model.replay_buffer


def _episodes(model: SAC) -> deque[dict[str, Any]]:
    """SB3's record of the recent finished episodes (made when learning starts)."""
    assert model.ep_info_buffer is not None, "the model has learned"
    return model.ep_info_buffer


def _assert_same_training(mine: SAC, theirs: SAC) -> None:
    """Every number SAC trains with: networks, optimisers, entropy, buffer, counters."""
    _assert_same_tensors(mine.policy.state_dict(), theirs.policy.state_dict(), "policy")
    for name in ("actor", "critic"):
        _assert_same_tensors(
            getattr(mine, name).optimizer.state_dict(),
            getattr(theirs, name).optimizer.state_dict(),
            f"{name}.optimizer",
        )
    assert (mine.ent_coef_optimizer is None) == (theirs.ent_coef_optimizer is None)
    if mine.ent_coef_optimizer is not None and theirs.ent_coef_optimizer is not None:
        assert mine.log_ent_coef is not None and theirs.log_ent_coef is not None
        assert torch.equal(mine.log_ent_coef, theirs.log_ent_coef)
        _assert_same_tensors(
            mine.ent_coef_optimizer.state_dict(),
            theirs.ent_coef_optimizer.state_dict(),
            "ent_coef_optimizer",
        )
    ours, old = _buffer(mine), _buffer(theirs)
    assert (ours.pos, ours.full) == (old.pos, old.full)
    for name, value in vars(old).items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(getattr(ours, name), value, err_msg=name)
    assert (mine.num_timesteps, mine._n_updates, mine._episode_num) == (
        theirs.num_timesteps,
        theirs._n_updates,
        theirs._episode_num,
    )
    # The finished episodes' returns and lengths (SB3's logs; "t" is wall time).
    assert [(e["r"], e["l"]) for e in _episodes(mine)] == [
        (e["r"], e["l"]) for e in _episodes(theirs)
    ]


def test_an_acord_resume_trains_exactly_as_from_the_pickle_format(tmp_path: Path) -> None:
    # Temporal smoothness is on: its hook on the actor's optimiser must survive the load.
    acord = _acord(temporal_smoothness=1.0)
    acord.learn(250, progress_bar=False)  # one 200-step episode finished
    assert len(_episodes(acord.model)) == 1
    save_training_checkpoint(acord, tmp_path / "new")
    _save_the_pickle_way(acord, tmp_path / "old" / "checkpoint")

    ours = _acord(seed=7, temporal_smoothness=1.0)
    assert load_training_checkpoint(ours, tmp_path / "new")
    ours.learn(100, reset_num_timesteps=False, progress_bar=False)
    before = _acord(seed=7, temporal_smoothness=1.0)
    _resume_the_pickle_way(before, tmp_path / "old" / "checkpoint")
    before.learn(100, reset_num_timesteps=False, progress_bar=False)

    assert ours.num_timesteps == 350 and ours.model._n_updates == 300
    assert len(_episodes(ours.model)) == 1
    _assert_same_training(ours.model, before.model)
    _assert_same_tensors(
        ours.discriminators.training_state(),
        before.discriminators.training_state(),
        "discriminators",
    )
    assert ours.env.get_state() == before.env.get_state()
    assert [e.to_dict() for e in ours.evaluations] == [e.to_dict() for e in before.evaluations]
    assert [e.timesteps for e in ours.evaluations] == [100, 200, 300]
    assert ours.temporal_smoothness is not None and ours.temporal_smoothness.last_value > 0


@pytest.mark.parametrize("ent_coef", ["auto", 0.1])
def test_a_plain_sac_resume_trains_exactly_as_from_the_pickle_format(
    tmp_path: Path, ent_coef: str | float
) -> None:
    # Checkpointed during the random warm-up (learning starts at 80), and the 100-transition
    # buffer wraps after the resume.
    run = _PlainRun(0, ent_coef)
    run.model.learn(60)
    assert not _buffer(run.model).full
    save_training_checkpoint(run, tmp_path / "new")
    _save_the_pickle_way(run, tmp_path / "old" / "checkpoint")

    # One after the other: each resume re-seeds the global generators the training draws on.
    ours = _PlainRun(3, ent_coef)
    assert load_training_checkpoint(ours, tmp_path / "new")
    ours.model.learn(140, reset_num_timesteps=False)
    before = _PlainRun(3, ent_coef)
    _resume_the_pickle_way(before, tmp_path / "old" / "checkpoint")
    before.model.learn(140, reset_num_timesteps=False)
    assert _buffer(ours.model).full and ours.model.num_timesteps == 200
    _assert_same_training(ours.model, before.model)
    assert ours.evaluations == before.evaluations == [{"timesteps": 0, "completion": None}]
    assert ours.model.seed == 0


def test_the_checkpoint_holds_only_tensors_arrays_and_json(tmp_path: Path) -> None:
    acord = _acord()
    acord.learn(60, progress_bar=False)
    directory = save_training_checkpoint(acord, tmp_path)
    assert sorted(p.name for p in directory.iterdir()) == sorted([*FILES, "state.json"])
    for name in ("model.pt", "discriminators.pt"):
        torch.load(directory / name, weights_only=True)
    with np.load(directory / "replay_buffer.npz", allow_pickle=False) as npz:
        arrays = {name: npz[name] for name in npz.files}
    # Only the 60 rows written so far, ACORD's own arrays beside SB3's.
    assert arrays["observations"].shape == (60, 1, 4) and int(arrays["pos"]) == 60
    assert {"features", "k", "failures", "env_rewards", "progress", "penalties"} <= set(arrays)
    np.testing.assert_array_equal(arrays["k"], acord.replay_buffer.k[:60])
    json.loads((directory / "state.json").read_text(encoding="utf-8"))


# -- code in a checkpoint is never run ----------------------------------------------------------


class _WritesMarker:
    """Unpickled, this creates the file ``path``: it stands in for any code an attacker pickles."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self) -> tuple[Any, ...]:
        return (open, (self.path, "w"))


def _rehash(directory: Path) -> None:
    # The attacker rewrites the hashes too: they protect against accidents only.
    state = json.loads((directory / "state.json").read_text(encoding="utf-8"))
    state["sha256"] = {name: sha256_file(directory / name) for name in state["sha256"]}
    (directory / "state.json").write_text(json.dumps(state), encoding="utf-8")


def _with_pickled_data(zip_path: Path, payload: bytes) -> None:
    """SB3's model.zip with its pickled observation space replaced by ``payload``."""
    with zipfile.ZipFile(zip_path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    data["observation_space"][":serialized:"] = base64.b64encode(payload).decode()
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(zip_path, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)


@pytest.fixture(scope="module")
def trained() -> Acord:
    torch.set_num_threads(1)
    acord = _acord()
    acord.learn(120, progress_bar=False)
    return acord


def test_a_pickle_format_checkpoint_is_refused_unread(trained: Acord, tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    legacy = run_dir / "checkpoint"
    _save_the_pickle_way(trained, legacy)
    in_zip, in_buffer = tmp_path / "ran-model-zip", tmp_path / "ran-replay-buffer"
    _with_pickled_data(legacy / "model.zip", pickle.dumps(_WritesMarker(in_zip)))
    (legacy / "replay_buffer.pkl").write_bytes(pickle.dumps(_WritesMarker(in_buffer)))
    _rehash(legacy)

    with pytest.raises(CheckpointError, match="older acord-bench in SB3's pickle format") as info:
        load_training_checkpoint(_acord(), run_dir)
    message = str(info.value)
    assert "no longer read for safety" in message and f"delete {legacy}" in message
    assert "without --resume" in message
    # A fresh run into the same directory is told the same, not "pass --resume".
    with pytest.raises(CheckpointError, match="pickle format"):
        refuse_existing_checkpoint(run_dir, resume=False)
    assert not in_zip.exists() and not in_buffer.exists()
    # The files are hostile indeed: SB3's own readers run them.
    load_from_zip_file(legacy / "model.zip")
    pickle.loads((legacy / "replay_buffer.pkl").read_bytes())
    assert in_zip.exists() and in_buffer.exists()
    # Deleting the checkpoint, as the message says, frees the directory for a fresh run.
    shutil.rmtree(legacy)
    refuse_existing_checkpoint(run_dir, resume=False)
    assert not load_training_checkpoint(_acord(), run_dir)


def _hostile_npz(path: Path, marker: Path) -> None:
    with np.load(path, allow_pickle=False) as npz:
        arrays = {name: npz[name] for name in npz.files}
    arrays["observations"] = np.array([_WritesMarker(marker)], dtype=object)
    np.savez(path, **arrays)


def _hostile_tensors(path: Path, marker: Path) -> None:
    saved = torch.load(path, weights_only=True)
    key = next(iter(saved))
    saved[key] = {"weight": _WritesMarker(marker)}
    torch.save(saved, path)


@pytest.mark.parametrize("name", FILES)
def test_code_pickled_into_any_checkpoint_file_is_never_run(
    trained: Acord, tmp_path: Path, name: str
) -> None:
    directory = save_training_checkpoint(trained, tmp_path)
    marker = tmp_path / "ran"
    (_hostile_npz if name.endswith(".npz") else _hostile_tensors)(directory / name, marker)
    _rehash(directory)
    with pytest.raises(CheckpointError, match=f"{name}.*(objects other than tensors|is object)"):
        load_training_checkpoint(_acord(), tmp_path)
    assert not marker.exists()
    # The file is hostile indeed: read the trusting way, it runs.
    if name.endswith(".npz"):
        with np.load(directory / name, allow_pickle=True) as npz:
            npz["observations"]
    else:
        torch.load(directory / name, weights_only=False)
    assert marker.exists()


# -- damaged or ill-shaped files are a CheckpointError ------------------------------------------

Edit = Callable[[Path], object]  # what it returns is not read


def _edit_npz(change: Callable[[dict[str, np.ndarray]], object]) -> Edit:
    def edit(directory: Path) -> None:
        path = directory / "replay_buffer.npz"
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
        change(arrays)
        with open(path, "wb") as handle:
            np.savez(handle, **arrays)

    return edit


def _edit_tensors(name: str, change: Callable[[dict[str, Any]], Any]) -> Edit:
    """``change`` edits the file's dict in place (what it returns is ignored)."""

    def edit(directory: Path) -> None:
        path = directory / name
        saved = torch.load(path, weights_only=True)
        change(saved)
        torch.save(saved, path)

    return edit


def _edit_state(change: Callable[[dict[str, Any]], Any], whole: bool = False) -> Edit:
    """``change`` edits state.json's dict in place, or with ``whole`` returns what to write."""

    def edit(directory: Path) -> None:
        path = directory / "state.json"
        state = json.loads(path.read_text(encoding="utf-8"))
        replaced = change(state)
        path.write_text(json.dumps(replaced if whole else state), encoding="utf-8")

    return edit


def _write(name: str, content: bytes) -> Edit:
    return lambda directory: (directory / name).write_bytes(content)


def _first_weight(saved: dict[str, Any]) -> str:
    return next(key for key in saved["policy"] if key.endswith("weight"))


def _set(container: dict[Any, Any], key: Any, value: Any) -> None:
    container[key] = value


def _npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


DAMAGE: dict[str, tuple[Edit, str]] = {
    # the replay buffer
    "observations of another dtype": (
        _edit_npz(lambda a: _set(a, "observations", a["observations"].astype(np.float64))),
        "'observations' is float64",
    ),
    "actions of another shape": (
        _edit_npz(lambda a: _set(a, "actions", np.zeros((120, 1, 2), np.float32))),
        "shape",
    ),
    "an array missing": (_edit_npz(lambda a: a.pop("k")), r"missing \['k'\]"),
    "an array unknown": (
        _edit_npz(lambda a: _set(a, "extra", np.zeros(3))),
        r"unknown \['extra'\]",
    ),
    "pos outside the buffer": (
        _edit_npz(lambda a: _set(a, "pos", np.int64(5_000))),
        "outside the run's buffer",
    ),
    "full, with too few rows": (_edit_npz(lambda a: _set(a, "full", np.bool_(True))), "shape"),
    "pos of another dtype": (_edit_npz(lambda a: _set(a, "pos", np.float64(3))), "'pos'"),
    "a non-finite reward": (_edit_npz(lambda a: a["rewards"].__setitem__(3, np.nan)), "not finite"),
    "dones that are not flags": (
        _edit_npz(lambda a: a["dones"].__setitem__(3, 0.5)),
        "other than 0 and 1",
    ),
    "a bare .npy": (_write("replay_buffer.npz", _npy_bytes(np.zeros(4))), "not an .npz"),
    "garbage for the buffer": (_write("replay_buffer.npz", b"PK\x03\x04garbage"), "cannot be read"),
    # the networks and optimisers
    "a weight of another shape": (
        _edit_tensors("model.pt", lambda s: _set(s["policy"], _first_weight(s), torch.zeros(3, 3))),
        "shape",
    ),
    "a weight missing": (
        _edit_tensors("model.pt", lambda s: s["policy"].pop(_first_weight(s))),
        "missing",
    ),
    "a weight under a number": (
        _edit_tensors("model.pt", lambda s: _set(s["policy"], 5, torch.zeros(1))),
        r"unknown \['5'\]",
    ),
    "a weight that is a list": (
        _edit_tensors("model.pt", lambda s: _set(s["policy"], _first_weight(s), [1.0, 2.0])),
        "is a list",
    ),
    "a non-finite weight": (
        _edit_tensors(
            "model.pt",
            lambda s: s["policy"][_first_weight(s)].view(-1).__setitem__(0, float("inf")),
        ),
        "not finite",
    ),
    "Adam moments of another shape": (
        _edit_tensors(
            "model.pt", lambda s: _set(s["actor_optimizer"]["state"][0], "exp_avg", torch.zeros(2))
        ),
        "state of parameter 0 exp_avg",
    ),
    "a negative second moment": (
        _edit_tensors(
            "model.pt",
            lambda s: s["critic_optimizer"]["state"][0]["exp_avg_sq"].view(-1).__setitem__(0, -1.0),
        ),
        "negative",
    ),
    "an Adam step missing": (
        _edit_tensors("model.pt", lambda s: s["actor_optimizer"]["state"][0].pop("step")),
        "Adam keeps",
    ),
    "optimiser state of an unknown parameter": (
        _edit_tensors("model.pt", lambda s: _set(s["actor_optimizer"]["state"], 999, {})),
        "lacks",
    ),
    "other parameter groups": (
        _edit_tensors(
            "model.pt", lambda s: s["critic_optimizer"]["param_groups"][0]["params"].pop()
        ),
        "parameter groups",
    ),
    "the entropy coefficient missing": (
        _edit_tensors("model.pt", lambda s: s.pop("log_ent_coef")),
        "a SAC checkpoint holds",
    ),
    "a bare tensor for the model": (
        lambda d: torch.save(torch.zeros(3), d / "model.pt"),
        "not a dict of tensors",
    ),
    "garbage for the model": (_write("model.pt", b"\x00" * 64), "cannot be read as tensors"),
    "a discriminator weight of another shape": (
        _edit_tensors(
            "discriminators.pt", lambda s: _set(s["model"], next(iter(s["model"])), torch.zeros(1))
        ),
        "discriminators.pt: model",
    ),
    "discriminators without their optimiser": (
        _edit_tensors("discriminators.pt", lambda s: s.pop("optimizer")),
        "model and optimizer",
    ),
    # state.json
    "a count missing": (
        _edit_state(lambda s: s["sac"].pop("n_updates")),
        "'sac.n_updates': missing",
    ),
    "steps of another type": (
        _edit_state(lambda s: _set(s, "num_timesteps", 1.5)),
        "'num_timesteps'",
    ),
    "a count of another type": (
        _edit_state(lambda s: _set(s["sac"], "episode_num", "12")),
        "'sac.episode_num'",
    ),
    "k outside [0, 1]": (
        _edit_state(lambda s: _set(s["wrapper"], "k", [2.0])),
        r"'wrapper.k\[0\]'",
    ),
    "k of the wrong length": (
        _edit_state(lambda s: _set(s["wrapper"], "k", [0.1, 0.2])),
        "1 behaviour parameters",
    ),
    "a generator state out of range": (
        _edit_state(lambda s: _set(s["base_env_rng"]["state"], "state", -1)),
        "'base_env_rng.state.state'",
    ),
    "an evaluation that is not numbers": (
        _edit_state(lambda s: _set(s["evaluations"][0], "rho", ["x"])),
        r"'evaluations\[0\].rho\[0\]'",
    ),
    "an unknown entropy mode": (
        _edit_state(lambda s: _set(s["sac"], "entropy", "maybe")),
        "'sac.entropy'",
    ),
    "an unknown field": (_edit_state(lambda s: _set(s, "extra", 1)), "unknown field"),
    "NaN in the JSON": (_write("state.json", b'{"kind": NaN}'), "unreadable"),
    "a list for the state": (_edit_state(lambda s: [s], whole=True), "not an acord-bench training"),
    "another format": (_edit_state(lambda s: _set(s, "format_version", 3)), "unsupported format 3"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_damaged_or_ill_shaped_files_are_a_checkpoint_error(
    trained: Acord, tmp_path: Path, damage: str
) -> None:
    edit, problem = DAMAGE[damage]
    directory = save_training_checkpoint(trained, tmp_path)
    edit(directory)
    if (directory / "state.json").read_text(encoding="utf-8").startswith("{"):
        with contextlib.suppress(KeyError, TypeError, ValueError):
            _rehash(directory)  # unless the edit broke state.json on purpose
    fresh = _acord(seed=3)
    before = fresh.model.policy.state_dict()["actor.mu.weight"].clone()
    with pytest.raises(CheckpointError, match=problem) as info:
        load_training_checkpoint(fresh, tmp_path)
    assert f"Delete {directory}" in str(info.value)
    # Nothing was loaded from a checkpoint that does not fit.
    assert fresh.num_timesteps == 0
    assert torch.equal(fresh.model.policy.state_dict()["actor.mu.weight"], before)


@pytest.fixture(scope="module")
def pristine(trained: Acord, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_training_checkpoint(trained, tmp_path_factory.mktemp("pristine"))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    name=st.sampled_from([*FILES, "state.json"]),
    cut=st.floats(0.0, 1.0, exclude_max=True),
    flips=st.lists(
        st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 255)), max_size=8
    ),
    truncate=st.booleans(),
)
def test_any_damage_to_a_file_loads_or_is_a_checkpoint_error(
    pristine: Path, name: str, cut: float, flips: list[tuple[float, int]], truncate: bool
) -> None:
    with tempfile.TemporaryDirectory() as folder:
        run_dir = Path(folder)
        directory = run_dir / "checkpoint"
        shutil.copytree(pristine, directory)
        data = bytearray((directory / name).read_bytes())
        if truncate:
            data = data[: int(cut * len(data))]
        for where, byte in flips:
            if data:
                data[int(where * len(data))] = byte
        (directory / name).write_bytes(bytes(data))
        if name != "state.json":
            _rehash(directory)
        try:
            loaded = load_training_checkpoint(_acord(seed=3), run_dir)
        except CheckpointError:
            return
        assert loaded


_JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**130), 2**130)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=4),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=5,
)


def _replace_somewhere(tree: Any, data: st.DataObject, values: st.SearchStrategy[Any]) -> None:
    """Walk down ``tree`` (dicts and lists) to a random entry; replace it by a drawn value,
    remove it, or add a drawn value beside it under a new key."""
    node = tree
    while True:
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        key = data.draw(st.sampled_from(keys))
        child = node[key]
        if not (isinstance(child, dict | list) and child) or data.draw(st.booleans()):
            break
        node = child
    change = data.draw(st.sampled_from(["replace", "remove", "add"]))
    if isinstance(node, dict) and change == "remove":
        del node[key]
    elif isinstance(node, dict) and change == "add":
        node[data.draw(st.integers(-2, 999) | st.text(max_size=4))] = data.draw(values)
    else:
        node[key] = data.draw(values)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_any_value_anywhere_in_state_json_loads_or_is_a_checkpoint_error(
    pristine: Path, data: st.DataObject
) -> None:
    state = json.loads((pristine / "state.json").read_text(encoding="utf-8"))
    _replace_somewhere(state, data, _JSON)
    with tempfile.TemporaryDirectory() as folder:
        shutil.copytree(pristine, Path(folder) / "checkpoint")
        (Path(folder) / "checkpoint" / "state.json").write_text(json.dumps(state), encoding="utf-8")
        try:
            loaded = load_training_checkpoint(_acord(seed=3), Path(folder))
        except CheckpointError:
            return
        assert loaded


_TENSORS = st.builds(
    lambda shape, dtype, fill: torch.full(shape, fill).to(dtype),
    shape=st.lists(st.integers(0, 4), max_size=3).map(tuple),
    dtype=st.sampled_from([torch.float32, torch.float64, torch.int64, torch.bool]),
    fill=st.sampled_from([0.0, 1.0, -1.0, float("nan"), float("inf")]),
)
_TENSOR_FILE_VALUES = _TENSORS | _JSON | st.tuples(st.floats(allow_nan=False), st.integers())
_ARRAYS = st.builds(
    lambda shape, dtype, fill: np.full(shape, fill).astype(dtype),
    shape=st.lists(st.integers(0, 4), max_size=3).map(tuple),
    dtype=st.sampled_from([np.float32, np.float64, np.int64, np.bool_, np.uint8]),
    fill=st.sampled_from([0.0, 1.0, -1.0, 0.5]),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(FILES), data=st.data())
def test_any_value_anywhere_in_a_tensor_or_array_file_loads_or_is_a_checkpoint_error(
    pristine: Path, name: str, data: st.DataObject
) -> None:
    with tempfile.TemporaryDirectory() as folder:
        directory = Path(folder) / "checkpoint"
        shutil.copytree(pristine, directory)
        path = directory / name
        if name.endswith(".npz"):
            with np.load(path, allow_pickle=False) as npz:
                arrays = {key: npz[key] for key in npz.files}
            arrays[data.draw(st.sampled_from([*arrays, "extra"]))] = data.draw(_ARRAYS)
            if data.draw(st.booleans()):
                del arrays[data.draw(st.sampled_from(sorted(arrays)))]
            with open(path, "wb") as handle:
                np.savez(handle, **arrays)
        else:
            saved = torch.load(path, weights_only=True)
            _replace_somewhere(saved, data, _TENSOR_FILE_VALUES)
            torch.save(saved, path)
        _rehash(directory)
        try:
            loaded = load_training_checkpoint(_acord(seed=3), Path(folder))
        except CheckpointError:
            return
        assert loaded


@pytest.mark.parametrize(
    "ids", [[torch.zeros(0)], torch.zeros(0), [torch.tensor([0, 1])], [0.0], "0", None]
)
def test_parameter_ids_that_are_not_plain_ints_are_a_checkpoint_error(ids: object) -> None:
    """A tampered optimiser whose param_groups' params hold a tensor (an empty one could not
    even be compared) or anything but a list of ints is refused, not a RuntimeError."""
    from acord_bench.policies.checkpoint_checks import _optimizer_state

    optimizer = torch.optim.Adam([torch.nn.Parameter(torch.zeros(2))])
    saved = optimizer.state_dict()
    saved["param_groups"][0]["params"] = ids
    with pytest.raises(CheckpointError, match="parameter groups do not fit"):
        _optimizer_state(optimizer, saved, "model.pt")
