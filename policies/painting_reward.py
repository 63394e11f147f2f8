"""The painting reward, every term of it: what both learned controllers are trained on.

Eq. 2 of the paper (:mod:`acord_bench.policies.acord_reward` computes it for ACORD, against its
discriminators; :class:`StyleRewardWrapper` for a style-library policy, against its known
style)::

      R = failure_scale * R_env                 on a failure (:func:`painting_failure`)
          -c                                    elif h(s, a) <= 0 (:func:`progress_for`)
          -log(e + eps) - penalties             otherwise

with ``c``, ``eps`` and the scales of :data:`PAINTING_REWARD_KWARGS`, the match error ``e``
read from the behaviour features (:func:`painting_features`: press and pitch, both "k up =
more"), and these penalties, each typed here (:class:`PenaltyTerms`, priced by
:class:`StepPricing` from the env's own state, never passed through ``info``):

* ``reward.smoothness``: the action-rate penalty ``w * mean |a_t - a_{t-1}|``
  (:func:`action_rate`) over the configuration's ``smooth_axes``;
* ``reward.hold_penalty`` (the style library): :func:`hold_excess`;
* ``[[shaping]]`` ``workspace_guard``: a step whose command was clipped costs its penalty;
* ``miss_penalty``: a waypoint the env moved past unreached costs its penalty;
* ``lateral_penalty``: the applied x-y command's speed across the line to the next waypoint.

Reward shaping, what the first runs taught:

* Positive match term, ``-log(|W - k| + 0.05)`` (0.05 to 3.0 per step), failures at the env's
  -100/-60/-20, ``c = 5``. A variant with ``log_eps = 1.5`` (every step negative, so that
  finishing pays) needed a failure scale of 10 to rule out crashing on purpose, and then learnt
  to lift the brush away from the press limit rather than use the press axis.
* The progress heuristic is thresholded (:func:`painting_progress`): with the raw product a
  policy crept at almost zero speed, which kept ``h > 0`` and stalled the tracing.
* Features are soft-clipped to the style axes (:func:`soft_clip`, slope 0.1 outside): with raw
  values Eq. 1's range term spread W over whatever the policy visited (press -35..+10 mm,
  mostly in the air); a hard clip made the air flat, and the policy never found the paper.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from acord_bench.policies.acord_reward import BehaviorFeature, ProgressFn
from acord_bench.policies.head import waypoint_direction, waypoint_frame_to_world
from acord_bench.policies.training_config import MIN_PROGRESS_SPEED, PAPER_MIN_PRESS, TrainingConfig
from acord_bench.scenarios.styles import Style, load_styles

__all__ = [
    "GUARD_PENALTY",
    "HOLD_TOLERANCE",
    "MIN_PROGRESS_SPEED",
    "PAINTING_REWARD_KWARGS",
    "PAPER_MIN_PRESS",
    "PRESS_ANCHOR_LOW",
    "PenaltyTerms",
    "StepPricing",
    "StyleRewardWrapper",
    "action_rate",
    "features_for",
    "hold_excess",
    "painting_failure",
    "painting_features",
    "painting_pitch",
    "painting_press",
    "painting_progress",
    "progress_for",
    "reward_kwargs",
    "shaping_penalty",
    "soft_clip",
]

#: Eq. 2's constants (``c``, the match term's scale, ``eps``, the failure scale).
PAINTING_REWARD_KWARGS: dict[str, Any] = {
    "progress_penalty": 5.0,
    "discriminator_scale": 1.0,
    "log_eps": 0.05,
    "failure_scale": 1.0,
}
#: What a step the workspace guard had to clip costs by default (the progress penalty ``c``).
GUARD_PENALTY = 5.0


def reward_kwargs(config: TrainingConfig) -> dict[str, Any]:
    """Eq. 2's constants under a configuration."""
    return {**PAINTING_REWARD_KWARGS, "failure_scale": config.reward.failure_scale}


# -- the behaviour features -------------------------------------------------------------------

#: Slope of a feature outside its style axis (see :func:`soft_clip`).
OUTSIDE_SLOPE = 0.1
#: The press end that k1 = 0 is anchored to: the lightest touch that still paints (a 1 mm
#: stroke at a touch, about 2 mm wide at 0.5 mm), not the 0 mm of the style axis.
PRESS_ANCHOR_LOW = 0.0005


