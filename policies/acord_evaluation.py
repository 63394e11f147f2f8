"""Measuring ACORD's k -> feature map: sweep each k_j, roll out, rank-correlate."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from acord_bench.errors import AcordBenchError
from acord_bench.jsonable import to_jsonable
from acord_bench.policies.acord_wrapper import INFO_KEY, BehaviorParameterWrapper
from acord_bench.rollout import CONTROLLER_ERROR, EpisodeSeeds, PolicyController, rollout
from acord_bench.stats import spearman_rho

__all__ = ["BehaviorEvaluation", "evaluate_behavior", "evaluate_completion"]


@dataclass(frozen=True)
class BehaviorEvaluation:
    """Sweeps of every k_j over ``levels``, with the other k held at each of ``base_k``.

    ``means[j][l]`` is the mean of feature j (after a warm-up) over the rollouts at level l,
    with the others at ``base_k[0]``; ``rho_by_base[b][j]`` is Spearman's rho between the
    levels and feature j's means with the others at ``base_k[b]``, with its sign (the
    declared direction should make it positive), and ``spread_by_base[b][j]`` = max - min of
    those means. ``rho[j]`` and ``spread[j]`` are the worst over the bases (the smallest):
    a slider that works only while the other sits mid-way is not a working slider.
    """

    timesteps: int
    feature_names: tuple[str, ...]
    levels: tuple[float, ...]
    means: tuple[tuple[float, ...], ...]
    rho: tuple[float, ...]
    spread: tuple[float, ...]
    failure_rate: float
    mean_return: float
    rollouts: int = field(default=0)
    base_k: tuple[float, ...] = (0.5,)
    rho_by_base: tuple[tuple[float, ...], ...] = ()
    spread_by_base: tuple[tuple[float, ...], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-able; NaN becomes None."""

        return to_jsonable(asdict(self))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> BehaviorEvaluation:
        def num(value: Any) -> float:
            return float("nan") if value is None else float(value)

        return cls(
            timesteps=int(data["timesteps"]),
            feature_names=tuple(data["feature_names"]),
            levels=tuple(num(v) for v in data["levels"]),
            means=tuple(tuple(num(v) for v in row) for row in data["means"]),
            rho=tuple(num(v) for v in data["rho"]),
            spread=tuple(num(v) for v in data["spread"]),
            failure_rate=num(data["failure_rate"]),
            mean_return=num(data["mean_return"]),
            rollouts=int(data.get("rollouts", 0)),
            # Evaluations written before several bases were swept held the others at 0.5.
            base_k=tuple(num(v) for v in data.get("base_k", (0.5,))),
            rho_by_base=tuple(tuple(num(v) for v in row) for row in data.get("rho_by_base", ())),
            spread_by_base=tuple(
                tuple(num(v) for v in row) for row in data.get("spread_by_base", ())
            ),
        )


@contextmanager
def _k_held(env: BehaviorParameterWrapper) -> Iterator[None]:
    """Inside: the wrapper keeps whatever k the caller sets (no resampling); after: its
    resampling and k as they were, so an evaluation mid-training leaves training's k alone."""
    resample, saved_k = env.resample, env.k
    env.resample = False
    try:
        yield
    finally:
        env.resample = resample
        env.set_k(saved_k)


def _raise_controller_error(failure: str | None) -> None:
    # The rollout turns a raising policy into a failed episode; an evaluation should raise.
    if failure is not None and failure.startswith(CONTROLLER_ERROR):
        raise AcordBenchError(f"the policy under evaluation failed: {failure}")


