"""The painting instance of ACORD on :class:`PaintingEnv`: k1 -> press, k2 -> pitch.

:func:`make_painting_acord` is the general :class:`~acord_bench.policies.acord_algorithm.Acord`
on the training env of :mod:`acord_bench.policies.painting_task` with the reward terms of
:mod:`acord_bench.policies.painting_reward`, both set by a
:class:`~acord_bench.policies.training_config.TrainingConfig`; :func:`train_painting_acord`
trains a configuration's phases resumably and writes (and optionally ships) the policy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from acord_bench.jsonable import to_jsonable
from acord_bench.policies.acord_algorithm import Acord
from acord_bench.policies.checkpoint import refuse_existing_checkpoint, save_policy
from acord_bench.policies.config_files import PhasePlan, resolve_phases
from acord_bench.policies.painting_reward import (
    features_for,
    painting_failure,
    progress_for,
    shaping_penalty,
)
from acord_bench.policies.painting_reward import reward_kwargs as eq2_constants
from acord_bench.policies.painting_task import make_training_env
from acord_bench.policies.resumable import train_resumably
from acord_bench.policies.shipping import acord_gate, policy_extra, ship_policy
from acord_bench.policies.training_config import TrainingConfig
from acord_bench.policies.training_phases import run_phases
from acord_bench.provenance import Provenance, capture_provenance

__all__ = [
    "PAINTING_DISCRIMINATOR_KWARGS",
    "PAINTING_EVAL_KWARGS",
    "RESAMPLE_EVERY",
    "make_painting_acord",
    "train_painting_acord",
]

#: Frequent small discriminator updates: Eq. 1's range term needs on the order of a thousand
#: gradient steps to spread W over [0, 1]; one step every 250 env steps would take 250k steps.
PAINTING_DISCRIMINATOR_KWARGS: dict[str, Any] = {
    "update_every": 25,
    "gradient_steps": 2,
    "learning_rate": 3e-4,
    # Pin W(0 mm) = 0, W(10 mm) = 1 (and 0-40 deg for pitch): without it the press map ran
    # from 18 mm above the paper to 8 mm into it, and half the k1 slider painted nothing.
    "anchor_weight": 1.0,
}

PAINTING_EVAL_KWARGS: dict[str, Any] = {
    "eval_freq": 10_000,
    "levels": 5,
    "rollout_steps": 150,
    "warmup_steps": 40,
    # Each slider swept with the other at mid-way, at 0 and at 1: an open policy whose pitch
    # map held at k1 = 0.5 reversed from k1 = 0.5 up (acord-open-n, worst rho -0.80), and
    # a sweep at 0.5 alone let the gate pass it. The gate reads the worst rho and range.
    "base_k": (0.5, 0.0, 1.0),
}
#: About half of a generated shape's episode (a heart takes about 230 steps at 4 cm/s).
RESAMPLE_EVERY = 120
#: Whole generated shapes the final evaluation traces (k held at 0.5) for the ship gate.
COMPLETION_EPISODES = 4


def default_config(steps: int = 130_000) -> TrainingConfig:
    """Every setting at its default (the ``paper`` protocol; not a shipped recipe)."""
    return TrainingConfig(learner="acord", steps=steps)


def make_painting_acord(
    config: TrainingConfig | None = None,
    seed: int | None = None,
    tensorboard_log: str | Path | None = None,
    resample_every: int = RESAMPLE_EVERY,
    sac_kwargs: dict[str, Any] | None = None,
    discriminator_kwargs: dict[str, Any] | None = None,
    reward_kwargs: dict[str, Any] | None = None,
    eval_kwargs: dict[str, Any] | None = None,
    device: str = "cpu",
    verbose: int = 0,
    torch_threads: int | None = 1,
) -> Acord:
    """An :class:`Acord` on generated painting shapes under ``config`` (default:
    :func:`default_config`); ``seed`` (default: the configuration's) and the keyword
    dictionaries override its settings (tests use tiny networks this way)."""
    config = default_config() if config is None else config
    if config.learner != "acord":
        raise ValueError(f"a {config.learner!r} configuration does not train ACORD")
    acord = config.acord_settings
    discriminator = {
        **PAINTING_DISCRIMINATOR_KWARGS,
        "anchor_weight": acord.anchor_weight,
        "min_slope": acord.min_slope,
        **(discriminator_kwargs or {}),
    }
    return Acord(
        lambda: make_training_env(config),
        features_for(config),
        eval_env=lambda: make_training_env(config, evaluation=True),
        progress=progress_for(config),
        is_failure=painting_failure,
        resample_every=resample_every,
        reward_kwargs={**eq2_constants(config), **(reward_kwargs or {})},
        sac_kwargs={**config.sac.kwargs(), **(sac_kwargs or {})},
        discriminator_kwargs=discriminator,
        eval_kwargs={**PAINTING_EVAL_KWARGS, **(eval_kwargs or {})},
        tensorboard_log=tensorboard_log,
        seed=config.seed if seed is None else seed,
        device=device,
        verbose=verbose,
        torch_threads=torch_threads,
        smoothness=config.reward.smoothness,
        smooth_axes=config.smooth_axes,
        temporal_smoothness=acord.temporal_smoothness,
        shaping_penalty=shaping_penalty,
    )


def train_painting_acord(
    config: TrainingConfig | None = None,
    out_dir: str | Path = "runs/acord",
    *,
    steps: int | None = None,
    resume: bool = False,
    fine_tune: bool = False,
    checkpoint_every: int = 25_000,
    progress_bar: bool = True,
    ship_to: str | Path | None = None,
    force: bool = False,
    resample_every: int = RESAMPLE_EVERY,
    sac_kwargs: dict[str, Any] | None = None,
    discriminator_kwargs: dict[str, Any] | None = None,
    reward_kwargs: dict[str, Any] | None = None,
    eval_kwargs: dict[str, Any] | None = None,
    torch_threads: int | None = 1,
    verbose: int = 0,
    command: str | None = None,
    provenance: Provenance | None = None,
) -> Path:
    """Train the painting ACORD of ``config`` (its phases, to ``steps`` env steps in all:
    default the configuration's); return the policy manifest.

    Writes ``out_dir/tensorboard`` (SB3 scalars and ``acord/*``: discriminator loss and range,
    signed Spearman rho and feature range per k, evaluation failure rate), a resumable
    ``out_dir/checkpoint`` every ``checkpoint_every`` steps, and, after a final evaluation on
    generated shapes, ``out_dir/policy.pt`` + ``policy.json`` (its ``extra["config"]`` the
    resolved configuration of the last phase); with ``ship_to`` (a stem such as
    ``policies/trained/acord``) a copy there too, if it passes :func:`acord_gate`.

    :param resume: Continue from ``out_dir/checkpoint``; without it a directory that holds one
        is refused rather than overwritten.
    :param fine_tune: With ``resume``: train the remaining steps with a configuration other
        than the run's (a phase of its own in the manifest); without it that is refused.
    :param provenance: The code that trains it (recorded as the manifest's ``versions``):
        default :func:`~acord_bench.provenance.capture_provenance` when this call starts,
        so a commit made while it trains is not the one its manifest names.
    """
    provenance = capture_provenance() if provenance is None else provenance
    config = default_config() if config is None else config
    out_dir = Path(out_dir)
    refuse_existing_checkpoint(out_dir, resume)
    out_dir.mkdir(parents=True, exist_ok=True)
    plans = resolve_phases(config, steps=steps)
    run = config.with_steps(plans[-1].to_step) if plans else config

    def train(plan: PhasePlan, *, resume: bool, fine_tune: bool, last: bool) -> Path:
        return _train_phase(
            plan,
            out_dir,
            resume=resume,
            fine_tune=fine_tune,
            checkpoint_every=checkpoint_every,
            progress_bar=progress_bar,
            ship_to=ship_to if last else None,
            force=force,
            resample_every=resample_every,
            sac_kwargs=sac_kwargs,
            discriminator_kwargs=discriminator_kwargs,
            reward_kwargs=reward_kwargs,
            eval_kwargs=eval_kwargs,
            torch_threads=torch_threads,
            verbose=verbose,
            command=command,
            run=run,
            provenance=provenance,
        )

    return run_phases(plans, train, out_dir, resume=resume, fine_tune=fine_tune)


def _train_phase(
    plan: PhasePlan,
    out_dir: Path,
    *,
    resume: bool,
    fine_tune: bool,
    checkpoint_every: int,
    progress_bar: bool,
    ship_to: str | Path | None,
    force: bool,
    command: str | None,
    run: TrainingConfig,
    provenance: Provenance,
    **make: Any,
) -> Path:
    config = plan.config
    acord = make_painting_acord(config, tensorboard_log=out_dir / "tensorboard", **make)
    command = command or (
        "acord-bench train acord, through the Python API "
        "(train_painting_acord; its configuration is extra.config)"
    )
    try:
        final, phases = train_resumably(
            acord,
            out_dir,
            plan.to_step,
            resume=resume,
            checkpoint_every=checkpoint_every,
            progress_bar=progress_bar,
            tb_log_name="acord_painting",
            command=command,
            training_options=config.recipe(),
            fine_tune=fine_tune,
        )
        scores = {
            "shapes": "generated (training distribution, other seeds)",
            "rho": dict(zip(final.feature_names, final.rho, strict=True)),
            "feature_range": dict(zip(final.feature_names, final.spread, strict=True)),
            # rho and range above are the worst over these levels of the other slider.
            "other_k_levels": list(final.base_k),
            "rho_by_other_k": [
                dict(zip(final.feature_names, row, strict=True)) for row in final.rho_by_base
            ],
            "failure_rate": final.failure_rate,
            "mean_return": final.mean_return,
            # Whole shapes, k at 0.5: the map sweep above cannot see a policy that stays put.
            "completion": acord.evaluate_completion(episodes=COMPLETION_EPISODES),
            "completion_episodes": COMPLETION_EPISODES,
        }
        manifest = save_policy(
            acord,
            out_dir / "policy",
            command=command,
            seed=config.seed,
            scores=to_jsonable(scores),
            extra=policy_extra(config, run),
            phases=phases,
            provenance=provenance,
        )
        if ship_to is not None:
            manifest = ship_policy(manifest, Path(ship_to), acord_gate, force=force)
        return manifest
    finally:
        acord.close()
