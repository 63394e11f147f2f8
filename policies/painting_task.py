"""The painting task as both learned controllers are trained on it: env, declarations, shaping.

ACORD (:mod:`acord_bench.policies.painting_acord`) and the style library
(:mod:`acord_bench.policies.style_library`) share what is here: the training env
(:func:`make_training_env`: generated shapes, no paint model, random starting style), the
progress heuristic and failure test of Eq. 2, the behaviour features (press and pitch, both
"k up = more"), the SAC and reward settings, and the helpers that write a policy's manifest
extras and ship it.

ACORD (:func:`~acord_bench.policies.painting_acord.make_painting_acord`) declares two
behaviour parameters, both "k up = more": ``k1`` -> press (how far the tip is pushed into
the paper, ``info["press"]``, m) and ``k2`` -> pitch (brush tilt about the tip,
``info["pitch"]``, rad).
Progress is ``h(s, a) = a_xy . (p_i - p_brush)``, normalised and thresholded (the commanded
x-y velocity must point at the next waypoint at 30 % of full speed or more, see
:func:`painting_progress`) and failures are the scene's (``info["failure"]``). Everything else
is the general :class:`~acord_bench.policies.acord_algorithm.Acord`.

The style library is six plain SAC policies, one per preset of ``styles.toml``, each rewarded
with the same Eq. 2 shape as ACORD but with the known style error in place of a discriminator
(see :class:`~acord_bench.policies.style_library.StyleRewardWrapper`).

Training only ever sees generated shapes (``PaintingEnv("random")``), never the heart or the
house, and runs without the paint model (``paint=False``), which the rewards do not need.

Reward shaping (Eq. 2 kept, its terms scaled; what the first runs taught):

* Positive match term, ``-log(|W - k| + 0.05)`` (0.05 to 3.0 per step), failures at the env's
  -100/-60/-20, ``c = 5``. A variant with ``log_eps = 1.5`` (every step negative, so that
  finishing pays) needed a failure scale of 10 to rule out crashing on purpose, and then learnt
  to lift the brush away from the press limit rather than use the press axis.
* The progress heuristic is thresholded (:func:`painting_progress`): with the raw product a
  policy crept at almost zero speed, which kept ``h > 0`` and stalled the tracing; with a
  positive match term that loophole would also be the best way to make an episode last.
* Features are soft-clipped to the style axes (:func:`soft_clip`, slope 0.1 outside): with raw
  values Eq. 1's range term spread W over whatever the policy visited (press -35..+10 mm,
  mostly in the air); a hard clip made the air flat, and the policy never found the paper.
* Training episodes start at a random press and pitch (:class:`RandomStart`) so every style
  is in the replay buffer from the first episode.

Observations are rescaled (:func:`observation_scale`) so that millimetres of press and of
waypoint offset are numbers of order one for the networks; the controllers apply the same
scale (:mod:`acord_bench.policies.serving`), which the manifests record.
"""

from __future__ import annotations

import json
import math
import shlex
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from acord_bench.errors import AcordBenchError
from acord_bench.policies.acord_reward import BehaviorFeature, ProgressFn
from acord_bench.policies.serving import (
    ACTION_FRAMES,
    CORNER_TURNS,
    LOOKAHEAD,
    MAX_ACTION_REPEAT,
    TracingRules,
    cap_speed,
    library_policy_name,
    low_pass,
    observation_scale,
    scale_observation,
    shipped_policy_path,
    waypoint_direction,
    waypoint_frame_to_world,
)
from acord_bench.protocol import DEFAULT as DEFAULT_PROTOCOL
from acord_bench.protocol import load_protocol
from acord_bench.scenarios import ENV_ID
from acord_bench.scenarios.env import (
    PASS_RADIUS_FACTOR,
    RANDOM_SCENARIO,
    PaintingEnv,
    observation_layout,
)
from acord_bench.scenarios.styles import load_styles

__all__ = [
    "MIN_PROGRESS_SPEED",
    "PAINTING_REWARD_KWARGS",
    "PAINTING_SAC_KWARGS",
    "TRAIN_MAX_STEPS",
    "PAPER_MIN_PRESS",
    "PRESS_ANCHOR_LOW",
    "GUARD_PENALTY",
    "LowPassAction",
    "SpeedCap",
    "MissPenalty",
    "LateralPenalty",
    "OffsetPenalty",
    "OBSERVATIONS",
    "PathEndIsTimeLimit",
    "RandomStart",
    "ScaledObservation",
    "SelectObservation",
    "StyleActions",
    "TrainingOptions",
    "WaypointFrameAction",
    "WorkspaceGuard",
    "copy_policy",
    "line_offset",
    "library_from_run",
    "make_painting_env",
    "make_training_env",
    "observation_entries",
    "painting_failure",
    "painting_features",
    "painting_pitch",
    "painting_press",
    "painting_progress",
    "progress_in_world",
    "policy_extra",
    "soft_clip",
    "steps_to_reach",
    "train_command",
]

#: Smaller nets than the original 256-256: on two CPU cores SAC's updates dominate the cost,
#: and tracing a waypoint while holding two set-points is a small function.
PAINTING_SAC_KWARGS: dict[str, Any] = {
    "buffer_size": 300_000,
    "learning_starts": 2_000,
    "policy_kwargs": {"net_arch": [128, 128]},
}

PAINTING_REWARD_KWARGS: dict[str, Any] = {
    "progress_penalty": 5.0,
    "discriminator_scale": 1.0,
    "log_eps": 0.05,
    "failure_scale": 1.0,
}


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


#: Training episodes are cut at 600 steps (30 s; a heart takes about 12 s at 4 cm/s): a
#: policy that stalls early in training then yields fresh starts instead of 1500 idle steps.
TRAIN_MAX_STEPS = 600


class TracingRulesWrapper(gym.Wrapper):
    """:class:`~acord_bench.policies.serving.TracingRules` in training, on the raw painting
    env (inside the observation scaling and every other wrapper): what the policy and every
    reward term see is the observation the rules show, and what the env applies is the
    command they let through, exactly as the controllers serve the policy."""

    def __init__(self, env: gym.Env, rules: TracingRules) -> None:
        super().__init__(env)
        self.rules = rules

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.rules.reset()
        return self.rules.observe(obs), info

    def step(self, action: Any) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(self.rules.command(action))
        return self.rules.observe(obs), reward, terminated, truncated, info


def make_painting_env(
    scenario: Any = RANDOM_SCENARIO, paint: bool = False, rules: TracingRules | None = None,
    **env_kwargs: Any
) -> gym.Env:
    """A scaled :class:`PaintingEnv`; by default a new generated shape every reset;
    ``rules``: :class:`TracingRulesWrapper` inside the scaling."""
    env: gym.Env = PaintingEnv(scenario, paint=paint, lookahead=LOOKAHEAD, **env_kwargs)
    if rules is not None and rules.active:
        env = TracingRulesWrapper(env, rules)
    return ScaledObservation(env)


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
        base = self.env.unwrapped
        if seed is not None:
            # Seed the base env first so the start draws below are reproducible.
            self.env.reset(seed=seed)
        rng = base.np_random
        base.start_height = float(rng.uniform(*self.height_range))
        pitch = float(rng.uniform(*load_styles().pitch_range))
        self.start_style = (-base.start_height, pitch)
        return self.env.reset(options={**(options or {}), "pitch": pitch})


def steps_to_reach(start: tuple[float, float], target: tuple[float, float],
                   tolerance: tuple[float, float], rates: tuple[float, float],
                   control_dt: float) -> int:
    """The fewest control steps after which a brush starting at ``start`` (press m, pitch
    rad) can be within ``tolerance`` of ``target``, moving each axis at its full ``rates``
    (m/s, rad/s): the env's rate limits bound how soon any controller can hold a style."""
    steps = 0
    for a, b, tol, rate in zip(start, target, tolerance, rates, strict=True):
        steps = max(steps, math.ceil(max(abs(a - b) - tol, 0.0) / (rate * control_dt) - 1e-9))
    return steps