def soft_clip(value: float, low: float, high: float, slope: float = OUTSIDE_SLOPE) -> float:
    """Identity on [low, high], slope ``slope`` outside: strictly increasing, so a monotone W
    still sees which way is up, while values far outside the axis no longer stretch Eq. 1's
    range over themselves."""
    if value < low:
        return low + slope * (value - low)
    if value > high:
        return high + slope * (value - high)
    return value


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

    :param press_low: Where k1 = 0 sits (m): ``None`` is the style axis's 0 mm,
        :data:`PRESS_ANCHOR_LOW` the lightest touch that paints.
    :param soft_clipped: Soft-clip the features to their ranges (:func:`soft_clip`).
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


def features_for(config: TrainingConfig) -> list[BehaviorFeature]:
    """The behaviour features under a configuration's ``[acord]`` section."""
    acord = config.acord_settings
    return painting_features(
        PRESS_ANCHOR_LOW if acord.press_anchor else None, soft_clipped=acord.soft_clip
    )


# -- progress and failure ---------------------------------------------------------------------


def painting_progress(
    obs: np.ndarray,
    action: np.ndarray,
    next_obs: np.ndarray,
    info: dict[str, Any],
    threshold: float = MIN_PROGRESS_SPEED,
) -> float:
    """h(s, a) = a_xy . (p_i - p_brush) / |p_i - p_brush| - threshold, from the observation
    acted on: the paper's product, normalised by the distance and less a threshold (by
    default 30 % of full speed toward the next waypoint)."""
    direction = waypoint_direction(obs)
    if direction is None:
        return 1.0  # on the waypoint: any direction is fine
    return float(np.asarray(action, dtype=float)[:2] @ direction) - threshold


def painting_contact_progress(
    obs: np.ndarray,
    action: np.ndarray,
    next_obs: np.ndarray,
    info: dict[str, Any],
    threshold: float = PAPER_MIN_PRESS,
) -> float:
    """h under ``paper``: press (m) less ``threshold``. The env moves x-y whatever the action
    says; what the controller adds to the task is paint on the paper."""
    return float(info["press"]) - threshold


def painting_xy_paint_progress(
    obs: np.ndarray,
    action: np.ndarray,
    next_obs: np.ndarray,
    info: dict[str, Any],
    threshold: float = MIN_PROGRESS_SPEED,
    min_press: float | None = PAPER_MIN_PRESS,
    heading_cos: float | None = None,
) -> float:
    """:func:`painting_progress` with more conditions, each off with ``None``: the brush must
    paint (press above ``min_press``, m); the command must point at the next waypoint within
    ``arccos(heading_cos)``.

    Why: with heading alone the open ACORD learnt to trace with the brush 6-14 mm above the
    paper for every k (``results/acord-open-smooth.md``), which Eq. 2 never penalised; and the
    heading term alone leaves the speed *across* the line to the waypoint free."""
    if min_press is not None and float(info["press"]) <= min_press:
        return -1.0
    direction = waypoint_direction(obs)
    xy = np.asarray(action, dtype=float)[:2]
    toward = None if direction is None else float(xy @ direction)
    h = 1.0 if toward is None else toward - threshold
    speed = float(np.linalg.norm(xy))
    if heading_cos is not None and toward is not None and speed > 1e-9:
        h = min(h, toward / speed - heading_cos)
    return h


def progress_in_world(progress: ProgressFn) -> ProgressFn:
    """``progress`` for a policy whose action is in the ``waypoint`` frame: the action is
    turned into world x-y from the observation acted on first."""

    def h(
        obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]
    ) -> SupportsFloat:
        return progress(obs, waypoint_frame_to_world(action, obs), next_obs, info)

    return h


