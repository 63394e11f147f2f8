"""ACORD (Adjustable Control Of RL Dynamics) for any gymnasium env with a vector observation.

The algorithm (Sheidlower et al., Section 3, Algorithm 1):

* A :class:`BehaviorParameterWrapper` appends the behaviour parameters ``k in [0, 1]^m`` to
  the observation and redraws them uniformly every ``n`` steps (domain randomisation over K).
  At run time the same wrapper takes ``k`` from outside (a user's sliders) with :meth:`set_k`.
* One discriminator per ``k_j`` learns ``W_j(s_i) -> k_j`` with Eq. 1 (MSE plus a range term),
  more slowly than the policy (every ``update_every`` env steps). Unlike the paper's free MLP,
  each ``W_j`` is monotone by construction in a declared direction, so "k up = feature up"
  cannot flip between updates (see :mod:`acord_bench.policies.discriminator`).
* SAC (stable-baselines3) learns on ``state + k`` with the reward of Eq. 2::

      R = failure_scale * R_env              if the step is a failure
          -c                                 elif h(s, a) <= 0
          scale * mean_i -log(|W_i(s_i) - k_i| + eps)    otherwise

  The replay buffer stores what Eq. 2 needs (feature values, k, failure flag, env reward,
  progress value) and **relabels rewards for every sampled batch from the current
  discriminators**, as the original code did, so old transitions never carry rewards of a map
  that has since moved.

Plugging in a task means declaring its features and (optionally) a progress heuristic and a
failure test::

    features = [BehaviorFeature("speed", extract=2, low=-0.2, high=0.6, direction=+1)]
    acord = Acord(lambda: gym.make("BipedalWalker-v3"), features,
                  progress=lambda obs, act, next_obs, info: next_obs[2],
                  is_failure=lambda obs, r, term, trunc, info: term and r <= -100)
    acord.learn(100_000)
    action, _ = acord.predict(obs_with_k)
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.type_aliases import MaybeCallback, ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize
from tqdm.auto import tqdm

from acord_bench.errors import AcordBenchError
from acord_bench.jsonable import to_jsonable
from acord_bench.policies.discriminator import DiscriminatorSet, DiscriminatorStats
from acord_bench.stats import spearman_rho

__all__ = [
    "DEFAULT_SAC_KWARGS",
    "INFO_KEY",
    "Acord",
    "AcordReplayBuffer",
    "AcordReward",
    "BehaviorEvaluation",
    "BehaviorFeature",
    "BehaviorParameterWrapper",
    "FailureFn",
    "ProgressFn",
    "RewardRelabeler",
    "TqdmProgressBar",
    "evaluate_behavior",
]

#: Key of the per-step record the wrapper adds to ``info`` and the replay buffer reads.
INFO_KEY = "acord"

#: ``progress(obs, action, next_obs, info) -> h``; Eq. 2 penalises ``h <= 0``.
ProgressFn = Callable[[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]], SupportsFloat]
#: ``is_failure(next_obs, env_reward, terminated, truncated, info) -> bool``.
FailureFn = Callable[[np.ndarray, float, bool, bool, dict[str, Any]], bool]
#: Where a feature comes from: an index into the base observation or ``f(next_obs, info)``.
FeatureExtract = int | Callable[[np.ndarray, dict[str, Any]], SupportsFloat]

#: SAC settings of the original ACORD code (lr, batch, gamma, tau); the rest are SB3's.
DEFAULT_SAC_KWARGS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "batch_size": 256,
    "gamma": 0.99,
    "tau": 0.02,
    "buffer_size": 1_000_000,
    "learning_starts": 1_000,
    "policy_kwargs": {"net_arch": [256, 256]},
}

_DEFAULT_DISCRIMINATOR_KWARGS: dict[str, Any] = {
    "hidden_sizes": (64, 64),
    "learning_rate": 1e-4,
    "range_eps": 1e-2,
    "anchor_weight": 0.0,
    "update_every": 250,
    "gradient_steps": 1,
    "batch_size": 256,
    "learning_starts": None,  # None: the SAC learning_starts
}

_DEFAULT_EVAL_KWARGS: dict[str, Any] = {
    "eval_freq": 10_000,  # env steps between evaluations; 0 turns them off
    "levels": 5,
    "rollout_steps": 200,
    "warmup_steps": 50,
    "episodes": 1,
    "base_k": 0.5,
    "seed": 12_345,
}


@dataclass(frozen=True)
class BehaviorFeature:
    """A behaviour feature ``s_i`` that one behaviour parameter ``k_j`` controls.

    :param name: Short name, used in logs and manifests (``"speed"``).
    :param extract: Index into the *base* observation (without k), or a callable
        ``f(next_obs, info) -> float`` evaluated on the observation the step produced.
    :param low: Lower end of the feature's physical range. Only a hint for normalising the
        discriminator input; the learned range is whatever the policy achieves.
    :param high: Upper end of that range.
    :param direction: +1 means "k up = feature up", -1 "k up = feature down". The
        discriminator is monotone in this direction, so the slider keeps its meaning.
    :param description: Free text for documentation and manifests.
    """

    name: str
    extract: FeatureExtract
    low: float
    high: float
    direction: int = 1
    description: str = ""

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("a behaviour feature needs a non-empty name")
        if not (math.isfinite(self.low) and math.isfinite(self.high)) or not self.high > self.low:
            raise ValueError(
                f"feature {self.name!r}: need finite low < high, got [{self.low}, {self.high}]"
            )
        if self.direction not in (1, -1):
            raise ValueError(f"feature {self.name!r}: direction must be +1 or -1")
        if not (isinstance(self.extract, int) or callable(self.extract)):
            raise TypeError(f"feature {self.name!r}: extract must be an int index or a callable")

    def value(self, obs: np.ndarray, info: dict[str, Any]) -> float:
        if isinstance(self.extract, int):
            return float(obs[self.extract])
        return float(self.extract(obs, info))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description; a callable extractor is recorded by its qualified name."""
        extract: int | str
        if isinstance(self.extract, int):
            extract = self.extract
        else:
            module = getattr(self.extract, "__module__", "?")
            extract = f"{module}:{getattr(self.extract, '__qualname__', repr(self.extract))}"
        return {
            "name": self.name,
            "extract": extract,
            "low": self.low,
            "high": self.high,
            "direction": self.direction,
            "description": self.description,
        }


