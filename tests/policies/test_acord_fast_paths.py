"""ACORD's relabelling takes shorter ways than the plain code (the discriminators' no-grad
forward, the replay buffer's flat-index gathering): they must give the same numbers, to the
bit, as the plain forward with gradients and numpy's indexing by two arrays."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
import torch
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.policies.acord_reward import AcordReward, RewardRelabeler
from acord_bench.policies.acord_wrapper import INFO_KEY, AcordReplayBuffer
from acord_bench.policies.discriminator import DiscriminatorSet


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def _same_without_gradients(discriminators: DiscriminatorSet, features: torch.Tensor) -> None:
    plain = discriminators(features).detach()  # gradients on: the modules' own forward
    with torch.no_grad():
        no_grad = discriminators(features)
    with torch.inference_mode():
        inference = discriminators(features)
    assert torch.equal(plain, no_grad)
    assert torch.equal(plain, inference)


_ranges = st.lists(
    st.tuples(
        st.floats(-5.0, 5.0), st.floats(1e-3, 10.0), st.sampled_from([1, -1])
    ),  # low, width, direction
    min_size=1,
    max_size=3,
)


@settings(max_examples=25, deadline=None)
@given(ranges=_ranges, batch=st.sampled_from([1, 7, 16, 33, 256]), seed=st.integers(0, 2**16))
def test_no_grad_predictions_are_the_plain_forwards_bits(
    ranges: list[tuple[float, float, int]], batch: int, seed: int
) -> None:
    discriminators = DiscriminatorSet(
        ranges=[(low, low + width) for low, width, _ in ranges],
        directions=[direction for _, _, direction in ranges],
        hidden_sizes=(16, 8),
        learning_rate=1e-2,
        anchor_weight=1.0,
        seed=seed,
    )
    rng = torch.Generator().manual_seed(seed)
    low = torch.tensor([r[0] for r in ranges])
    width = torch.tensor([r[1] for r in ranges])
    # Values inside and well outside each declared range.
    features = low + width * (3.0 * torch.rand(batch, len(ranges), generator=rng) - 1.0)
    _same_without_gradients(discriminators, features)
    # After each way the weights change: an optimiser step, a loaded state (copied in and
    # assigned), an in-place edit, a cast; and on a non-contiguous batch.
    for _ in range(3):
        discriminators.train_step(features, torch.rand(batch, len(ranges), generator=rng), 2)
        _same_without_gradients(discriminators, features)
    state = {key: value + 0.01 for key, value in discriminators.state_dict().items()}
    discriminators.load_state_dict(state)
    _same_without_gradients(discriminators, features)
    state = {key: value * 1.1 for key, value in discriminators.state_dict().items()}
    discriminators.load_state_dict(state, assign=True)
    _same_without_gradients(discriminators, features)
    with torch.no_grad():
        next(iter(discriminators.parameters())).mul_(0.5)
    _same_without_gradients(discriminators, features)
    _same_without_gradients(discriminators, features.t().contiguous().t())
    discriminators.double()
    _same_without_gradients(discriminators, features.double())


def _filled_buffer(n_envs: int = 2, size: int = 40, seed: int = 0) -> AcordReplayBuffer:
    rng = np.random.default_rng(seed)
    observation_space = spaces.Box(-10.0, 10.0, shape=(5,), dtype=np.float32)
    action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    buffer = AcordReplayBuffer(
        size, observation_space, action_space, device="cpu", n_envs=n_envs, n_features=2
    )
    for _ in range(size - 3):
        infos = [
            {
                INFO_KEY: {
                    "features": rng.normal(size=2).astype(np.float32),
                    "k": rng.uniform(size=2).astype(np.float32),
                    "failure": bool(rng.uniform() < 0.2),
                    "env_reward": float(rng.normal()),
                    "progress": float(rng.normal()),
                    "penalty": float(rng.uniform()),
                },
                "TimeLimit.truncated": bool(rng.uniform() < 0.3),
            }
            for _ in range(n_envs)
        ]
        buffer.add(
            rng.normal(size=(n_envs, 5)).astype(np.float32),
            rng.normal(size=(n_envs, 5)).astype(np.float32),
            rng.uniform(-1, 1, size=(n_envs, 2)).astype(np.float32),
            rng.normal(size=n_envs).astype(np.float32),
            rng.uniform(size=n_envs) < 0.3,
            infos,
        )
    discriminators = DiscriminatorSet([(-1.0, 1.0), (-2.0, 0.5)], [1, -1], seed=seed)
    buffer.relabeler = RewardRelabeler(discriminators, AcordReward(failure_scale=2.0))
    return buffer


def test_sampled_batches_hold_the_stored_rows_and_their_eq_2_rewards() -> None:
    buffer = _filled_buffer(n_envs=2)
    assert buffer.relabeler is not None
    batch_inds = np.random.default_rng(1).integers(0, buffer.pos, 64)
    np.random.seed(3)
    samples = buffer._get_samples(batch_inds)
    np.random.seed(3)  # the env indices it drew
    at = (batch_inds, np.random.randint(0, high=buffer.n_envs, size=(len(batch_inds),)))
    assert len(set(at[1].tolist())) == 2  # both envs' rows are sampled

    def tensor(array: np.ndarray) -> torch.Tensor:
        return torch.tensor(array)

    assert torch.equal(samples.observations, tensor(buffer.observations[at]))
    assert torch.equal(samples.actions, tensor(buffer.actions[at]))
    assert torch.equal(samples.next_observations, tensor(buffer.next_observations[at]))
    dones = (buffer.dones[at] * (1 - buffer.timeouts[at])).reshape(-1, 1)
    assert torch.equal(samples.dones, tensor(dones))
    with torch.no_grad():
        expected = buffer.relabeler.reward.compute(
            buffer.relabeler.discriminators(tensor(buffer.features[at])),
            tensor(buffer.k[at]),
            tensor(buffer.failures[at]),
            tensor(buffer.env_rewards[at]),
            tensor(buffer.progress[at]),
            tensor(buffer.penalties[at]),
        )
    assert torch.equal(samples.rewards, expected.reshape(-1, 1))
    assert torch.equal(buffer.relabel(*at), expected.reshape(-1, 1))
    features, k = buffer.sample_behavior(16)
    assert features.shape == k.shape == (16, 2)


def test_relabelling_statistics_are_the_batches_means() -> None:
    buffer = _filled_buffer(n_envs=1)
    relabeler = buffer.relabeler
    assert relabeler is not None
    relabeler.pop_stats()
    means = []
    for seed in range(3):
        inds = np.random.default_rng(seed).integers(0, buffer.pos, 32)
        at = (inds, np.zeros(32, dtype=int))
        rewards = buffer.relabel(*at)[:, 0]
        means.append(
            [
                float(rewards.mean()),
                float(torch.tensor(buffer.failures[at]).float().mean()),
                float((torch.tensor(buffer.progress[at]) <= 0).float().mean()),
            ]
        )
    stats = relabeler.pop_stats()
    expected = np.mean(means, axis=0)
    assert [stats["reward_mean"], stats["failure_frac"], stats["no_progress_frac"]] == list(
        expected
    )
    assert relabeler.pop_stats() == {}


def _discriminators(seed: int, steps: int = 2) -> DiscriminatorSet:
    discriminators = DiscriminatorSet(
        [(0.0005, 0.01), (0.0, 0.7)], [1, -1], hidden_sizes=(64, 64), anchor_weight=1.0, seed=seed
    )
    rng = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        features = torch.rand(64, 2, generator=rng) * torch.tensor([0.02, 1.0])
        discriminators.train_step(features, torch.rand(64, 2, generator=rng), 2)
    return discriminators


def _bits(array: np.ndarray) -> np.ndarray:
    return array.view(np.uint32)


@settings(max_examples=30, deadline=None)
@given(
    batch=st.sampled_from([32, 64, 100, 256]), share=st.floats(0.0, 1.0), seed=st.integers(0, 2**16)
)
def test_predicting_some_rows_gives_them_the_whole_batchs_bits(
    batch: int, share: float, seed: int
) -> None:
    discriminators = _discriminators(seed, steps=seed % 3)
    rng = np.random.default_rng(seed)
    features = (rng.normal(size=(batch, 2)) * [0.01, 0.5]).astype(np.float32)
    needed = rng.uniform(size=batch) < share
    with torch.inference_mode():
        whole = discriminators(torch.from_numpy(features)).numpy()
        some = discriminators.predict_rows(features, needed)
    assert some.shape == whole.shape and some.dtype == whole.dtype
    np.testing.assert_array_equal(_bits(some[needed]), _bits(whole[needed]))


class _RowCountDependent(DiscriminatorSet):
    """A set whose batch arithmetic depends on the batch's size, as a matrix product's kernel
    may: the probe must see it and compute whole batches."""

    def _forward_inputs(self, inputs: Sequence[torch.Tensor]) -> torch.Tensor:
        return super()._forward_inputs(inputs) + 1e-3 * (len(inputs[0]) != 256)


def test_a_batch_that_would_change_bits_is_computed_whole() -> None:
    discriminators = _RowCountDependent([(0.0, 1.0), (0.0, 1.0)], [1, 1], seed=0)
    rng = np.random.default_rng(0)
    features = rng.uniform(size=(256, 2)).astype(np.float32)
    with torch.inference_mode():
        whole = discriminators(torch.from_numpy(features)).numpy()
        for _ in range(2):  # the probe's verdict, then the verdict remembered
            needed = rng.uniform(size=256) < 0.3
            some = discriminators.predict_rows(features, needed)
            np.testing.assert_array_equal(_bits(some), _bits(whole))
    assert set(discriminators._row_probes.values()) == {False}


@settings(max_examples=30, deadline=None)
@given(
    batch=st.sampled_from([31, 64, 256]),
    failures=st.sampled_from([0.0, 0.1, 1.0]),
    stalls=st.sampled_from([0.0, 0.7, 1.0]),
    penalties=st.sampled_from(["zero", "negative zero", "some"]),
    scales=st.sampled_from([(1.0, 1.0), (2.0, 0.7)]),
    seed=st.integers(0, 2**16),
)
def test_relabelling_rows_gives_the_plain_relabellings_bits_and_statistics(
    batch: int,
    failures: float,
    stalls: float,
    penalties: str,
    scales: tuple[float, float],
    seed: int,
) -> None:
    rng = np.random.default_rng(seed)
    features = (rng.normal(size=(batch, 2)) * [0.01, 0.5]).astype(np.float32)
    k = rng.uniform(size=(batch, 2)).astype(np.float32)
    failure = rng.uniform(size=batch) < failures
    env_reward = rng.normal(size=batch).astype(np.float32)
    progress = np.where(rng.uniform(size=batch) < stalls, -1.0, 1.0).astype(np.float32)
    penalty = {
        "zero": np.zeros(batch, np.float32),
        "negative zero": np.full(batch, -0.0, np.float32),
        "some": (rng.uniform(size=batch) * (rng.uniform(size=batch) < 0.5)).astype(np.float32),
    }[penalties]
    reward = AcordReward(
        failure_scale=scales[0], discriminator_scale=scales[1], progress_penalty=5.0, log_eps=0.05
    )
    fast = RewardRelabeler(_discriminators(seed), reward)
    plain = RewardRelabeler(fast.discriminators, reward)
    arrays = (features, k, failure, env_reward, progress)
    expected = plain(*map(torch.from_numpy, arrays), penalty=torch.from_numpy(penalty))
    got = fast.relabel_rows(*arrays, penalty)
    np.testing.assert_array_equal(_bits(got.numpy()), _bits(expected.numpy()))
    assert fast.pop_stats() == plain.pop_stats()
