"""The painting instance of ACORD, and the RL style library, on :class:`PaintingEnv`.

ACORD (:func:`make_painting_acord`, :func:`train_painting_acord`) declares two behaviour
parameters, both "k up = more": ``k1`` -> press (how far the tip is pushed into the paper,
``info["press"]``, m) and ``k2`` -> pitch (brush tilt about the tip, ``info["pitch"]``, rad).
Progress is ``h(s, a) = a_xy . (p_i - p_brush)``, normalised and thresholded (the commanded
x-y velocity must point at the next waypoint at 30 % of full speed or more, see
:func:`painting_progress`) and failures are the scene's (``info["failure"]``). Everything else
is the general :class:`~acord_bench.policies.acord.Acord`.

The style library (:func:`train_library_policy`, :func:`train_library`) is six plain SAC
policies, one per preset of ``styles.toml``, each rewarded with the same Eq. 2 shape as ACORD
but with the known style error in place of a discriminator (see :class:`StyleRewardWrapper`).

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
scale, which the manifests record.
"""

from __future__ import annotations

import json
import math
import shlex
import shutil
import time
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from acord_bench.errors import CheckpointError, UnknownNameError
from acord_bench.jsonable import to_jsonable
from acord_bench.policies.acord import (
    DEFAULT_SAC_KWARGS,
    Acord,
    BehaviorFeature,
    TqdmProgressBar,
)
from acord_bench.policies.checkpoint import (
    refuse_existing_checkpoint,
    save_policy,
    train_resumably,
)
from acord_bench.scenarios.env import RANDOM_SCENARIO, PaintingEnv, observation_layout
from acord_bench.scenarios.styles import Style, load_styles

__all__ = [
    "ACORD_POLICY_NAME",
    "PAINTING_DISCRIMINATOR_KWARGS",
    "PAINTING_REWARD_KWARGS",
    "PAINTING_SAC_KWARGS",
    "ScaledObservation",
    "StyleRewardWrapper",
    "library_policy_name",
    "make_painting_acord",
    "make_painting_env",
    "observation_scale",
    "painting_failure",
    "painting_features",
    "painting_pitch",
    "painting_press",
    "painting_progress",
    "scale_observation",
    "shipped_policy_path",
    "train_library",
    "train_library_policy",
    "train_painting_acord",
]

LOOKAHEAD = 2
ACORD_POLICY_NAME = "acord"

#: Smaller nets than the original 256-256: on two CPU cores SAC's updates dominate the cost,
#: and tracing a waypoint while holding two set-points is a small function.
PAINTING_SAC_KWARGS: dict[str, Any] = {
    "buffer_size": 300_000,
    "learning_starts": 2_000,
    "policy_kwargs": {"net_arch": [128, 128]},
}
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
PAINTING_REWARD_KWARGS: dict[str, Any] = {
    "progress_penalty": 5.0,
    "discriminator_scale": 1.0,
    "log_eps": 0.05,
    "failure_scale": 1.0,
}
PAINTING_EVAL_KWARGS: dict[str, Any] = {
    "eval_freq": 10_000,
    "levels": 5,
    "rollout_steps": 150,
    "warmup_steps": 40,
}
#: About half of a generated shape's episode (a heart takes about 230 steps at 4 cm/s).
RESAMPLE_EVERY = 120


# -- observation scaling ------------------------------------------------------------------


def observation_scale(lookahead: int = LOOKAHEAD) -> np.ndarray:
    """Per-entry factors that bring the observation to order-one numbers.

    Tip height and waypoint offsets are millimetres that matter; velocities are a few cm/s.
    """
    layout = observation_layout(lookahead)
    scale = np.ones(layout["progress"].stop, dtype=np.float32)
    scale[layout["tip_position"]] = [1.0, 1.0, 100.0]  # height: 1 cm -> 1
    scale[layout["tip_velocity"]] = [10.0, 10.0, 50.0]
    scale[layout["waypoints"]] = 50.0  # 2 cm -> 1
    return scale