@dataclass(frozen=True)
class AcordReward:
    """Eq. 2 with a constant on each term.

    :param failure_scale: Multiplies the env reward on a failure step.
    :param progress_penalty: ``c``: reward ``-c`` when ``h(s, a) <= 0`` (original code: 15).
    :param discriminator_scale: Multiplies the discriminator term.
    :param log_eps: Added inside the log so a perfect match gives a finite reward
        ``-log(eps)`` (about 4.6 for 1e-2) instead of infinity.
    """

    failure_scale: float = 1.0
    progress_penalty: float = 15.0
    discriminator_scale: float = 1.0
    log_eps: float = 1e-2

    def __post_init__(self) -> None:
        if not self.log_eps > 0:
            raise ValueError("log_eps must be > 0")

    def compute(
        self,
        prediction: torch.Tensor,
        k: torch.Tensor,
        failure: torch.Tensor,
        env_reward: torch.Tensor,
        progress: torch.Tensor,
    ) -> torch.Tensor:
        """Rewards for a batch: prediction and k (B, m); failure, env_reward, progress (B,)."""
        match = -torch.log((prediction - k).abs() + self.log_eps).mean(dim=-1)
        reward = self.discriminator_scale * match
        reward = torch.where(progress <= 0, torch.full_like(reward, -self.progress_penalty), reward)
        return torch.where(failure, self.failure_scale * env_reward, reward)


class RewardRelabeler:
    """Recomputes Eq. 2 for a replay batch from the discriminators as they are *now*."""

    def __init__(self, discriminators: DiscriminatorSet, reward: AcordReward) -> None:
        self.discriminators = discriminators
        self.reward = reward
        self._sums = np.zeros(3)
        self._count = 0

    @torch.no_grad()
    def __call__(
        self,
        features: torch.Tensor,
        k: torch.Tensor,
        failure: torch.Tensor,
        env_reward: torch.Tensor,
        progress: torch.Tensor,
    ) -> torch.Tensor:
        prediction = self.discriminators(features.to(self.discriminators.device))
        reward = self.reward.compute(prediction, k, failure, env_reward, progress)
        self._sums += [
            float(reward.mean()),
            float(failure.float().mean()),
            float((progress <= 0).float().mean()),
        ]
        self._count += 1
        return reward

    def pop_stats(self) -> dict[str, float]:
        """Means over the batches relabelled since the last call (empty if none)."""
        if self._count == 0:
            return {}
        mean = self._sums / self._count
        self._sums, self._count = np.zeros(3), 0
        return {"reward_mean": mean[0], "failure_frac": mean[1], "no_progress_frac": mean[2]}