def evaluate_behavior(
    act: Callable[[np.ndarray], np.ndarray],
    env: BehaviorParameterWrapper,
    levels: int = 5,
    rollout_steps: int = 200,
    warmup_steps: int = 50,
    episodes: int = 1,
    base_k: float | Sequence[float] = 0.5,
    seed: int = 12_345,
    timesteps: int = 0,
) -> BehaviorEvaluation:
    """Sweep each k_j with the others fixed, run short rollouts, measure the k -> feature map.

    :param act: Deterministic policy: observation (with k) -> action.
    :param env: A wrapper used only for evaluation; it is put in hold mode and restored.
    :param levels: Number of evenly spaced k_j values in [0, 1].
    :param rollout_steps: Steps per rollout (fewer if the episode ends).
    :param warmup_steps: Steps ignored at the start of a rollout, while the behaviour settles;
        a rollout shorter than that uses all its steps.
    :param episodes: Rollouts per level, with seeds ``seed, seed + 1, ...`` at every level so
        that levels differ only in k.
    :param base_k: Value of the k's not being swept, or several: each sweep is run with the
        others at each of them, and ``rho`` / ``spread`` report the worst.
    :param seed: First reset seed.
    :param timesteps: Training step count to record with the result.
    """
    if levels < 2:
        raise ValueError("need at least 2 levels to measure a map")
    grid = np.linspace(0.0, 1.0, levels)
    bases = (float(base_k),) if isinstance(base_k, int | float) else tuple(map(float, base_k))
    if not bases or not all(0.0 <= b <= 1.0 for b in bases):
        raise ValueError(f"base_k must be one or more values in [0, 1], got {base_k!r}")
    m = env.n_features
    means = np.zeros((len(bases), m, levels))
    failures, returns, rollouts = 0, [], 0
    controller = PolicyController(act)
    with _k_held(env):
        for j in range(m):

            def fields(info: Mapping[str, Any], j: int = j) -> dict[str, Any]:
                record = info[INFO_KEY]
                return {"feature": float(record["features"][j]), "failure": bool(record["failure"])}

            for (base_index, base), (level_index, level) in itertools.product(
                enumerate(bases), enumerate(grid)
            ):
                k = np.full(m, base, np.float32)
                k[j] = level
                per_episode = []
                for episode in range(episodes):
                    env.set_k(k)
                    record = rollout(
                        env,
                        controller,
                        seeds=EpisodeSeeds(env=seed + episode),
                        max_steps=rollout_steps,
                        fields=fields,
                        check_actions=False,
                    )
                    _raise_controller_error(record.failure)
                    values = record.trace.get("feature", np.zeros(0)).tolist()
                    kept = values[warmup_steps:] if len(values) > warmup_steps else values
                    per_episode.append(float(np.mean(kept)))
                    failures += int(bool(np.any(record.trace.get("failure", False))))
                    returns.append(record.total_reward)
                    rollouts += 1
                means[base_index, j, level_index] = float(np.mean(per_episode))
    rho_by_base = np.array([[spearman_rho(grid, row) for row in per_base] for per_base in means])
    spread_by_base = np.ptp(means, axis=2)
    return BehaviorEvaluation(
        timesteps=int(timesteps),
        feature_names=tuple(f.name for f in env.features),
        levels=tuple(float(v) for v in grid),
        means=tuple(tuple(float(v) for v in row) for row in means[0]),
        rho=tuple(float(np.min(column)) for column in rho_by_base.T),
        spread=tuple(float(np.min(column)) for column in spread_by_base.T),
        failure_rate=failures / max(rollouts, 1),
        mean_return=float(np.mean(returns)) if returns else float("nan"),
        rollouts=rollouts,
        base_k=bases,
        rho_by_base=tuple(tuple(float(v) for v in row) for row in rho_by_base),
        spread_by_base=tuple(tuple(float(v) for v in row) for row in spread_by_base),
    )


def evaluate_completion(
    act: Callable[[np.ndarray], np.ndarray],
    env: BehaviorParameterWrapper,
    episodes: int = 4,
    k: float | Sequence[float] = 0.5,
    seed: int = 54_321,
) -> float:
    """The share of whole episodes the policy ends in success, with k held (one value for
    every k, or one each), seeds ``seed, seed + 1, ...``.

    Why beside :func:`evaluate_behavior`: its rollouts are short and it counts failures
    only, so a policy that holds its style but never finishes the task (stays put, painting
    in place until the time limit) scores a perfect map and no failures.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    m = env.n_features
    held = np.broadcast_to(np.asarray(k, dtype=np.float32), (m,)).copy()
    if not np.all((held >= 0.0) & (held <= 1.0)):
        raise ValueError(f"k must lie in [0, 1], got {k!r}")
    controller = PolicyController(act)
    successes = 0
    with _k_held(env):
        for episode in range(episodes):
            env.set_k(held)
            record = rollout(
                env, controller, seeds=EpisodeSeeds(env=seed + episode), check_actions=False
            )
            _raise_controller_error(record.failure)
            successes += int(record.success)
    return successes / episodes