def progress_for(config: TrainingConfig) -> ProgressFn:
    """h of Eq. 2 under a configuration (``paper``: painting; ``open``: toward the next
    waypoint, with ``reward.paint_progress`` and ``reward.heading_cos``)."""
    if not config.controls_xy:
        return partial(painting_contact_progress, threshold=PAPER_MIN_PRESS)
    reward = config.reward
    h: ProgressFn
    if not reward.paint_progress and reward.heading_cos is None:
        h = partial(painting_progress, threshold=MIN_PROGRESS_SPEED)
    else:
        h = partial(
            painting_xy_paint_progress,
            threshold=MIN_PROGRESS_SPEED,
            min_press=PAPER_MIN_PRESS if reward.paint_progress else None,
            heading_cos=reward.heading_cos,
        )
    return progress_in_world(h) if config.head.action_frame == "waypoint" else h


def painting_failure(
    obs: np.ndarray, reward: float, terminated: bool, truncated: bool, info: dict[str, Any]
) -> bool:
    """A failure of the scene (workspace, collision, joint limit, IK)."""
    return info.get("failure") is not None


# -- penalties --------------------------------------------------------------------------------


def action_rate(action: np.ndarray, previous: np.ndarray, axes: Sequence[int] = (2, 3)) -> float:
    """Mean |a_t - a_{t-1}| over ``axes`` (default: the style rates of a four-axis action)."""
    axes = list(axes)
    return float(
        np.mean(np.abs(np.asarray(action, float)[axes] - np.asarray(previous, float)[axes]))
    )


#: The band a library policy must hold its preset in: press (m), pitch (rad).
HOLD_TOLERANCE = (0.0005, math.radians(2.0))


def hold_excess(error: np.ndarray) -> float:
    """How far a (press, pitch) error lies beyond half the hold band, per axis as a share of
    the band's other half, each at most 1, summed: 0 within (0.25 mm, 1 deg), 1 per axis at
    the band's edge and beyond. Bounded so that, at a weight below half the progress penalty,
    progressing out of the band still pays more than not progressing."""
    share = np.abs(np.asarray(error, dtype=float)) / np.array(HOLD_TOLERANCE)
    return float(np.sum(np.clip(2.0 * share - 1.0, 0.0, 1.0)))


@dataclass(frozen=True)
class PenaltyTerms:
    """What one policy step costs in training besides Eq. 2 (each 0 when its shaping step is
    not configured). Summed over the control steps of a held decision."""

    guard: float = 0.0
    miss: float = 0.0
    lateral: float = 0.0
    #: Waypoints passed without being reached (what ``miss`` prices), a count.
    missed: int = 0

    @property
    def total(self) -> float:
        return self.guard + self.miss + self.lateral

    def __add__(self, other: PenaltyTerms) -> PenaltyTerms:
        return PenaltyTerms(
            self.guard + other.guard,
            self.miss + other.miss,
            self.lateral + other.lateral,
            self.missed + other.missed,
        )


class StepPricing:
    """Prices a control step's :class:`PenaltyTerms` from the env's state (configured by the
    ``[[shaping]]`` entries; ``None``: that term off). Stateful: :meth:`reset` each episode.

    * ``guard_penalty``: a step whose command the workspace guard clipped. Why: Eq. 2's match
      term is positive, so a terminating failure costs the whole future return, a cliff far
      steeper than anything near the set-point (``results/acord/notes.md``).
    * ``miss_penalty``: each waypoint the env moved past unreached. Why: h points the command
      at the next waypoint but never asks for the waypoint itself, so a smooth open ACORD cut
      corners by 4-10 mm (``results/acord-open.md``). With ``scored_pass_factor`` (strict
      reach, whose env never passes a waypoint unreached) the first step on which the
      benchmark's rule would have passed the current waypoint unreached is priced once.
    * ``lateral_weight``: the applied x-y command's speed across the line from the tip to the
      next waypoint (of the observation acted on). Why: the heading gate makes every direction
      inside its cone equally good; this prices pointing beside the waypoint, in proportion.
    """

    def __init__(
        self,
        guard_penalty: float | None = None,
        miss_penalty: float | None = None,
        scored_pass_factor: float | None = None,
        lateral_weight: float | None = None,
    ) -> None:
        self.guard_penalty, self.miss_penalty = guard_penalty, miss_penalty
        self.scored_pass_factor, self.lateral_weight = scored_pass_factor, lateral_weight
        self._priced: set[int] = set()

    def reset(self) -> None:
        self._priced = set()

    def price(
        self,
        base: Any,
        shown: np.ndarray,
        waypoint_before: int,
        clipped: bool,
        info: dict[str, Any],
    ) -> PenaltyTerms:
        """The step just taken on the unwrapped env ``base``: ``shown`` is the observation the
        action was chosen on, ``waypoint_before`` the env's waypoint index before it."""
        guard = self.guard_penalty if (clipped and self.guard_penalty) else 0.0
        missed = 0
        if self.miss_penalty:
            after = int(base.waypoint_index)
            if after > waypoint_before:
                missed = int((~base.reached[waypoint_before:after]).sum())
            if (
                self.scored_pass_factor is not None
                and after < len(base.reached)
                and after not in self._priced
                and not base.reached[after]
                and base.would_pass(after, info["tip_xy"], self.scored_pass_factor)
            ):
                self._priced.add(after)
                missed += 1
        lateral = 0.0
        if self.lateral_weight:
            direction = waypoint_direction(shown)
            applied = np.asarray(base.previous_action, dtype=float)[:2]
            across = (
                0.0
                if direction is None
                else abs(float(applied[0] * direction[1] - applied[1] * direction[0]))
            )
            lateral = self.lateral_weight * across
        return PenaltyTerms(float(guard), float(self.miss_penalty or 0.0) * missed, lateral, missed)


