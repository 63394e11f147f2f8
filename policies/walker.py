"""ACORD on gymnasium's BipedalWalker-v3, the paper's simulation check (Section 3.3).

Two behaviour parameters, as in the paper:

* ``k1`` -> forward speed, the hull's horizontal velocity (observation index 2), k up = faster;
* ``k2`` -> hull angle (observation index 0), k up = a larger angle (tilted back, nose up;
  Box2D angles are counter-clockwise and the walker walks towards +x).

Progress ``h = v_x`` (Eq. 2 penalises standing still or walking backwards) and a failure is
the env's crash: ``terminated`` with the env's -100 reward (hull on the ground or off the left
edge). The same :class:`~acord_bench.policies.acord.Acord` code runs here as on the painting
task; only these declarations differ.

Box2D is an optional extra (``pip install 'acord-bench[walker]'``); without it
:func:`make_walker_env` raises :class:`~acord_bench.errors.AcordBenchError` with that hint.

Full run (the paper trained about 2 million steps; on a 2-core laptop with one torch thread,
expect tens of steps per second, so this is a job of many hours, resumable)::

    acord-bench train walker --steps 2000000 --seed 0 --out runs/walker-s0
    # interrupted? the same command with --resume continues from the last checkpoint:
    acord-bench train walker --steps 2000000 --seed 0 --out runs/walker-s0 --resume
    tensorboard --logdir runs/walker-s0/tensorboard

The run directory then holds ``policy.pt`` + ``policy.json`` (weights-only policy and its
manifest, see :mod:`acord_bench.policies.checkpoint`), ``checkpoint/`` (resumable state) and
``tensorboard/``. Throughput against plain SAC::

    acord-bench train walker --throughput 3000 --repeats 2 --seed 0
"""

from __future__ import annotations

import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from acord_bench.errors import AcordBenchError
from acord_bench.jsonable import to_jsonable
from acord_bench.policies.acord_algorithm import DEFAULT_SAC_KWARGS, Acord
from acord_bench.policies.acord_reward import BehaviorFeature
from acord_bench.policies.checkpoint import refuse_existing_checkpoint, save_policy
from acord_bench.policies.resumable import train_resumably
from acord_bench.policies.training_tools import learning_throughput
from acord_bench.provenance import Provenance, capture_provenance

__all__ = [
    "WALKER_ENV_ID",
    "WALKER_INSTALL_HINT",
    "make_walker_acord",
    "make_walker_env",
    "train_walker",
    "walker_failure",
    "walker_features",
    "walker_progress",
    "walker_throughput",
]

WALKER_ENV_ID = "BipedalWalker-v3"

#: Walker-specific settings over :data:`DEFAULT_SAC_KWARGS`. A 300k buffer keeps the
#: checkpoint's replay buffer (replay_buffer.npz) near 100 MB; learning starts after 10k
#: random steps.
WALKER_SAC_KWARGS: dict[str, Any] = {"buffer_size": 300_000, "learning_starts": 10_000}
#: The original walker code updated its discriminators every 1000 env steps.
WALKER_DISCRIMINATOR_KWARGS: dict[str, Any] = {"update_every": 1_000}
#: c = 2: standing still for 50 steps costs as much as one fall (-100); a larger c makes an
#: early fall the better deal while the agent cannot walk yet.
WALKER_REWARD_KWARGS: dict[str, Any] = {"progress_penalty": 2.0}
WALKER_EVAL_KWARGS: dict[str, Any] = {
    "eval_freq": 25_000,
    "rollout_steps": 300,
    "warmup_steps": 100,
}
_SPEED_INDEX, _ANGLE_INDEX = 2, 0


def walker_features() -> list[BehaviorFeature]:
    """k1: forward speed (obs[2]); k2: hull angle (obs[0]); both "k up = feature up"."""
    return [
        BehaviorFeature(
            "speed",
            extract=_SPEED_INDEX,
            low=-0.1,
            high=0.6,
            direction=1,
            description="hull horizontal velocity, obs[2] (scaled units of the env)",
        ),
        BehaviorFeature(
            "hull_angle",
            extract=_ANGLE_INDEX,
            low=-0.5,
            high=0.5,
            direction=1,
            description="hull angle in rad, obs[0]; positive tilts the nose up",
        ),
    ]