class BehaviorParameterWrapper(gym.Wrapper):
    """Appends ``k in [0, 1]^m`` to a Box observation and records what Eq. 2 needs.

    In training mode (``resample=True``) k is drawn uniformly at every reset and every
    ``resample_every`` steps after that, from the wrapper's own generator, which
    ``reset(seed=...)`` seeds (a stream apart from the base env's). With ``resample=False``
    k stays at whatever :meth:`set_k` last set, for a user's sliders or an evaluation sweep;
    :meth:`set_k` may be called between any two steps.

    Each ``step`` adds ``info["acord"] = {"k", "features", "progress", "failure",
    "env_reward"}``, where ``k`` is the value the action was chosen under (the one in the
    observation that was acted on). The reward returned is the env's, unchanged: ACORD's
    reward is computed in the replay buffer, from the current discriminators.

    :param env: Base env with a 1-D Box observation space.
    :param features: The behaviour features, one per k.
    :param progress: Progress heuristic ``h``; ``None`` disables the progress term.
    :param is_failure: Failure test; ``None`` means no step is a failure.
    :param resample_every: ``n``: steps between draws of k (about half an episode).
    :param resample: Draw k at random (training) or hold it (deployment, evaluation).
    :param initial_k: k before the first draw or :meth:`set_k` (default 0.5 each).
    """

    def __init__(
        self,
        env: gym.Env,
        features: Sequence[BehaviorFeature],
        progress: ProgressFn | None = None,
        is_failure: FailureFn | None = None,
        resample_every: int = 500,
        resample: bool = True,
        initial_k: Sequence[float] | None = None,
    ) -> None:
        super().__init__(env)
        base = env.observation_space
        if not isinstance(base, spaces.Box) or len(base.shape) != 1:
            raise ValueError(
                f"ACORD needs a 1-D Box observation space, got {base}; flatten it first "
                "(gymnasium.wrappers.FlattenObservation)"
            )
        if not features:
            raise ValueError("ACORD needs at least one behaviour feature")
        if resample_every < 1:
            raise ValueError(f"resample_every must be >= 1, got {resample_every}")
        for feature in features:
            if (
                isinstance(feature.extract, int)
                and not -base.shape[0] <= feature.extract < (base.shape[0])
            ):
                raise ValueError(
                    f"feature {feature.name!r}: index {feature.extract} is outside the "
                    f"observation of size {base.shape[0]}"
                )
        self.features = tuple(features)
        self.progress = progress
        self.is_failure = is_failure
        self.resample_every = int(resample_every)
        self.resample = bool(resample)
        m = len(self.features)
        self.observation_space = spaces.Box(
            low=np.concatenate([base.low.astype(np.float32), np.zeros(m, np.float32)]),
            high=np.concatenate([base.high.astype(np.float32), np.ones(m, np.float32)]),
            dtype=np.float32,
        )
        self._k = np.full(m, 0.5, np.float32)
        if initial_k is not None:
            self.set_k(initial_k)
        self._k_rng: np.random.Generator | None = None
        self._steps_since_draw = 0
        self._last_obs: np.ndarray | None = None

    @property
    def n_features(self) -> int:
        return len(self.features)

    @property
    def k(self) -> np.ndarray:
        """The k in effect now (a copy)."""
        return self._k.copy()

    def set_k(self, k: Sequence[float] | np.ndarray) -> None:
        """Set k from outside; it holds until the next draw (none when ``resample=False``)."""
        value = np.asarray(k, dtype=np.float32).reshape(-1)
        if value.shape != (self.n_features,):
            raise ValueError(f"k must have {self.n_features} values, got shape {value.shape}")
        if not np.all(np.isfinite(value)) or value.min() < 0.0 or value.max() > 1.0:
            raise ValueError(f"every k must lie in [0, 1], got {value.tolist()}")
        self._k = value

    @staticmethod
    def _make_rng(seed: int) -> np.random.Generator:
        # A stream of its own: the base env seeded with the same integer must not draw the
        # same numbers as k does.
        return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), 0x4B])))

    def _draw_k(self) -> None:
        if self._k_rng is None:
            self._k_rng = np.random.Generator(np.random.PCG64())
        self._k = self._k_rng.uniform(0.0, 1.0, size=self.n_features).astype(np.float32)
        self._steps_since_draw = 0

    def _with_k(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(obs, dtype=np.float32).reshape(-1), self._k])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._k_rng = self._make_rng(seed)
        if self.resample:
            self._draw_k()
        self._steps_since_draw = 0
        self._last_obs = np.asarray(obs)
        return self._with_k(obs), info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._last_obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs = np.asarray(obs)
        info = dict(info)
        h = 1.0
        if self.progress is not None:
            h = float(self.progress(self._last_obs, np.asarray(action), obs, info))
        failure = False
        if self.is_failure is not None:
            failure = bool(self.is_failure(obs, float(reward), terminated, truncated, info))
        info[INFO_KEY] = {
            "k": self._k.copy(),
            "features": np.array([f.value(obs, info) for f in self.features], np.float32),
            "progress": h,
            "failure": failure,
            "env_reward": float(reward),
        }
        self._last_obs = obs
        self._steps_since_draw += 1
        if self.resample and self._steps_since_draw >= self.resample_every:
            self._draw_k()
        return self._with_k(obs), reward, terminated, truncated, info

    def get_state(self) -> dict[str, Any]:
        """k, the step counter and the generator state, all JSON-able (for checkpoints)."""
        rng = None if self._k_rng is None else self._k_rng.bit_generator.state
        return {
            "k": self._k.tolist(),
            "steps_since_draw": self._steps_since_draw,
            "resample": self.resample,
            "rng": rng,
        }

    def set_state(self, state: Mapping[str, Any]) -> None:
        self.set_k(state["k"])
        self._steps_since_draw = int(state["steps_since_draw"])
        self.resample = bool(state["resample"])
        if state.get("rng") is None:
            self._k_rng = None
        else:
            self._k_rng = np.random.Generator(np.random.PCG64())
            self._k_rng.bit_generator.state = dict(state["rng"])


