"""The painting instance of ACORD on :class:`PaintingEnv`: k1 -> press, k2 -> pitch.

:func:`make_painting_acord` is the general :class:`~acord_bench.policies.acord_algorithm.Acord`
with the painting declarations of :mod:`acord_bench.policies.painting_task`;
:func:`train_painting_acord` trains it resumably and writes (and optionally ships) the policy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from acord_bench.jsonable import to_jsonable
from acord_bench.policies.acord_algorithm import Acord
from acord_bench.policies.checkpoint import (
    refuse_existing_checkpoint,
    save_policy,
    train_resumably,
)
from acord_bench.policies.painting_task import (
    PAINTING_SAC_KWARGS,
    TrainingOptions,
    acord_gate,
    painting_failure,
    policy_extra,
    ship_policy,
    train_command,
)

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


def make_painting_acord(
    seed: int = 0,
    tensorboard_log: str | Path | None = None,
    resample_every: int = RESAMPLE_EVERY,
    sac_kwargs: dict[str, Any] | None = None,
    discriminator_kwargs: dict[str, Any] | None = None,
    reward_kwargs: dict[str, Any] | None = None,
    eval_kwargs: dict[str, Any] | None = None,
    device: str = "cpu",
    verbose: int = 0,
    torch_threads: int | None = 1,
    options: TrainingOptions | None = None,
) -> Acord:
    """An :class:`Acord` on generated painting shapes with the defaults above (overridable);
    ``options`` (default: :class:`TrainingOptions`, the ``paper`` protocol) sets the protocol,
    the anchor weight, the slope floor, the soft clip, the progress threshold and the
    smoothness penalty."""
    options = TrainingOptions() if options is None else options
    if options.observation != "full":
        raise ValueError(f"observation {options.observation!r} is for the style library; the "
                         "ACORD controller feeds its policy the full observation")
    if options.hold_penalty:
        raise ValueError("hold_penalty is a style-library switch: ACORD holds no fixed style")
    discriminator = {**PAINTING_DISCRIMINATOR_KWARGS, "anchor_weight": options.anchor_weight,
                     "min_slope": options.min_slope, **(discriminator_kwargs or {})}
    return Acord(
        options.env,
        options.features(),
        eval_env=options.eval_env,
        progress=options.progress(),
        is_failure=painting_failure,
        resample_every=resample_every,
        reward_kwargs={**options.reward_kwargs(), **(reward_kwargs or {})},
        sac_kwargs={**PAINTING_SAC_KWARGS, **options.sac_overrides(), **(sac_kwargs or {})},
        discriminator_kwargs=discriminator,
        eval_kwargs={**PAINTING_EVAL_KWARGS, **(eval_kwargs or {})},
        tensorboard_log=tensorboard_log,
        seed=seed,
        device=device,
        verbose=verbose,
        torch_threads=torch_threads,
        smoothness=options.smoothness,
        smooth_axes=options.smooth_axes,
        temporal_smoothness=options.temporal_smoothness,
    )


def train_painting_acord(
    steps: int,
    seed: int = 0,
    out_dir: str | Path = "runs/acord",
    *,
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
    options: TrainingOptions | None = None,
) -> Path:
    """Train the painting ACORD for ``steps`` env steps in total; return the policy manifest.

    Writes ``out_dir/tensorboard`` (SB3 scalars and ``acord/*``: discriminator loss and range,
    signed Spearman rho and feature range per k, evaluation failure rate), a resumable
    ``out_dir/checkpoint`` every ``checkpoint_every`` steps, and, after a final evaluation on
    generated shapes, ``out_dir/policy.pt`` + ``policy.json``; with ``ship_to`` (a stem such as
    ``policies/trained/acord``) a copy there too.

    :param resume: Continue from ``out_dir/checkpoint``; without it a directory that holds one
        is refused rather than overwritten.
    :param fine_tune: With ``resume``: train the remaining steps with ``options`` other than
        the run's (a second phase in the manifest); without it other options are refused.
    """
    options = TrainingOptions() if options is None else options
    out_dir = Path(out_dir)
    refuse_existing_checkpoint(out_dir, resume)
    out_dir.mkdir(parents=True, exist_ok=True)
    acord = make_painting_acord(
        seed=seed,
        tensorboard_log=out_dir / "tensorboard",
        resample_every=resample_every,
        sac_kwargs=sac_kwargs,
        discriminator_kwargs=discriminator_kwargs,
        reward_kwargs=reward_kwargs,
        eval_kwargs=eval_kwargs,
        verbose=verbose,
        torch_threads=torch_threads,
        options=options,
    )
    command = command or train_command("acord", steps, seed, out_dir, options.cli_args())
    try:
        final, phases = train_resumably(acord, out_dir, steps, resume=resume,
                                        checkpoint_every=checkpoint_every,
                                        progress_bar=progress_bar, tb_log_name="acord_painting",
                                        command=command, training_options=options.as_dict(),
                                        option_defaults=TrainingOptions.defaults(),
                                        fine_tune=fine_tune)
        scores = {
            "shapes": "generated (training distribution, other seeds)",
            "rho": dict(zip(final.feature_names, final.rho, strict=True)),
            "feature_range": dict(zip(final.feature_names, final.spread, strict=True)),
            # rho and range above are the worst over these levels of the other slider.
            "other_k_levels": list(final.base_k),
            "rho_by_other_k": [dict(zip(final.feature_names, row, strict=True))
                               for row in final.rho_by_base],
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
            seed=seed,
            scores=to_jsonable(scores),
            extra=policy_extra(options),
            phases=phases,
        )
        if ship_to is not None:
            manifest = ship_policy(manifest, Path(ship_to), acord_gate, force=force)
        return manifest
    finally:
        acord.close()