def walker_progress(
    obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]
) -> float:
    """h(s, a) = v_x after the step: Eq. 2 penalises not moving forward."""
    return float(next_obs[_SPEED_INDEX])


def walker_failure(
    obs: np.ndarray, reward: float, terminated: bool, truncated: bool, info: dict[str, Any]
) -> bool:
    """A crash: the env ends the episode with its -100 reward (reaching the end is no failure)."""
    return bool(terminated) and reward <= -100.0 + 1e-6


#: How to get the walker's physics engine.
WALKER_INSTALL_HINT = "pip install 'acord-bench[walker]'"


def make_walker_env(hardcore: bool = False) -> gym.Env:
    """BipedalWalker-v3; raises :class:`AcordBenchError` if Box2D (the ``walker`` extra) is
    not installed."""
    try:
        import Box2D  # noqa: F401  (gymnasium's box2d envs need it; imported only here)
    except ImportError as error:
        raise AcordBenchError(
            f"the walker needs Box2D, which is not installed: {WALKER_INSTALL_HINT}"
        ) from error
    return gym.make(WALKER_ENV_ID, hardcore=hardcore)


def make_walker_acord(
    seed: int = 0,
    tensorboard_log: str | Path | None = None,
    hardcore: bool = False,
    resample_every: int = 500,
    sac_kwargs: dict[str, Any] | None = None,
    discriminator_kwargs: dict[str, Any] | None = None,
    reward_kwargs: dict[str, Any] | None = None,
    eval_kwargs: dict[str, Any] | None = None,
    device: str = "cpu",
    verbose: int = 0,
    torch_threads: int | None = 1,
) -> Acord:
    """An :class:`Acord` on BipedalWalker-v3 with the walker defaults above (overridable)."""

    def factory() -> gym.Env:
        return make_walker_env(hardcore)

    return Acord(
        factory,
        walker_features(),
        progress=walker_progress,
        is_failure=walker_failure,
        resample_every=resample_every,
        reward_kwargs={**WALKER_REWARD_KWARGS, **(reward_kwargs or {})},
        sac_kwargs={**WALKER_SAC_KWARGS, **(sac_kwargs or {})},
        discriminator_kwargs={**WALKER_DISCRIMINATOR_KWARGS, **(discriminator_kwargs or {})},
        eval_kwargs={**WALKER_EVAL_KWARGS, **(eval_kwargs or {})},
        tensorboard_log=tensorboard_log,
        seed=seed,
        device=device,
        verbose=verbose,
        torch_threads=torch_threads,
    )


def _default_command(steps: int, seed: int, out_dir: Path) -> str:
    args = ["acord-bench", "train", "walker"]
    args += ["--steps", str(steps), "--seed", str(seed), "--out", str(out_dir)]
    return shlex.join(args)