def scale_observation(obs: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """The network input for a raw :class:`PaintingEnv` observation."""
    factors = observation_scale() if scale is None else scale
    return (np.asarray(obs, dtype=np.float32) * factors).astype(np.float32)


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


def make_painting_env(
    scenario: Any = RANDOM_SCENARIO, paint: bool = False, **env_kwargs: Any
) -> gym.Env:
    """A scaled :class:`PaintingEnv`; by default a new generated shape every reset."""
    return ScaledObservation(PaintingEnv(scenario, paint=paint, lookahead=LOOKAHEAD, **env_kwargs))


class RandomStart(gym.Wrapper):
    """Starts each training episode at a random press and pitch within the style axes.

    Why: a run that always started 4 mm above the paper never found the paper in 30k steps
    (with a hard-clipped press nothing rewarded going down). Starts spread over the axes put
    every style in the replay buffer from the first episode.
    """

    def __init__(self, env: gym.Env, height_range: tuple[float, float] = (-0.008, 0.003)) -> None:
        super().__init__(env)
        self.height_range = height_range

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
        return self.env.reset(options={**(options or {}), "pitch": pitch})


def make_training_env() -> gym.Env:
    """The training env: generated shapes, no paint model, :data:`TRAIN_MAX_STEPS`, random
    starting style (:class:`RandomStart`)."""
    return RandomStart(make_painting_env(RANDOM_SCENARIO, max_steps=TRAIN_MAX_STEPS))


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


def painting_press(obs: np.ndarray, info: dict[str, Any]) -> float:
    """Feature s_1: how far the tip is pressed into the paper (m), soft-clipped to 0-10 mm."""
    low, high = load_styles().press_range
    return soft_clip(float(info["press"]), low, high)


def painting_pitch(obs: np.ndarray, info: dict[str, Any]) -> float:
    """Feature s_2: brush pitch about the tip (rad), soft-clipped to 0-40 deg."""
    low, high = load_styles().pitch_range
    return soft_clip(float(info["pitch"]), low, high)


def painting_features() -> list[BehaviorFeature]:
    """k1 -> press, k2 -> pitch, both "k up = more pressure, more tilt"."""
    styles = load_styles()
    return [
        BehaviorFeature(
            "press",
            extract=painting_press,
            low=styles.press_range[0],
            high=styles.press_range[1],
            direction=1,
            description="tip depth into the paper, m (info['press'] = -tip height)",
        ),
        BehaviorFeature(
            "pitch",
            extract=painting_pitch,
            low=styles.pitch_range[0],
            high=styles.pitch_range[1],
            direction=1,
            description="brush tilt about the tip, rad (info['pitch'])",
        ),
    ]


#: Share of full speed that the commanded x-y velocity must have toward the next waypoint.
MIN_PROGRESS_SPEED = 0.3


def painting_progress(
    obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, info: dict[str, Any]
) -> float:
    """h(s, a) = a_xy . (p_i - p_brush) / |p_i - p_brush| - 0.3, from the observation acted on.

    The paper's product ``a_xy . (p_i - p_brush)``, normalised by the distance and less a
    threshold: with the raw product a policy learnt to creep (commanding almost zero speed
    toward the waypoint keeps h > 0), and stalled for the rest of the episode, since with a
    discount of 0.99 nothing beyond about 100 steps rewards finishing. Now h > 0 needs at least
    30 % of full speed (2.4 cm/s) toward the next waypoint.
    """
    rel = np.asarray(obs, dtype=float)[observation_layout(LOOKAHEAD)["waypoints"]][:2]
    dist = float(np.linalg.norm(rel))
    if dist < 1e-12:
        return 1.0  # on the waypoint: any direction is fine
    return float(np.asarray(action, dtype=float)[:2] @ rel) / dist - MIN_PROGRESS_SPEED


def painting_failure(
    obs: np.ndarray, reward: float, terminated: bool, truncated: bool, info: dict[str, Any]
) -> bool:
    """A failure of the scene (workspace, collision, joint limit, IK)."""
    return info.get("failure") is not None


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
) -> Acord:
    """An :class:`Acord` on generated painting shapes with the defaults above (overridable)."""
    return Acord(
        make_training_env,
        painting_features(),
        progress=painting_progress,
        is_failure=painting_failure,
        resample_every=resample_every,
        reward_kwargs={**PAINTING_REWARD_KWARGS, **(reward_kwargs or {})},
        sac_kwargs={**PAINTING_SAC_KWARGS, **(sac_kwargs or {})},
        discriminator_kwargs={**PAINTING_DISCRIMINATOR_KWARGS, **(discriminator_kwargs or {})},
        eval_kwargs={**PAINTING_EVAL_KWARGS, **(eval_kwargs or {})},
        tensorboard_log=tensorboard_log,
        seed=seed,
        device=device,
        verbose=verbose,
        torch_threads=torch_threads,
    )



