from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC

from acord_bench.errors import CheckpointError
from acord_bench.policies.acord_algorithm import Acord
from acord_bench.policies.acord_reward import BehaviorFeature
from acord_bench.policies.checkpoint import (
    has_training_checkpoint,
    load_discriminators,
    load_training_checkpoint,
    save_policy,
)
from acord_bench.policies.resumable import TrainingCheckpointCallback
from acord_bench.policies.serving import POLICY_KIND, load_policy, sha256_file

# Pendulum-v1: obs = [cos, sin, angular velocity]; one k on the angular velocity.
OMEGA = BehaviorFeature("omega", extract=2, low=-8.0, high=8.0, direction=-1)


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def _acord(features: list[BehaviorFeature] | None = None, seed: int = 0) -> Acord:
    return Acord(
        lambda: gym.make("Pendulum-v1"),
        features or [OMEGA],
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
    )


@pytest.fixture(scope="module")
def trained() -> Acord:
    torch.set_num_threads(1)
    acord = _acord()
    acord.learn(200, progress_bar=False)
    return acord


@pytest.fixture()
def saved(trained: Acord, tmp_path: Path) -> Path:
    return save_policy(trained, tmp_path / "policy", command="pytest", scores={"coverage": 0.5})


def test_round_trip_gives_identical_actions(trained: Acord, saved: Path) -> None:
    actor = load_policy(saved)
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, size=(64, 4)).astype(np.float32)
    obs[:, 2] *= 8.0
    obs[:, 3] = rng.uniform(0, 1, size=64)
    expected, _ = trained.model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(actor.act(obs), expected)
    single, _ = trained.predict(obs[0])
    np.testing.assert_array_equal(actor.act(obs[0]), single)
    # The .pt path and the bare stem load the same policy.
    np.testing.assert_array_equal(load_policy(saved.with_suffix(".pt")).act(obs), expected)
    np.testing.assert_array_equal(load_policy(saved.with_suffix("")).act(obs), expected)


def test_manifest_records_what_rebuilding_and_trusting_need(trained: Acord, saved: Path) -> None:
    manifest = json.loads(saved.read_text(encoding="utf-8"))
    assert manifest["kind"] == POLICY_KIND
    assert manifest["weights"]["sha256"] == sha256_file(saved.with_suffix(".pt"))
    assert manifest["architecture"]["actor"]["hidden_sizes"] == [32, 16]
    assert manifest["observation_space"]["shape"] == [4]
    assert manifest["action_space"]["low"] == [-2.0]
    assert manifest["behavior"]["features"][0]["name"] == "omega"
    assert manifest["behavior"]["features"][0]["direction"] == -1
    assert manifest["behavior"]["k_slice"] == [3, 4]
    training = manifest["training"]
    assert training["command"] == "pytest" and training["seed"] == 0
    assert training["steps"] == 200 and training["wall_time_s"] > 0
    assert manifest["evaluation"]["scores"] == {"coverage": 0.5}
    assert [e["timesteps"] for e in manifest["evaluation"]["history"]] == [100, 200]
    assert {"torch", "stable-baselines3", "gymnasium", "python"} <= set(manifest["versions"])
    actor = load_policy(saved)
    assert actor.observation_space is not None and actor.observation_space.shape == (4,)
    assert actor.manifest["training"]["steps"] == 200


def test_discriminators_load_with_the_policy(trained: Acord, saved: Path) -> None:
    loaded = load_discriminators(saved)
    features = torch.linspace(-8, 8, 17)[:, None]
    with torch.no_grad():
        torch.testing.assert_close(loaded(features), trained.discriminators(features))


def test_plain_sac_can_be_exported(tmp_path: Path) -> None:
    model = SAC("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs={"net_arch": [8]}, seed=0)
    path = save_policy(model, tmp_path / "sac.pt")
    obs = np.array([[1.0, 0.0, 0.5]], np.float32)
    expected, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(load_policy(path).act(obs), expected)
    with pytest.raises(CheckpointError, match="no discriminators"):
        load_discriminators(path)


def test_missing_files_raise(saved: Path, tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="not found"):
        load_policy(tmp_path / "nothing_here.pt")
    saved.with_suffix(".pt").unlink()
    with pytest.raises(CheckpointError, match="not found"):
        load_policy(saved)


def test_tampered_weights_raise(saved: Path) -> None:
    weights = saved.with_suffix(".pt")
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0x01
    weights.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="does not match its manifest"):
        load_policy(saved)