def train_walker(
    steps: int,
    seed: int = 0,
    out_dir: str | Path = "runs/walker",
    *,
    resume: bool = False,
    checkpoint_every: int = 50_000,
    progress_bar: bool = True,
    hardcore: bool = False,
    resample_every: int = 500,
    sac_kwargs: dict[str, Any] | None = None,
    discriminator_kwargs: dict[str, Any] | None = None,
    reward_kwargs: dict[str, Any] | None = None,
    eval_kwargs: dict[str, Any] | None = None,
    device: str = "cpu",
    torch_threads: int | None = 1,
    verbose: int = 0,
    command: str | None = None,
    provenance: Provenance | None = None,
) -> Path:
    """Train ACORD on the walker for ``steps`` env steps in total; return the policy manifest.

    Writes ``out_dir/tensorboard`` (SB3 scalars plus ``acord/*``: discriminator loss and
    range, per-feature Spearman rho with its sign, evaluation failure rate),
    ``out_dir/checkpoint`` every ``checkpoint_every`` steps, and at the end, after a final
    evaluation, ``out_dir/policy.pt`` and ``out_dir/policy.json``.

    :param steps: Total env steps of the run (a resumed run trains only the rest).
    :param seed: Seeds SAC, the env, the k stream and the discriminators.
    :param out_dir: Run directory.
    :param resume: Continue from ``out_dir/checkpoint``. Without it, a directory that already
        holds a checkpoint is refused rather than overwritten.
    :param checkpoint_every: Env steps between training checkpoints.
    :param progress_bar: Show a tqdm bar.
    :param eval_kwargs: Overrides of the periodic evaluation (``eval_freq`` 25k steps, ...).
    :param command: Recorded in the manifest (default: the equivalent ``acord-bench train
        walker`` command).
    :param provenance: The code that trains it (recorded as the manifest's ``versions``):
        default :func:`~acord_bench.provenance.capture_provenance` when this call starts,
        so a commit made while it trains is not the one its manifest names.
    """
    provenance = capture_provenance() if provenance is None else provenance
    out_dir = Path(out_dir)
    refuse_existing_checkpoint(out_dir, resume)
    out_dir.mkdir(parents=True, exist_ok=True)
    acord = make_walker_acord(
        seed=seed,
        tensorboard_log=out_dir / "tensorboard",
        hardcore=hardcore,
        resample_every=resample_every,
        sac_kwargs=sac_kwargs,
        discriminator_kwargs=discriminator_kwargs,
        reward_kwargs=reward_kwargs,
        eval_kwargs=eval_kwargs,
        device=device,
        verbose=verbose,
        torch_threads=torch_threads,
    )
    try:
        command = command or _default_command(steps, seed, out_dir)
        final, phases = train_resumably(
            acord,
            out_dir,
            steps,
            resume=resume,
            checkpoint_every=checkpoint_every,
            progress_bar=progress_bar,
            tb_log_name="acord_walker",
            command=command,
            training_options={"hardcore": hardcore},
        )
        scores = {
            "rho": dict(zip(final.feature_names, final.rho, strict=True)),
            "feature_range": dict(zip(final.feature_names, final.spread, strict=True)),
            "failure_rate": final.failure_rate,
            "mean_return": final.mean_return,
        }
        return save_policy(
            acord,
            out_dir / "policy",
            command=command,
            seed=seed,
            scores=to_jsonable(scores),
            extra={"env_id": WALKER_ENV_ID, "hardcore": hardcore},
            phases=phases,
            provenance=provenance,
        )
    finally:
        acord.close()


def walker_throughput(
    measured_steps: int = 3_000,
    learning_starts: int = 1_000,
    seed: int = 0,
    net_arch: Sequence[int] = (256, 256),
    torch_threads: int = 1,
    repeats: int = 1,
) -> dict[str, Any]:
    """Env steps per second, learning included, of ACORD and of plain SB3 SAC on the walker.

    Both run ``learning_starts`` random steps, then ``measured_steps`` timed steps with one
    SAC gradient step per env step, the same nets and batch size; ACORD adds its wrapper,
    per-batch reward relabelling and discriminator updates (every 1000 steps); its periodic
    evaluation is off so the two loops do the same work otherwise. With ``repeats > 1`` the
    two alternate (ACORD, SAC, ACORD, ...) so that load from other processes hits both alike.
    """
    torch.set_num_threads(torch_threads)
    sac_kwargs = {
        "learning_starts": learning_starts,
        "buffer_size": learning_starts + measured_steps,
        "policy_kwargs": {"net_arch": list(net_arch)},
    }
    acord_rates, sac_rates = learning_throughput(
        lambda: make_walker_acord(
            seed=seed, sac_kwargs=sac_kwargs, eval_kwargs={"eval_freq": 0}, torch_threads=None
        ),
        make_walker_env,
        {**DEFAULT_SAC_KWARGS, **sac_kwargs},
        measured_steps=measured_steps,
        learning_starts=learning_starts,
        repeats=repeats,
        seed=seed,
    )
    return {
        "env": WALKER_ENV_ID,
        "measured_steps": measured_steps,
        "learning_starts": learning_starts,
        "net_arch": list(net_arch),
        "batch_size": DEFAULT_SAC_KWARGS["batch_size"],
        "torch_threads": torch.get_num_threads(),
        "acord_steps_per_s": acord_rates,
        "sac_steps_per_s": sac_rates,
        "acord_over_sac": float(np.mean(acord_rates) / np.mean(sac_rates)),
    }