class StyleActions(gym.ActionWrapper):
    """A 2-D action (height rate, pitch rate) for an env whose x-y the env moves itself.

    Under ``paper`` the env ignores the action's x and y; left in the action space they are
    two dimensions that SAC explores at full entropy and its critic must learn to ignore (the
    first 20k-step library runs with them held their style only to about 2 mm and 7 deg).
    The env receives ``[0, 0, a_height, a_pitch]``; a shipped policy of this kind has
    ``action_dim`` 2 and the controllers pad its output the same way.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def action(self, action: np.ndarray) -> np.ndarray:
        a = np.asarray(action, dtype=np.float32).reshape(2)
        return np.array([0.0, 0.0, a[0], a[1]], dtype=np.float32)


#: What a step the :class:`WorkspaceGuard` had to clip costs (the progress penalty ``c``).
GUARD_PENALTY = 5.0
#: How far inside the scene's failure limits the guard holds the commanded tip.
GUARD_MARGIN = {"height_m": 0.001, "pitch_rad": 0.02, "xy_m": 0.002}


class WorkspaceGuard(gym.Wrapper):
    """Training only: clips a command that would take the tip past the scene's workspace
    limits (press, pitch and, where the policy moves x-y, the paper's edges), and reports
    ``info["training_penalty"] = GUARD_PENALTY`` for that step instead of ending the episode.

    Why: Eq. 2's match term is positive (up to 3 a step), so a terminating failure costs the
    whole future return (about 300 at a discount of 0.99), a cliff far steeper than anything
    near the set-point. With it a style-library policy learnt to hold a fixed set-point
    (heavy-tilted) only to 1-2 mm and 4-8 deg in 20k steps; the same SAC on an exact copy of
    the hold task without the cliff holds within 0.5 mm / 2 deg after 5k steps, and with
    a clip-and-penalty like this one as fast (``results/acord/notes.md``). The reward
    wrappers of both learned controllers subtract the penalty; the benchmark's env is never
    guarded, so an evaluated policy still fails where it crosses a limit.
    """

    def __init__(self, env: gym.Env, controls_xy: bool, penalty: float = GUARD_PENALTY) -> None:
        super().__init__(env)
        from acord_bench.scenarios.world import HEIGHT_RANGE, MAX_ABS_PITCH

        base = env.unwrapped
        self.controls_xy, self.penalty = bool(controls_xy), float(penalty)
        self._step = base.action_scale.as_array() * base.control_dt
        pitch = MAX_ABS_PITCH - GUARD_MARGIN["pitch_rad"]
        # Per axis, the tip's (x, y, height, pitch) range the guard keeps it in.
        (cx, cy), (sx, sy) = base.world.paper_center, base.world.paper_size
        hx, hy = 0.5 * sx - GUARD_MARGIN["xy_m"], 0.5 * sy - GUARD_MARGIN["xy_m"]
        self._low = np.array([cx - hx, cy - hy, HEIGHT_RANGE[0] + GUARD_MARGIN["height_m"],
                              -pitch])
        self._high = np.array([cx + hx, cy + hy, HEIGHT_RANGE[1] - GUARD_MARGIN["height_m"],
                               pitch])

    def step(self, action: Any) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        a = np.clip(np.asarray(action, dtype=float).reshape(4), -1.0, 1.0)
        tip = self.env.unwrapped.world.tip_state()
        now = np.array([tip.position[0], tip.position[1], tip.position[2], tip.pitch])
        # The action (in [-1, 1]) that would land the tip on each limit this step.
        lo, hi = (self._low - now) / self._step, (self._high - now) / self._step
        guarded = np.clip(a, np.minimum(lo, 0.0), np.maximum(hi, 0.0))
        axes = slice(0, 4) if self.controls_xy else slice(2, 4)  # paper: the env moves x-y
        clipped = bool(np.any(guarded[axes] != a[axes]))
        a[axes] = guarded[axes]
        obs, reward, terminated, truncated, info = self.env.step(a.astype(np.float32))
        info = dict(info)
        info["training_penalty"] = self.penalty if clipped else 0.0
        return obs, reward, terminated, truncated, info


class LowPassAction(gym.ActionWrapper):
    """A first-order low-pass filter on the 4-axis command, part of the policy:
    ``a_sent = beta * a_previous + (1 - beta) * a_policy``, where ``a_previous`` is the
    command the env applied last (the observation's ``previous_action``, so the filter's state
    is in what the policy sees). The controllers apply the same filter to a policy whose
    manifest records ``extra["action_filter"]`` (:func:`~acord_bench.policies.serving.low_pass`).

    Why: an action-rate penalty alone left the open ACORD's brush zigzagging across the path
    5.6 times a second (``results/acord-open-smooth.md``); a filter with beta = 0.8 (a time
    constant of about 0.2 s at 20 Hz) cannot reverse a command within a step, whatever the
    network outputs, and is what robot learning commonly puts between a policy and an arm.
    """

    def __init__(self, env: gym.Env, beta: float, axes: Sequence[int] | None = None) -> None:
        super().__init__(env)
        if not 0.0 <= beta < 1.0:
            raise ValueError(f"action filter beta must be in [0, 1), got {beta}")
        self.beta = float(beta)
        self.axes = None if axes is None else tuple(axes)  # None: every entry

    def action(self, action: np.ndarray) -> np.ndarray:
        previous = np.asarray(self.env.unwrapped.previous_action, dtype=np.float32)
        return low_pass(np.asarray(action, dtype=np.float32), previous, self.beta, self.axes)


class SpeedCap(gym.ActionWrapper):
    """An x-y speed cap, part of the policy: an x-y command longer than ``cap`` (a share of
    full speed, 80 mm/s) is scaled down to that length (:func:`~acord_bench.policies.serving.
    cap_speed`). The manifest records ``extra["speed_cap"]`` and the controllers apply it.

    Why: the protocol's speed is 40 mm/s (0.5); a progress condition on speed
    (``--max-speed``) only rewards keeping under it, and left a 20k-step library policy
    still learning to move at all. A cap makes the speed a bound of the policy's output, as
    the env's action scale is, so training spends itself on the path and the style.
    """

    def __init__(self, env: gym.Env, cap: float) -> None:
        super().__init__(env)
        if not 0.0 < cap <= 1.0:
            raise ValueError(f"speed cap must be in (0, 1], got {cap}")
        self.cap = float(cap)

    def action(self, action: np.ndarray) -> np.ndarray:
        return cap_speed(np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0), self.cap)


#: :class:`MissPenalty`'s default: ten steps of no progress (``-c`` each).
DEFAULT_MISS_PENALTY = 50.0


class MissPenalty(gym.Wrapper):
    """Training under ``open`` only: each waypoint the env moves past without the tip having
    come within the reach tolerance costs ``penalty``, added to ``info["training_penalty"]``
    (which both learned controllers' rewards subtract).

    Why: the benchmark's env moves the next waypoint on when the tip passes it within 2.5
    times the tolerance, and scores it missed; h of Eq. 2 points the command at the next
    waypoint but never asks for the waypoint itself, so a smooth open ACORD cut the corners by
    4-10 mm and completed 10 % of its episodes (``results/acord-open.md``). Training with the
    strict rule instead (the waypoint stays the target until reached) taught circling. This
    keeps the benchmark's rule and prices what it scores: a miss. (Eq. 2 gives a step without
    progress ``-c`` whatever its penalties, so a miss on such a step costs ``c``, not
    ``penalty``; the style library's reward does the same.)

    ``scored_pass_factor`` (with ``--strict-reach``, whose env never passes a waypoint
    unreached): the first step on which the benchmark's rule, with that factor, *would* have
    passed the current waypoint unreached costs ``penalty`` once, and training keeps the
    waypoint as the target. Why: under the strict rule a policy is never shown the misses the
    benchmark scores. Measured (``results/acord-open/notes.md``): with P = 50 it helped
    neither two library styles nor the open ACORD; the library's hairpin misses were the
    env's pass rule, fixed in ``Painting-v2``.
    """

    def __init__(self, env: gym.Env, penalty: float = DEFAULT_MISS_PENALTY,
                 scored_pass_factor: float | None = None) -> None:
        super().__init__(env)
        if not penalty > 0.0:
            raise ValueError(f"miss penalty must be > 0, got {penalty}")
        self.penalty = float(penalty)
        self.scored_pass_factor = scored_pass_factor
        self._priced: set[int] = set()

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        self._priced = set()
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        base = self.env.unwrapped
        before = int(base.waypoint_index)
        obs, reward, terminated, truncated, info = self.env.step(action)
        after = int(base.waypoint_index)
        missed = int((~base.reached[before:after]).sum()) if after > before else 0
        if (self.scored_pass_factor is not None and after < len(base.reached)
                and after not in self._priced and not base.reached[after]
                and base.would_pass(after, info["tip_xy"], self.scored_pass_factor)):
            self._priced.add(after)
            missed += 1
        info = dict(info)
        info["missed_now"] = missed
        info["training_penalty"] = float(info.get("training_penalty", 0.0)) \
            + self.penalty * missed
        return obs, reward, terminated, truncated, info


class ObservationMemory(gym.Wrapper):
    """A wrapper whose step needs the observation the action was chosen on: the last one
    ``reset`` or ``step`` returned (:meth:`acted_on`; :meth:`remember` keeps the next)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._obs = np.asarray(obs)
        return obs, info

    def acted_on(self) -> np.ndarray:
        if self._obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        return self._obs

    def remember(self, obs: Any) -> None:
        self._obs = np.asarray(obs)


class LateralPenalty(ObservationMemory):
    """Training under ``open`` only: each step costs ``weight`` times the speed across the
    line from the tip to the next waypoint of the x-y command the env applied (after the
    policy's speed cap and filter; a share of full speed, 80 mm/s), added to
    ``info["training_penalty"]``.

    Why: Eq. 2's heading gate (``--heading-cos``) makes every direction inside its cone
    equally good, and the action-rate penalty prices how fast the command turns, not where
    it points; this prices pointing beside the waypoint, in proportion. It was tried on the
    open ACORD's chatter away from sharp corners (0.65 flips/s against the filtered tracer's
    0.19; ``docs/experiments/chatter_at_corners.py``). Measured with ``--action-filter 0.7``
    (``results/acord-open/notes.md``): W = 5 left ACORD's chatter at 1.05 flips/s; with W = 20
    and 50 ACORD learned to stay put (it finished no shape in 120k steps). Fine-tuning a
    policy that already traces (``--resume --fine-tune``, 60k more steps) with W = 20 or 50
    left its chatter at 0.98 and 1.22 flips/s and narrowed its maps below the ship gate. The
    shipped open library is trained with W = 5 (and the workspace guard).
    """

    def __init__(self, env: gym.Env, weight: float) -> None:
        super().__init__(env)
        if not weight > 0.0:
            raise ValueError(f"lateral penalty weight must be > 0, got {weight}")
        self.weight = float(weight)

    def step(self, action: Any) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        direction = waypoint_direction(self.acted_on())
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.remember(obs)
        applied = np.asarray(self.env.unwrapped.previous_action, dtype=float)[:2]
        across = 0.0 if direction is None else \
            abs(float(applied[0] * direction[1] - applied[1] * direction[0]))
        info = dict(info)
        info["across_speed"] = across
        info["training_penalty"] = float(info.get("training_penalty", 0.0)) \
            + self.weight * across
        return obs, reward, terminated, truncated, info


class OffsetPenalty(gym.Wrapper):
    """Training under ``open`` only: each step costs ``weight`` times the tip's distance from
    the shape's line (the segment into the waypoint being traced; before the first waypoint,
    the distance to it), as a share of the shape's reach tolerance, added to
    ``info["training_penalty"]``.

    Why: the open ACORD's consistency gap on unseen shapes is its path, not its style (the
    replay split of ``acord-bench unseen-report``): 95 % of the shape's line lies within
    1.8-2.6 mm of its path against the tracer's 1.0 mm. Eq. 2 only asks the tip to come within
    the reach tolerance (4 mm) of each waypoint, so nothing in training prices running 2 mm
    beside the line between them; :class:`LateralPenalty` prices the command's direction,
    not where the tip is. Measured (``results/acord-open/notes.md``, session 10): the shipped
    open recipe with W = 2, trained from scratch, stopped tracing (0 of 4 whole shapes). No
    shipped policy uses it.
    """

    def __init__(self, env: gym.Env, weight: float) -> None:
        super().__init__(env)
        if not weight > 0.0:
            raise ValueError(f"offset penalty weight must be > 0, got {weight}")
        self.weight = float(weight)

    def step(self, action: Any) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        base = self.env.unwrapped
        offset = line_offset(np.asarray(info["tip_xy"], dtype=float), base.waypoints,
                             int(info["waypoint_index"]))
        info = dict(info)
        info["line_offset"] = offset
        info["training_penalty"] = float(info.get("training_penalty", 0.0)) \
            + self.weight * offset / (base.scenario.reach_tolerance_mm / 1000.0)
        return obs, reward, terminated, truncated, info


def line_offset(tip: np.ndarray, waypoints: np.ndarray, index: int) -> float:
    """The tip's distance (m) from the segment into waypoint ``index`` (the one being traced;
    past the last, the last segment; at the first, the distance to that waypoint)."""
    index = min(index, len(waypoints) - 1)
    b = waypoints[index]
    if index == 0:
        return float(np.linalg.norm(tip - b))
    a = waypoints[index - 1]
    ab = b - a
    t = float(np.clip((tip - a) @ ab / max(float(ab @ ab), 1e-18), 0.0, 1.0))
    return float(np.linalg.norm(tip - (a + t * ab)))


class WaypointFrameAction(ObservationMemory):
    """The policy's x-y action read in the ``waypoint`` frame, part of the policy: (along,
    across) the line from the brush to the next waypoint, turned into the env's x-y by
    :func:`~acord_bench.policies.serving.waypoint_frame_to_world` from the observation acted
    on. The manifest records ``extra["action_frame"]`` and the controllers turn it the same
    way (:class:`~acord_bench.policies.serving.PolicyCommand`).

    Why: every smoothing of the world-frame command tried on the open ACORD (action-rate
    penalties, a low-pass filter, frame skip, CAPS, lateral and offset penalties) left it
    about 1 flip/s across the path, or cost it the maps (``results/acord-open/notes.md``).
    In world x-y the output that traces turns with each segment, and the filter that smooths
    it also rounds every corner (0.75 flips/s for a perfect heading behind beta 0.8). In
    this frame the tracer's motion is one constant output, and the action-rate penalty prices
    a change of heading relative to the path, not the path's own turns. It is a rotation: any
    x-y motion stays reachable."""

    def step(self, action: Any) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        world = waypoint_frame_to_world(np.asarray(action, dtype=np.float32), self.acted_on())
        obs, reward, terminated, truncated, info = self.env.step(world)
        self.remember(obs)
        return obs, reward, terminated, truncated, info


def progress_in_world(progress: ProgressFn) -> ProgressFn:
    """``progress`` (h of Eq. 2, which reads the action's x-y as the env's) for a policy
    whose action is in the ``waypoint`` frame: the action is turned into world x-y from the
    observation acted on first, as :class:`WaypointFrameAction` turns it."""

    def h(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray,
          info: dict[str, Any]) -> float:
        return progress(obs, waypoint_frame_to_world(action, obs), next_obs, info)

    return h


class ActionRepeat(gym.Wrapper):
    """Each action held for ``repeat`` env steps (fewer where the episode ends first): one
    policy decision per ``repeat`` control steps. The rewards are summed, as are the
    training penalties the inner wrappers add to ``info["training_penalty"]``; the
    observation and the rest of ``info`` are the last step's. Part of the policy: the
    manifest records ``extra["action_repeat"]`` and the controllers hold each decision as
    long (:class:`~acord_bench.policies.serving.HeldDecision`).

    Why: the low-pass filter smooths a command by lagging it, so a policy behind it must turn
    before a waypoint to pass it on the line, and the across-path chatter counts that
    curve-following. Holding a decision lowers the rate at which the command can change
    without lagging it; it is the field's other smoothing tool (frame skip). Measured
    (``results/acord-open/notes.md``): the open ACORD's recipe with ``--action-repeat 2`` in
    place of ``--action-filter 0.8`` never learned to trace in 100k decisions (one seed); no
    shipped policy uses it."""

    def __init__(self, env: gym.Env, repeat: int) -> None:
        super().__init__(env)
        if not (isinstance(repeat, int) and 1 <= repeat <= MAX_ACTION_REPEAT):
            raise ValueError(f"action repeat must be an integer in 1..{MAX_ACTION_REPEAT}, "
                             f"got {repeat!r}")
        self.repeat = repeat

    def step(self, action: Any) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        total, penalty = 0.0, 0.0
        for _ in range(self.repeat):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            penalty += float(info.get("training_penalty", 0.0))
            if terminated or truncated:
                break
        info = dict(info)
        if penalty:
            info["training_penalty"] = penalty
        return obs, total, terminated, truncated, info


class PathEndIsTimeLimit(gym.Wrapper):
    """Training under ``paper``: the end of the reference path truncates an episode rather
    than terminating it, so SAC bootstraps through it (as through any time limit).

    Why: under ``paper`` the env's painting policy sets when the path ends, whatever the
    controller does, so the end is a time limit, not an outcome. Counted as terminal, the
    value of every state carries the time left (a positive return of up to 3 a step cut to 0
    at an end the observation does not show), noise far larger than the style terms. Failures
    still terminate.
    """

    def step(self, action: Any) -> tuple[np.ndarray, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated and info.get("failure") is None:
            terminated, truncated = False, True
        return obs, reward, terminated, truncated, info


#: The observations a training run can give its policy: ``full`` (every entry of the
#: painting observation) or ``style`` (tip height and pitch, the state of the two integrators
#: a ``paper``-protocol style policy drives; the rest moves with the env's x-y path).
OBSERVATIONS = ("full", "style")


def observation_entries(observation: str) -> list[int] | None:
    """Indices of the painting observation a policy of this ``observation`` sees (``None``:
    all of them). A shipped policy records them as ``extra["observation_entries"]``."""
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
    if observation == "full":
        return None
    layout = observation_layout(LOOKAHEAD)
    return [layout["tip_position"].start + 2, layout["pitch"].start]


class SelectObservation(gym.ObservationWrapper):
    """Keeps the observation entries ``entries`` (of the already scaled observation).

    Why ``style`` under ``paper``: with the whole observation a library policy reacted to the
    x-y motion it does not command (the path's start, its corners) and held heavy-tilted on
    54 % of the steps after 10k training steps; with tip height and pitch alone, 100 %
    (``results/acord/notes.md``).
    """

    def __init__(self, env: gym.Env, entries: Sequence[int]) -> None:
        super().__init__(env)
        self.entries = np.asarray(list(entries), dtype=np.intp)
        box = env.observation_space
        self.observation_space = spaces.Box(box.low[self.entries], box.high[self.entries],
                                            dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.asarray(observation, dtype=np.float32)[self.entries]


def make_training_env(protocol: str = "open", workspace_guard: bool = False,
                      path_end_truncates: bool = False, observation: str = "full",
                      action_filter: float = 0.0, strict_reach: bool = False,
                      miss_penalty: float = 0.0, speed_cap: float | None = None,
                      filter_axes: Sequence[int] | None = None,
                      reach_margin: float = 0.0, lateral_penalty: float = 0.0,
                      action_repeat: int = 1, offset_penalty: float = 0.0,
                      action_frame: str = "world", corner_hold: bool = False,
                      settle_first: bool = False, corner_turns: str = "tip") -> gym.Env:
    """The training env: generated shapes, no paint model, :data:`TRAIN_MAX_STEPS`, random
    starting style (:class:`RandomStart`); under ``protocol`` (``paper``: the env's reference
    follower moves x-y at the protocol's speed after its settle, and the policy's action is
    the style axes only, :class:`StyleActions`; ``open``: the policy moves x-y too);
    ``workspace_guard``: :class:`WorkspaceGuard` (clip and penalise instead of failing);
    ``path_end_truncates`` (``paper`` only): :class:`PathEndIsTimeLimit`; ``observation``:
    what the policy sees (:data:`OBSERVATIONS`, :class:`SelectObservation`);
    ``action_filter``: :class:`LowPassAction` with that beta (0: none) on ``filter_axes``
    (``None``: all); ``strict_reach``
    (``open`` only): the next waypoint moves on only when the tip comes within the reach
    tolerance, never on passing it nearby, so a policy that cuts a corner is still shown the
    waypoint it missed; ``miss_penalty`` (``open`` only): :class:`MissPenalty` (0: none);
    ``speed_cap`` (``open`` only): :class:`SpeedCap`, outside the filter (None: none);
    ``reach_margin`` (mm, ``open`` only): a waypoint counts as reached only that much inside
    the shape's tolerance (``PaintingEnv(reach_margin_mm=...)``); ``lateral_penalty``
    (``open`` only): :class:`LateralPenalty` with that weight (0: none), outside the cap and
    the filter so it prices the command the env applies; ``offset_penalty`` (``open``
    only): :class:`OffsetPenalty` with that weight (0: none); ``action_frame`` (``open``
    only): ``waypoint`` reads the policy's x-y action along and across the line to the next
    waypoint (:class:`WaypointFrameAction`, outside the cap, the filter and the penalties,
    which all see the world command); ``action_repeat``:
    :class:`ActionRepeat` (1: a decision every step), outermost, so each held decision is one
    step of the policy and everything inside prices every control step; ``corner_hold``,
    ``settle_first`` (``open`` only) and ``corner_turns``: :class:`TracingRulesWrapper`,
    innermost."""
    spec = load_protocol(protocol)
    if reach_margin and spec.xy != "controller":
        raise ValueError(f"reach_margin needs a protocol whose controller moves x-y, not "
                         f"{protocol!r}")
    env_kwargs = {**spec.env_kwargs(), **({"pass_radius_factor": 1.0} if strict_reach else {}),
                  **({"reach_margin_mm": reach_margin} if reach_margin else {})}
    if (corner_hold or settle_first) and spec.xy != "controller":
        raise ValueError(f"corner_hold and settle_first need a protocol whose controller "
                         f"moves x-y, not {protocol!r}")
    env = make_painting_env(RANDOM_SCENARIO, max_steps=TRAIN_MAX_STEPS,
                            rules=TracingRules(corner_hold, settle_first, corner_turns),
                            **env_kwargs)
    entries = observation_entries(observation)
    if entries is not None:
        env = SelectObservation(env, entries)
    if path_end_truncates:
        if spec.xy != "reference":
            raise ValueError(f"path_end_truncates needs a protocol whose env moves x-y, not "
                             f"{protocol!r} (there the controller decides when the path ends)")
        env = PathEndIsTimeLimit(env)
    if workspace_guard:
        env = WorkspaceGuard(env, controls_xy=spec.xy == "controller")
    if miss_penalty:
        if spec.xy != "controller":
            raise ValueError(f"miss_penalty needs a protocol whose controller moves x-y, not "
                             f"{protocol!r}")
        scored = (spec.env_kwargs().get("pass_radius_factor", PASS_RADIUS_FACTOR)
                  if strict_reach else None)
        env = MissPenalty(env, miss_penalty, scored_pass_factor=scored)
    if action_filter:
        env = LowPassAction(env, action_filter, filter_axes)
    if speed_cap is not None:
        if spec.xy != "controller":
            raise ValueError(f"speed_cap needs a protocol whose controller moves x-y, not "
                             f"{protocol!r}")
        env = SpeedCap(env, speed_cap)  # applied before the filter, as the controllers do
    if lateral_penalty:
        if spec.xy != "controller":
            raise ValueError(f"lateral_penalty needs a protocol whose controller moves x-y, "
                             f"not {protocol!r}")
        env = LateralPenalty(env, lateral_penalty)
    if offset_penalty:
        if spec.xy != "controller":
            raise ValueError(f"offset_penalty needs a protocol whose controller moves x-y, "
                             f"not {protocol!r}")
        env = OffsetPenalty(env, offset_penalty)
    if action_frame not in ACTION_FRAMES:
        raise ValueError(f"action_frame must be one of {list(ACTION_FRAMES)}, got "
                         f"{action_frame!r}")
    if action_frame == "waypoint":
        if spec.xy != "controller":
            raise ValueError(f"action_frame 'waypoint' needs a protocol whose controller moves "
                             f"x-y, not {protocol!r}")
        env = WaypointFrameAction(env)
    if spec.xy == "reference":
        env = StyleActions(env)
    if action_repeat != 1:
        env = ActionRepeat(env, action_repeat)
    return RandomStart(env)


# -- the ACORD declarations ---------------------------------------------------------------


#: Slope of a feature outside its style axis (see :func:`soft_clip`).
OUTSIDE_SLOPE = 0.1


def soft_clip(value: float, low: float, high: float, slope: float = OUTSIDE_SLOPE) -> float:
    """Identity on [low, high], slope ``slope`` outside: strictly increasing, so a monotone W
    still sees which way is up, while values far outside the axis no longer stretch Eq. 1's
    range over themselves."""
    if value < low:
        return low + slope * (value - low)
    if value > high:
        return high + slope * (value - high)
    return value


#: The press end that k1 = 0 is anchored to: the lightest touch that still paints (a 1 mm
#: stroke at a touch, about 2 mm wide at 0.5 mm), not the 0 mm of the style axis (at 0 mm and
#: above it the brush is in the air, and a third of the old k1 slider painted nothing).
PRESS_ANCHOR_LOW = 0.0005


def painting_press(obs: np.ndarray, info: dict[str, Any]) -> float:
    """Feature s_1: how far the tip is pressed into the paper (m), soft-clipped to 0-10 mm."""
    low, high = load_styles().press_range
    return soft_clip(float(info["press"]), low, high)


def painting_pitch(obs: np.ndarray, info: dict[str, Any]) -> float:
    """Feature s_2: brush pitch about the tip (rad), soft-clipped to 0-40 deg."""
    low, high = load_styles().pitch_range
    return soft_clip(float(info["pitch"]), low, high)


def painting_press_anchored(obs: np.ndarray, info: dict[str, Any]) -> float:
    """Feature s_1 soft-clipped to [:data:`PRESS_ANCHOR_LOW`, 10 mm]."""
    return soft_clip(float(info["press"]), PRESS_ANCHOR_LOW, load_styles().press_range[1])


def painting_press_raw(obs: np.ndarray, info: dict[str, Any]) -> float:
    """Feature s_1 unclipped (the paper's Eq. 1 on the raw feature)."""
    return float(info["press"])


def painting_pitch_raw(obs: np.ndarray, info: dict[str, Any]) -> float:
    """Feature s_2 unclipped."""
    return float(info["pitch"])


def painting_features(
    press_low: float | None = None, soft_clipped: bool = True
) -> list[BehaviorFeature]:
    """k1 -> press, k2 -> pitch, both "k up = more pressure, more tilt".

    :param press_low: Where k1 = 0 sits (m; the discriminator anchor and the soft clip's lower
        end): ``None`` is the style axis's 0 mm (what the ``open`` policy shipped first was
        trained with), :data:`PRESS_ANCHOR_LOW` the lightest touch that paints.
    :param soft_clipped: Soft-clip the features to their ranges (:func:`soft_clip`); off:
        the raw values.
    """
    styles = load_styles()
    low = styles.press_range[0] if press_low is None else float(press_low)
    if not soft_clipped:
        press_fn, pitch_fn = painting_press_raw, painting_pitch_raw
    elif press_low is None:
        press_fn, pitch_fn = painting_press, painting_pitch
    elif low == PRESS_ANCHOR_LOW:
        press_fn, pitch_fn = painting_press_anchored, painting_pitch
    else:
        raise ValueError(f"press_low must be None or {PRESS_ANCHOR_LOW} m, got {press_low}")
    return [
        BehaviorFeature(
            "press",
            extract=press_fn,
            low=low,
            high=styles.press_range[1],
            direction=1,
            description="tip depth into the paper, m (info['press'] = -tip height)",
        ),
        BehaviorFeature(
            "pitch",
            extract=pitch_fn,
            low=styles.pitch_range[0],
            high=styles.pitch_range[1],
            direction=1,
            description="brush tilt about the tip, rad (info['pitch'])",
        ),
    ]


#: Share of full speed that the commanded x-y velocity must have toward the next waypoint.
MIN_PROGRESS_SPEED = 0.3


def painting_progress(
    obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any],
    threshold: float = MIN_PROGRESS_SPEED,
) -> float:
    """h(s, a) = a_xy . (p_i - p_brush) / |p_i - p_brush| - threshold, from the observation
    acted on.

    The paper's product ``a_xy . (p_i - p_brush)``, normalised by the distance and less a
    threshold: with the raw product a policy learnt to creep (commanding almost zero speed
    toward the waypoint keeps h > 0), and stalled for the rest of the episode, since with a
    discount of 0.99 nothing beyond about 100 steps rewards finishing. By default h > 0 needs
    at least 30 % of full speed (2.4 cm/s) toward the next waypoint.
    """
    direction = waypoint_direction(obs)
    if direction is None:
        return 1.0  # on the waypoint: any direction is fine
    return float(np.asarray(action, dtype=float)[:2] @ direction) - threshold


#: Under ``paper`` the env moves x-y, so "progress" is painting: ``h = press - 0.25 mm``.
PAPER_MIN_PRESS = 0.00025


def painting_contact_progress(
    obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any],
    threshold: float = PAPER_MIN_PRESS,
) -> float:
    """h under the ``paper`` protocol: press (m) less ``threshold``, from the step's info.

    The env's reference follower makes the x-y progress whatever the action says, so Eq. 2's
    ``a_xy . (p_i - p_brush)`` would only score ignored numbers. What the controller adds to
    the task is paint on the paper: a step in the air (or barely touching) earns ``-c``.
    """
    return float(info["press"]) - threshold


def painting_xy_paint_progress(
    obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any],
    threshold: float = MIN_PROGRESS_SPEED, min_press: float | None = PAPER_MIN_PRESS,
    max_speed: float | None = None, heading_cos: float | None = None,
) -> float:
    """:func:`painting_progress` with more conditions, each off with ``None``: the brush
    must paint (press above ``min_press``, m); the commanded x-y speed may not pass
    ``max_speed`` (a share of full speed); the command must point at the next waypoint within
    ``arccos(heading_cos)``.

    Why: with heading alone the open ACORD learnt to trace with the brush 6-14 mm above the
    paper for every k (``results/acord-open-smooth.md``), which Eq. 2 never penalised; the
    open policies traced at up to twice the protocol's speed, cutting corners; and the
    heading term alone leaves the speed *across* the line to the waypoint free (0.3 toward it
    and full speed sideways is progress), the zigzag that makes the chatter."""
    if min_press is not None and float(info["press"]) <= min_press:
        return -1.0
    direction = waypoint_direction(obs)
    xy = np.asarray(action, dtype=float)[:2]
    toward = None if direction is None else float(xy @ direction)
    h = 1.0 if toward is None else toward - threshold
    speed = float(np.linalg.norm(xy))
    if max_speed is not None:
        h = min(h, max_speed - speed)
    if heading_cos is not None and toward is not None and speed > 1e-9:
        h = min(h, toward / speed - heading_cos)
    return h


#: Action entries that the smoothness penalty covers: the style axes (height and pitch rate).
STYLE_ACTION_AXES = (2, 3)
#: The x-y entries of the open protocol's action.
XY_ACTION_AXES = (0, 1)


@dataclass(frozen=True)
class TrainingOptions:
    """The switches of a painting training run (``acord-bench train ... --protocol`` etc.),
    all recorded in the manifest (:meth:`as_dict`).

    :param protocol: ``paper`` (the env moves x-y; the policy learns press and pitch) or
        ``open`` (the policy commands all four axes).
    :param anchor_weight: Weight of the discriminator anchor term (ACORD; 0: Eq. 1 alone).
    :param soft_clip: Soft-clip the features to their axes (off: the raw values).
    :param progress_threshold: h's threshold: under ``open`` the share of full speed toward
        the next waypoint (default 0.3); under ``paper`` the press in m that counts as
        painting (default :data:`PAPER_MIN_PRESS`). ``None``: that default.
    :param smoothness: Weight of the action-rate penalty ``w * mean |a_t - a_{t-1}|`` over
        the style axes (0: off).
    :param smooth_xy: Under ``open``, let the penalty cover the x-y entries too (the brush's
        across-path chatter comes from them); under ``paper`` the env moves x-y and this is
        refused.
    :param press_anchor: Anchor k1 = 0 at the lightest touch (:data:`PRESS_ANCHOR_LOW`)
        instead of the axis's 0 mm.
    :param ent_coef: SAC's entropy coefficient (SB3 syntax, ``"auto_0.05"``: tuned, starting
        at 0.05); ``None``: SB3's default (``"auto"``, starting at 1.0, which under ``paper``
        left a 20k-step library policy still exploring widely).
    :param path_end_truncates: Under ``paper``, the path's end truncates training episodes
        (:class:`PathEndIsTimeLimit`; SAC bootstraps through it) instead of terminating them.
    :param observation: What the policy sees (:data:`OBSERVATIONS`): ``full`` or, under
        ``paper``, ``style`` (tip height and pitch; the style library only).
    :param min_slope: ACORD: the discriminators' slope floor across each feature's axis
        (``DiscriminatorSet(min_slope=...)``; 0: off, the anchors alone).
    :param action_filter: beta of the policy's low-pass action filter
        (:class:`LowPassAction`; 0: none). Part of the policy: the manifest records it and the
        controllers apply it.
    :param strict_reach: Under ``open``, training's next waypoint moves on only when reached
        within the tolerance (not when passed nearby).
    :param paint_progress: Under ``open``, h also needs the brush to paint
        (:func:`painting_xy_paint_progress`).
    :param max_speed: Under ``open``, h also needs the commanded x-y speed at most this share
        of full speed (the protocol's 40 mm/s is 0.5); ``None``: no limit.
    :param heading_cos: Under ``open``, h also needs the command to point at the next waypoint
        within ``arccos(heading_cos)``; ``None``: any direction with enough speed toward it.
    :param miss_penalty: Under ``open``, what each waypoint passed without being reached
        costs in training (:class:`MissPenalty`; 0: nothing). With ``strict_reach``, where
        training passes none unreached, what each waypoint the benchmark's rule *would* have
        passed unreached costs, once.
    :param speed_cap: Under ``open``, the policy's x-y speed cap as a share of full speed
        (:class:`SpeedCap`; ``None``: none). Part of the policy, like the action filter.
    :param failure_scale: Multiplies the scene's failure rewards (-100 / -60 / -20) in
        training. With 1 (the paper's) an episode that earns ``-c`` a step is worth less than
        ending it on a failure: at a discount of 0.99, ``-c / (1 - 0.99) = -500``. From
        25 every failure costs more than any run of ``-c`` steps.
    :param xy_only_smoothing: Under ``open``, the action-rate penalty and the action filter
        cover the x-y entries only: the style axes are neither penalised nor filtered, so a
        press or pitch correction costs nothing and lands at once. Why: with both on every
        axis an open library probe at 40 mm/s held pitch 11 deg off its preset (6 deg with
        this), and the open ACORD's maps spanned less (``results/acord-open.md``).
    :param reach_margin: Under ``open``, training counts a waypoint reached only this many mm
        inside the shape's tolerance (0: at the tolerance; evaluations always use the
        tolerance). Why: a ``--strict-reach`` library policy learned to graze waypoints at the
        tolerance's edge and, on new shapes, passed some 0.4-0.9 mm outside it. Measured
        (``results/acord-open/notes.md``): 1.5 mm with ``--miss-penalty 15`` completed 9 of 12
        shapes (8 without); with ``--strict-reach`` it completed none. ``heading_cos`` is
        what cured the grazing.
    :param lateral_penalty: Under ``open``, the weight of :class:`LateralPenalty`: each
        training step costs it times the applied x-y command's speed across the line to the
        next waypoint, as a share of full speed (0: off).
    :param offset_penalty: Under ``open``, the weight of :class:`OffsetPenalty`: each
        training step costs it times the tip's distance from the shape's line, as a share of
        the reach tolerance (0: off).
    :param action_repeat: Hold each policy decision for this many control steps
        (:class:`ActionRepeat`; 1: a decision every step). Part of the policy, like the action
        filter: the manifest records it and the controllers hold each decision as long.
    :param temporal_smoothness: ACORD: the weight of CAPS's temporal term on the actor's loss
        (:class:`~acord_bench.policies.action_smoothness.TemporalSmoothness`; 0: off), over
        the action entries the action-rate penalty covers (:attr:`smooth_axes`). It shapes
        the policy's weights only: nothing of it is applied when the policy serves.
    :param action_frame: Under ``open``, the frame the policy's x-y action is read in
        (:data:`~acord_bench.policies.serving.ACTION_FRAMES`): ``world`` (the env's x and y)
        or ``waypoint`` (along and across the line from the brush to the next waypoint,
        :class:`WaypointFrameAction`). Part of the policy: the manifest records it and the
        controllers turn the action the same way. The action-rate penalty then prices the
        change of the policy's own output, in its frame.
    :param hold_penalty: The style library: each training step costs it times how far the
        achieved press and pitch lie beyond half the hold band (0.25 mm, 1 deg), per axis as
        a share of the band's other half and at most 1, summed over the two axes (0: off;
        :func:`~acord_bench.policies.style_library.hold_excess`). Why: Eq. 2's
        ``-log(e + 0.05)`` is nearly flat across the band's edge (0.5 mm off costs 0.18 a
        step more than 0.25 mm), so nothing in it asks for the band on every step, which
        issue 10 asks of the library.
    :param corner_hold: Under ``open``, the policy is shown a sharp corner the env moved past
        before the tip reached it until the tip reaches it (the scripted tracer's corner
        rule; :class:`~acord_bench.policies.serving.TracingRules`). Part of the policy: the
        manifest records it and the controllers apply it.
    :param corner_turns: With ``corner_hold``, how a sharp corner is told
        (:data:`~acord_bench.policies.serving.CORNER_TURNS`): ``tip`` (the tip's heading
        against the way on, the tracer's rule) or ``path`` (the path's own turn there).
    :param settle_first: Under ``open``, the x-y command is held at zero until the brush
        first touches the paper (the tracer's settle). Part of the policy, like
        ``corner_hold``.
    :param workspace_guard: Train behind :class:`WorkspaceGuard` (a command past the
        workspace limits is clipped and penalised instead of ending the episode); off: the
        scene's failures end training episodes, as they end evaluated ones.
    """

    protocol: str = DEFAULT_PROTOCOL
    anchor_weight: float = 1.0
    soft_clip: bool = True
    progress_threshold: float | None = None
    smoothness: float = 0.0
    press_anchor: bool = True
    ent_coef: str | None = None
    smooth_xy: bool = False
    workspace_guard: bool = False
    path_end_truncates: bool = False
    observation: str = "full"
    min_slope: float = 0.0
    action_filter: float = 0.0
    strict_reach: bool = False
    paint_progress: bool = False
    max_speed: float | None = None
    heading_cos: float | None = None
    miss_penalty: float = 0.0
    failure_scale: float = 1.0
    speed_cap: float | None = None
    xy_only_smoothing: bool = False
    reach_margin: float = 0.0
    lateral_penalty: float = 0.0
    action_repeat: int = 1
    temporal_smoothness: float = 0.0
    offset_penalty: float = 0.0
    action_frame: str = "world"
    hold_penalty: float = 0.0
    corner_hold: bool = False
    settle_first: bool = False
    corner_turns: str = "tip"

    def _check_numbers(self) -> None:
        """NaN passes every range check below (each comparison with it is False), and the
        entropy coefficient is SB3's text, which SB3 would read as any float: both are
        checked first."""
        for item in fields(self):
            value = getattr(self, item.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"{item.name} must be a finite number, got {value}")
        if self.ent_coef is not None and self.ent_coef != "auto":
            text = self.ent_coef.removeprefix("auto_")
            try:
                value = float(text)
            except ValueError:
                value = math.nan
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ent_coef must be auto, auto_X (tuned, from X) or X (fixed), "
                                 f"X a number above 0, got {self.ent_coef!r}")

    def __post_init__(self) -> None:
        self._check_numbers()
        if self.corner_turns not in CORNER_TURNS:
            raise ValueError(f"corner_turns must be one of {list(CORNER_TURNS)}, got "
                             f"{self.corner_turns!r}")
        if self.corner_turns != "tip" and not self.corner_hold:
            raise ValueError("corner_turns says how corner_hold tells a corner: set "
                             "corner_hold too")
        load_protocol(self.protocol)  # unknown names fail here, with the known ones
        observation_entries(self.observation)  # unknown names fail here
        if self.observation != "full" and self.controls_xy:
            raise ValueError(f"observation {self.observation!r} leaves out the waypoints: it "
                             f"needs a protocol whose env moves x-y, not {self.protocol!r}")
        if self.path_end_truncates and self.controls_xy:
            raise ValueError(f"path_end_truncates needs a protocol whose env moves x-y, not "
                             f"{self.protocol!r}")
        if not 0.0 <= self.action_filter < 1.0:
            raise ValueError(f"action_filter must be in [0, 1), got {self.action_filter}")
        if self.max_speed is not None and not self.threshold < self.max_speed <= 1.0:
            raise ValueError(f"max_speed must lie above the progress threshold "
                             f"({self.threshold:g}) and at most 1, got {self.max_speed}")
        if self.heading_cos is not None and not -1.0 < self.heading_cos < 1.0:
            raise ValueError(f"heading_cos must be in (-1, 1), got {self.heading_cos}")
        if self.miss_penalty < 0:
            raise ValueError(f"miss_penalty must be >= 0, got {self.miss_penalty}")
        if self.lateral_penalty < 0:
            raise ValueError(f"lateral_penalty must be >= 0, got {self.lateral_penalty}")
        if self.hold_penalty < 0:
            raise ValueError(f"hold_penalty must be >= 0, got {self.hold_penalty}")
        if self.offset_penalty < 0:
            raise ValueError(f"offset_penalty must be >= 0, got {self.offset_penalty}")
        if self.speed_cap is not None and not self.threshold < self.speed_cap <= 1.0:
            raise ValueError(f"speed_cap must lie above the progress threshold "
                             f"({self.threshold:g}) and at most 1, got {self.speed_cap}")
        if not self.failure_scale > 0:
            raise ValueError(f"failure_scale must be > 0, got {self.failure_scale}")
        if not 0.0 <= self.reach_margin < 4.0:
            raise ValueError(f"reach_margin must be in [0, 4) mm (the generated shapes' "
                             f"tolerance is 4 mm), got {self.reach_margin}")
        if self.action_frame not in ACTION_FRAMES:
            raise ValueError(f"action_frame must be one of {list(ACTION_FRAMES)}, got "
                             f"{self.action_frame!r}")
        if self.action_frame != "world" and not self.controls_xy:
            raise ValueError(f"action_frame {self.action_frame!r} needs a protocol whose "
                             f"controller moves x-y, not {self.protocol!r}")
        for name in ("strict_reach", "paint_progress", "max_speed", "heading_cos",
                     "miss_penalty", "speed_cap", "xy_only_smoothing", "reach_margin",
                     "lateral_penalty", "offset_penalty", "corner_hold", "settle_first"):
            if getattr(self, name) not in (False, None) and not self.controls_xy:
                raise ValueError(f"{name} needs a protocol whose controller moves x-y, not "
                                 f"{self.protocol!r}")
        if not (isinstance(self.action_repeat, int) and not isinstance(self.action_repeat, bool)
                and 1 <= self.action_repeat <= MAX_ACTION_REPEAT):
            raise ValueError(f"action_repeat must be an integer in 1..{MAX_ACTION_REPEAT}, "
                             f"got {self.action_repeat!r}")
        if not 0.0 <= self.min_slope <= 1.0:
            raise ValueError(f"min_slope must be in [0, 1], got {self.min_slope}")
        if self.anchor_weight < 0 or self.smoothness < 0 or self.temporal_smoothness < 0:
            raise ValueError("anchor_weight, smoothness and temporal_smoothness must be >= 0")
        if self.xy_only_smoothing and not (self.smoothness or self.action_filter):
            raise ValueError("xy_only_smoothing restricts the smoothness penalty and the "
                             "action filter to x-y: set smoothness or action_filter too")
        if self.smooth_xy and not self.controls_xy:
            raise ValueError(f"smooth_xy needs a protocol whose controller moves x-y, not "
                             f"{self.protocol!r}")

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """Every switch at its default (what a run recorded before a switch existed trained
        with)."""
        return asdict(cls())

    @property
    def controls_xy(self) -> bool:
        return load_protocol(self.protocol).xy == "controller"

    @property
    def threshold(self) -> float:
        if self.progress_threshold is not None:
            return float(self.progress_threshold)
        return MIN_PROGRESS_SPEED if self.controls_xy else PAPER_MIN_PRESS

    def progress(self) -> ProgressFn:
        if not self.controls_xy:
            return partial(painting_contact_progress, threshold=self.threshold)
        h: ProgressFn
        if not self.paint_progress and self.max_speed is None and self.heading_cos is None:
            h = partial(painting_progress, threshold=self.threshold)
        else:
            h = partial(painting_xy_paint_progress, threshold=self.threshold,
                        min_press=PAPER_MIN_PRESS if self.paint_progress else None,
                        max_speed=self.max_speed, heading_cos=self.heading_cos)
        return progress_in_world(h) if self.action_frame == "waypoint" else h

    def features(self) -> list[BehaviorFeature]:
        return painting_features(PRESS_ANCHOR_LOW if self.press_anchor else None,
                                 soft_clipped=self.soft_clip)

    def _policy_parts(self) -> dict[str, Any]:
        """The ``make_training_env`` switches that are part of the policy (the controllers
        apply the same ones when it serves), so training and evaluation share them."""
        return {"observation": self.observation, "action_filter": self.action_filter,
                "speed_cap": self.speed_cap, "filter_axes": self.filter_axes,
                "action_repeat": self.action_repeat, "action_frame": self.action_frame,
                "corner_hold": self.corner_hold, "settle_first": self.settle_first,
                "corner_turns": self.corner_turns}

    def env(self) -> gym.Env:
        return make_training_env(self.protocol, workspace_guard=self.workspace_guard,
                                 path_end_truncates=self.path_end_truncates,
                                 strict_reach=self.strict_reach,
                                 miss_penalty=self.miss_penalty,
                                 reach_margin=self.reach_margin,
                                 lateral_penalty=self.lateral_penalty,
                                 offset_penalty=self.offset_penalty,
                                 **self._policy_parts())

    def eval_env(self) -> gym.Env:
        """The training env as evaluations see it: never guarded and with the benchmark's
        waypoint rule, so a policy's scores count every workspace failure it would have in
        the benchmark; with the policy's own parts (:meth:`_policy_parts`: action frame,
        speed cap, action filter, action repeat and tracing rules)."""
        return make_training_env(self.protocol, **self._policy_parts())

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "progress_threshold_used": self.threshold,
                "progress": "press - threshold (m)" if not self.controls_xy
                else "a_xy . unit(p_i - p_brush) - threshold"
                + (", -1 while the brush does not paint" if self.paint_progress else "")
                + (", at most max_speed - |a_xy|" if self.max_speed is not None else "")
                + (", at most cos(a_xy, p_i - p_brush) - heading_cos"
                   if self.heading_cos is not None else ""),
                "smooth_axes": list(self.smooth_axes),
                "action": ("along, across the line to the next waypoint"
                           if self.action_frame == "waypoint" else "x, y")
                + ", height rate, pitch rate" if self.controls_xy
                else "height rate, pitch rate (the env moves x-y)",
                "protocol_spec": load_protocol(self.protocol).as_dict()}

    def cli_args(self) -> list[str]:
        args = ["--protocol", self.protocol, "--anchor-weight", f"{self.anchor_weight:g}"]
        if not self.soft_clip:
            args.append("--no-soft-clip")
        if self.progress_threshold is not None:
            args += ["--progress-threshold", f"{self.progress_threshold:g}"]
        if self.smoothness:
            args += ["--smoothness", f"{self.smoothness:g}"]
        if self.temporal_smoothness:
            args += ["--temporal-smoothness", f"{self.temporal_smoothness:g}"]
        if not self.press_anchor:
            args.append("--no-press-anchor")
        if self.ent_coef is not None:
            args += ["--ent-coef", self.ent_coef]
        if self.smooth_xy:
            args.append("--smooth-xy")
        if self.workspace_guard:
            args.append("--workspace-guard")
        if self.path_end_truncates:
            args.append("--path-end-truncates")
        if self.observation != "full":
            args += ["--observation", self.observation]
        if self.min_slope:
            args += ["--min-slope", f"{self.min_slope:g}"]
        if self.action_filter:
            args += ["--action-filter", f"{self.action_filter:g}"]
        if self.strict_reach:
            args.append("--strict-reach")
        if self.paint_progress:
            args.append("--paint-progress")
        if self.max_speed is not None:
            args += ["--max-speed", f"{self.max_speed:g}"]
        if self.heading_cos is not None:
            args += ["--heading-cos", f"{self.heading_cos:g}"]
        if self.miss_penalty:
            args += ["--miss-penalty", f"{self.miss_penalty:g}"]
        if self.speed_cap is not None:
            args += ["--speed-cap", f"{self.speed_cap:g}"]
        if self.failure_scale != 1.0:
            args += ["--failure-scale", f"{self.failure_scale:g}"]
        if self.xy_only_smoothing:
            args.append("--xy-only-smoothing")
        if self.reach_margin:
            args += ["--reach-margin", f"{self.reach_margin:g}"]
        if self.lateral_penalty:
            args += ["--lateral-penalty", f"{self.lateral_penalty:g}"]
        if self.offset_penalty:
            args += ["--offset-penalty", f"{self.offset_penalty:g}"]
        if self.action_repeat != 1:
            args += ["--action-repeat", str(self.action_repeat)]
        if self.action_frame != "world":
            args += ["--action-frame", self.action_frame]
        if self.hold_penalty:
            args += ["--hold-penalty", f"{self.hold_penalty:g}"]
        if self.corner_hold:
            args.append("--corner-hold")
        if self.settle_first:
            args.append("--settle-first")
        if self.corner_turns != "tip":
            args += ["--corner-turns", self.corner_turns]
        return args

    @property
    def smooth_axes(self) -> tuple[int, ...]:
        """The entries the action-rate penalty covers: the style ones (all of the action under
        ``paper``), and under ``open`` with :attr:`smooth_xy` the x-y ones as well."""
        if not self.controls_xy:
            return (0, 1)  # the whole action: press and pitch rate alone
        if self.xy_only_smoothing:
            return XY_ACTION_AXES
        return (*XY_ACTION_AXES, *STYLE_ACTION_AXES) if self.smooth_xy else STYLE_ACTION_AXES

    @property
    def filter_axes(self) -> tuple[int, ...] | None:
        """The entries the action filter covers: x-y only with :attr:`xy_only_smoothing`,
        otherwise all (``None``)."""
        return XY_ACTION_AXES if self.xy_only_smoothing else None

    def sac_overrides(self) -> dict[str, Any]:
        return {} if self.ent_coef is None else {"ent_coef": self.ent_coef}

    def reward_kwargs(self) -> dict[str, Any]:
        """Eq. 2's constants for these options (:data:`PAINTING_REWARD_KWARGS` overridden)."""
        return {**PAINTING_REWARD_KWARGS, "failure_scale": self.failure_scale}