def test_a_folder_given_as_a_policy_is_said_to_be_one(saved: Path) -> None:
    """A training's --out folder given as the policy said "DIR.json not found"."""
    with pytest.raises(CheckpointError, match="is a folder, not a policy.*policy.json"):
        load_policy(saved.parent)


def test_a_digest_in_upper_case_hex_is_the_same_digest(saved: Path) -> None:
    """Upper-case hex (as some tools write it) was refused as a mismatch that showed the same
    digest twice; a digest of other weights is still refused."""
    manifest = json.loads(saved.read_text(encoding="utf-8"))
    manifest["weights"]["sha256"] = manifest["weights"]["sha256"].upper()
    saved.write_text(json.dumps(manifest), encoding="utf-8")
    assert load_policy(saved) is not None
    manifest["weights"]["sha256"] = "A" * 64
    saved.write_text(json.dumps(manifest), encoding="utf-8")
    with pytest.raises(CheckpointError, match="does not match its manifest"):
        load_policy(saved)


def test_truncated_weights_raise(saved: Path) -> None:
    weights = saved.with_suffix(".pt")
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="modified, truncated or replaced"):
        load_policy(saved)


def test_truncated_manifest_raises(saved: Path) -> None:
    saved.write_text(saved.read_text(encoding="utf-8")[:50], encoding="utf-8")
    with pytest.raises(CheckpointError, match="unreadable"):
        load_policy(saved)


def test_wrong_kind_of_manifest_raises(saved: Path) -> None:
    manifest = json.loads(saved.read_text(encoding="utf-8"))
    manifest["kind"] = "acord-bench/leaderboard"
    saved.write_text(json.dumps(manifest), encoding="utf-8")
    with pytest.raises(CheckpointError, match="kind 'acord-bench/leaderboard'"):
        load_policy(saved)


def test_a_deeply_nested_manifest_is_unreadable_not_a_crash(saved: Path) -> None:
    saved.write_text("[" * 100_000 + "]" * 100_000, encoding="utf-8")
    with pytest.raises(CheckpointError, match="unreadable"):
        load_policy(saved)


@pytest.mark.parametrize("name", ["/etc/passwd", "../clean/acord.pt", "", ".", "..", 7])
def test_a_weights_file_must_be_a_name_next_to_its_manifest(saved: Path, name: object) -> None:
    manifest = json.loads(saved.read_text(encoding="utf-8"))
    manifest["weights"]["file"] = name
    saved.write_text(json.dumps(manifest), encoding="utf-8")
    with pytest.raises(CheckpointError, match="weights.file must be the name of a file next"):
        load_policy(saved)


def test_a_weights_file_torch_reads_only_unsafely_is_refused_without_that_advice(
    saved: Path,
) -> None:
    """A file torch cannot read with weights_only (1 KiB of zeros reads as its legacy tar
    format): refused as damaged, never with torch's advice to load it unsafely."""
    manifest = json.loads(saved.read_text(encoding="utf-8"))
    weights = saved.with_name(manifest["weights"]["file"])
    weights.write_bytes(bytes(1024))
    manifest["weights"]["sha256"] = sha256_file(weights)
    saved.write_text(json.dumps(manifest), encoding="utf-8")
    with pytest.raises(CheckpointError, match="damaged, or holds objects") as caught:
        load_policy(saved)
    assert "weights_only" not in str(caught.value)


@pytest.mark.parametrize(
    ("field", "value", "says"),
    [
        ("hidden_sizes", [-1, 128], "whole numbers from 1"),
        ("hidden_sizes", [128.5, 128], "whole numbers from 1"),
        ("hidden_sizes", "256", "whole numbers from 1"),
        ("obs_dim", -5, "whole numbers from 1"),
        ("hidden_sizes", [10_000_000, 10_000_000], "parameters, more than"),
    ],
)
def test_a_manifests_architecture_is_checked_before_anything_is_allocated(
    saved: Path, field: str, value: object, says: str
) -> None:
    """The manifest's numbers are read before its tensors: a negative, fractional or huge
    layer is refused, never built (10^14 parameters would be asked of the allocator)."""
    manifest = json.loads(saved.read_text(encoding="utf-8"))
    manifest["architecture"]["actor"][field] = value
    saved.write_text(json.dumps(manifest), encoding="utf-8")
    with pytest.raises(CheckpointError, match=says):
        load_policy(saved)


class _Payload:
    """Stands in for code an attacker might pickle into a weights file."""


def test_pickled_code_is_refused_even_with_a_matching_sha(saved: Path) -> None:
    weights = saved.with_suffix(".pt")
    torch.save({"actor.mu.weight": _Payload()}, weights)
    manifest = json.loads(saved.read_text(encoding="utf-8"))
    manifest["weights"]["sha256"] = sha256_file(weights)  # the attacker updates the hash too
    saved.write_text(json.dumps(manifest), encoding="utf-8")
    with pytest.raises(CheckpointError, match="cannot read weights file"):
        load_policy(saved)