class AcordReplayBuffer(ReplayBuffer):
    """SB3 replay buffer that relabels rewards with Eq. 2 every time a batch is sampled.

    Besides the usual transition it stores, per step, the feature values, the k the action
    was taken under, the failure flag, the env reward and the progress value (read from
    ``info["acord"]``, see :class:`BehaviorParameterWrapper`). ``relabeler`` must be set
    before sampling; :class:`Acord` attaches it, and it is not pickled with the buffer.

    :param n_features: m, the number of behaviour parameters.
    :param info_key: Key of the wrapper's record in ``info``.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: torch.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        n_features: int = 1,
        info_key: str = INFO_KEY,
    ) -> None:
        if optimize_memory_usage:
            raise ValueError("AcordReplayBuffer does not support optimize_memory_usage=True")
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=False,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.n_features = int(n_features)
        self.info_key = info_key
        shape = (self.buffer_size, self.n_envs)
        self.features = np.zeros((*shape, self.n_features), dtype=np.float32)
        self.k = np.zeros((*shape, self.n_features), dtype=np.float32)
        self.failures = np.zeros(shape, dtype=bool)
        self.env_rewards = np.zeros(shape, dtype=np.float32)
        self.progress = np.zeros(shape, dtype=np.float32)
        self.relabeler: RewardRelabeler | None = None

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        for env_index, info in enumerate(infos):
            record = info.get(self.info_key)
            if record is None:
                raise AcordBenchError(
                    f"info has no {self.info_key!r} record: wrap the env in "
                    "BehaviorParameterWrapper (Acord does this for you)"
                )
            self.features[self.pos, env_index] = record["features"]
            self.k[self.pos, env_index] = record["k"]
            self.failures[self.pos, env_index] = record["failure"]
            self.env_rewards[self.pos, env_index] = record["env_reward"]
            self.progress[self.pos, env_index] = record["progress"]
        super().add(obs, next_obs, action, reward, done, infos)

    def relabel(self, batch_inds: np.ndarray, env_indices: np.ndarray) -> torch.Tensor:
        """Eq. 2 rewards, shape (B, 1), for stored transitions, from the current discriminators."""
        if self.relabeler is None:
            raise AcordBenchError(
                "AcordReplayBuffer has no relabeler: attach one (Acord does) before sampling"
            )
        at = (batch_inds, env_indices)
        reward = self.relabeler(
            self.to_torch(self.features[at]),
            self.to_torch(self.k[at]),
            torch.as_tensor(self.failures[at], device=self.device),
            self.to_torch(self.env_rewards[at]),
            self.to_torch(self.progress[at]),
        )
        return reward.reshape(-1, 1).to(torch.float32)

    def _get_samples(
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> ReplayBufferSamples:
        if env is not None:
            raise AcordBenchError("ACORD's relabelled rewards cannot be used with VecNormalize")
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        at = (batch_inds, env_indices)
        # Timeouts are not terminal: bootstrapping continues through them.
        dones = (self.dones[at] * (1 - self.timeouts[at])).reshape(-1, 1)
        return ReplayBufferSamples(
            observations=self.to_torch(self.observations[at]),
            actions=self.to_torch(self.actions[at]),
            next_observations=self.to_torch(self.next_observations[at]),
            dones=self.to_torch(dones),
            rewards=self.relabel(batch_inds, env_indices),
        )

    def sample_behavior(self, batch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
        """A uniform batch of (features, k), each (B, m), for training the discriminators."""
        upper = self.buffer_size if self.full else self.pos
        if upper == 0:
            raise AcordBenchError("the replay buffer is empty")
        batch_inds = np.random.randint(0, upper, size=batch_size)
        env_indices = np.random.randint(0, high=self.n_envs, size=(batch_size,))
        at = (batch_inds, env_indices)
        return self.to_torch(self.features[at]), self.to_torch(self.k[at])

    def __getstate__(self) -> dict[str, Any]:
        # The relabeler holds live networks; they are saved as weights elsewhere.
        state = self.__dict__.copy()
        state["relabeler"] = None
        return state




@dataclass(frozen=True)
class BehaviorEvaluation:
    """One sweep of every k_j over ``levels`` with the other k held at ``base_k``.

    ``means[j][l]`` is the mean of feature j (after a warm-up) over the rollouts at level l;
    ``rho[j]`` is Spearman's rho between the levels and those means, with its sign (the
    declared direction should make it positive); ``spread[j]`` = max - min of the means.
    """

    timesteps: int
    feature_names: tuple[str, ...]
    levels: tuple[float, ...]
    means: tuple[tuple[float, ...], ...]
    rho: tuple[float, ...]
    spread: tuple[float, ...]
    failure_rate: float
    mean_return: float
    rollouts: int = field(default=0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able; NaN becomes None."""

        return to_jsonable(asdict(self))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> BehaviorEvaluation:
        def num(value: Any) -> float:
            return float("nan") if value is None else float(value)

        return cls(
            timesteps=int(data["timesteps"]),
            feature_names=tuple(data["feature_names"]),
            levels=tuple(num(v) for v in data["levels"]),
            means=tuple(tuple(num(v) for v in row) for row in data["means"]),
            rho=tuple(num(v) for v in data["rho"]),
            spread=tuple(num(v) for v in data["spread"]),
            failure_rate=num(data["failure_rate"]),
            mean_return=num(data["mean_return"]),
            rollouts=int(data.get("rollouts", 0)),
        )