def action_rate(action: np.ndarray, previous: np.ndarray,
                axes: Sequence[int] = STYLE_ACTION_AXES) -> float:
    """Mean |a_t - a_{t-1}| over ``axes`` (default :data:`STYLE_ACTION_AXES`)."""
    axes = list(axes)
    return float(np.mean(np.abs(np.asarray(action, float)[axes]
                                - np.asarray(previous, float)[axes])))


def painting_failure(
    obs: np.ndarray, reward: float, terminated: bool, truncated: bool, info: dict[str, Any]
) -> bool:
    """A failure of the scene (workspace, collision, joint limit, IK)."""
    return info.get("failure") is not None


def policy_extra(options: TrainingOptions | None = None) -> dict[str, Any]:
    """What a painting policy's manifest records under ``extra`` (the controllers read the
    observation scale from it; ``protocol`` and ``training_options`` say how it was trained)."""
    extra: dict[str, Any] = {
        "env": "acord_bench.scenarios.env:PaintingEnv",
        # The version says the pass rule it trained under (v0 before the bisector rule).
        "env_id": ENV_ID,
        "lookahead": LOOKAHEAD,
        "observation_scale": observation_scale().tolist(),
        "training_shapes": "generated (PaintingEnv('random')); never heart or house",
    }
    if options is not None:
        extra["protocol"] = options.protocol
        extra["training_options"] = options.as_dict()
        if options.action_filter:
            # The controllers apply the same low-pass filter (serving.low_pass).
            extra["action_filter"] = options.action_filter
            if options.filter_axes is not None:
                extra["action_filter_axes"] = list(options.filter_axes)
        if options.speed_cap is not None:
            extra["speed_cap"] = options.speed_cap  # applied by serving.PolicyCommand too
        if options.action_repeat != 1:
            extra["action_repeat"] = options.action_repeat  # serving.HeldDecision holds it
        if options.action_frame != "world":
            extra["action_frame"] = options.action_frame  # serving.PolicyCommand turns it
        if options.corner_hold:
            extra["corner_hold"] = True  # serving.TracingRules applies both
            if options.corner_turns != "tip":
                extra["corner_turns"] = options.corner_turns
        if options.settle_first:
            extra["settle_first"] = True
        entries = observation_entries(options.observation)
        if entries is not None:
            # The controllers feed the policy these entries of the scaled observation.
            extra["observation_entries"] = entries
    return extra


