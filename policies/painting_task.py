"""The painting env as both learned controllers are trained and evaluated on it.

:func:`make_training_env` builds it from a :class:`~acord_bench.policies.training_config.
TrainingConfig`: generated shapes (``PaintingEnv("random")``, never the heart or the house),
no paint model (the rewards do not need it), :data:`TRAIN_MAX_STEPS`, a random starting style
(:class:`RandomStart`), and one wrapper, :class:`TrainingHead`, that applies the policy's
head (:class:`~acord_bench.policies.head.PolicyHead`, through the same
:class:`~acord_bench.policies.head.HeadRun` the controllers serve it with) and the
configuration's ``[[shaping]]`` steps between the head and the env: the workspace guard's
clip, the path's end as a time limit, and the pricing of the penalties
(:class:`~acord_bench.policies.painting_reward.StepPricing`). Its evaluation twin
(``evaluation=True``) has the head and nothing else: never guarded and with the benchmark's
waypoint rule, so a policy's scores count every failure it would have in the benchmark.

:func:`make_painting_env` is the plain scaled env (no head) that throughput measurements use.
"""

from __future__ import annotations

import math
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from acord_bench.policies.head import PolicyHead, observation_scale, scale_observation
from acord_bench.policies.painting_reward import PenaltyTerms, StepPricing
from acord_bench.policies.training_config import TrainingConfig
from acord_bench.scenarios.env import PASS_RADIUS_FACTOR, RANDOM_SCENARIO, PaintingEnv
from acord_bench.scenarios.styles import load_styles

__all__ = [
    "TRAIN_MAX_STEPS",
    "RandomStart",
    "ScaledObservation",
    "TrainingHead",
    "WorkspaceGuard",
    "make_painting_env",
    "make_training_env",
    "steps_to_reach",
]

#: Training episodes are cut at 600 steps (30 s; a heart takes about 12 s at 4 cm/s): a
#: policy that stalls early in training then yields fresh starts instead of 1500 idle steps.
TRAIN_MAX_STEPS = 600