def evaluate_behavior(
    act: Callable[[np.ndarray], np.ndarray],
    env: BehaviorParameterWrapper,
    levels: int = 5,
    rollout_steps: int = 200,
    warmup_steps: int = 50,
    episodes: int = 1,
    base_k: float = 0.5,
    seed: int = 12_345,
    timesteps: int = 0,
) -> BehaviorEvaluation:
    """Sweep each k_j with the others fixed, run short rollouts, measure the k -> feature map.

    :param act: Deterministic policy: observation (with k) -> action.
    :param env: A wrapper used only for evaluation; it is put in hold mode and restored.
    :param levels: Number of evenly spaced k_j values in [0, 1].
    :param rollout_steps: Steps per rollout (fewer if the episode ends).
    :param warmup_steps: Steps ignored at the start of a rollout, while the behaviour settles;
        a rollout shorter than that uses all its steps.
    :param episodes: Rollouts per level, with seeds ``seed, seed + 1, ...`` at every level so
        that levels differ only in k.
    :param base_k: Value of the k's not being swept.
    :param seed: First reset seed.
    :param timesteps: Training step count to record with the result.
    """
    if levels < 2:
        raise ValueError("need at least 2 levels to measure a map")
    grid = np.linspace(0.0, 1.0, levels)
    m = env.n_features
    means = np.zeros((m, levels))
    failures, returns, rollouts = 0, [], 0
    held, saved_k = env.resample, env.k
    env.resample = False
    try:
        for j in range(m):
            for level_index, level in enumerate(grid):
                k = np.full(m, base_k, np.float32)
                k[j] = level
                per_episode = []
                for episode in range(episodes):
                    env.set_k(k)
                    obs, _ = env.reset(seed=seed + episode)
                    values, total, failed = [], 0.0, False
                    for _ in range(rollout_steps):
                        obs, reward, terminated, truncated, info = env.step(act(obs))
                        record = info[INFO_KEY]
                        values.append(float(record["features"][j]))
                        total += float(reward)
                        failed = failed or bool(record["failure"])
                        if terminated or truncated:
                            break
                    kept = values[warmup_steps:] if len(values) > warmup_steps else values
                    per_episode.append(float(np.mean(kept)))
                    failures += int(failed)
                    returns.append(total)
                    rollouts += 1
                means[j, level_index] = float(np.mean(per_episode))
    finally:
        env.resample = held
        env.set_k(saved_k)
    return BehaviorEvaluation(
        timesteps=int(timesteps),
        feature_names=tuple(f.name for f in env.features),
        levels=tuple(float(v) for v in grid),
        means=tuple(tuple(float(v) for v in row) for row in means),
        rho=tuple(spearman_rho(grid, row) for row in means),
        spread=tuple(float(np.ptp(row)) for row in means),
        failure_rate=failures / max(rollouts, 1),
        mean_return=float(np.mean(returns)) if returns else float("nan"),
        rollouts=rollouts,
    )