def _obs_extra() -> dict[str, Any]:
    return {
        "env": "acord_bench.scenarios.env:PaintingEnv",
        "lookahead": LOOKAHEAD,
        "observation_scale": observation_scale().tolist(),
        "training_shapes": "generated (PaintingEnv('random')); never heart or house",
    }


def shipped_policy_path(name: str) -> Path:
    """``policies/trained/<name>`` (no suffix) inside the installed package."""
    return Path(str(resources.files("acord_bench.policies").joinpath("trained", name)))


def library_policy_name(style: str) -> str:
    return f"library-{style}"


def _copy_policy(manifest: Path, destination: Path) -> Path:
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


def train_painting_acord(
    steps: int,
    seed: int = 0,
    out_dir: str | Path = "runs/acord",
    *,
    resume: bool = False,
    checkpoint_every: int = 25_000,
    progress_bar: bool = True,
    ship_to: str | Path | None = None,
    resample_every: int = RESAMPLE_EVERY,
    sac_kwargs: dict[str, Any] | None = None,
    discriminator_kwargs: dict[str, Any] | None = None,
    reward_kwargs: dict[str, Any] | None = None,
    eval_kwargs: dict[str, Any] | None = None,
    torch_threads: int | None = 1,
    verbose: int = 0,
    command: str | None = None,
) -> Path:
    """Train the painting ACORD for ``steps`` env steps in total; return the policy manifest.

    Writes ``out_dir/tensorboard`` (SB3 scalars and ``acord/*``: discriminator loss and range,
    signed Spearman rho and feature range per k, evaluation failure rate), a resumable
    ``out_dir/checkpoint`` every ``checkpoint_every`` steps, and, after a final evaluation on
    generated shapes, ``out_dir/policy.pt`` + ``policy.json``; with ``ship_to`` (a stem such as
    ``policies/trained/acord``) a copy there too.

    :param resume: Continue from ``out_dir/checkpoint``; without it a directory that holds one
        is refused rather than overwritten.
    """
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
    )
    try:
        final = train_resumably(acord, out_dir, steps, resume=resume,
                                checkpoint_every=checkpoint_every, progress_bar=progress_bar,
                                tb_log_name="acord_painting")
        scores = {
            "shapes": "generated (training distribution, other seeds)",
            "rho": dict(zip(final.feature_names, final.rho, strict=True)),
            "feature_range": dict(zip(final.feature_names, final.spread, strict=True)),
            "failure_rate": final.failure_rate,
            "mean_return": final.mean_return,
        }
        manifest = save_policy(
            acord,
            out_dir / "policy",
            command=command or _command("acord", steps, seed, out_dir),
            seed=seed,
            scores=to_jsonable(scores),
            extra=_obs_extra(),
        )
        if ship_to is not None:
            manifest = _copy_policy(manifest, Path(ship_to))
        return manifest
    finally:
        acord.close()


def _command(what: str, steps: int, seed: int, out_dir: Path, extra: Sequence[str] = ()) -> str:
    args = ["acord-bench", "train", what, "--steps", str(steps), "--seed", str(seed)]
    return shlex.join([*args, "--out", str(out_dir), *extra])


# -- the style library --------------------------------------------------------------------


