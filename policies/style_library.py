"""The RL style library: six plain SAC policies, one per preset of ``styles.toml``.

Each is rewarded with the same Eq. 2 shape as ACORD but with the known style error in place
of a discriminator (:class:`StyleRewardWrapper`), on the painting training env of
:mod:`acord_bench.policies.painting_task`. :func:`train_library_policy` trains one resumably
(the one training-checkpoint scheme of :mod:`acord_bench.policies.checkpoint`);
:func:`train_library` trains the six.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from acord_bench.errors import AcordBenchError, UnknownNameError
from acord_bench.jsonable import to_jsonable
from acord_bench.policies.acord_algorithm import DEFAULT_SAC_KWARGS
from acord_bench.policies.checkpoint import (
    TrainingCheckpointCallback,
    load_training_checkpoint,
    refuse_existing_checkpoint,
    save_policy,
    save_training_checkpoint,
)
from acord_bench.policies.painting_task import (
    PAINTING_REWARD_KWARGS,
    PAINTING_SAC_KWARGS,
    TrainingOptions,
    action_rate,
    library_gate,
    make_training_env,
    painting_failure,
    painting_progress,
    policy_extra,
    ship_policy,
    steps_to_reach,
    train_command,
)
from acord_bench.policies.serving import library_policy_name
from acord_bench.policies.training_phases import finish_phase, start_phase
from acord_bench.policies.training_tools import TqdmProgressBar
from acord_bench.rollout import CONTROLLER_ERROR, EpisodeSeeds, PolicyController, rollout
from acord_bench.scenarios.styles import Style, load_styles

__all__ = [
    "StyleRewardWrapper",
    "evaluate_library_policy",
    "train_library",
    "train_library_policy",
]


class StyleRewardWrapper(gym.Wrapper):
    """Replaces the env reward with Eq. 2's shape for one fixed style.

    ``failure_scale * R_env`` on a failure; ``-c`` when ``h(s, a) <= 0``; otherwise
    ``-scale * log(e + eps)`` where ``e`` is the mean over the two axes of the style error in
    normalised units (each axis's range in ``styles.toml`` = 1). The constants are ACORD's, so
    the library and ACORD are trained on the same terms. ``info["style_error"]`` holds ``e``.
    """

    def __init__(
        self,
        env: gym.Env,
        style: Style,
        progress_penalty: float = PAINTING_REWARD_KWARGS["progress_penalty"],
        scale: float = PAINTING_REWARD_KWARGS["discriminator_scale"],
        log_eps: float = PAINTING_REWARD_KWARGS["log_eps"],
        failure_scale: float = PAINTING_REWARD_KWARGS["failure_scale"],
        progress: Any = painting_progress,
        smoothness: float = 0.0,
        smooth_axes: Sequence[int] = (2, 3),
        hold_penalty: float = 0.0,
    ) -> None:
        super().__init__(env)
        self.hold_penalty = float(hold_penalty)
        self.progress, self.smoothness = progress, float(smoothness)
        self.smooth_axes = tuple(smooth_axes)
        self._last_action: np.ndarray | None = None
        self.style = style
        self.styles = load_styles()
        self.target = self.styles.normalise(style.as_array())
        self.progress_penalty, self.scale = progress_penalty, scale
        self.log_eps, self.failure_scale = log_eps, failure_scale
        self._last_obs: np.ndarray | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs = np.asarray(obs)
        self._last_action = None
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._last_obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        style = np.array([info["press"], info["pitch"]])
        achieved = self.styles.normalise(style)
        error = float(np.mean(np.abs(achieved - self.target)))
        info["style_error"] = error
        if painting_failure(obs, float(reward), terminated, truncated, info):
            shaped = self.failure_scale * float(reward)
        elif self.progress(self._last_obs, np.asarray(action), obs, info) <= 0:
            shaped = -self.progress_penalty
        else:
            shaped = -self.scale * math.log(error + self.log_eps)
            # A training wrapper's penalty (the workspace guard's clipped command).
            shaped -= float(info.get("training_penalty", 0.0))
            if self.hold_penalty > 0:
                shaped -= self.hold_penalty * hold_excess(style - self.style.as_array())
            if self.smoothness > 0:
                act = np.asarray(action, dtype=float).reshape(-1)
                previous = np.zeros_like(act) if self._last_action is None else self._last_action
                shaped -= self.smoothness * action_rate(act, previous, self.smooth_axes)
        self._last_action = np.asarray(action, dtype=float).reshape(-1).copy()
        self._last_obs = np.asarray(obs)
        return obs, shaped, terminated, truncated, info


def _library_env(style: Style, options: TrainingOptions | None = None,
                 evaluation: bool = False) -> gym.Env:
    if options is None:  # what the open-protocol library was trained with
        return StyleRewardWrapper(make_training_env("open"), style)
    return StyleRewardWrapper(options.eval_env() if evaluation else options.env(), style,
                              progress=options.progress(), smoothness=options.smoothness,
                              smooth_axes=options.smooth_axes,
                              failure_scale=options.failure_scale,
                              hold_penalty=options.hold_penalty)


def _style_error(info: Any) -> dict[str, Any]:
    return {"style_error": info["style_error"], "press": info["press"], "pitch": info["pitch"]}


#: The band a library policy must hold its preset in: press (m), pitch (rad).
HOLD_TOLERANCE = (0.0005, math.radians(2.0))


def hold_excess(error: np.ndarray) -> float:
    """How far a (press, pitch) error lies beyond half the hold band, per axis as a share of
    the band's other half, each at most 1, summed: 0 within (0.25 mm, 1 deg), 1 per axis at
    the band's edge and beyond. Bounded so that, at a weight below half the progress
    penalty, progressing out of the band still pays more than not progressing: unbounded,
    an episode starting far from the preset (8 mm off: 31 units) taught a fine-tune to stall
    until the style had settled."""
    share = np.abs(np.asarray(error, dtype=float)) / np.array(HOLD_TOLERANCE)
    return float(np.sum(np.clip(2.0 * share - 1.0, 0.0, 1.0)))


def hold_from_step(env: gym.Env, style: Style, hold_after_steps: int = 20,
                   action_repeat: int = 1) -> int:
    """The first trace entry of the episode ``env`` (an evaluation env, with a
    :class:`~acord_bench.policies.painting_task.RandomStart`) just started that the held
    share judges: ``hold_after_steps`` control steps, or the fewest the rate limits need from
    its start to the band, whichever is more; in entries of a trace that records one per
    decision of ``action_repeat`` steps."""
    base = env.unwrapped
    scale = base.action_scale
    reach = steps_to_reach(env.get_wrapper_attr("start_style"), (style.press, style.pitch),
                           HOLD_TOLERANCE, (scale.height_rate, scale.pitch_rate),
                           base.control_dt)
    return -(-max(hold_after_steps, reach) // action_repeat)


def evaluate_library_policy(
    act: Any, style: Style, episodes: int = 2, seed: int = 54_321, warmup_steps: int = 40,
    options: TrainingOptions | None = None, hold_after_steps: int = 20,
) -> dict[str, float]:
    """Completion rate, mean style error (normalised units, after a warm-up of
    ``warmup_steps``) and the share of steps within 0.5 mm and 2 deg of the style after
    ``hold_after_steps`` (20: the first second), on generated shapes; ``act`` maps a scaled
    observation to an action. Both counts are control steps: a policy with an action repeat
    (``options.action_repeat``) records one step of the trace per decision.

    The held share counts from the first second, or from the first step the env's rate
    limits let any brush be within the band from the episode's random start
    (:func:`hold_from_step`), whichever is later: from 40 deg an upright preset is 1.3 s
    away at full pitch rate, so the first second alone judged steps no controller can hold."""
    per = 1 if options is None else options.action_repeat
    warmup_steps = -(-warmup_steps // per)
    env = _library_env(style, options, evaluation=True)  # never guarded
    controller = PolicyController(act)
    completed, errors = 0, []
    press_err: list[float] = []
    pitch_err: list[float] = []
    try:
        for episode in range(episodes):
            record = rollout(env, controller, seeds=EpisodeSeeds(env=seed + episode),
                             fields=_style_error, check_actions=False)
            if record.failure is not None and record.failure.startswith(CONTROLLER_ERROR):
                raise AcordBenchError(f"the policy under evaluation failed: {record.failure}")
            errors.extend(record.trace.get("style_error", np.zeros(0))[warmup_steps:].tolist())
            hold = hold_from_step(env, style, hold_after_steps, per)
            press_err.extend(np.abs(record.trace.get("press", np.zeros(0))[hold:]
                                    - style.press).tolist())
            pitch_err.extend(np.abs(record.trace.get("pitch", np.zeros(0))[hold:]
                                    - style.pitch).tolist())
            completed += int(record.success)
    finally:
        env.close()
    within = [p <= HOLD_TOLERANCE[0] and q <= HOLD_TOLERANCE[1]
              for p, q in zip(press_err, pitch_err, strict=True)]
    return {
        "completion": completed / episodes,
        "style_error": float(np.mean(errors)) if errors else float("nan"),
        # mean |error| after the first second, and the share of those steps in tolerance
        "press_error_m": float(np.mean(press_err)) if press_err else float("nan"),
        "pitch_error_rad": float(np.mean(pitch_err)) if pitch_err else float("nan"),
        "within_0.5mm_2deg": float(np.mean(within)) if within else float("nan"),
    }


class _LibraryEvaluation(BaseCallback):
    """Periodic evaluation into TensorBoard."""

    def __init__(self, run: _LibraryRun, eval_freq: int) -> None:
        super().__init__()
        self.run, self.eval_freq = run, eval_freq

    def _on_step(self) -> bool:
        t = self.num_timesteps
        if self.eval_freq > 0 and t % self.eval_freq == 0:
            result = self.run.evaluate()
            self.logger.record("library/completion", result["completion"])
            self.logger.record("library/style_error", result["style_error"])
            self.logger.dump(t)
        return True


class _LibraryRun:
    """One style's SAC run: model, env and bookkeeping (a :class:`~acord_bench.policies.
    checkpoint.SacRun`, so the one checkpoint scheme saves and resumes it)."""

    def __init__(self, style: Style, seed: int, out_dir: Path, sac_kwargs: dict[str, Any],
                 options: TrainingOptions | None = None) -> None:
        self.style, self.seed, self.out_dir = style, seed, out_dir
        self.options = options
        self.env = _library_env(style, options)
        kwargs = {**DEFAULT_SAC_KWARGS, **PAINTING_SAC_KWARGS, **sac_kwargs}
        self.model = SAC(
            kwargs.pop("policy", "MlpPolicy"),
            self.env,
            seed=seed,
            device="cpu",
            tensorboard_log=str(out_dir / "tensorboard"),
            **kwargs,
        )
        self.wall_time_s = 0.0
        self.evaluations: list[dict[str, Any]] = []

    def fingerprint(self) -> dict[str, Any]:
        return {
            "style": self.style.name,
            "observation_shape": list(self.env.observation_space.shape),
            "action_shape": list(self.env.action_space.shape),
        }

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.model.predict(obs, deterministic=True)[0]

    def evaluate(self, **kwargs: Any) -> dict[str, float]:
        result = evaluate_library_policy(self.act, self.style, options=self.options, **kwargs)
        self.evaluations.append(
            {"timesteps": int(self.model.num_timesteps), **to_jsonable(result)})
        return result


def train_library_policy(
    style: str | Style,
    steps: int,
    seed: int = 0,
    out_dir: str | Path = "runs/library",
    *,
    resume: bool = False,
    fine_tune: bool = False,
    checkpoint_every: int = 25_000,
    eval_freq: int = 10_000,
    eval_episodes: int = 4,
    progress_bar: bool = True,
    ship_to: str | Path | None = None,
    force: bool = False,
    sac_kwargs: dict[str, Any] | None = None,
    torch_threads: int | None = 1,
    command: str | None = None,
    options: TrainingOptions | None = None,
) -> Path:
    """Train one library policy (plain SAC holding ``style``); return its manifest.

    ``options`` (default: :class:`TrainingOptions`, the ``paper`` protocol) sets the
    protocol, the progress threshold and the smoothness penalty; ``ship_to`` receives
    ``library-paper-<style>`` under ``paper``, ``library-<style>`` under ``open``.

    The run lives in ``out_dir/<style>/`` (TensorBoard, checkpoint, ``policy.pt/.json``);
    ``ship_to`` is a directory that receives ``library-<style>.pt/.json``.

    :param resume: Continue from ``out_dir/<style>/checkpoint``; without it a directory that
        holds one is refused rather than overwritten.
    :param fine_tune: With ``resume``: train the remaining steps with ``options`` other than
        the run's (a second phase in the manifest); without it other options are refused.
    """
    options = TrainingOptions() if options is None else options
    if options.temporal_smoothness:
        raise ValueError("temporal_smoothness is an ACORD switch: the style library's SAC "
                         "runs have no such term")
    styles = load_styles()
    chosen = style if isinstance(style, Style) else styles.get(style)
    run_dir = Path(out_dir) / chosen.name
    refuse_existing_checkpoint(run_dir, resume)
    run_dir.mkdir(parents=True, exist_ok=True)
    if torch_threads is not None:
        torch.set_num_threads(torch_threads)
    run = _LibraryRun(chosen, seed, run_dir,
                      {**options.sac_overrides(), **dict(sac_kwargs or {})}, options)
    command = command or train_command("library", steps, seed, Path(out_dir),
                                       ["--style", chosen.name, *options.cli_args()])
    try:
        resumed = resume and load_training_checkpoint(run, run_dir)
        start_phase(run_dir, int(run.model.num_timesteps), command=command,
                    training_options=options.as_dict(), fine_tune=fine_tune,
                    defaults=TrainingOptions.defaults())
        remaining = steps - int(run.model.num_timesteps)
        if remaining > 0:
            callbacks: list[BaseCallback] = [
                _LibraryEvaluation(run, eval_freq),
                # The final checkpoint is written below, after the final evaluation.
                TrainingCheckpointCallback(run, run_dir, checkpoint_every, save_on_end=False),
            ]
            if progress_bar:
                callbacks.append(TqdmProgressBar(desc=f"library {chosen.name}"))
            started = time.perf_counter()
            try:
                run.model.learn(
                    remaining,
                    callback=CallbackList(callbacks),
                    reset_num_timesteps=not resumed,
                    tb_log_name=f"library_{chosen.name}",
                )
            finally:
                run.wall_time_s += time.perf_counter() - started
        final = run.evaluate(episodes=eval_episodes)
        save_training_checkpoint(run, run_dir)
        phases = finish_phase(run_dir, int(run.model.num_timesteps))
        scores = {
            "shapes": "generated (training distribution, other seeds)",
            "episodes": eval_episodes,
            "style": {"name": chosen.name, "press_m": chosen.press, "pitch_rad": chosen.pitch},
            **final,
            "history": run.evaluations,
        }
        manifest = save_policy(
            run.model,
            run_dir / "policy",
            command=command,
            seed=seed,
            scores=to_jsonable(scores),
            wall_time_s=run.wall_time_s,
            extra={**policy_extra(options), "style": chosen.name},
            phases=phases,
        )
        if ship_to is not None:
            name = library_policy_name(chosen.name, options.protocol)
            manifest = ship_policy(manifest, Path(ship_to) / name, library_gate, force=force)
        return manifest
    finally:
        run.env.close()


def train_library(
    steps: int,
    seed: int = 0,
    out_dir: str | Path = "runs/library",
    *,
    styles: Sequence[str] | None = None,
    **kwargs: Any,
) -> list[Path]:
    """Train every library policy (or the named ``styles``) one after the other."""
    space = load_styles()
    names = list(styles) if styles else space.names()
    for name in names:
        if name not in space.names():
            raise UnknownNameError("style", name, space.names())
    return [train_library_policy(name, steps, seed, out_dir, **kwargs) for name in names]
