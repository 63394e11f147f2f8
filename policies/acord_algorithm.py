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
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.type_aliases import MaybeCallback
from tqdm.auto import tqdm

from acord_bench.errors import AcordBenchError
from acord_bench.policies.acord_evaluation import (
    BehaviorEvaluation,
    evaluate_behavior,
    evaluate_completion,
)
from acord_bench.policies.acord_reward import (
    AcordReward,
    BehaviorFeature,
    FailureFn,
    ProgressFn,
    RewardRelabeler,
)
from acord_bench.policies.acord_wrapper import INFO_KEY, AcordReplayBuffer, BehaviorParameterWrapper
from acord_bench.policies.action_smoothness import TemporalSmoothness
from acord_bench.policies.discriminator import DiscriminatorSet, DiscriminatorStats
from acord_bench.policies.training_tools import TqdmProgressBar, log_to_no_folder

__all__ = ["DEFAULT_SAC_KWARGS", "Acord"]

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
    "min_slope": 0.0,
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
        if self.acord.temporal_smoothness is not None:
            self.logger.record(
                "acord/temporal_smoothness", self.acord.temporal_smoothness.last_value
            )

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
            # above the progress bar, which stays whole
            tqdm.write(
                f"[ACORD] t={self.num_timesteps}: rho {rhos}; fail {result.failure_rate:.2f}"
            )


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
        ``range_eps`` 1e-2, ``anchor_weight`` 0, ``min_slope`` 0 (see
        :class:`~acord_bench.policies.discriminator.DiscriminatorSet`), ``update_every``
        250 env steps, ``gradient_steps`` 1 per update,
        ``batch_size`` 256, ``learning_starts`` (default: SAC's).
    :param eval_kwargs: ``eval_freq`` 10_000 env steps (0: never), ``levels`` 5,
        ``rollout_steps`` 200, ``warmup_steps`` 50, ``episodes`` 1, ``base_k`` 0.5 (or
        several, the worst reported), ``seed``.
    :param tensorboard_log: TensorBoard directory (``None``: no TensorBoard).
    :param seed: Seeds SAC, the env (and so the k stream) and the discriminator weights.
    :param device: Torch device for SAC and the discriminators.
    :param verbose: 1 prints each evaluation as one line above the progress bar. SB3's own
        console log (its tables of losses) is never printed: SAC runs at verbosity 0, which
        keeps its TensorBoard log (``tensorboard_log``) and writes nothing to the console.
    :param torch_threads: If set, ``torch.set_num_threads`` at the start of :meth:`learn`.
    :param smoothness: Weight of the action-rate penalty ``w * mean |a_t - a_{t-1}|`` over
        ``smooth_axes`` (subtracted from Eq. 2's match term; 0: off).
    :param smooth_axes: Action entries the penalty covers.
    :param temporal_smoothness: Weight of CAPS's temporal term on the actor's loss
        (:class:`~acord_bench.policies.action_smoothness.TemporalSmoothness`; 0: off), over
        ``smooth_axes`` (all entries when empty).
    :param shaping_penalty: What the task's training wrappers priced a step at
        (:class:`~acord_bench.policies.acord_wrapper.BehaviorParameterWrapper`).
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
        smoothness: float = 0.0,
        smooth_axes: Sequence[int] = (),
        temporal_smoothness: float = 0.0,
        shaping_penalty: Callable[[gym.Env], float] | None = None,
    ) -> None:
        self.features = tuple(features)
        if not self.features:
            raise ValueError("ACORD needs at least one behaviour feature")
        names = [f.name for f in self.features]
        if len(set(names)) != len(names):
            raise ValueError(f"feature names must be unique, got {names}")
        factory: Callable[[], gym.Env] | None = None
        if isinstance(env, gym.Env):
            base_env = env
        elif callable(env):
            base_env, factory = env(), env
        else:
            raise TypeError(f"env must be a gymnasium Env or a factory of one, got {env!r}")
        self._eval_env_factory: Callable[[], gym.Env] | None = (
            eval_env if eval_env is not None else factory
        )
        self._eval_env: BehaviorParameterWrapper | None = None
        self.progress, self.is_failure = progress, is_failure
        self.seed, self.verbose, self.torch_threads = seed, verbose, torch_threads
        self.env = BehaviorParameterWrapper(
            base_env,
            self.features,
            progress,
            is_failure,
            resample_every=resample_every,
            smoothness=smoothness,
            smooth_axes=smooth_axes,
            shaping_penalty=shaping_penalty,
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
            min_slope=disc["min_slope"],
            seed=seed,
            device=device,
        )
        self.relabeler = RewardRelabeler(self.discriminators, self.reward)
        self.temporal_smoothness = (
            TemporalSmoothness(
                temporal_smoothness,
                held_entries=len(self.features),
                axes=list(smooth_axes) if smooth_axes else None,
            )
            if temporal_smoothness
            else None
        )
        self.model = SAC(
            sac.pop("policy", "MlpPolicy"),
            self.env,
            replay_buffer_class=AcordReplayBuffer,
            replay_buffer_kwargs={"n_features": len(self.features), "info_key": INFO_KEY},
            tensorboard_log=None if tensorboard_log is None else str(tensorboard_log),
            seed=seed,
            device=device,
            verbose=0,  # SB3's stdout tables would break the progress bar; TensorBoard kept
            **sac,
        )
        if tensorboard_log is None:  # SB3 would make a folder of its own in /tmp
            log_to_no_folder(self.model)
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
        model.verbose = 0  # a checkpoint saved with SB3's console log on keeps it off
        if self.temporal_smoothness is not None:
            self.temporal_smoothness.attach(model)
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

    def evaluate_completion(self, episodes: int = 4, k: float = 0.5, seed: int = 54_321) -> float:
        """The share of whole evaluation-env episodes finished in success with k held (see
        :func:`evaluate_completion`)."""
        return evaluate_completion(
            lambda obs: self.predict(obs, deterministic=True)[0],
            self._evaluation_env(),
            episodes=episodes,
            k=k,
            seed=seed,
        )

    def predict(
        self, observation: np.ndarray, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """Action for an observation that already ends with k (as the wrapper makes it)."""
        action, _ = self.model.predict(observation, deterministic=deterministic)
        return action, None

    def config(self) -> dict[str, Any]:
        """JSON-able description of this run's settings (for manifests)."""
        sac: dict[str, Any] = {
            k: v for k, v in self.sac_kwargs.items() if isinstance(v, int | float | str)
        }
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
            "temporal_smoothness": 0.0
            if self.temporal_smoothness is None
            else self.temporal_smoothness.weight,
            "temporal_smoothness_axes": None
            if self.temporal_smoothness is None
            else self.temporal_smoothness.axes,
        }

    def close(self) -> None:
        if self.model.env is not None:
            self.model.env.close()
        else:
            self.env.close()
        if self._eval_env is not None:
            self._eval_env.close()
            self._eval_env = None
