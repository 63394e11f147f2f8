from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from acord_bench.errors import AcordBenchError
from acord_bench.policies.acord_algorithm import Acord
from acord_bench.policies.acord_evaluation import (
    BehaviorEvaluation,
    evaluate_behavior,
    evaluate_completion,
)
from acord_bench.policies.acord_reward import AcordReward, BehaviorFeature
from acord_bench.policies.acord_wrapper import INFO_KEY, BehaviorParameterWrapper
from acord_bench.policies.discriminator import (
    DiscriminatorSet,
    FeatureDiscriminator,
    acord_discriminator_loss,
)
from acord_bench.stats import spearman_rho


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


class LineEnv(gym.Env):
    """A point on a line: x += 0.1 * a, clipped to [-1, 1]; obs = [x, velocity].

    The behaviour feature is x itself, so a good ACORD policy parks x where W(x) = k.
    Touching a wall ends the episode with -10 when ``walls_fail``.
    """

    def __init__(self, horizon: int = 40, walls_fail: bool = False) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.horizon, self.walls_fail = horizon, walls_fail
        self._x, self._v, self._t = 0.0, 0.0, 0

    def _obs(self) -> np.ndarray:
        return np.array([self._x, self._v], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._x, self._v, self._t = float(self.np_random.uniform(-0.2, 0.2)), 0.0, 0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._v = 0.1 * float(np.clip(action[0], -1.0, 1.0))
        self._x = float(np.clip(self._x + self._v, -1.0, 1.0))
        self._t += 1
        at_wall = abs(self._x) >= 1.0
        terminated = self.walls_fail and at_wall
        reward = -10.0 if terminated else -abs(self._x)
        return self._obs(), reward, terminated, self._t >= self.horizon, {}


X = BehaviorFeature("x", extract=0, low=-1.0, high=1.0, direction=1)


def _tiny_acord(tmp_path: Path | None = None, **overrides: Any) -> Acord:
    settings: dict[str, Any] = {
        "resample_every": 20,
        "sac_kwargs": {
            "learning_starts": 50,
            "batch_size": 32,
            "buffer_size": 2_000,
            "policy_kwargs": {"net_arch": [32, 32]},
        },
        "discriminator_kwargs": {"update_every": 25, "batch_size": 64},
        "eval_kwargs": {"eval_freq": 0, "levels": 3, "rollout_steps": 20, "warmup_steps": 5},
        "seed": 0,
    }
    settings.update(overrides)
    if tmp_path is not None:
        settings["tensorboard_log"] = tmp_path / "tb"
    features = settings.pop("features", [X])
    progress = settings.pop("progress", None)
    is_failure = settings.pop("is_failure", None)
    return Acord(LineEnv, features, progress, is_failure, **settings)


# -- the wrapper ---------------------------------------------------------------------------


def _k_sequence(seed: int, steps: int = 23, n: int = 5) -> list[np.ndarray]:
    env = BehaviorParameterWrapper(LineEnv(horizon=1000), [X, X], resample_every=n)
    obs, _ = env.reset(seed=seed)
    seen = [obs[-2:].copy()]
    for _ in range(steps):
        acted_on = obs[-2:].copy()
        obs, _, _, _, info = env.step(np.zeros(1, np.float32))
        np.testing.assert_array_equal(info[INFO_KEY]["k"], acted_on)
        seen.append(obs[-2:].copy())
    return seen


def test_wrapper_appends_k_and_resamples_every_n_steps() -> None:
    env = BehaviorParameterWrapper(LineEnv(), [X, X], resample_every=5)
    space = env.observation_space
    assert isinstance(space, spaces.Box) and space.shape == (4,)
    np.testing.assert_array_equal(space.low[-2:], [0.0, 0.0])
    np.testing.assert_array_equal(space.high[-2:], [1.0, 1.0])

    seen = _k_sequence(seed=3)
    for t in range(1, len(seen)):
        changed = not np.array_equal(seen[t], seen[t - 1])
        assert changed == (t % 5 == 0), f"step {t}"
    assert all(((k >= 0.0) & (k <= 1.0)).all() for k in seen)


def test_wrapper_records_the_action_rate_penalty_from_the_last_action_of_the_episode() -> None:
    env = BehaviorParameterWrapper(LineEnv(horizon=1000), [X], smoothness=2.0, smooth_axes=[0])
    env.reset(seed=0)
    penalties = []
    for a in (0.5, -0.25, -0.25, 1.0):
        action = np.array([a], np.float32)
        penalties.append(env.step(action)[4][INFO_KEY]["penalty"])
        action[0] = 9.0  # the wrapper keeps its own copy of the action it saw
    assert penalties == [2.0 * 0.5, 2.0 * 0.75, 0.0, 2.0 * 1.25]
    env.reset(seed=1)  # a new episode starts from a resting action
    assert env.step(np.array([-0.5], np.float32))[4][INFO_KEY]["penalty"] == 2.0 * 0.5
    plain = BehaviorParameterWrapper(LineEnv(horizon=1000), [X])
    plain.reset(seed=0)
    assert plain.step(np.array([1.0], np.float32))[4][INFO_KEY]["penalty"] == 0.0


def test_wrapper_k_stream_is_deterministic_per_seed() -> None:
    first, again, other = _k_sequence(3), _k_sequence(3), _k_sequence(4)
    np.testing.assert_array_equal(np.array(first), np.array(again))
    assert not np.array_equal(np.array(first), np.array(other))


def test_wrapper_holds_k_set_from_outside() -> None:
    env = BehaviorParameterWrapper(LineEnv(), [X], resample_every=2, resample=False)
    env.set_k([0.25])
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        assert obs[-1] == pytest.approx(0.25)
        obs, *_ = env.step(np.ones(1, np.float32))
    env.set_k(np.array([0.75]))  # a slider moved mid-episode
    obs, *_ = env.step(np.ones(1, np.float32))
    assert obs[-1] == pytest.approx(0.75)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        env.set_k([1.5])
    with pytest.raises(ValueError, match="1 values"):
        env.set_k([0.1, 0.2])


def test_wrapper_state_round_trip_continues_the_same_stream() -> None:
    env = BehaviorParameterWrapper(LineEnv(horizon=1000), [X], resample_every=3)
    env.reset(seed=1)
    for _ in range(4):
        env.step(np.zeros(1, np.float32))
    state = env.get_state()
    ahead = [env.step(np.zeros(1, np.float32))[0][-1] for _ in range(9)]
    clone = BehaviorParameterWrapper(LineEnv(horizon=1000), [X], resample_every=3)
    clone.reset(seed=99)
    clone.set_state(state)
    again = [clone.step(np.zeros(1, np.float32))[0][-1] for _ in range(9)]
    assert ahead == again


def test_wrapper_rejects_bad_set_ups() -> None:
    class DictEnv(LineEnv):
        def __init__(self) -> None:
            super().__init__()
            self.observation_space = spaces.Dict({"x": spaces.Box(-1, 1, (1,))})

    with pytest.raises(ValueError, match="1-D Box"):
        BehaviorParameterWrapper(DictEnv(), [X])
    with pytest.raises(ValueError, match="outside the observation"):
        BehaviorParameterWrapper(LineEnv(), [BehaviorFeature("z", 5, 0.0, 1.0)])
    with pytest.raises(ValueError, match="low < high"):
        BehaviorFeature("bad", 0, 1.0, 1.0)
    with pytest.raises(ValueError, match="direction"):
        BehaviorFeature("bad", 0, 0.0, 1.0, direction=2)


def test_callable_feature_reads_obs_and_info() -> None:
    feature = BehaviorFeature("speed2", lambda obs, info: 2.0 * obs[1], -0.2, 0.2)
    env = BehaviorParameterWrapper(LineEnv(), [feature])
    env.reset(seed=0)
    obs, *_, info = env.step(np.array([0.5], np.float32))
    assert info[INFO_KEY]["features"][0] == pytest.approx(2.0 * 0.05)


# -- the discriminator -----------------------------------------------------------------------


@pytest.mark.parametrize("direction", [1, -1])
def test_discriminator_is_monotone_in_the_declared_direction_for_any_weights(
    direction: int,
) -> None:
    grid = torch.linspace(-3.0, 3.0, 401)
    for seed in range(20):
        torch.manual_seed(seed)
        disc = FeatureDiscriminator(-1.0, 1.0, direction, hidden_sizes=(16, 16))
        with torch.no_grad():
            for parameter in disc.parameters():
                parameter.copy_(torch.randn_like(parameter) * 4.0)
            steps = torch.diff(disc(grid))
        assert (direction * steps >= -1e-7).all(), f"seed {seed} breaks monotonicity"
        assert ((disc(grid) >= 0) & (disc(grid) <= 1)).all()


def _toy_batch(
    n: int, direction: int, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    k = torch.rand(n, 1, generator=generator)
    noise = 0.05 * torch.randn(n, 1, generator=generator)
    # A physical feature in [2, 5] (not in [0, 1]) that moves with k in `direction`.
    feature = 3.5 + direction * 1.5 * (2 * k - 1) + noise
    return feature, k


@pytest.mark.parametrize("direction", [1, -1])
def test_discriminator_learns_a_noisy_map_with_the_right_sign(direction: int) -> None:
    generator = torch.Generator().manual_seed(0)
    discs = DiscriminatorSet([(2.0, 5.0)], [direction], hidden_sizes=(32, 32), learning_rate=1e-2)
    losses, mses = [], []
    for _ in range(400):
        stats = discs.train_step(*_toy_batch(256, direction, generator))
        losses.append(stats.loss[0])
        mses.append(stats.mse[0])
    # The range term alone is at least 1 / (1 + eps), so the loss falls towards about 1.
    assert np.mean(losses[-20:]) < np.mean(losses[:20]) - 0.3
    assert np.mean(losses[-20:]) < 1.2
    assert np.mean(mses[-20:]) < 0.25 * np.mean(mses[:20])
    assert np.mean(mses[-20:]) < 0.005

    feature, k = _toy_batch(500, direction, generator)
    with torch.no_grad():
        predicted = discs(feature)[:, 0].numpy()
    assert spearman_rho(k[:, 0].numpy(), predicted) > 0.9
    # The map covers most of [0, 1], as the range term asks.
    assert predicted.max() - predicted.min() > 0.7


def test_a_wrongly_declared_direction_cannot_fit() -> None:
    # The feature rises with k, but the user declared -1: a monotone W can only anti-correlate.
    generator = torch.Generator().manual_seed(1)
    discs = DiscriminatorSet([(2.0, 5.0)], [-1], hidden_sizes=(32, 32), learning_rate=3e-3)
    stats = [discs.train_step(*_toy_batch(256, +1, generator)) for _ in range(200)]
    assert stats[-1].mse[0] > 0.1
    feature, k = _toy_batch(500, +1, generator)
    with torch.no_grad():
        assert spearman_rho(k[:, 0].numpy(), discs(feature)[:, 0].numpy()) < -0.9


def test_loss_is_eq_1() -> None:
    prediction = torch.tensor([0.2, 0.4, 0.9])
    k = torch.tensor([0.0, 0.5, 1.0])
    loss, mse, spread = acord_discriminator_loss(prediction, k, range_eps=0.1)
    expected_mse = ((prediction - k) ** 2).mean()
    assert mse.item() == pytest.approx(expected_mse.item())
    assert spread.item() == pytest.approx(0.7)
    assert loss.item() == pytest.approx(expected_mse.item() + 1.0 / (0.7 + 0.1))


# -- the reward (Eq. 2) ----------------------------------------------------------------------


def test_reward_applies_failure_progress_and_discriminator_terms() -> None:
    reward = AcordReward(
        failure_scale=0.5, progress_penalty=7.0, discriminator_scale=2.0, log_eps=0.01
    )
    prediction = torch.tensor([[0.3, 0.8], [0.3, 0.8], [0.3, 0.8], [0.5, 0.5]])
    k = torch.tensor([[0.3, 0.6], [0.3, 0.6], [0.3, 0.6], [0.5, 0.5]])
    failure = torch.tensor([True, False, False, True])
    env_reward = torch.tensor([-100.0, -1.0, -1.0, -20.0])
    progress = torch.tensor([-1.0, 0.0, 0.3, 1.0])
    out = reward.compute(prediction, k, failure, env_reward, progress)
    match = 2.0 * -(np.log(0.0 + 0.01) + np.log(0.2 + 0.01)) / 2
    np.testing.assert_allclose(out.numpy(), [-50.0, -7.0, match, -10.0], rtol=1e-5)


# -- relabelling in the replay buffer --------------------------------------------------------


def test_rewards_are_relabelled_from_the_current_discriminator() -> None:
    acord = _tiny_acord(sac_kwargs={"learning_starts": 10_000, "buffer_size": 500})
    acord.learn(120, progress_bar=False)
    buffer = acord.replay_buffer
    np.random.seed(0)
    before = buffer.sample(64)
    with torch.no_grad():
        for parameter in acord.discriminators.parameters():
            parameter.add_(0.7)
    np.random.seed(0)
    after = buffer.sample(64)
    torch.testing.assert_close(before.observations, after.observations)
    assert not torch.allclose(before.rewards, after.rewards)
    # And the new rewards are exactly Eq. 2 on the new discriminators.
    # The feature is x in the observation the step produced; k the one the action saw.
    features = after.next_observations[:, :1]
    k = after.observations[:, -1:]
    with torch.no_grad():
        expected = acord.reward.compute(
            acord.discriminators(features),
            k,
            torch.zeros(64, dtype=torch.bool),
            torch.zeros(64),
            torch.ones(64),
        )
    torch.testing.assert_close(after.rewards[:, 0], expected)


def test_buffer_stores_what_eq_2_needs_and_applies_failure_and_progress() -> None:
    # Failures at the walls, and "progress" only when moving right.
    acord = Acord(
        lambda: LineEnv(horizon=200, walls_fail=True),
        [X],
        progress=lambda obs, action, next_obs, info: next_obs[1],
        is_failure=lambda obs, reward, terminated, truncated, info: terminated,
        reward_kwargs={"progress_penalty": 3.0},
        sac_kwargs={"learning_starts": 10_000, "buffer_size": 2_000},
        eval_kwargs={"eval_freq": 0},
        seed=1,
    )
    acord.learn(1_000, progress_bar=False)
    buffer = acord.replay_buffer
    n = buffer.size()
    failures, progress = buffer.failures[:n, 0], buffer.progress[:n, 0]
    assert failures.any() and (~failures).any()
    assert (progress <= 0).any() and (progress > 0).any()
    np.testing.assert_allclose(progress, buffer.next_observations[:n, 0, 1])
    np.testing.assert_array_equal(buffer.features[:n, 0, 0], buffer.next_observations[:n, 0, 0])
    np.testing.assert_array_equal(buffer.k[:n, 0, 0], buffer.observations[:n, 0, -1])

    rewards = buffer.relabel(np.arange(n), np.zeros(n, dtype=int)).numpy()[:, 0]
    np.testing.assert_allclose(rewards[failures], -10.0)
    assert (rewards[~failures & (progress <= 0)] == -3.0).all()
    rest = ~failures & (progress > 0)
    assert (rewards[rest] > -0.05).all()


def test_buffer_without_relabeler_refuses_to_sample() -> None:
    acord = _tiny_acord(sac_kwargs={"learning_starts": 10_000, "buffer_size": 500})
    acord.learn(30, progress_bar=False)
    acord.replay_buffer.relabeler = None
    with pytest.raises(AcordBenchError, match="relabeler"):
        acord.replay_buffer.sample(8)


# -- evaluation and training -----------------------------------------------------------------


def test_evaluation_reports_rho_with_its_sign() -> None:
    env = BehaviorParameterWrapper(LineEnv(), [X], resample=False)

    def follows(obs: np.ndarray) -> np.ndarray:  # parks x at 2k - 1
        return np.clip([(2 * obs[-1] - 1 - obs[0]) * 10], -1, 1).astype(np.float32)

    def reversed_(obs: np.ndarray) -> np.ndarray:  # parks x at 1 - 2k
        return np.clip([(1 - 2 * obs[-1] - obs[0]) * 10], -1, 1).astype(np.float32)

    up = evaluate_behavior(follows, env, levels=5, rollout_steps=30, warmup_steps=15)
    down = evaluate_behavior(reversed_, env, levels=5, rollout_steps=30, warmup_steps=15)
    assert up.rho == (pytest.approx(1.0),)
    assert down.rho == (pytest.approx(-1.0),)
    assert up.spread[0] > 1.5 and up.failure_rate == 0.0
    assert env.resample is False


def test_evaluation_over_several_other_k_levels_reports_the_worst_map() -> None:
    # x follows k0 while k1 <= 0.5 and reverses above: a sweep with k1 at 0.5 alone calls
    # the map perfect; with k1 at 0.5, 0 and 1 too, rho is the worst of the three (-1).
    v = BehaviorFeature("v", extract=1, low=-0.1, high=0.1, direction=1)
    env = BehaviorParameterWrapper(LineEnv(), [X, v], resample=False)

    def coupled(obs: np.ndarray) -> np.ndarray:
        k0, k1 = obs[-2], obs[-1]
        target = 2 * k0 - 1 if k1 <= 0.5 else 1 - 2 * k0
        return np.clip([(target - obs[0]) * 10], -1, 1).astype(np.float32)

    settings = {"levels": 5, "rollout_steps": 30, "warmup_steps": 15}
    mid = evaluate_behavior(coupled, env, **settings)
    several = evaluate_behavior(coupled, env, base_k=(0.5, 0.0, 1.0), **settings)
    assert mid.rho[0] == pytest.approx(1.0) and mid.base_k == (0.5,)
    assert several.base_k == (0.5, 0.0, 1.0)
    assert [row[0] for row in several.rho_by_base] == pytest.approx([1.0, 1.0, -1.0])
    assert several.rho[0] == pytest.approx(-1.0)
    assert several.means == mid.means  # the map at the first base, as before
    assert several.rollouts == 3 * mid.rollouts
    assert BehaviorEvaluation.from_dict(several.to_dict()).to_dict() == several.to_dict()
    with pytest.raises(ValueError, match="base_k"):
        evaluate_behavior(coupled, env, base_k=(0.5, 1.5), **settings)


def test_smoke_training_logs_discriminator_and_rho(tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acord = _tiny_acord(
        tmp_path,
        eval_kwargs={"eval_freq": 150, "levels": 3, "rollout_steps": 20, "warmup_steps": 5},
    )
    acord.learn(300, progress_bar=False)
    assert acord.num_timesteps == 300
    assert [e.timesteps for e in acord.evaluations] == [150, 300]
    assert len(acord.evaluations[-1].rho) == 1
    obs, _ = acord.env.reset(seed=0)
    action, _ = acord.predict(obs)
    assert action.shape == (1,)

    (run,) = (tmp_path / "tb").iterdir()
    events = EventAccumulator(str(run))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"acord/rho/x", "acord/feature_range/x", "acord/discriminator_loss/x"} <= tags
    assert "acord/discriminator_range/x" in tags


def test_acord_rejects_reserved_and_unknown_settings() -> None:
    with pytest.raises(ValueError, match="replay_buffer_class"):
        _tiny_acord(sac_kwargs={"replay_buffer_class": object})
    with pytest.raises(ValueError, match="unknown discriminator_kwargs"):
        _tiny_acord(discriminator_kwargs={"hiden": (8,)})
    with pytest.raises(ValueError, match="unique"):
        _tiny_acord(features=[X, X])


@pytest.mark.slow
def test_acord_learns_a_monotone_map_on_the_line() -> None:
    acord = _tiny_acord(
        resample_every=20,
        sac_kwargs={
            "learning_starts": 500,
            "batch_size": 128,
            "buffer_size": 20_000,
            "policy_kwargs": {"net_arch": [64, 64]},
        },
        discriminator_kwargs={"update_every": 50, "gradient_steps": 5},
        eval_kwargs={"eval_freq": 0, "levels": 5, "rollout_steps": 30, "warmup_steps": 15},
    )
    acord.learn(8_000, progress_bar=False)
    result = acord.evaluate()
    assert result.rho[0] > 0.9, result
    assert result.spread[0] > 0.5, result


def test_anchored_discriminator_pins_its_ends_to_the_physical_range() -> None:
    # The features visited run far past the declared range (2..5): below it, like a brush
    # held in the air. Eq. 1 alone lets W spread over all of it; anchors pin W(2) = 0, W(5) = 1.
    generator = torch.Generator().manual_seed(0)

    def batch(n: int) -> tuple[torch.Tensor, torch.Tensor]:
        k = torch.rand(n, 1, generator=generator)
        return -10.0 + 15.0 * k, k  # features -10..5

    free = DiscriminatorSet([(2.0, 5.0)], [1], hidden_sizes=(32, 32), learning_rate=1e-2, seed=0)
    anchored = DiscriminatorSet(
        [(2.0, 5.0)], [1], hidden_sizes=(32, 32), learning_rate=1e-2, anchor_weight=5.0, seed=0
    )
    for _ in range(400):
        features, k = batch(256)
        free.train_step(features, k)
        anchored.train_step(features, k)
    ends = torch.tensor([[2.0], [5.0]])
    with torch.no_grad():
        w_free, w_anchored = free(ends)[:, 0], anchored(ends)[:, 0]
    assert w_anchored[0] < 0.1 and w_anchored[1] > 0.9
    assert w_free[0] > 0.5  # without anchors, W(2) sits high: most of the map lies below 2


def test_slope_floor_keeps_the_map_from_going_flat_inside_the_anchors() -> None:
    # The states visited span only the middle fifth of the declared range (0..1), as for a
    # policy whose map is compressed: anchors and Eq. 1 alone are met by a W that is flat
    # near both ends (k = 0 already matched at 0.4). The slope floor makes W rise across
    # every tenth of the range, so W(0.3) is no longer 0 and k = 0 asks for less.
    generator = torch.Generator().manual_seed(0)

    def batch(n: int) -> tuple[torch.Tensor, torch.Tensor]:
        k = torch.rand(n, 1, generator=generator)
        return 0.4 + 0.2 * k, k

    settings: dict[str, Any] = {
        "hidden_sizes": (32, 32),
        "learning_rate": 1e-2,
        "anchor_weight": 5.0,
        "seed": 0,
    }
    ends_only = DiscriminatorSet([(0.0, 1.0)], [1], **settings)
    floored = DiscriminatorSet([(0.0, 1.0)], [1], min_slope=0.5, **settings)
    for _ in range(400):
        features, k = batch(256)
        ends_only.train_step(features, k)
        floored.train_step(features, k)
    grid = torch.linspace(0.0, 1.0, 11).unsqueeze(-1)
    with torch.no_grad():
        w_ends, w_floor = ends_only(grid)[:, 0], floored(grid)[:, 0]
        penalty = float(floored.slope_penalty())
    assert float(w_ends[3]) < 0.05  # flat below the visited states
    assert float(w_floor[3]) > 0.1
    assert bool(torch.all(w_floor[1:] - w_floor[:-1] > 0.02))  # rises over every tenth
    assert penalty < 0.1
    with pytest.raises(ValueError, match="min_slope"):
        DiscriminatorSet([(0.0, 1.0)], [1], min_slope=1.5)


class GoalLineEnv(LineEnv):
    """LineEnv whose episode ends in success when x reaches 0.9 (else the time limit)."""

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(action)
        if self._x >= 0.9:
            return obs, reward, True, False, {"success": True}
        return obs, reward, terminated, truncated, info


def test_completion_counts_whole_episodes_a_policy_that_stays_put_finishes_none() -> None:
    env = BehaviorParameterWrapper(GoalLineEnv(horizon=60), [X], resample=False)

    def stays(obs: np.ndarray) -> np.ndarray:  # parks x where k says: no failure, no goal
        return np.clip([(2 * obs[-1] - 1 - obs[0]) * 10], -1, 1).astype(np.float32)

    def goes_if_k_high(obs: np.ndarray) -> np.ndarray:
        return np.array([1.0 if obs[-1] > 0.5 else 0.0], dtype=np.float32)

    assert evaluate_behavior(stays, env, levels=3, rollout_steps=30).failure_rate == 0.0
    assert evaluate_completion(stays, env, episodes=3) == 0.0
    assert evaluate_completion(goes_if_k_high, env, episodes=3, k=0.9) == 1.0
    assert evaluate_completion(goes_if_k_high, env, episodes=3, k=0.1) == 0.0
    assert env.resample is False
    with pytest.raises(ValueError, match="k must lie"):
        evaluate_completion(stays, env, k=1.5)