class StyleRewardWrapper(gym.Wrapper):
    """Replaces the env reward with Eq. 2's shape for one fixed style.

    ``failure_scale * R_env`` on a failure; ``-c`` when ``h(s, a) <= 0``; otherwise
    ``-scale * log(e + eps)`` where ``e`` is the mean over the two axes of the style error in
    normalised units (each axis's range in ``styles.toml`` = 1). The constants are ACORD's, so
    the library and ACORD are trained on the same terms. ``info["style_error"]`` holds ``e``.
    """

    def __init__(
        self,
        env: gym.Env,
        style: Style,
        progress_penalty: float = PAINTING_REWARD_KWARGS["progress_penalty"],
        scale: float = PAINTING_REWARD_KWARGS["discriminator_scale"],
        log_eps: float = PAINTING_REWARD_KWARGS["log_eps"],
        failure_scale: float = PAINTING_REWARD_KWARGS["failure_scale"],
    ) -> None:
        super().__init__(env)
        self.style = style
        self.styles = load_styles()
        self.target = self.styles.normalise(style.as_array())
        self.progress_penalty, self.scale = progress_penalty, scale
        self.log_eps, self.failure_scale = log_eps, failure_scale
        self._last_obs: np.ndarray | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs = np.asarray(obs)
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._last_obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        achieved = self.styles.normalise(np.array([info["press"], info["pitch"]]))
        error = float(np.mean(np.abs(achieved - self.target)))
        info["style_error"] = error
        if painting_failure(obs, float(reward), terminated, truncated, info):
            shaped = self.failure_scale * float(reward)
        elif painting_progress(self._last_obs, np.asarray(action), obs, info) <= 0:
            shaped = -self.progress_penalty
        else:
            shaped = -self.scale * math.log(error + self.log_eps)
        self._last_obs = np.asarray(obs)
        return obs, shaped, terminated, truncated, info


def _library_env(style: Style) -> gym.Env:
    return StyleRewardWrapper(make_training_env(), style)


def evaluate_library_policy(
    act: Any, style: Style, episodes: int = 2, seed: int = 54_321, warmup_steps: int = 40
) -> dict[str, float]:
    """Completion rate and mean style error (normalised units, after a warm-up) on generated
    shapes; ``act`` maps a scaled observation to an action."""
    env = _library_env(style)
    completed, errors = 0, []
    try:
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + episode)
            done, step, info = False, 0, {}
            while not done:
                obs, _, terminated, truncated, info = env.step(act(obs))
                done = terminated or truncated
                if step >= warmup_steps:
                    errors.append(info["style_error"])
                step += 1
            completed += int(bool(info.get("success")))
    finally:
        env.close()
    return {
        "completion": completed / episodes,
        "style_error": float(np.mean(errors)) if errors else float("nan"),
    }


class _LibraryCallback(BaseCallback):
    """Periodic evaluation into TensorBoard, and resumable checkpoints."""

    def __init__(self, run: _LibraryRun, eval_freq: int, checkpoint_every: int) -> None:
        super().__init__()
        self.run, self.eval_freq, self.checkpoint_every = run, eval_freq, checkpoint_every

    def _on_step(self) -> bool:
        t = self.num_timesteps
        if self.eval_freq > 0 and t % self.eval_freq == 0:
            result = self.run.evaluate()
            self.logger.record("library/completion", result["completion"])
            self.logger.record("library/style_error", result["style_error"])
            self.logger.dump(t)
        if t % self.checkpoint_every == 0:
            self.run.save_checkpoint()
        return True


