"""The data side of ACORD: the env wrapper that appends k and records what Eq. 2 needs, and
the SB3 replay buffer that stores those records and relabels rewards from them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from acord_bench.errors import AcordBenchError
from acord_bench.policies.acord_reward import (
    BehaviorFeature,
    FailureFn,
    ProgressFn,
    RewardRelabeler,
)
from acord_bench.seeding import Stream, generator

__all__ = ["INFO_KEY", "AcordReplayBuffer", "BehaviorParameterWrapper"]

#: Key of the per-step record the wrapper adds to ``info`` and the replay buffer reads.
INFO_KEY = "acord"


class BehaviorParameterWrapper(gym.Wrapper):
    """Appends ``k in [0, 1]^m`` to a Box observation and records what Eq. 2 needs.

    In training mode (``resample=True``) k is drawn uniformly at every reset and every
    ``resample_every`` steps after that, from the wrapper's own generator, which
    ``reset(seed=...)`` seeds (a stream apart from the base env's). With ``resample=False``
    k stays at whatever :meth:`set_k` last set, for a user's sliders or an evaluation sweep;
    :meth:`set_k` may be called between any two steps.

    Each ``step`` adds ``info["acord"] = {"k", "features", "progress", "failure",
    "env_reward", "penalty"}`` (the action-rate penalty plus what ``shaping_penalty`` says
    the step cost, when given), where ``k`` is the value the
    action was chosen under (the one in the observation that was acted on). The reward
    returned is the env's, unchanged: ACORD's reward is computed in the replay buffer, from
    the current discriminators.

    :param env: Base env with a 1-D Box observation space.
    :param features: The behaviour features, one per k.
    :param progress: Progress heuristic ``h``; ``None`` disables the progress term.
    :param is_failure: Failure test; ``None`` means no step is a failure.
    :param resample_every: ``n``: steps between draws of k (about half an episode).
    :param resample: Draw k at random (training) or hold it (deployment, evaluation).
    :param initial_k: k before the first draw or :meth:`set_k` (default 0.5 each).
    :param shaping_penalty: ``f(env) -> float``, asked after each step with the wrapped env:
        what the task's training wrappers priced the step at (the painting task's
        :func:`~acord_bench.policies.painting_reward.shaping_penalty`); ``None``: nothing.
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
        smoothness: float = 0.0,
        smooth_axes: Sequence[int] = (),
        shaping_penalty: Callable[[gym.Env], float] | None = None,
    ) -> None:
        super().__init__(env)
        self.shaping_penalty = shaping_penalty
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
        # Action-rate penalty: smoothness * mean |a_t - a_{t-1}| over smooth_axes (0: off).
        self.smoothness = float(smoothness)
        self.smooth_axes = [int(i) for i in smooth_axes]
        self._last_action: np.ndarray | None = None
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
        return generator(seed, Stream.BEHAVIOR_PARAMETERS)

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
        self._last_action = None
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
        penalty = 0.0
        if self.smoothness > 0 and self.smooth_axes:
            act = np.array(action, dtype=float).reshape(-1)  # a copy, kept for the next step
            previous = np.zeros_like(act) if self._last_action is None else self._last_action
            penalty = self.smoothness * float(
                np.mean(np.abs(act[self.smooth_axes] - previous[self.smooth_axes]))
            )
            self._last_action = act
        if self.shaping_penalty is not None:
            penalty += float(self.shaping_penalty(self.env))
        info[INFO_KEY] = {
            "k": self._k.copy(),
            "features": np.array([f.value(obs, info) for f in self.features], np.float32),
            "progress": h,
            "failure": failure,
            "env_reward": float(reward),
            "penalty": penalty,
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
        self.penalties = np.zeros(shape, dtype=np.float32)
        self.relabeler: RewardRelabeler | None = None
        self.last_samples: ReplayBufferSamples | None = None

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
            self.penalties[self.pos, env_index] = record.get("penalty", 0.0)
        super().add(obs, next_obs, action, reward, done, infos)

    def relabel(self, batch_inds: np.ndarray, env_indices: np.ndarray) -> torch.Tensor:
        """Eq. 2 rewards, shape (B, 1), for stored transitions, from the current discriminators."""
        return self._relabel(batch_inds * self.n_envs + env_indices)

    def _relabel(self, flat: np.ndarray) -> torch.Tensor:
        if self.relabeler is None:
            raise AcordBenchError(
                "AcordReplayBuffer has no relabeler: attach one (Acord does) before sampling"
            )
        take = self._take
        features, k, failures = (
            take(self.features, flat),
            take(self.k, flat),
            take(self.failures, flat),
        )
        env_rewards, progress = take(self.env_rewards, flat), take(self.progress, flat)
        penalty = take(self._penalties(), flat)
        if self.device.type == "cpu":
            reward = self.relabeler.relabel_rows(
                features, k, failures, env_rewards, progress, penalty
            )
        else:
            tensor = self._tensor
            reward = self.relabeler(
                tensor(features),
                tensor(k),
                tensor(failures),
                tensor(env_rewards),
                tensor(progress),
                penalty=tensor(penalty),
            )
        return reward.reshape(-1, 1).to(torch.float32)

    def _rows(self, array: np.ndarray, flat: np.ndarray) -> torch.Tensor:
        """``array[batch_inds, env_indices]`` as a tensor (see :meth:`_take`)."""
        return self._tensor(self._take(array, flat))

    def _take(self, array: np.ndarray, flat: np.ndarray) -> np.ndarray:
        """``array[batch_inds, env_indices]`` for ``flat = batch_inds * n_envs + env_indices``:
        the same rows, taken from the array seen as (buffer_size * n_envs, ...), several times
        quicker than numpy's indexing by two arrays."""
        return array.reshape(self.buffer_size * self.n_envs, *array.shape[2:]).take(flat, axis=0)

    def _tensor(self, rows: np.ndarray) -> torch.Tensor:
        # The rows are a copy already: on the CPU the tensor shares their memory.
        if self.device.type == "cpu":
            return torch.from_numpy(rows)
        return self.to_torch(rows, copy=False)

    def _penalties(self) -> np.ndarray:
        # Buffers pickled before the smoothness penalty existed have none.
        if not hasattr(self, "penalties"):
            self.penalties = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        return self.penalties

    def _get_samples(
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> ReplayBufferSamples:
        if env is not None:
            raise AcordBenchError("ACORD's relabelled rewards cannot be used with VecNormalize")
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        flat = batch_inds * self.n_envs + env_indices
        # Timeouts are not terminal: bootstrapping continues through them.
        dones = self._take(self.dones, flat) * (1 - self._take(self.timeouts, flat))
        samples = ReplayBufferSamples(
            observations=self._rows(self.observations, flat),
            actions=self._rows(self.actions, flat),
            next_observations=self._rows(self.next_observations, flat),
            dones=self._tensor(dones.reshape(-1, 1)),
            rewards=self._relabel(flat),
        )
        # The batch of this update, for a term on the actor's loss (TemporalSmoothness).
        self.last_samples = samples
        return samples

    def sample_behavior(self, batch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
        """A uniform batch of (features, k), each (B, m), for training the discriminators."""
        upper = self.buffer_size if self.full else self.pos
        if upper == 0:
            raise AcordBenchError("the replay buffer is empty")
        batch_inds = np.random.randint(0, upper, size=batch_size)
        env_indices = np.random.randint(0, high=self.n_envs, size=(batch_size,))
        flat = batch_inds * self.n_envs + env_indices
        return self._rows(self.features, flat), self._rows(self.k, flat)

    def __getstate__(self) -> dict[str, Any]:
        # The relabeler holds live networks; they are saved as weights elsewhere.
        state = self.__dict__.copy()
        state["relabeler"] = None
        state["last_samples"] = None
        return state
