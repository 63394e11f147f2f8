"""Training utilities shared by every trainer: a progress bar and the learning-throughput
timer (ACORD against plain SAC, same nets and env)."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from tqdm.auto import tqdm

__all__ = ["StepTimer", "TqdmProgressBar", "learning_throughput"]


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


class StepTimer(BaseCallback):
    """Times the steps after ``start`` (so random warm-up steps are not counted)."""

    def __init__(self, start: int) -> None:
        super().__init__()
        self.start = start
        self.started_at: float | None = None
        self.ended_at: float | None = None

    def _on_step(self) -> bool:
        if self.num_timesteps == self.start:
            self.started_at = time.perf_counter()
        return True

    def _on_training_end(self) -> None:
        self.ended_at = time.perf_counter()

    def steps_per_s(self, measured_steps: int) -> float:
        assert self.started_at is not None and self.ended_at is not None
        return measured_steps / (self.ended_at - self.started_at)


def log_to_no_folder(model: Any) -> Any:
    """``model`` (an SB3 algorithm without a TensorBoard folder) with a logger that writes
    nothing and makes no folder. SB3's own, made at each ``learn()``, is a new empty folder
    in the temp directory (``SB3-<date and time>``) every time: hundreds of them after a day
    of tests, outside any ``--out``. The training itself does not read its logger."""
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def learning_throughput(
    make_acord: Callable[[], Any],
    make_env: Callable[[], gym.Env],
    sac_kwargs: Mapping[str, Any],
    *,
    measured_steps: int,
    learning_starts: int,
    repeats: int = 1,
    seed: int = 0,
) -> tuple[list[float], list[float]]:
    """Env steps per second, learning included, of ACORD and of plain SB3 SAC; alternating.

    Each repeat trains a fresh ``make_acord()`` (an :class:`~acord_bench.policies.
    acord_algorithm.Acord`, its periodic evaluation off) and then a plain ``SAC("MlpPolicy",
    make_env(), **sac_kwargs)`` for ``learning_starts`` random steps plus ``measured_steps``
    timed ones, so that load from other processes hits both alike. Returns the two lists of
    rates (ACORD's, SAC's), one per repeat.
    """
    acord_rates, sac_rates = [], []
    for _ in range(repeats):
        acord = make_acord()
        timer = StepTimer(learning_starts)
        acord.learn(learning_starts + measured_steps, callback=timer, progress_bar=False)
        acord.close()
        acord_rates.append(timer.steps_per_s(measured_steps))
        env = make_env()
        model = log_to_no_folder(SAC("MlpPolicy", env, seed=seed, device="cpu", **dict(sac_kwargs)))
        timer = StepTimer(learning_starts)
        model.learn(learning_starts + measured_steps, callback=timer)
        env.close()
        sac_rates.append(timer.steps_per_s(measured_steps))
    return acord_rates, sac_rates