def copy_policy(manifest: Path, destination: Path) -> Path:
    """Copy a policy (weights + manifest) to ``destination`` (a stem); return the manifest."""
    destination.parent.mkdir(parents=True, exist_ok=True)
    data = json.loads(manifest.read_text())
    weights = manifest.with_name(data["weights"]["file"])
    new_weights = destination.with_name(destination.name + ".pt")
    shutil.copyfile(weights, new_weights)
    data["weights"]["file"] = new_weights.name
    new_manifest = destination.with_name(destination.name + ".json")
    new_manifest.write_text(json.dumps(data, indent=2) + "\n")
    return new_manifest


def library_from_run(run_dir: Path, destination: Path, protocol: str = "open") -> list[str]:
    """Lay a library training run out as a policy directory ``StyleLibraryController`` reads.

    Each preset's ``run_dir/<style>/policy.json`` (the ``--out`` of ``acord-bench train
    library``) is copied to ``destination/library[-paper]-<style>``; a style the run lacks
    is copied from the shipped policies instead (a run of some styles is measured beside the
    shipped rest). Returns the styles taken from the shipped policies.
    """
    if not run_dir.is_dir():
        raise FileNotFoundError(f"{run_dir} is not a directory: pass the --out of "
                                f"'acord-bench train library'")
    shipped = []
    for style in load_styles().presets:
        name = library_policy_name(style.name, protocol)
        trained = run_dir / style.name / "policy.json"
        if not trained.exists():
            trained = shipped_policy_path(name).with_suffix(".json")
            shipped.append(style.name)
        copy_policy(trained, destination / name)
    return shipped


