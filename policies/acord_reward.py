"""ACORD's reward (Sheidlower et al., Eq. 2): the behaviour features it is computed on, the
reward itself, and the relabeler that recomputes it for every replay batch::

      R = failure_scale * R_env              if the step is a failure
          -c                                 elif h(s, a) <= 0
          scale * mean_i -log(|W_i(s_i) - k_i| + eps)    otherwise

A task declares its :class:`BehaviorFeature` list, and optionally a progress heuristic
(:data:`ProgressFn`) and a failure test (:data:`FailureFn`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, SupportsFloat

import numpy as np
import torch

from acord_bench.policies.discriminator import DiscriminatorSet

__all__ = [
    "AcordReward",
    "BehaviorFeature",
    "FailureFn",
    "FeatureExtract",
    "ProgressFn",
    "RewardRelabeler",
]

#: ``progress(obs, action, next_obs, info) -> h``; Eq. 2 penalises ``h <= 0``.
ProgressFn = Callable[[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]], SupportsFloat]
#: ``is_failure(next_obs, env_reward, terminated, truncated, info) -> bool``.
FailureFn = Callable[[np.ndarray, float, bool, bool, dict[str, Any]], bool]
#: Where a feature comes from: an index into the base observation or ``f(next_obs, info)``.
FeatureExtract = int | Callable[[np.ndarray, dict[str, Any]], SupportsFloat]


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
        penalty: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Rewards for a batch: prediction and k (B, m); failure, env_reward, progress (B,);
        ``penalty`` (B,), if given, is subtracted from the match term (the action-rate penalty
        and any training wrapper's penalty the wrapper records); a step without progress gets
        ``-c`` and a failure step its env reward instead, whatever its penalty."""
        return self._rewards(prediction, k, failure, env_reward, progress <= 0, penalty)

    def _rewards(
        self,
        prediction: torch.Tensor,
        k: torch.Tensor,
        failure: torch.Tensor,
        env_reward: torch.Tensor,
        no_progress: torch.Tensor,
        penalty: torch.Tensor | None,
    ) -> torch.Tensor:
        reward = self._match(prediction, k)
        if penalty is not None:
            reward = reward - penalty.reshape(reward.shape)
        reward = reward.masked_fill(no_progress, -self.progress_penalty)
        return torch.where(failure, self._on_failure(env_reward), reward)

    def _match(self, prediction: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """The match term of every row, ``scale * mean_i -log(|W_i - k_i| + eps)``, (B,)."""
        match = -torch.log((prediction - k).abs() + self.log_eps).mean(dim=-1)
        # A scale of 1 multiplies nothing: x * 1.0 is x, to the bit.
        return match if self.discriminator_scale == 1.0 else self.discriminator_scale * match

    def _on_failure(self, env_reward: torch.Tensor) -> torch.Tensor:
        return env_reward if self.failure_scale == 1.0 else self.failure_scale * env_reward


class RewardRelabeler:
    """Recomputes Eq. 2 for a replay batch from the discriminators as they are *now*."""

    def __init__(self, discriminators: DiscriminatorSet, reward: AcordReward) -> None:
        self.discriminators = discriminators
        self.reward = reward
        # Each batch's (reward mean, failure share, no-progress share), summed in float64
        # in batch order.
        self._sums = [0.0, 0.0, 0.0]
        self._count = 0

    def __call__(
        self,
        features: torch.Tensor,
        k: torch.Tensor,
        failure: torch.Tensor,
        env_reward: torch.Tensor,
        progress: torch.Tensor,
        penalty: torch.Tensor | None = None,
    ) -> torch.Tensor:
        # Inference mode: the same numbers as under no_grad, with less bookkeeping per
        # operation (this runs once per SAC update); the clone is an ordinary tensor again.
        with torch.inference_mode():
            prediction = self.discriminators(features.to(self.discriminators.device))
            no_progress = progress <= 0
            reward = self.reward._rewards(prediction, k, failure, env_reward, no_progress, penalty)
            self._add_stats(
                float(reward.mean()),
                float(failure.float().mean()),
                float(no_progress.float().mean()),
            )
        return reward.clone()

    def relabel_rows(
        self,
        features: np.ndarray,
        k: np.ndarray,
        failure: np.ndarray,
        env_reward: np.ndarray,
        progress: np.ndarray,
        penalty: np.ndarray,
    ) -> torch.Tensor:
        """:meth:`__call__` on a replay buffer's rows as numpy arrays (features and k (B, m)
        float32; failure (B,) bool; env reward, progress, penalty (B,) float32), the same
        numbers to the bit, by a shorter way where the discriminators are on the CPU: W is
        computed only for the rows whose reward uses it
        (:meth:`~acord_bench.policies.discriminator.DiscriminatorSet.predict_rows`); Eq. 2's
        arithmetic (differences, sums, products, choices, each one IEEE operation in numpy
        as in torch) is numpy's but for the logarithm and the mean over features (torch's,
        as in :meth:`AcordReward.compute`); the masks and their shares are numpy's (a share
        of n flags is the float32 quotient of two whole numbers, as torch's mean makes it);
        the batch's mean reward is torch's."""
        n = len(failure)
        if self.discriminators.device.type != "cpu" or n > _EXACT_COUNT:
            return self(
                *(torch.from_numpy(a) for a in (features, k, failure, env_reward, progress)),
                penalty=torch.from_numpy(penalty),
            )
        no_progress = progress <= 0
        # A failure's reward is its env reward and a step without progress gets -c: W of
        # those rows is never used.
        prediction = self.discriminators.predict_rows(features, ~(no_progress | failure))
        error = np.abs(prediction - k)
        error += self.reward.log_eps  # a Python float: float32 arithmetic, as torch's
        with torch.inference_mode():  # the logarithm and the mean over features: torch's
            log_mean = torch.log(torch.from_numpy(error)).mean(dim=-1).numpy()
        match = -log_mean
        if self.reward.discriminator_scale != 1.0:
            match = self.reward.discriminator_scale * match
        reward = match - penalty
        reward[no_progress] = -self.reward.progress_penalty
        if failure.any():
            on_failure = env_reward
            if self.reward.failure_scale != 1.0:
                on_failure = self.reward.failure_scale * env_reward
            reward = np.where(failure, on_failure, reward)
        rewards = torch.from_numpy(reward)
        self._add_stats(
            float(rewards.mean()),
            _share(int(np.count_nonzero(failure)), n),
            _share(int(np.count_nonzero(no_progress)), n),
        )
        return rewards

    def _add_stats(self, reward_mean: float, failure_frac: float, no_progress_frac: float) -> None:
        sums = self._sums
        sums[0] += reward_mean
        sums[1] += failure_frac
        sums[2] += no_progress_frac
        self._count += 1

    def pop_stats(self) -> dict[str, float]:
        """Means over the batches relabelled since the last call (empty if none)."""
        if self._count == 0:
            return {}
        mean = np.array(self._sums) / self._count
        self._sums, self._count = [0.0, 0.0, 0.0], 0
        return {"reward_mean": mean[0], "failure_frac": mean[1], "no_progress_frac": mean[2]}


#: The most flags whose count float32 holds exactly (2**24): a share of up to that many is
#: ``float32(count) / float32(n)`` both ways.
_EXACT_COUNT = 2**24


def _share(count: int, n: int) -> float:
    """``float(mask.float().mean())`` for a mask of ``n`` flags, ``count`` of them set: torch
    sums the flags (exactly, up to :data:`_EXACT_COUNT`) and divides by ``n`` in float32."""
    return float(np.float32(count) / np.float32(n))