def test_weights_that_do_not_fit_the_architecture_raise(saved: Path) -> None:
    manifest = json.loads(saved.read_text(encoding="utf-8"))
    manifest["architecture"]["actor"]["hidden_sizes"] = [64, 64]
    saved.write_text(json.dumps(manifest), encoding="utf-8")
    with pytest.raises(CheckpointError, match="does not fit"):
        load_policy(saved)


# -- training checkpoints --------------------------------------------------------------------


def test_training_checkpoint_resumes_the_run(tmp_path: Path) -> None:
    acord = _acord()
    assert not load_training_checkpoint(acord, tmp_path)
    acord.learn(200, callback=TrainingCheckpointCallback(acord, tmp_path, 100), progress_bar=False)
    assert has_training_checkpoint(tmp_path)

    resumed = _acord(seed=7)
    assert load_training_checkpoint(resumed, tmp_path)
    assert resumed.num_timesteps == 200
    assert resumed.replay_buffer.size() == acord.replay_buffer.size()
    np.testing.assert_array_equal(
        resumed.replay_buffer.features[:150], acord.replay_buffer.features[:150]
    )
    for mine, theirs in zip(
        resumed.discriminators.parameters(), acord.discriminators.parameters(), strict=True
    ):
        torch.testing.assert_close(mine, theirs)
    assert resumed.env.get_state() == acord.env.get_state()
    assert [e.timesteps for e in resumed.evaluations] == [100, 200]
    obs = np.array([1.0, 0.0, 0.3, 0.5], np.float32)
    np.testing.assert_array_equal(resumed.predict(obs)[0], acord.predict(obs)[0])

    resumed.learn(100, reset_num_timesteps=False, progress_bar=False)
    assert resumed.num_timesteps == 300
    assert resumed.evaluations[-1].timesteps == 300


def test_a_periodic_checkpoint_holds_its_last_step_and_its_update(tmp_path: Path) -> None:
    """SB3 calls a callback's step before it stores that step's transition and trains on
    it: a checkpoint written there was one transition and one gradient update short, so
    every resumed run lost both (1099 updates where the run that was never stopped did
    1100)."""
    acord = _acord()
    callback = TrainingCheckpointCallback(acord, tmp_path, 100, save_on_end=False)
    acord.learn(130, callback=callback, progress_bar=False)
    resumed = _acord()
    assert load_training_checkpoint(resumed, tmp_path, same_seed=True)
    assert resumed.num_timesteps == 100
    assert resumed.replay_buffer.size() == 100  # step 100's transition kept
    assert resumed.model._n_updates == 100 - 50  # an update a step after learning_starts
    with pytest.raises(CheckpointError, match="trained with seed 0, and this command gives"):
        load_training_checkpoint(_acord(seed=7), tmp_path, same_seed=True)


def test_damaged_or_foreign_training_checkpoints_raise(tmp_path: Path) -> None:
    acord = _acord()
    acord.learn(60, callback=TrainingCheckpointCallback(acord, tmp_path, 60), progress_bar=False)
    other = BehaviorFeature("cos", extract=0, low=-1.0, high=1.0)
    with pytest.raises(CheckpointError, match="different set-up"):
        load_training_checkpoint(_acord([other]), tmp_path)
    model_zip = tmp_path / "checkpoint" / "model.pt"
    model_zip.write_bytes(model_zip.read_bytes()[:-10])
    with pytest.raises(CheckpointError, match="damaged"):
        load_training_checkpoint(_acord(), tmp_path)


def test_a_weights_files_tensors_are_named_by_text() -> None:
    from acord_bench.policies.actor import tensor_section

    with pytest.raises(CheckpointError, match="named by text, not by 5"):
        hand_made: dict[Any, torch.Tensor] = {5: torch.zeros(1), "actor.mu.bias": torch.zeros(1)}
        tensor_section(hand_made, "actor.")


def test_training_makes_no_folder_outside_its_own(tmp_path: Path, monkeypatch) -> None:  # noqa: ANN001
    """SB3 makes a new empty ``SB3-<date>`` folder in the temp directory at every learn()
    of a model without a TensorBoard folder (hundreds after a day of tests): not here."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    acord = _acord()
    acord.learn(60, progress_bar=False)
    acord.learn(60, progress_bar=False, reset_num_timesteps=False)
    assert not list(tmp_path.glob("SB3-*"))