class ShipRefused(AcordBenchError):
    """``--ship`` of a policy that fails the shipped policy's evaluation gate."""


#: The ACORD policy's evaluation gate, on the training evaluation's numbers (generated shapes):
#: at most this share of evaluation episodes may fail, every k must move its feature the right
#: way (signed Spearman rho at least this), over at least this share of the feature's range.
#: It must also finish this share of whole shapes (``completion``; manifests written before
#: it was measured carry none and are not held to it).
ACORD_GATE = {"max_failure_rate": 0.1, "min_rho": 0.8, "min_range_share": 0.5,
              "min_completion": 0.75}
#: A library policy's gate: completion, mean style error (normalised units) after warm-up, and
#: the share of steps after the first second within 0.5 mm and 2 deg of the preset (issue
#: 10's tolerance; manifests written before it was measured carry none and are not held to
#: it). The held share is a floor, not issue 10's "every step": the shipped policies hold
#: 99.0-100 % on training's evaluation shapes, and the same weights move by 0.3 points
#: between two sets of generated shapes (``results/acord-open/notes.md``).
LIBRARY_GATE = {"min_completion": 0.9, "max_style_error": 0.15, "min_held_share": 0.98}


def _number(value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        return math.nan
    return out


def acord_gate(manifest: dict[str, Any]) -> list[str]:
    """What keeps an ACORD policy (its manifest) from being shipped: [] if it passes."""
    scores = manifest.get("evaluation", {}).get("scores", {})
    problems = []
    failure = _number(scores.get("failure_rate"))
    if not failure <= ACORD_GATE["max_failure_rate"]:
        problems.append(f"failure-free rollouts {1 - failure:.2f} < "
                        f"{1 - ACORD_GATE['max_failure_rate']:.2f}")
    if "completion" in scores:
        completion = _number(scores["completion"])
        if not completion >= ACORD_GATE["min_completion"]:
            problems.append(f"whole shapes finished {completion:.2f} < "
                            f"{ACORD_GATE['min_completion']:.2f} (the policy does not trace "
                            "the shape to its end)")
    features = manifest.get("behavior", {}).get("features", [])
    for feature in features:
        name = feature.get("name")
        rho = _number(scores.get("rho", {}).get(name))
        if not rho >= ACORD_GATE["min_rho"]:
            problems.append(f"map rho for {name} {rho:.2f} < {ACORD_GATE['min_rho']:.2f}")
        span = _number(feature.get("high")) - _number(feature.get("low"))
        share = _number(scores.get("feature_range", {}).get(name)) / span if span else math.nan
        if not share >= ACORD_GATE["min_range_share"]:
            problems.append(f"range of {name} {share:.2f} of its axis < "
                            f"{ACORD_GATE['min_range_share']:.2f}")
    if not features:
        problems.append("the manifest names no behaviour features")
    return problems


def library_gate(manifest: dict[str, Any]) -> list[str]:
    """What keeps a style-library policy (its manifest) from being shipped: [] if it passes."""
    scores = manifest.get("evaluation", {}).get("scores", {})
    problems = []
    completion = _number(scores.get("completion"))
    if not completion >= LIBRARY_GATE["min_completion"]:
        problems.append(f"completion {completion:.2f} < {LIBRARY_GATE['min_completion']:.2f}")
    error = _number(scores.get("style_error"))
    if not error <= LIBRARY_GATE["max_style_error"]:
        problems.append(f"style error {error:.3f} > {LIBRARY_GATE['max_style_error']:.3f} "
                        "(style tolerance)")
    if "within_0.5mm_2deg" in scores:
        held = _number(scores["within_0.5mm_2deg"])
        if not held >= LIBRARY_GATE["min_held_share"]:
            problems.append(f"style held within 0.5 mm and 2 deg on {held:.1%} of the steps "
                            f"after the first second < {LIBRARY_GATE['min_held_share']:.0%}")
    return problems


def ship_policy(manifest: Path, destination: Path, gate: Callable[[dict[str, Any]], list[str]],
                *, force: bool = False) -> Path:
    """Ship a trained policy to ``destination`` (a stem in ``policies/trained``).

    A shipped policy is replaced only if the new one passes ``gate`` (its evaluation gate),
    or with ``force``, which keeps the old files beside the new ones
    (``acord.pt.bak-<timestamp>``). Raises :class:`ShipRefused` otherwise.
    """
    old_weights = destination.with_name(destination.name + ".pt")
    old_manifest = destination.with_name(destination.name + ".json")
    if old_weights.exists() or old_manifest.exists():
        problems = gate(json.loads(manifest.read_text()))
        if problems and not force:
            raise ShipRefused(
                f"not shipped: the new policy fails {destination.name}'s evaluation gate "
                f"({'; '.join(problems)}); the shipped {old_manifest.name} is unchanged and the "
                f"new policy is at {manifest}; pass --force to ship it anyway (the old files "
                "are kept beside it)")
        if force:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            for old in (old_weights, old_manifest):
                if old.exists():
                    shutil.copy2(old, old.with_name(f"{old.name}.bak-{stamp}"))
    return copy_policy(manifest, destination)


def train_command(
    what: str, steps: int, seed: int, out_dir: Path, extra: Sequence[str] = ()
) -> str:
    """The ``acord-bench train`` command line of a run (recorded in its manifest)."""
    args = ["acord-bench", "train", what, "--steps", str(steps), "--seed", str(seed)]
    return shlex.join([*args, "--out", str(out_dir), *extra])