def shaping_penalty(env: gym.Env) -> float:
    """The :class:`PenaltyTerms` total of the step ``env`` (a training env, which holds a
    :class:`~acord_bench.policies.painting_task.TrainingHead`) just took."""
    terms: PenaltyTerms = env.get_wrapper_attr("last_terms")
    return terms.total


# -- the style library's reward -----------------------------------------------------------------


class StyleRewardWrapper(gym.Wrapper):
    """Replaces the env reward with Eq. 2's shape for one fixed style: ``failure_scale *
    R_env`` on a failure; ``-c`` when ``h(s, a) <= 0``; otherwise ``-scale * log(e + eps)``
    less the penalties, where ``e`` is the mean over the two axes of the style error in
    normalised units (each axis's range in ``styles.toml`` = 1). The constants are ACORD's,
    so the library and ACORD are trained on the same terms. ``info["style_error"]`` holds
    ``e`` (what the evaluations record)."""

    def __init__(self, env: gym.Env, style: Style, config: TrainingConfig) -> None:
        super().__init__(env)
        constants = reward_kwargs(config)
        self.progress = progress_for(config)
        self.smoothness, self.smooth_axes = config.reward.smoothness, config.smooth_axes
        self.hold_penalty = config.reward.hold_penalty
        self.style, self.styles = style, load_styles()
        self.target = self.styles.normalise(style.as_array())
        self.progress_penalty = constants["progress_penalty"]
        self.scale, self.log_eps = constants["discriminator_scale"], constants["log_eps"]
        self.failure_scale = constants["failure_scale"]
        self._last_obs: np.ndarray | None = None
        self._last_action: np.ndarray | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs, self._last_action = np.asarray(obs), None
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._last_obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        style = np.array([info["press"], info["pitch"]])
        error = float(np.mean(np.abs(self.styles.normalise(style) - self.target)))
        info["style_error"] = error
        if painting_failure(obs, float(reward), terminated, truncated, info):
            shaped = self.failure_scale * float(reward)
        elif float(self.progress(self._last_obs, np.asarray(action), obs, info)) <= 0:
            shaped = -self.progress_penalty
        else:
            shaped = -self.scale * math.log(error + self.log_eps) - shaping_penalty(self.env)
            if self.hold_penalty > 0:
                shaped -= self.hold_penalty * hold_excess(style - self.style.as_array())
            if self.smoothness > 0:
                act = np.asarray(action, dtype=float).reshape(-1)
                previous = np.zeros_like(act) if self._last_action is None else self._last_action
                shaped -= self.smoothness * action_rate(act, previous, self.smooth_axes)
        self._last_action = np.asarray(action, dtype=float).reshape(-1).copy()
        self._last_obs = np.asarray(obs)
        return obs, shaped, terminated, truncated, info
