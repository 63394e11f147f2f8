"""The RL style library: six plain SAC policies, one per preset of ``styles.toml``.

Each is rewarded with the same Eq. 2 shape as ACORD but with the known style error in place
of a discriminator (:class:`~acord_bench.policies.painting_reward.StyleRewardWrapper`), on the
painting training env of :mod:`acord_bench.policies.painting_task`, both set by a
:class:`~acord_bench.policies.training_config.TrainingConfig` (``learner = "library"``).
:func:`train_library_policy` trains one resumably, phase by phase (the one
training-checkpoint scheme of :mod:`acord_bench.policies.checkpoint`); :func:`train_library`
trains the configuration's styles.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from acord_bench.errors import AcordBenchError, UnknownNameError
from acord_bench.jsonable import to_jsonable
from acord_bench.policies.acord_algorithm import DEFAULT_SAC_KWARGS
from acord_bench.policies.checkpoint import (
    load_training_checkpoint,
    refuse_existing_checkpoint,
    save_policy,
    save_training_checkpoint,
)
from acord_bench.policies.config_files import PhasePlan, resolve_phases
from acord_bench.policies.painting_reward import HOLD_TOLERANCE, StyleRewardWrapper
from acord_bench.policies.painting_task import make_training_env, steps_to_reach
from acord_bench.policies.resumable import TrainingCheckpointCallback
from acord_bench.policies.serving import library_policy_name
from acord_bench.policies.shipping import library_gate, policy_extra, ship_policy
from acord_bench.policies.training_config import TrainingConfig
from acord_bench.policies.training_phases import finish_phase, run_phases, start_phase
from acord_bench.policies.training_tools import TqdmProgressBar
from acord_bench.provenance import Provenance, capture_provenance
from acord_bench.rollout import CONTROLLER_ERROR, EpisodeSeeds, PolicyController, rollout
from acord_bench.scenarios.env import PaintingEnv
from acord_bench.scenarios.styles import Style, load_styles

__all__ = ["default_config", "evaluate_library_policy", "train_library", "train_library_policy"]


def default_config(steps: int = 20_000) -> TrainingConfig:
    """Every setting at its default (the ``paper`` protocol; not a shipped recipe)."""
    return TrainingConfig(learner="library", steps=steps)


def _library_env(style: Style, config: TrainingConfig, evaluation: bool = False) -> gym.Env:
    return StyleRewardWrapper(make_training_env(config, evaluation=evaluation), style, config)


def _style_error(info: Any) -> dict[str, Any]:
    return {"style_error": info["style_error"], "press": info["press"], "pitch": info["pitch"]}


def hold_from_step(
    env: gym.Env, style: Style, hold_after_steps: int = 20, action_repeat: int = 1
) -> int:
    """The first trace entry of the episode ``env`` (an evaluation env, with a
    :class:`~acord_bench.policies.painting_task.RandomStart`) just started that the held
    share judges: ``hold_after_steps`` control steps, or the fewest the rate limits need from
    its start to the band, whichever is more; in entries of a trace that records one per
    decision of ``action_repeat`` steps."""
    base = env.unwrapped
    if not isinstance(base, PaintingEnv):
        raise TypeError(f"hold_from_step needs a painting env, got {type(base).__name__}")
    scale = base.action_scale
    reach = steps_to_reach(
        env.get_wrapper_attr("start_style"),
        (style.press, style.pitch),
        HOLD_TOLERANCE,
        (scale.height_rate, scale.pitch_rate),
        base.control_dt,
    )
    return -(-max(hold_after_steps, reach) // action_repeat)


def evaluate_library_policy(
    act: Any,
    style: Style,
    episodes: int = 2,
    seed: int = 54_321,
    warmup_steps: int = 40,
    config: TrainingConfig | None = None,
    hold_after_steps: int = 20,
) -> dict[str, float]:
    """Completion rate, mean style error (normalised units, after a warm-up of
    ``warmup_steps``) and the share of steps within 0.5 mm and 2 deg of the style after
    ``hold_after_steps`` (20: the first second), on generated shapes; ``act`` maps a scaled
    observation to an action. Both counts are control steps: a policy with an action repeat
    (``head.action_repeat``) records one step of the trace per decision.

    The held share counts from the first second, or from the first step the env's rate
    limits let any brush be within the band from the episode's random start
    (:func:`hold_from_step`), whichever is later: from 40 deg an upright preset is 1.3 s
    away at full pitch rate, so the first second alone judged steps no controller can hold."""
    config = default_config() if config is None else config
    per = config.head.action_repeat
    warmup_steps = -(-warmup_steps // per)
    env = _library_env(style, config, evaluation=True)  # never guarded
    controller = PolicyController(act)
    completed, errors = 0, []
    press_err: list[float] = []
    pitch_err: list[float] = []
    try:
        for episode in range(episodes):
            record = rollout(
                env,
                controller,
                seeds=EpisodeSeeds(env=seed + episode),
                fields=_style_error,
                check_actions=False,
            )
            if record.failure is not None and record.failure.startswith(CONTROLLER_ERROR):
                raise AcordBenchError(f"the policy under evaluation failed: {record.failure}")
            errors.extend(record.trace.get("style_error", np.zeros(0))[warmup_steps:].tolist())
            hold = hold_from_step(env, style, hold_after_steps, per)
            press_err.extend(
                np.abs(record.trace.get("press", np.zeros(0))[hold:] - style.press).tolist()
            )
            pitch_err.extend(
                np.abs(record.trace.get("pitch", np.zeros(0))[hold:] - style.pitch).tolist()
            )
            completed += int(record.success)
    finally:
        env.close()
    within = [
        p <= HOLD_TOLERANCE[0] and q <= HOLD_TOLERANCE[1]
        for p, q in zip(press_err, pitch_err, strict=True)
    ]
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

    def __init__(
        self,
        style: Style,
        seed: int,
        out_dir: Path,
        sac_kwargs: dict[str, Any],
        config: TrainingConfig,
    ) -> None:
        self.style, self.out_dir = style, out_dir
        self.seed: int | None = seed  # as SacRun declares it (always given here)
        self.config = config
        self.env = _library_env(style, config)
        kwargs = {**DEFAULT_SAC_KWARGS, **config.sac.kwargs(), **sac_kwargs}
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
            "observation_shape": list(_shape(self.env.observation_space)),
            "action_shape": list(_shape(self.env.action_space)),
        }

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.model.predict(obs, deterministic=True)[0]

    def evaluate(self, **kwargs: Any) -> dict[str, float]:
        result = evaluate_library_policy(self.act, self.style, config=self.config, **kwargs)
        self.evaluations.append({"timesteps": int(self.model.num_timesteps), **to_jsonable(result)})
        return result


def _shape(space: gym.Space[Any]) -> tuple[int, ...]:
    if space.shape is None:  # the painting env's spaces are Boxes, which have one
        raise TypeError(f"a library policy's spaces have a shape, not {space!r}")
    return space.shape


def train_library_policy(
    style: str | Style,
    config: TrainingConfig | None = None,
    out_dir: str | Path = "runs/library",
    *,
    steps: int | None = None,
    resume: bool = False,
    fine_tune: bool = False,
    checkpoint_every: int = 25_000,
    eval_freq: int = 10_000,
    eval_episodes: int | None = None,
    progress_bar: bool = True,
    ship_to: str | Path | None = None,
    force: bool = False,
    sac_kwargs: dict[str, Any] | None = None,
    torch_threads: int | None = 1,
    command: str | None = None,
    provenance: Provenance | None = None,
) -> Path:
    """Train one library policy (plain SAC holding ``style``) under ``config`` (default:
    :func:`default_config`), phase by phase, to ``steps`` env steps in all (default: the
    style's plan in ``[library.per_style]``, else the configuration's); return its manifest.

    The run lives in ``out_dir/<style>/`` (TensorBoard, checkpoint, ``policy.pt/.json``);
    ``ship_to`` is a directory that receives ``library-paper-<style>`` under ``paper``,
    ``library-<style>`` under ``open``, if it passes :func:`library_gate`.

    :param eval_episodes: Shapes of the final evaluation (default: the configuration's
        ``library.eval_episodes``).
    :param resume: Continue from ``out_dir/<style>/checkpoint``; without it a directory that
        holds one is refused rather than overwritten.
    :param fine_tune: With ``resume``: train the remaining steps with a configuration other
        than the run's (a phase of its own in the manifest); without it that is refused.
    :param provenance: The code that trains it (recorded as the manifest's ``versions``):
        default :func:`~acord_bench.provenance.capture_provenance` when this call starts,
        so a commit made while it trains is not the one its manifest names.
    """
    provenance = capture_provenance() if provenance is None else provenance
    config = default_config() if config is None else config
    if config.learner != "library":
        raise ValueError(f"a {config.learner!r} configuration does not train the style library")
    styles = load_styles()
    chosen = style if isinstance(style, Style) else styles.get(style)
    run_dir = Path(out_dir) / chosen.name
    refuse_existing_checkpoint(run_dir, resume)
    run_dir.mkdir(parents=True, exist_ok=True)
    if torch_threads is not None:
        torch.set_num_threads(torch_threads)
    episodes = config.library_settings.eval_episodes if eval_episodes is None else eval_episodes

    plans = resolve_phases(config, chosen.name, steps=steps)
    run = config.with_steps(plans[-1].to_step) if plans else config

    def train(plan: PhasePlan, *, resume: bool, fine_tune: bool, last: bool) -> Path:
        return _train_phase(
            chosen,
            plan,
            run,
            run_dir,
            resume=resume,
            fine_tune=fine_tune,
            checkpoint_every=checkpoint_every,
            eval_freq=eval_freq,
            eval_episodes=episodes,
            progress_bar=progress_bar,
            ship_to=ship_to if last else None,
            force=force,
            sac_kwargs=dict(sac_kwargs or {}),
            command=command,
            provenance=provenance,
        )

    return run_phases(plans, train, run_dir, resume=resume, fine_tune=fine_tune)


def _train_phase(
    chosen: Style,
    plan: PhasePlan,
    whole: TrainingConfig,
    run_dir: Path,
    *,
    resume: bool,
    fine_tune: bool,
    checkpoint_every: int,
    eval_freq: int,
    eval_episodes: int,
    progress_bar: bool,
    ship_to: str | Path | None,
    force: bool,
    sac_kwargs: dict[str, Any],
    command: str | None,
    provenance: Provenance,
) -> Path:
    config, steps = plan.config, plan.to_step
    run = _LibraryRun(chosen, config.seed, run_dir, sac_kwargs, config)
    command = command or (
        f"acord-bench train library --style {chosen.name}, through the "
        "Python API (train_library_policy; its configuration is extra.config)"
    )
    try:
        resumed = resume and load_training_checkpoint(run, run_dir, same_seed=True)
        start_phase(
            run_dir,
            int(run.model.num_timesteps),
            command=command,
            training_options=config.recipe(),
            fine_tune=fine_tune,
        )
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
            seed=config.seed,
            scores=to_jsonable(scores),
            wall_time_s=run.wall_time_s,
            extra={**policy_extra(config, whole), "style": chosen.name},
            phases=phases,
            provenance=provenance,
        )
        if ship_to is not None:
            name = library_policy_name(chosen.name, config.task.protocol)
            manifest = ship_policy(manifest, Path(ship_to) / name, library_gate, force=force)
        return manifest
    finally:
        run.env.close()


def train_library(
    config: TrainingConfig | None = None,
    out_dir: str | Path = "runs/library",
    *,
    styles: Sequence[str] | None = None,
    provenance: Provenance | None = None,
    **kwargs: Any,
) -> list[Path]:
    """Train the named ``styles`` (default: the configuration's ``library.styles``, else all
    six) one after the other; every manifest names the code of this call's start
    (``provenance``, default :func:`~acord_bench.provenance.capture_provenance` now)."""
    provenance = capture_provenance() if provenance is None else provenance
    config = default_config() if config is None else config
    space = load_styles()
    names = list(styles or config.library_settings.styles or space.names())
    for name in names:
        if name not in space.names():
            raise UnknownNameError("style", name, space.names())
    return [
        train_library_policy(name, config, out_dir, provenance=provenance, **kwargs)
        for name in names
    ]