class TqdmProgressBar(BaseCallback):
    """A plain tqdm progress bar over env steps (SB3's own needs ``rich``)."""

    def __init__(self, desc: str = "ACORD") -> None:
        super().__init__()
        self.desc = desc
        self._bar: tqdm | None = None

    def _on_training_start(self) -> None:
        total = int(self.locals["total_timesteps"])
        self._bar = tqdm(total=total, initial=self.model.num_timesteps, desc=self.desc)

    def _on_step(self) -> bool:
        if self._bar is not None:
            self._bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


class _AcordCallback(BaseCallback):
    """Discriminator updates, periodic behaviour evaluation and their TensorBoard scalars."""

    def __init__(self, acord: Acord) -> None:
        super().__init__()
        self.acord = acord

    def _on_step(self) -> bool:
        acord, t = self.acord, self.num_timesteps
        config = acord.discriminator_config
        if t >= acord.discriminator_learning_starts and t % config["update_every"] == 0:
            self._log_discriminators(acord.train_discriminators())
        eval_freq = int(acord.eval_config["eval_freq"])
        if eval_freq > 0 and t % eval_freq == 0 and acord.can_evaluate:
            self._log_evaluation(acord.evaluate())
        return True

    def _log_discriminators(self, stats: DiscriminatorStats | None) -> None:
        if stats is None:
            return
        for j, feature in enumerate(self.acord.features):
            self.logger.record(f"acord/discriminator_loss/{feature.name}", stats.loss[j])
            self.logger.record(f"acord/discriminator_mse/{feature.name}", stats.mse[j])
            self.logger.record(f"acord/discriminator_range/{feature.name}", stats.spread[j])
        for key, value in self.acord.relabeler.pop_stats().items():
            self.logger.record(f"acord/relabel_{key}", value)

    def _log_evaluation(self, result: BehaviorEvaluation) -> None:
        for j, name in enumerate(result.feature_names):
            self.logger.record(f"acord/rho/{name}", result.rho[j])
            self.logger.record(f"acord/feature_range/{name}", result.spread[j])
        self.logger.record("acord/eval_failure_rate", result.failure_rate)
        self.logger.record("acord/eval_return", result.mean_return)
        self.logger.dump(self.num_timesteps)
        if self.acord.verbose > 0:
            names = result.feature_names
            rhos = ", ".join(f"{n}={r:+.2f}" for n, r in zip(names, result.rho, strict=True))
            print(f"[ACORD] t={self.num_timesteps}: rho {rhos}; fail {result.failure_rate:.2f}")


def _merge(defaults: Mapping[str, Any], given: Mapping[str, Any] | None, what: str) -> dict:
    given = dict(given or {})
    unknown = set(given) - set(defaults)
    if unknown:
        raise ValueError(f"unknown {what} keys {sorted(unknown)}; known: {sorted(defaults)}")
    return {**defaults, **given}


