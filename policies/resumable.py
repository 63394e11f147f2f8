"""Training that survives being stopped: a checkpoint every so many env steps
(:class:`TrainingCheckpointCallback`) and the loop that resumes one (:func:`train_resumably`),
over :mod:`acord_bench.policies.checkpoint`'s files and
:mod:`acord_bench.policies.training_phases`' record of which command trained which steps."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from acord_bench.policies.checkpoint import Run, load_training_checkpoint, save_training_checkpoint
from acord_bench.policies.training_phases import finish_phase, start_phase


class TrainingCheckpointCallback(BaseCallback):
    """Writes a training checkpoint every ``save_freq`` env steps (and at the end of training).

    :param acord: The run to checkpoint (an :class:`Acord` or a :class:`SacRun`).
    :param run_dir: Its run directory.
    :param save_freq: Env steps between checkpoints.
    :param save_on_end: Also save when ``learn`` returns (off when the caller saves anyway).
    """

    def __init__(
        self, acord: Run, run_dir: str | Path, save_freq: int = 50_000, save_on_end: bool = True
    ) -> None:
        super().__init__()
        if save_freq < 1:
            raise ValueError(f"save_freq must be >= 1, got {save_freq}")
        self.acord, self.run_dir, self.save_freq = acord, Path(run_dir), int(save_freq)
        self.save_on_end = save_on_end
        self._due = False

    def _on_step(self) -> bool:
        # Due now, written when the next rollout starts: SB3 calls this after the env's step
        # but before it stores that step's transition and trains on it. A checkpoint written
        # here lost both (a resumed run was one transition and one update short, each time).
        if self.num_timesteps % self.save_freq == 0:
            self._due = True
        return True

    def _on_rollout_start(self) -> None:
        if self._due:  # the last step stored and trained on: the checkpoint holds them
            self._due = False
            save_training_checkpoint(self.acord, self.run_dir)

    def _on_training_end(self) -> None:
        if self.save_on_end:
            save_training_checkpoint(self.acord, self.run_dir)


def train_resumably(
    acord: Any,
    out_dir: Path,
    steps: int,
    *,
    resume: bool,
    checkpoint_every: int,
    progress_bar: bool,
    tb_log_name: str,
    command: str | None,
    training_options: Mapping[str, Any],
    fine_tune: bool = False,
    option_defaults: Mapping[str, Any] | None = None,
) -> tuple[Any, list[dict[str, Any]]]:
    """Train ``acord`` to ``steps`` env steps in all, resuming ``out_dir``'s checkpoint when
    asked; checkpoint every ``checkpoint_every`` steps and once more after a final
    evaluation. Return that evaluation (a ``BehaviorEvaluation``) and the run's phases
    (:mod:`~acord_bench.policies.training_phases`: which command trained which steps;
    ``fine_tune`` lets a resume change ``training_options``)."""
    resumed = resume and load_training_checkpoint(acord, out_dir, same_seed=True)
    start_phase(
        out_dir,
        int(acord.num_timesteps),
        command=command,
        training_options=dict(training_options),
        fine_tune=fine_tune,
        defaults=option_defaults,
    )
    remaining = steps - acord.num_timesteps
    if remaining > 0:
        acord.learn(
            remaining,
            # The final checkpoint is written below, after the final evaluation.
            callback=TrainingCheckpointCallback(
                acord, out_dir, checkpoint_every, save_on_end=False
            ),
            progress_bar=progress_bar,
            reset_num_timesteps=not resumed,
            tb_log_name=tb_log_name,
        )
    if not acord.evaluations or acord.evaluations[-1].timesteps != acord.num_timesteps:
        acord.evaluate()
    save_training_checkpoint(acord, out_dir)
    return acord.evaluations[-1], finish_phase(out_dir, int(acord.num_timesteps))


__all__ = ["TrainingCheckpointCallback", "train_resumably"]