class _LibraryRun:
    """One style's SAC run: model, its run directory and its bookkeeping."""

    def __init__(self, style: Style, seed: int, out_dir: Path, sac_kwargs: dict[str, Any]) -> None:
        self.style, self.seed, self.out_dir = style, seed, out_dir
        self.env = _library_env(style)
        kwargs = {**DEFAULT_SAC_KWARGS, **PAINTING_SAC_KWARGS, **sac_kwargs}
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

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.model.predict(obs, deterministic=True)[0]

    def evaluate(self) -> dict[str, float]:
        result = evaluate_library_policy(self.act, self.style)
        self.evaluations.append(
            {"timesteps": int(self.model.num_timesteps), **to_jsonable(result)})
        return result

    @property
    def checkpoint_dir(self) -> Path:
        return self.out_dir / "checkpoint"

    def save_checkpoint(self) -> None:
        # Write beside and swap, so an interruption keeps the last complete checkpoint.
        incoming = self.out_dir / "checkpoint.incoming"
        shutil.rmtree(incoming, ignore_errors=True)
        incoming.mkdir(parents=True)
        self.model.save(incoming / "model.zip")
        self.model.save_replay_buffer(incoming / "replay_buffer.pkl")
        state = {
            "style": self.style.name,
            "seed": self.seed,
            "num_timesteps": int(self.model.num_timesteps),
            "wall_time_s": self.wall_time_s,
            "evaluations": self.evaluations,
        }
        (incoming / "state.json").write_text(json.dumps(state, indent=1))
        shutil.rmtree(self.checkpoint_dir, ignore_errors=True)
        incoming.rename(self.checkpoint_dir)

    def load_checkpoint(self) -> bool:
        state_file = self.checkpoint_dir / "state.json"
        if not state_file.is_file():
            return False
        try:
            state = json.loads(state_file.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise CheckpointError(f"{state_file} is unreadable: {error}") from error
        if state.get("style") != self.style.name:
            raise CheckpointError(
                f"{self.checkpoint_dir} holds style {state.get('style')!r}, not "
                f"{self.style.name!r}; use a fresh run directory"
            )
        self.model = SAC.load(self.checkpoint_dir / "model.zip", env=self.env, device="cpu")
        self.model.load_replay_buffer(self.checkpoint_dir / "replay_buffer.pkl")
        self.wall_time_s = float(state["wall_time_s"])
        self.evaluations = list(state["evaluations"])
        return True


def train_library_policy(
    style: str | Style,
    steps: int,
    seed: int = 0,
    out_dir: str | Path = "runs/library",
    *,
    resume: bool = False,
    checkpoint_every: int = 25_000,
    eval_freq: int = 10_000,
    eval_episodes: int = 4,
    progress_bar: bool = True,
    ship_to: str | Path | None = None,
    sac_kwargs: dict[str, Any] | None = None,
    torch_threads: int | None = 1,
    command: str | None = None,
) -> Path:
    """Train one library policy (plain SAC holding ``style``); return its manifest.

    The run lives in ``out_dir/<style>/`` (TensorBoard, checkpoint, ``policy.pt/.json``);
    ``ship_to`` is a directory that receives ``library-<style>.pt/.json``.
    """
    styles = load_styles()
    chosen = style if isinstance(style, Style) else styles.get(style)
    run_dir = Path(out_dir) / chosen.name
    if not resume and (run_dir / "checkpoint" / "state.json").is_file():
        raise CheckpointError(
            f"{run_dir} already holds a training checkpoint: pass --resume to continue it, "
            "or choose another directory"
        )
    run_dir.mkdir(parents=True, exist_ok=True)
    if torch_threads is not None:
        torch.set_num_threads(torch_threads)
    run = _LibraryRun(chosen, seed, run_dir, dict(sac_kwargs or {}))
    try:
        resumed = resume and run.load_checkpoint()
        remaining = steps - int(run.model.num_timesteps)
        if remaining > 0:
            callbacks: list[BaseCallback] = [_LibraryCallback(run, eval_freq, checkpoint_every)]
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
        final = evaluate_library_policy(run.act, chosen, episodes=eval_episodes)
        run.evaluations.append({"timesteps": int(run.model.num_timesteps), **to_jsonable(final)})
        run.save_checkpoint()
        scores = {
            "shapes": "generated (training distribution, other seeds)",
            "style": {"name": chosen.name, "press_m": chosen.press, "pitch_rad": chosen.pitch},
            "completion": final["completion"],
            "style_error": final["style_error"],
            "history": run.evaluations,
        }
        manifest = save_policy(
            run.model,
            run_dir / "policy",
            command=command or _command("library", steps, seed, Path(out_dir),
                                        ["--style", chosen.name]),
            seed=seed,
            scores=to_jsonable(scores),
            wall_time_s=run.wall_time_s,
            extra={**_obs_extra(), "style": chosen.name},
        )
        if ship_to is not None:
            manifest = _copy_policy(manifest, Path(ship_to) / library_policy_name(chosen.name))
        return manifest
    finally:
        run.env.close()


def train_library(
    steps: int,
    seed: int = 0,
    out_dir: str | Path = "runs/library",
    *,
    styles: Sequence[str] | None = None,
    **kwargs: Any,
) -> list[Path]:
    """Train every library policy (or the named ``styles``) one after the other."""
    space = load_styles()
    names = list(styles) if styles else space.names()
    for name in names:
        if name not in space.names():
            raise UnknownNameError("style", name, space.names())
    return [train_library_policy(name, steps, seed, out_dir, **kwargs) for name in names]