class Acord:
    """ACORD on any gymnasium env with a 1-D Box observation and a Box action.

    :param env: The base env, or a factory for it (a factory also gives the evaluation env).
    :param features: One :class:`BehaviorFeature` per behaviour parameter k_j.
    :param progress: ``h(obs, action, next_obs, info)``; Eq. 2 gives ``-c`` when ``h <= 0``.
        ``None``: no progress term.
    :param is_failure: ``(next_obs, env_reward, terminated, truncated, info) -> bool``; Eq. 2
        gives the env reward on failures. ``None``: no failures.
    :param resample_every: ``n``, env steps between draws of k (about half an episode).
    :param eval_env: Factory for the evaluation env; default: ``env`` if it is a factory.
        Without one, periodic evaluation is skipped.
    :param reward_kwargs: Overrides of :class:`AcordReward` (``failure_scale``,
        ``progress_penalty``, ``discriminator_scale``, ``log_eps``).
    :param sac_kwargs: Overrides of :data:`DEFAULT_SAC_KWARGS`, passed to SB3's ``SAC``.
    :param discriminator_kwargs: ``hidden_sizes`` (64, 64), ``learning_rate`` 1e-4,
        ``range_eps`` 1e-2, ``update_every`` 250 env steps, ``gradient_steps`` 1 per update,
        ``batch_size`` 256, ``learning_starts`` (default: SAC's).
    :param eval_kwargs: ``eval_freq`` 10_000 env steps (0: never), ``levels`` 5,
        ``rollout_steps`` 200, ``warmup_steps`` 50, ``episodes`` 1, ``base_k`` 0.5, ``seed``.
    :param tensorboard_log: TensorBoard directory (``None``: no TensorBoard).
    :param seed: Seeds SAC, the env (and so the k stream) and the discriminator weights.
    :param device: Torch device for SAC and the discriminators.
    :param verbose: SB3 verbosity; 1 also prints each evaluation.
    :param torch_threads: If set, ``torch.set_num_threads`` at the start of :meth:`learn`.
    """

    def __init__(
        self,
        env: gym.Env | Callable[[], gym.Env],
        features: Sequence[BehaviorFeature],
        progress: ProgressFn | None = None,
        is_failure: FailureFn | None = None,
        *,
        resample_every: int = 500,
        eval_env: Callable[[], gym.Env] | None = None,
        reward_kwargs: dict[str, Any] | None = None,
        sac_kwargs: dict[str, Any] | None = None,
        discriminator_kwargs: dict[str, Any] | None = None,
        eval_kwargs: dict[str, Any] | None = None,
        tensorboard_log: str | Path | None = None,
        seed: int | None = None,
        device: str = "cpu",
        verbose: int = 0,
        torch_threads: int | None = None,
    ) -> None:
        self.features = tuple(features)
        if not self.features:
            raise ValueError("ACORD needs at least one behaviour feature")
        names = [f.name for f in self.features]
        if len(set(names)) != len(names):
            raise ValueError(f"feature names must be unique, got {names}")
        is_factory = callable(env) and not isinstance(env, gym.Env)
        base_env = env() if is_factory else env
        self._eval_env_factory = eval_env if eval_env is not None else (env if is_factory else None)
        self._eval_env: BehaviorParameterWrapper | None = None
        self.progress, self.is_failure = progress, is_failure
        self.seed, self.verbose, self.torch_threads = seed, verbose, torch_threads
        self.env = BehaviorParameterWrapper(
            base_env, self.features, progress, is_failure, resample_every=resample_every
        )
        self.reward = AcordReward(**(reward_kwargs or {}))
        self.discriminator_config = _merge(
            _DEFAULT_DISCRIMINATOR_KWARGS, discriminator_kwargs, "discriminator_kwargs"
        )
        self.eval_config = _merge(_DEFAULT_EVAL_KWARGS, eval_kwargs, "eval_kwargs")
        sac = copy.deepcopy(DEFAULT_SAC_KWARGS)
        sac.update(copy.deepcopy(sac_kwargs or {}))
        for reserved in ("replay_buffer_class", "replay_buffer_kwargs", "env", "seed"):
            if reserved in sac:
                raise ValueError(f"sac_kwargs may not set {reserved!r}: Acord sets it")
        self.sac_kwargs = dict(sac)
        disc = self.discriminator_config
        self.discriminators = DiscriminatorSet(
            ranges=[(f.low, f.high) for f in self.features],
            directions=[f.direction for f in self.features],
            hidden_sizes=disc["hidden_sizes"],
            learning_rate=disc["learning_rate"],
            range_eps=disc["range_eps"],
            anchor_weight=disc["anchor_weight"],
            seed=seed,
            device=device,
        )
        self.relabeler = RewardRelabeler(self.discriminators, self.reward)
        self.model = SAC(
            sac.pop("policy", "MlpPolicy"),
            self.env,
            replay_buffer_class=AcordReplayBuffer,
            replay_buffer_kwargs={"n_features": len(self.features), "info_key": INFO_KEY},
            tensorboard_log=None if tensorboard_log is None else str(tensorboard_log),
            seed=seed,
            device=device,
            verbose=verbose,
            **sac,
        )
        self.replace_model(self.model)
        self.evaluations: list[BehaviorEvaluation] = []
        self._wall_time_done = 0.0
        self._learn_started: float | None = None

    # -- model plumbing -------------------------------------------------------------------
    def replace_model(self, model: SAC) -> None:
        """Use ``model`` (e.g. one loaded from a training checkpoint) and attach the relabeler."""
        if not isinstance(model.replay_buffer, AcordReplayBuffer):
            raise AcordBenchError("the SAC model must use AcordReplayBuffer")
        model.replay_buffer.relabeler = self.relabeler
        self.model = model

    @property
    def replay_buffer(self) -> AcordReplayBuffer:
        buffer = self.model.replay_buffer
        assert isinstance(buffer, AcordReplayBuffer)
        return buffer

    @property
    def num_timesteps(self) -> int:
        return int(self.model.num_timesteps)

    @property
    def wall_time_s(self) -> float:
        """Seconds spent in :meth:`learn` so far, over all calls (and resumed runs)."""
        running = 0.0 if self._learn_started is None else time.perf_counter() - self._learn_started
        return self._wall_time_done + running

    @wall_time_s.setter
    def wall_time_s(self, value: float) -> None:
        self._wall_time_done = float(value)

    @property
    def discriminator_learning_starts(self) -> int:
        start = self.discriminator_config["learning_starts"]
        return int(self.model.learning_starts if start is None else start)

    # -- training --------------------------------------------------------------------------
    def train_discriminators(self) -> DiscriminatorStats | None:
        """One discriminator update (Eq. 1) on a replay batch; ``None`` if too little data."""
        if self.replay_buffer.size() < 2:
            return None
        config = self.discriminator_config
        features, k = self.replay_buffer.sample_behavior(int(config["batch_size"]))
        return self.discriminators.train_step(features, k, int(config["gradient_steps"]))

    def learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        progress_bar: bool = True,
        log_interval: int = 4,
        tb_log_name: str = "acord",
        reset_num_timesteps: bool = True,
    ) -> Acord:
        """Train for ``total_timesteps`` more env steps (SB3 semantics).

        :param callback: SB3 callback(s), called after the ACORD callback at every step.
        :param progress_bar: Show a tqdm bar.
        :param log_interval: Episodes between SB3 log dumps.
        :param tb_log_name: TensorBoard run name.
        :param reset_num_timesteps: False continues the step count (and the TensorBoard run),
            as after resuming from a checkpoint.
        """
        if self.torch_threads is not None:
            torch.set_num_threads(self.torch_threads)
        callbacks: list[BaseCallback] = [_AcordCallback(self)]
        if progress_bar:
            callbacks.append(TqdmProgressBar())
        if isinstance(callback, BaseCallback):
            callbacks.append(callback)
        elif isinstance(callback, list):
            callbacks.extend(callback)
        elif callback is not None:
            raise TypeError("callback must be a BaseCallback, a list of them or None")
        self._learn_started = time.perf_counter()
        try:
            self.model.learn(
                total_timesteps,
                callback=CallbackList(callbacks),
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=False,
            )
        finally:
            self._wall_time_done += time.perf_counter() - self._learn_started
            self._learn_started = None
        return self

    # -- evaluation and use ----------------------------------------------------------------
    @property
    def can_evaluate(self) -> bool:
        return self._eval_env_factory is not None

    def _evaluation_env(self) -> BehaviorParameterWrapper:
        if self._eval_env is None:
            if self._eval_env_factory is None:
                raise AcordBenchError(
                    "no evaluation env: pass env as a factory or give eval_env=<factory>"
                )
            self._eval_env = BehaviorParameterWrapper(
                self._eval_env_factory(),
                self.features,
                self.progress,
                self.is_failure,
                resample_every=self.env.resample_every,
                resample=False,
            )
        return self._eval_env

    def evaluate(self, **overrides: Any) -> BehaviorEvaluation:
        """Sweep each k_j (see :func:`evaluate_behavior`), record and return the result."""
        settings = {**self.eval_config, **overrides}
        settings.pop("eval_freq", None)
        result = evaluate_behavior(
            lambda obs: self.predict(obs, deterministic=True)[0],
            self._evaluation_env(),
            timesteps=self.num_timesteps,
            **settings,
        )
        self.evaluations.append(result)
        return result

    def predict(
        self, observation: np.ndarray, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """Action for an observation that already ends with k (as the wrapper makes it)."""
        action, _ = self.model.predict(observation, deterministic=deterministic)
        return action, None

    def config(self) -> dict[str, Any]:
        """JSON-able description of this run's settings (for manifests)."""
        sac = {k: v for k, v in self.sac_kwargs.items() if isinstance(v, int | float | str)}
        sac["net_arch"] = list(self.model.policy.actor.net_arch)
        return {
            "features": [f.to_dict() for f in self.features],
            "resample_every": self.env.resample_every,
            "reward": asdict(self.reward),
            "discriminator": {
                **self.discriminators.architecture(),
                **{k: v for k, v in self.discriminator_config.items() if k != "hidden_sizes"},
                "learning_rate": self.discriminators.learning_rate,
            },
            "sac": sac,
            "eval": dict(self.eval_config),
        }

    def close(self) -> None:
        if self.model.env is not None:
            self.model.env.close()
        else:
            self.env.close()
        if self._eval_env is not None:
            self._eval_env.close()
            self._eval_env = None