class ScaledObservation(gym.ObservationWrapper):
    """Multiplies the observation by :func:`observation_scale`; ``info`` is untouched."""

    def __init__(self, env: gym.Env, scale: np.ndarray | None = None) -> None:
        super().__init__(env)
        self.scale = observation_scale() if scale is None else np.asarray(scale, np.float32)
        n = self.scale.shape[0]
        if env.observation_space.shape != (n,):
            raise ValueError(f"scale has {n} entries, observation {env.observation_space.shape}")
        bound = np.float32(10.0) * self.scale
        self.observation_space = spaces.Box(-bound, bound, dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return scale_observation(observation, self.scale)


def make_painting_env(
    scenario: Any = RANDOM_SCENARIO, paint: bool = False, **env_kwargs: Any
) -> gym.Env:
    """A scaled :class:`PaintingEnv` (no head); by default a new generated shape every
    reset."""
    from acord_bench.policies.head import LOOKAHEAD

    return ScaledObservation(PaintingEnv(scenario, paint=paint, lookahead=LOOKAHEAD, **env_kwargs))


#: How far inside the scene's failure limits the guard holds the commanded tip.
GUARD_MARGIN = {"height_m": 0.001, "pitch_rad": 0.02, "xy_m": 0.002}


class WorkspaceGuard:
    """Training only (``[[shaping]]`` ``workspace_guard``): clips a command that would take
    the tip past the scene's workspace limits (press, pitch and, where the policy moves x-y,
    the paper's edges) instead of letting the step end the episode; the step is then priced
    (:class:`~acord_bench.policies.painting_reward.StepPricing`). The benchmark's env is never
    guarded, so an evaluated policy still fails where it crosses a limit."""

    def __init__(self, base: PaintingEnv, controls_xy: bool) -> None:
        from acord_bench.scenarios.world import HEIGHT_RANGE, MAX_ABS_PITCH

        self.base, self.controls_xy = base, bool(controls_xy)
        self._step = base.action_scale.as_array() * base.control_dt
        pitch = MAX_ABS_PITCH - GUARD_MARGIN["pitch_rad"]
        (cx, cy), (sx, sy) = base.world.paper_center, base.world.paper_size
        hx, hy = 0.5 * sx - GUARD_MARGIN["xy_m"], 0.5 * sy - GUARD_MARGIN["xy_m"]
        self._low = np.array([cx - hx, cy - hy, HEIGHT_RANGE[0] + GUARD_MARGIN["height_m"], -pitch])
        self._high = np.array([cx + hx, cy + hy, HEIGHT_RANGE[1] - GUARD_MARGIN["height_m"], pitch])

    def clip(self, command: np.ndarray) -> tuple[np.ndarray, bool]:
        """The command, guarded, and whether the guard had to change it."""
        a = np.clip(np.asarray(command, dtype=float).reshape(4), -1.0, 1.0)
        tip = self.base.world.tip_state()
        now = np.array([tip.position[0], tip.position[1], tip.position[2], tip.pitch])
        # The action (in [-1, 1]) that would land the tip on each limit this step.
        lo, hi = (self._low - now) / self._step, (self._high - now) / self._step
        guarded = np.clip(a, np.minimum(lo, 0.0), np.maximum(hi, 0.0))
        axes = slice(0, 4) if self.controls_xy else slice(2, 4)  # paper: the env moves x-y
        clipped = bool(np.any(guarded[axes] != a[axes]))
        a[axes] = guarded[axes]
        return a.astype(np.float32), clipped


class TrainingHead(gym.Wrapper):
    """The one training wrapper around the raw painting env: the policy's head (what the
    network sees, what its output becomes, through the controllers' own
    :class:`~acord_bench.policies.head.HeadRun`) and, between the head and the env, the
    training-only shaping steps.

    Each :meth:`step` is one policy decision: the head's command, guarded (``guard``), is
    applied for ``head.action_repeat`` control steps (fewer where the episode ends first);
    the env rewards are summed, and so are the :class:`PenaltyTerms` each control step is
    priced with (:attr:`last_terms`; what the learners' rewards subtract). With
    ``path_end_is_time_limit`` (``paper``: the env's painting policy sets when the path ends,
    whatever the controller does) the path's end truncates instead of terminating, so SAC
    bootstraps through it; failures still terminate.
    """

    def __init__(
        self,
        env: PaintingEnv,
        head: PolicyHead,
        *,
        guard: WorkspaceGuard | None = None,
        pricing: StepPricing | None = None,
        path_end_is_time_limit: bool = False,
    ) -> None:
        super().__init__(env)
        self.base = env
        self.head, self.run = head, head.start()
        self.guard, self.pricing = guard, pricing or StepPricing()
        self.path_end_is_time_limit = bool(path_end_is_time_limit)
        scale = np.asarray(head.observation_scale, dtype=np.float32)
        if env.observation_space.shape != scale.shape:
            raise ValueError(
                f"the head's scale has {scale.shape[0]} entries, the observation "
                f"{env.observation_space.shape}"
            )
        bound = np.float32(10.0) * scale
        if head.observation_entries is not None:
            bound = bound[list(head.observation_entries)]
        self.observation_space = spaces.Box(-bound, bound, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(head.action_dim,), dtype=np.float32)
        self.last_terms = PenaltyTerms()
        self._shown: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        raw, info = self.env.reset(**kwargs)
        self.run.reset()
        self.pricing.reset()
        self.last_terms = PenaltyTerms()
        self._shown = self.run.observe(raw)
        return self.run.network_input(self._shown), info

    def command(self, action: np.ndarray) -> np.ndarray:
        """The env command the head makes of ``action`` now (before the guard)."""
        if self._shown is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        return self.run.command(action, self._shown)

    def step(self, action: Any) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        base = self.base
        total, terms = 0.0, PenaltyTerms()
        terminated, truncated, info = False, False, {}
        for _ in range(self.head.action_repeat):
            shown = self._shown
            command = self.command(action)
            clipped = False
            if self.guard is not None:
                command, clipped = self.guard.clip(command)
            before = int(base.waypoint_index)
            raw, reward, terminated, truncated, info = self.env.step(command)
            assert shown is not None
            terms = terms + self.pricing.price(base, shown, before, clipped, info)
            if self.path_end_is_time_limit and terminated and info.get("failure") is None:
                terminated, truncated = False, True
            self._shown = self.run.observe(raw)
            total += float(reward)
            if terminated or truncated:
                break
        self.last_terms = terms
        assert self._shown is not None
        return self.run.network_input(self._shown), total, terminated, truncated, info


class RandomStart(gym.Wrapper):
    """Starts each training episode at a random press and pitch within the style axes.

    Why: a run that always started 4 mm above the paper never found the paper in 30k steps
    (with a hard-clipped press nothing rewarded going down). Starts spread over the axes put
    every style in the replay buffer from the first episode.
    """

    def __init__(self, env: gym.Env, height_range: tuple[float, float] = (-0.008, 0.003)) -> None:
        super().__init__(env)
        self.height_range = height_range
        #: the last episode's starting (press m, pitch rad): how far the style it must hold
        #: is from where it starts (:func:`steps_to_reach`)
        self.start_style: tuple[float, float] | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        base = cast(PaintingEnv, self.env.unwrapped)
        if seed is not None:
            # Seed the base env first so the start draws below are reproducible.
            self.env.reset(seed=seed)
        rng = base.np_random
        base.start_height = float(rng.uniform(*self.height_range))
        pitch = float(rng.uniform(*load_styles().pitch_range))
        self.start_style = (-base.start_height, pitch)
        return self.env.reset(options={**(options or {}), "pitch": pitch})


def steps_to_reach(
    start: tuple[float, float],
    target: tuple[float, float],
    tolerance: tuple[float, float],
    rates: tuple[float, float],
    control_dt: float,
) -> int:
    """The fewest control steps after which a brush starting at ``start`` (press m, pitch
    rad) can be within ``tolerance`` of ``target``, moving each axis at its full ``rates``
    (m/s, rad/s): the env's rate limits bound how soon any controller can hold a style."""
    steps = 0
    for a, b, tol, rate in zip(start, target, tolerance, rates, strict=True):
        steps = max(steps, math.ceil(max(abs(a - b) - tol, 0.0) / (rate * control_dt) - 1e-9))
    return steps


def make_training_env(config: TrainingConfig, evaluation: bool = False) -> gym.Env:
    """The training env of a configuration (see the module's doc); ``evaluation``: its twin
    for the evaluations (the head alone, the benchmark's waypoint rule)."""
    from acord_bench.protocol import load_protocol

    spec = load_protocol(config.task.protocol)
    env_kwargs = dict(spec.env_kwargs())
    if config.task.strict_reach and not evaluation:
        env_kwargs["pass_radius_factor"] = 1.0
    from acord_bench.policies.head import LOOKAHEAD

    base = PaintingEnv(
        RANDOM_SCENARIO, paint=False, lookahead=LOOKAHEAD, max_steps=TRAIN_MAX_STEPS, **env_kwargs
    )
    guard, pricing, path_end = None, None, False
    if not evaluation:
        guarded = config.shaping_step("workspace_guard")
        miss = config.shaping_step("miss_penalty")
        lateral = config.shaping_step("lateral_penalty")
        if guarded is not None:
            guard = WorkspaceGuard(base, controls_xy=config.controls_xy)
        scored = (
            spec.env_kwargs().get("pass_radius_factor", PASS_RADIUS_FACTOR)
            if config.task.strict_reach
            else None
        )
        pricing = StepPricing(
            guard_penalty=None if guarded is None else guarded.penalty,
            miss_penalty=None if miss is None else miss.penalty,
            scored_pass_factor=scored if miss is not None else None,
            lateral_weight=None if lateral is None else lateral.weight,
        )
        path_end = config.shaping_step("path_end_is_time_limit") is not None
    env = TrainingHead(
        base, config.policy_head(), guard=guard, pricing=pricing, path_end_is_time_limit=path_end
    )
    return RandomStart(env)
