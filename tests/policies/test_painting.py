"""The painting task both learned controllers train on: features, Eq. 2's terms and penalties,
the training env and its head, smoke trainings of both learners, the shipping helpers."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from acord_bench.errors import CheckpointError, ConfigFileError
from acord_bench.policies.checkpoint import load_discriminators
from acord_bench.policies.config_files import build_config
from acord_bench.policies.painting_acord import make_painting_acord, train_painting_acord
from acord_bench.policies.painting_reward import (
    GUARD_PENALTY,
    HOLD_TOLERANCE,
    PAINTING_REWARD_KWARGS,
    PRESS_ANCHOR_LOW,
    StepPricing,
    StyleRewardWrapper,
    features_for,
    hold_excess,
    painting_failure,
    painting_features,
    painting_progress,
    progress_for,
    shaping_penalty,
)
from acord_bench.policies.painting_task import (
    ScaledObservation,
    TrainingHead,
    make_painting_env,
    make_training_env,
    steps_to_reach,
)
from acord_bench.policies.serving import (
    library_policy_name,
    load_policy,
    observation_scale,
    shipped_policy_path,
)
from acord_bench.policies.shipping import acord_gate, copy_policy, library_from_run, policy_extra
from acord_bench.policies.style_library import _library_env, hold_from_step, train_library_policy
from acord_bench.scenarios.env import PaintingEnv, observation_layout
from acord_bench.scenarios.styles import load_styles

LAYOUT = observation_layout(2)
OPEN = {"task.protocol": "open"}

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _painting(env: gym.Env) -> PaintingEnv:
    """The painting env under a training env's wrappers."""
    base = env.unwrapped
    assert isinstance(base, PaintingEnv)
    return base


def _guard(**params: float) -> dict[str, object]:
    return {"kind": "workspace_guard", **params}


def test_features_are_press_and_pitch_both_k_up_is_more() -> None:
    press, pitch = painting_features()
    styles = load_styles()
    assert (press.name, pitch.name) == ("press", "pitch")
    assert press.direction == pitch.direction == 1
    assert (press.low, press.high) == styles.press_range
    assert (pitch.low, pitch.high) == styles.pitch_range
    info = {"press": 0.004, "pitch": 0.3}
    assert press.value(np.zeros(3), info) == pytest.approx(0.004)
    assert pitch.value(np.zeros(3), info) == pytest.approx(0.3)
    # Outside the axes the features go on rising, ten times more slowly.
    assert press.value(np.zeros(3), {"press": -0.010, "pitch": 0}) == pytest.approx(-0.001)
    assert pitch.value(np.zeros(3), {"press": 0, "pitch": -0.5}) == pytest.approx(-0.05)
    # [acord]: k1 = 0 at the lightest touch that paints by default; the raw features off.
    anchored, _ = features_for(build_config("acord"))
    assert anchored.low == PRESS_ANCHOR_LOW
    assert anchored.value(np.zeros(3), {"press": -0.0095}) == pytest.approx(
        PRESS_ANCHOR_LOW - 0.001
    )
    raw, _ = features_for(
        build_config("acord", {"acord.soft_clip": False, "acord.press_anchor": False})
    )
    assert raw.low == 0.0 and raw.value(np.zeros(3), {"press": -0.02}) == -0.02


def test_progress_is_action_xy_dot_offset_to_next_waypoint() -> None:
    obs = np.zeros(LAYOUT["progress"].stop)
    obs[LAYOUT["waypoints"]] = [0.01, 0.0, 0.02, 0.0]  # next waypoint ahead in +x
    toward = np.array([1.0, 0.0, 0.0, 0.0])
    assert painting_progress(obs, toward, obs, {}) > 0
    assert painting_progress(obs, -toward, obs, {}) < 0
    assert painting_progress(obs, np.array([0.0, 1.0, 1.0, 1.0]), obs, {}) < 0
    # Creeping toward it is no progress: at least 30 % of full speed is needed.
    assert painting_progress(obs, 0.2 * toward, obs, {}) < 0
    assert painting_progress(obs, 0.4 * toward, obs, {}) > 0
    assert painting_failure(obs, -100.0, True, False, {"failure": "workspace"})
    assert not painting_failure(obs, -0.01, True, False, {"failure": None})
    # Under paper "progress" is painting: pressed past the threshold, whatever the x-y action.
    paper = progress_for(build_config("acord"))
    assert float(paper(obs, np.zeros(4), obs, {"press": 0.002})) > 0
    assert float(paper(obs, np.ones(4), obs, {"press": 0.0001})) <= 0


def test_paint_progress_and_the_heading_cone_narrow_what_counts_as_progress() -> None:
    obs = np.zeros(LAYOUT["progress"].stop, dtype=np.float32)
    obs[LAYOUT["waypoints"].start] = 0.01  # the next waypoint is 1 cm along +x
    toward = np.array([1.0, 0.0, 0.0, 0.0])
    heading = progress_for(build_config("acord", OPEN))
    painting = progress_for(build_config("acord", {**OPEN, "reward.paint_progress": True}))
    for press, expected in ((0.002, True), (-0.003, False), (0.0001, False)):
        info = {"press": press}
        assert float(heading(obs, toward, obs, info)) > 0
        assert (float(painting(obs, toward, obs, info)) > 0) == expected
    # 0.5 toward the waypoint and 0.5 sideways (45 deg off) passes the plain heading term but
    # not a cone of arccos(0.95) = 18 deg.
    info = {"press": 0.002}
    sideways = np.array([0.5, 0.5, 0.0, 0.0])
    coned = progress_for(build_config("acord", {**OPEN, "reward.heading_cos": 0.95}))
    assert float(heading(obs, sideways, obs, info)) > 0
    assert float(coned(obs, sideways, obs, info)) <= 0
    assert float(coned(obs, 0.5 * toward, obs, info)) > 0
    for bad in ({"reward.paint_progress": True}, {"reward.heading_cos": 0.9}):
        with pytest.raises(ConfigFileError, match="needs a protocol whose controller"):
            build_config("acord", bad)


def test_scaled_env_matches_the_scale_and_keeps_info() -> None:
    env = make_painting_env("heart")
    raw = PaintingEnv("heart", paint=False)
    try:
        assert isinstance(env, ScaledObservation)
        obs, info = env.reset(seed=3)
        raw_obs, _ = raw.reset(seed=3)
        np.testing.assert_allclose(obs, raw_obs * observation_scale(), rtol=1e-5, atol=1e-6)
        assert "press" in info and env.observation_space.contains(obs)
    finally:
        env.close()
        raw.close()


def _toward(obs: np.ndarray) -> np.ndarray:
    rel = np.asarray(obs)[LAYOUT["waypoints"]][:2].astype(float)
    return np.concatenate([rel / np.linalg.norm(rel), [0.0, 0.0]]).astype(np.float32)


def test_style_reward_follows_eq2_terms_and_prices_the_hold_band() -> None:
    press, pitch = HOLD_TOLERANCE
    assert hold_excess(np.array([press / 2, -pitch / 2])) == 0.0  # within half the band
    assert hold_excess(np.array([press, 0.0])) == pytest.approx(1.0)
    assert hold_excess(np.array([0.75 * press, 0.0])) == pytest.approx(0.5)
    assert hold_excess(np.array([-3 * press, 9 * pitch])) == pytest.approx(2.0)  # bounded
    style = load_styles().get("heavy-tilted")
    open_ = build_config("library", OPEN)
    plain = StyleRewardWrapper(make_training_env(open_, evaluation=True), style, open_)
    held_config = build_config("library", {**OPEN, "reward.hold_penalty": 3.0})
    held = StyleRewardWrapper(make_training_env(held_config, evaluation=True), style, held_config)
    try:
        obs, _ = plain.reset(seed=0)
        held.reset(seed=0)
        _, r_plain, *_, info = plain.step(_toward(obs))
        _, r_held, *_ = held.step(_toward(obs))
        assert r_plain == pytest.approx(
            -PAINTING_REWARD_KWARGS["discriminator_scale"]
            * math.log(info["style_error"] + PAINTING_REWARD_KWARGS["log_eps"])
        )
        excess = hold_excess(np.array([info["press"], info["pitch"]]) - style.as_array())
        assert excess > 0  # the episode starts far from the heaviest, tilted preset
        assert float(r_plain) - float(r_held) == pytest.approx(3.0 * excess)
        _, r_back, *_ = plain.step(-_toward(obs))
        assert r_back == -PAINTING_REWARD_KWARGS["progress_penalty"]
    finally:
        plain.close()
        held.close()
    with pytest.raises(ConfigFileError, match="reward.hold_penalty.*0 or more"):
        build_config("library", {"reward.hold_penalty": -1.0})
    with pytest.raises(ConfigFileError, match="style-library term"):
        build_config("acord", {"reward.hold_penalty": 1.0})


def test_acord_smoke_training_writes_a_loadable_policy_and_resumes(
    tmp_path: Path, tiny_sac: dict, tiny_eval: dict
) -> None:
    out = tmp_path / "acord"
    tiny = {
        "progress_bar": False,
        "sac_kwargs": tiny_sac,
        "eval_kwargs": tiny_eval,
        "discriminator_kwargs": {"hidden_sizes": (8, 8)},
    }
    config = build_config("acord", seed=1, steps=300)
    manifest = train_painting_acord(config, out, ship_to=tmp_path / "shipped" / "acord", **tiny)
    actor = load_policy(manifest)
    data = json.loads(manifest.read_text(encoding="utf-8"))
    assert data["training"]["steps"] == 300 and data["training"]["seed"] == 1
    assert data["extra"]["observation_scale"] == pytest.approx(observation_scale().tolist())
    assert data["extra"]["config"] == config.resolved()
    assert [f["name"] for f in data["behavior"]["features"]] == ["press", "pitch"]
    scores = data["evaluation"]["scores"]
    assert 0.0 <= scores["completion"] <= 1.0 and scores["completion_episodes"] == 4
    assert actor.obs_dim == observation_scale().size + 2
    assert load_discriminators(manifest).n_features == 2
    action = actor.act(np.zeros(actor.obs_dim, np.float32))
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)  # paper: height, pitch rates
    # Refuses to overwrite a run, continues it with resume.
    with pytest.raises(CheckpointError, match="resume"):
        train_painting_acord(config, out, steps=400, **tiny)
    resumed = train_painting_acord(config, out, steps=400, resume=True, **tiny)
    training = json.loads(resumed.read_text(encoding="utf-8"))["training"]
    assert training["steps"] == 400 and len(training["phases"]) == 1
    # Another configuration on a resume: refused unless it is asked to fine-tune.
    other = build_config("acord", {"acord.anchor_weight": 0.0}, seed=1, steps=500)
    with pytest.raises(CheckpointError, match=r"acord.*--fine-tune"):
        train_painting_acord(other, out, resume=True, **tiny)
    tuned = train_painting_acord(other, out, resume=True, fine_tune=True, **tiny)
    phases = json.loads(tuned.read_text(encoding="utf-8"))["training"]["phases"]
    assert [(p["from_step"], p["to_step"]) for p in phases] == [(0, 400), (400, 500)]
    assert [p["training_options"]["acord"]["anchor_weight"] for p in phases] == [1.0, 0.0]


def test_a_configurations_phases_train_in_one_run_each_recorded(
    tmp_path: Path, tiny_sac: dict, tiny_eval: dict
) -> None:
    # [[phases]]: from its from_step the run trains with the phase's settings merged in, as
    # a fine-tune of the steps before; the manifest records both phases and the whole
    # configuration, and serves the last phase's head.
    config = build_config(
        "acord",
        {
            **OPEN,
            "phases": [
                {"from_step": 200, "set": {"head": {"corner_hold": True, "settle_first": True}}}
            ],
        },
        steps=300,
    )
    manifest = train_painting_acord(
        config,
        tmp_path / "r",
        progress_bar=False,
        sac_kwargs=tiny_sac,
        eval_kwargs=tiny_eval,
        discriminator_kwargs={"hidden_sizes": (8, 8)},
    )
    data = json.loads(manifest.read_text(encoding="utf-8"))
    phases = data["training"]["phases"]
    assert [(p["from_step"], p["to_step"]) for p in phases] == [(0, 200), (200, 300)]
    assert [p["training_options"]["head"]["corner_hold"] for p in phases] == [False, True]
    assert data["extra"]["config"] == config.resolved()
    assert data["extra"]["corner_hold"] is True and data["extra"]["settle_first"] is True
    # A shorter --steps leaves the phases past it out.
    short = train_painting_acord(
        config,
        tmp_path / "s",
        steps=150,
        progress_bar=False,
        sac_kwargs=tiny_sac,
        eval_kwargs=tiny_eval,
        discriminator_kwargs={"hidden_sizes": (8, 8)},
    )
    data = json.loads(short.read_text(encoding="utf-8"))
    assert len(data["training"]["phases"]) == 1 and "corner_hold" not in data["extra"]
    assert data["extra"]["config"]["steps"] == 150


def test_library_smoke_training_writes_a_loadable_policy(tmp_path: Path, tiny_sac: dict) -> None:
    manifest = train_library_policy(
        "heavy-tilted",
        build_config("library", seed=2),
        tmp_path / "lib",
        steps=300,
        eval_freq=0,
        eval_episodes=1,
        progress_bar=False,
        sac_kwargs=tiny_sac,
        ship_to=tmp_path / "shipped",
    )
    # The default protocol is paper: shipped as library-paper-<style>.
    assert manifest == tmp_path / "shipped" / "library-paper-heavy-tilted.json"
    actor = load_policy(manifest)
    data = actor.manifest
    assert data["extra"]["style"] == "heavy-tilted"
    assert data["extra"]["protocol"] == "paper"
    assert data["extra"]["config"]["task"]["protocol"] == "paper"
    assert {"press_error_m", "pitch_error_rad", "within_0.5mm_2deg"} <= set(
        data["evaluation"]["scores"]
    )
    assert data["training"]["steps"] == 300 and data["training"]["seed"] == 2
    assert {"completion", "style_error"} <= set(data["evaluation"]["scores"])
    assert actor.obs_dim == observation_scale().size


def test_library_training_resumes_through_the_one_checkpoint_scheme(
    tmp_path: Path, tiny_sac: dict
) -> None:
    config = build_config("library", seed=2)
    run: dict[str, Any] = dict(
        eval_freq=0, eval_episodes=1, progress_bar=False, sac_kwargs=tiny_sac
    )
    out = tmp_path / "lib"
    train_library_policy("heavy-tilted", config, out, steps=300, checkpoint_every=150, **run)
    state = json.loads(
        (out / "heavy-tilted" / "checkpoint" / "state.json").read_text(encoding="utf-8")
    )
    assert state["kind"] == "acord-bench/training-checkpoint"
    assert state["fingerprint"]["style"] == "heavy-tilted" and state["num_timesteps"] == 300
    with pytest.raises(CheckpointError, match="resume"):
        train_library_policy("heavy-tilted", config, out, steps=400, **run)
    manifest = train_library_policy("heavy-tilted", config, out, steps=400, resume=True, **run)
    data = json.loads(manifest.read_text(encoding="utf-8"))
    assert data["training"]["steps"] == 400
    assert [e["timesteps"] for e in data["evaluation"]["scores"]["history"]] == [300, 400]
    assert data["evaluation"]["scores"]["episodes"] == 1
    # Resumed at the steps already done, it re-evaluates on more shapes without training.
    manifest = train_library_policy(
        "heavy-tilted", config, out, steps=400, resume=True, **{**run, "eval_episodes": 2}
    )
    data = json.loads(manifest.read_text(encoding="utf-8"))
    assert data["training"]["steps"] == 400 and data["evaluation"]["scores"]["episodes"] == 2
    [phase] = data["training"]["phases"]  # resumes with the run's configuration: one phase
    assert (phase["from_step"], phase["to_step"]) == (0, 400)
    # Another configuration on a resume needs fine_tune, and is a phase of its own.
    smoother = build_config("library", {"reward.smoothness": 0.5}, seed=2)
    with pytest.raises(CheckpointError, match=r"smoothness.*--fine-tune"):
        train_library_policy("heavy-tilted", smoother, out, steps=500, resume=True, **run)
    manifest = train_library_policy(
        "heavy-tilted",
        smoother,
        out,
        steps=500,
        resume=True,
        fine_tune=True,
        command="second",
        **run,
    )
    first, second = json.loads(manifest.read_text(encoding="utf-8"))["training"]["phases"]
    assert (first["to_step"], second["from_step"], second["to_step"]) == (400, 400, 500)
    assert second["training_options"]["reward"]["smoothness"] == 0.5
    assert second["command"] == "second"


def test_the_action_rate_penalty_covers_the_configured_axes() -> None:
    from acord_bench.policies.acord_reward import AcordReward
    from acord_bench.policies.acord_wrapper import INFO_KEY, BehaviorParameterWrapper

    cases = (
        (build_config("acord", OPEN), [0.0, 0.0], (2, 3)),
        (build_config("acord"), [], (0, 1)),  # paper: (height rate, pitch rate) only
        (build_config("acord", {**OPEN, "reward.smooth_axes": "xy"}), None, (0, 1)),
        (build_config("acord", {**OPEN, "reward.smooth_axes": "all"}), None, (0, 1, 2, 3)),
    )
    for config, pad, axes in cases:
        assert config.smooth_axes == axes
        if pad is None:
            continue
        env = BehaviorParameterWrapper(
            make_training_env(config),
            features_for(config),
            progress_for(config),
            smoothness=0.5,
            smooth_axes=config.smooth_axes,
            shaping_penalty=shaping_penalty,
        )
        try:
            assert env.action_space.shape == (len(pad) + 2,)
            env.reset(seed=0)
            *_, info = env.step(np.array([*pad, 1.0, -1.0]))
            assert info[INFO_KEY]["penalty"] == pytest.approx(0.5)  # from a_{-1} = 0
            if pad:
                *_, info = env.step(np.array([1.0, 1.0, 1.0, -1.0]))  # x-y changes are free
                assert info[INFO_KEY]["penalty"] == pytest.approx(0.0)
            *_, info = env.step(np.array([*pad, -1.0, 1.0]))
            assert info[INFO_KEY]["penalty"] == pytest.approx(1.0)
        finally:
            env.close()
    with pytest.raises(ConfigFileError, match="reward.smooth_axes"):
        build_config("acord", {"reward.smooth_axes": "xy"})  # paper: the env moves x-y
    reward = AcordReward(progress_penalty=5.0, log_eps=0.05)
    args = (
        torch.tensor([[0.5, 0.5]]),
        torch.tensor([[0.5, 0.5]]),
        torch.tensor([False]),
        torch.tensor([0.0]),
        torch.tensor([1.0]),
    )
    plain = reward.compute(*args)
    assert reward.compute(*args, penalty=torch.tensor([0.3])) == pytest.approx(plain - 0.3)


@pytest.mark.parametrize("protocol", ["paper", "open"])
def test_workspace_guard_turns_a_workspace_failure_into_a_penalised_clipped_step(
    protocol: str,
) -> None:
    # Driving the brush straight down ends an unguarded training episode on the press limit;
    # behind the guard the tip stops just inside the limit, every clipped step is priced, and
    # no step fails. The evaluation env is never guarded.
    from acord_bench.policies.acord_wrapper import INFO_KEY, BehaviorParameterWrapper
    from acord_bench.scenarios.world import HEIGHT_RANGE

    for guard in (False, True):
        config = build_config(
            "acord", {"task.protocol": protocol, "shaping": [_guard()] if guard else []}
        )
        env = BehaviorParameterWrapper(
            make_training_env(config),
            features_for(config),
            progress_for(config),
            is_failure=painting_failure,
            shaping_penalty=shaping_penalty,
        )
        shape = env.action_space.shape
        assert shape is not None
        down = np.zeros(shape, dtype=np.float32)
        down[-2] = -1.0  # full speed down: the height rate is the second-last entry
        try:
            env.reset(seed=0)
            infos = []
            for _ in range(40):
                *_, terminated, truncated, info = env.step(down)
                infos.append(info)
                if terminated or truncated:
                    break
        finally:
            env.close()
        failures = [i["failure"] for i in infos if i["failure"] is not None]
        if not guard:
            assert failures == ["workspace"]
            continue
        assert failures == [] and len(infos) == 40
        assert -infos[-1]["press"] > HEIGHT_RANGE[0]  # held inside the limit
        penalties = [i[INFO_KEY]["penalty"] for i in infos]
        assert penalties[0] == 0.0 and penalties[-1] == GUARD_PENALTY
        evaluation = make_training_env(config, evaluation=True)
        try:
            assert evaluation.get_wrapper_attr("guard") is None
        finally:
            evaluation.close()


def test_path_end_is_time_limit_truncates_the_paper_paths_end() -> None:
    # Under paper the env decides when the path ends: with the shaping step the end truncates
    # (SAC bootstraps through it) instead of terminating; under open it is refused.
    ends = {}
    for flag in (False, True):
        config = build_config(
            "acord", {"shaping": [{"kind": "path_end_is_time_limit"}] if flag else []}
        )
        env = make_training_env(config)
        terminated = truncated = False
        info: dict[str, Any] = {}
        try:
            env.reset(seed=0)
            for _ in range(1000):
                *_, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
                if terminated or truncated:
                    break
        finally:
            env.close()
        assert info["failure"] is None and info["progress"] > 0.99
        ends[flag] = (terminated, truncated)
    assert ends == {False: (True, False), True: (False, True)}
    with pytest.raises(ConfigFileError, match=r"shaping\[0\]\.kind.*env moves x-y"):
        build_config("acord", {**OPEN, "shaping": [{"kind": "path_end_is_time_limit"}]})


def _applied(
    config: object, action: list[float], evaluation: bool = False, steps: int = 1
) -> list[np.ndarray]:
    env = make_training_env(config, evaluation=evaluation)  # type: ignore[arg-type]
    try:
        env.reset(seed=0)
        out = []
        for _ in range(steps):
            env.step(np.asarray(action, dtype=np.float32))
            out.append(np.asarray(_painting(env).previous_action, dtype=float).copy())
        return out
    finally:
        env.close()


def test_the_head_filters_caps_and_frames_the_command_in_training_and_evaluation() -> None:
    # head.action_filter 0.8: a full reversal moves the applied command a fifth of the way;
    # filter_axes xy leaves press and pitch unfiltered; speed_cap 0.5 scales a diagonal to
    # half of full speed before the filter. Part of the policy: evaluation applies them too,
    # and the manifest records them.
    filtered = build_config("acord", {**OPEN, "head.action_filter": 0.8})
    env = make_training_env(filtered)
    try:
        env.reset(seed=0)
        applied = []
        for sign in (1.0, 1.0, -1.0):
            env.step(np.array([sign, 0.0, 0.0, 0.0], dtype=np.float32))
            applied.append(float(_painting(env).previous_action[0]))
    finally:
        env.close()
    assert np.allclose(applied, [0.2, 0.36, 0.088], atol=1e-6)
    xy = build_config("acord", {**OPEN, "head.action_filter": 0.5, "head.filter_axes": "xy"})
    capped = build_config("acord", {**OPEN, "head.action_filter": 0.5, "head.speed_cap": 0.5})
    for evaluation in (False, True):
        assert np.allclose(
            _applied(xy, [0.6, 0.0, 0.8, -0.6], evaluation)[0], [0.3, 0.0, 0.8, -0.6], atol=1e-6
        )
        diagonal = 0.5 / np.sqrt(2)
        assert np.allclose(
            _applied(capped, [1.0, 1.0, 0.4, 0.0], evaluation)[0],
            0.5 * np.array([diagonal, diagonal, 0.4, 0.0]),
            atol=1e-6,
        )
    assert policy_extra(filtered)["action_filter"] == 0.8
    assert policy_extra(xy)["action_filter_axes"] == [0, 1]
    assert policy_extra(capped)["speed_cap"] == 0.5
    plain = policy_extra(build_config("acord", OPEN))
    assert not {"action_filter", "action_filter_axes", "speed_cap"} & set(plain)
    for bad, field in (
        ({"head.action_filter": 1.0}, "head.action_filter"),
        ({"head.speed_cap": 0.2}, "head.speed_cap"),  # under h's 0.3
        ({"head.filter_axes": "xy"}, "head.filter_axes"),
    ):  # no filter
        with pytest.raises(ConfigFileError, match=field):
            build_config("acord", {**OPEN, **bad})
    with pytest.raises(ConfigFileError, match="head.speed_cap"):
        build_config("acord", {"head.speed_cap": 0.5})  # paper


def test_waypoint_frame_reads_the_x_y_action_along_and_across_the_line_to_the_waypoint() -> None:
    # head.action_frame waypoint: the env applies the policy's (along, across) turned into
    # world x-y, so a constant (1, 0) heads at each next waypoint in turn and traces the
    # shape; h of Eq. 2 reads the same turned command.
    framed = build_config("acord", {**OPEN, "head.speed_cap": 0.5, "head.action_frame": "waypoint"})
    assert policy_extra(framed)["action_frame"] == "waypoint"
    for evaluation in (False, True):
        env = make_training_env(framed, evaluation=evaluation)
        try:
            obs, _ = env.reset(seed=3)
            for _ in range(120):
                rel = np.asarray(obs, dtype=float)[LAYOUT["waypoints"]][:2]
                obs, _, terminated, truncated, _ = env.step(
                    np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32)
                )
                applied = np.asarray(_painting(env).previous_action[:2], dtype=float)
                assert np.hypot(*applied) == pytest.approx(0.5, abs=1e-5)
                assert applied @ rel / np.linalg.norm(rel) == pytest.approx(0.5, abs=1e-5)
                if terminated or truncated:
                    break
            base = _painting(env)
            assert base.waypoint_index > 20 and base.reached[: base.waypoint_index].all()
        finally:
            env.close()
    h = progress_for(framed)
    obs = np.zeros(LAYOUT["progress"].stop, dtype=np.float32)
    obs[LAYOUT["waypoints"]] = [0.0, 0.02, 0.03, 0.02]
    info = {"press": 0.001}
    assert float(h(obs, np.array([0.8, 0.0, 0, 0]), obs, info)) == pytest.approx(0.5)
    assert float(h(obs, np.array([0.0, 0.8, 0, 0]), obs, info)) == pytest.approx(-0.3)
    with pytest.raises(ConfigFileError, match="head.action_frame"):
        build_config("acord", {"head.action_frame": "waypoint"})
    with pytest.raises(ConfigFileError, match="head.action_frame.*'world' or 'waypoint'"):
        build_config("acord", {**OPEN, "head.action_frame": "polar"})


def test_lateral_penalty_prices_the_applied_command_across_the_line_to_the_waypoint() -> None:
    # lateral_penalty weight 2: a step costs 2 x the speed (share of full) of the command the
    # env applied, after the cap and filter, across the line from the tip to the waypoint.
    config = build_config(
        "acord",
        {
            **OPEN,
            "head.speed_cap": 0.5,
            "head.action_filter": 0.5,
            "shaping": [{"kind": "lateral_penalty", "weight": 2.0}],
        },
    )

    def charged(turn_deg: float, evaluation: bool = False) -> tuple[float, float]:
        env = make_training_env(config, evaluation=evaluation)
        try:
            obs, _ = env.reset(seed=0)
            d = _toward(obs)[:2].astype(float)
            c, s = np.cos(np.radians(turn_deg)), np.sin(np.radians(turn_deg))
            env.step(np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], 0, 0], np.float32))
            applied = np.asarray(_painting(env).previous_action, dtype=float)[:2]
            return shaping_penalty(env), abs(applied[0] * d[1] - applied[1] * d[0])
        finally:
            env.close()

    on_line, beside = charged(0.0), charged(90.0)
    assert beside[1] > 0.1 and beside[0] == pytest.approx(2.0 * beside[1], abs=1e-6)
    assert on_line[0] == pytest.approx(2.0 * on_line[1], abs=1e-6)
    assert on_line[0] < 0.1 * beside[0]
    assert charged(90.0, evaluation=True)[0] == 0.0  # the benchmark's env, unpriced
    with pytest.raises(ConfigFileError, match=r"shaping\[0\]\.kind"):
        build_config("acord", {"shaping": [{"kind": "lateral_penalty", "weight": 1.0}]})
    with pytest.raises(ConfigFileError, match=r"shaping\[0\]\.weight.*positive"):
        build_config("acord", {**OPEN, "shaping": [{"kind": "lateral_penalty", "weight": -1.0}]})


def test_action_repeat_holds_a_decision_for_n_control_steps_and_sums_what_they_cost() -> None:
    # head.action_repeat 3: one policy step is three control steps of the same output; their
    # rewards and penalties are summed, the observation is the last one's.
    lateral = [{"kind": "lateral_penalty", "weight": 2.0}]
    single = make_training_env(build_config("acord", {**OPEN, "shaping": lateral}))
    held = make_training_env(
        build_config("acord", {**OPEN, "shaping": lateral, "head.action_repeat": 3})
    )
    command = np.array([0.9, 0.9, -1.0, 1.0], dtype=np.float32)
    try:
        obs, _ = single.reset(seed=4)
        held.reset(seed=4)
        rewards, penalties = [], []
        for _ in range(3):
            obs, reward, *_ = single.step(command)
            rewards.append(float(reward))
            penalties.append(shaping_penalty(single))
        held_obs, held_reward, *_ = held.step(command)
        assert np.allclose(held_obs, obs)
        assert held_reward == pytest.approx(sum(rewards))
        assert min(penalties) > 0  # the lateral penalty charged every step of the hold
        assert shaping_penalty(held) == pytest.approx(sum(penalties))
        assert _painting(held).steps == 3
    finally:
        single.close()
        held.close()
    with pytest.raises(ConfigFileError, match="head.action_repeat"):
        build_config("acord", {"head.action_repeat": 9})


def test_miss_pricing_charges_each_waypoint_passed_unreached_and_what_strict_reach_hides() -> None:
    class Scripted(SimpleNamespace):
        def would_pass(self, index: int, tip_xy: object, factor: float) -> bool:
            self.asked.append((index, factor))
            return bool(self.passing)

    # The env's rule moves on: past an unreached waypoint (charged), a reached one (free),
    # two unreached at once (charged twice).
    base = Scripted(
        waypoint_index=0,
        reached=np.zeros(6, dtype=bool),
        passing=False,
        asked=[],
        previous_action=np.zeros(4),
    )
    pricing = StepPricing(miss_penalty=50.0)
    charged = []
    for index, newly in ((1, []), (2, [1]), (4, []), (4, [])):
        before, base.waypoint_index = base.waypoint_index, index
        base.reached[newly] = True
        charged.append(pricing.price(base, np.zeros(24), before, False, {}))
    assert [t.missed for t in charged] == [1, 0, 2, 0]
    assert [t.miss for t in charged] == [50.0, 0.0, 100.0, 0.0]
    # Strict reach never passes one unreached: the step on which the benchmark's rule would
    # have is priced, once per waypoint, and the waypoint stays the target.
    base = Scripted(
        waypoint_index=0,
        reached=np.zeros(3, dtype=bool),
        passing=False,
        asked=[],
        previous_action=np.zeros(4),
    )
    pricing = StepPricing(miss_penalty=50.0, scored_pass_factor=2.5)
    missed = []
    for index, newly, passing in (
        (0, [], False),
        (0, [], True),
        (0, [], True),
        (1, [0], False),
        (1, [], True),
    ):
        before, base.waypoint_index, base.passing = base.waypoint_index, index, passing
        base.reached[newly] = True
        missed.append(
            pricing.price(base, np.zeros(24), before, False, {"tip_xy": np.zeros(2)}).missed
        )
    assert missed == [0, 1, 0, 0, 1] and {f for _, f in base.asked} == {2.5}
    env = PaintingEnv("heart", paint=False, pass_radius_factor=1.0)
    try:
        env.reset(seed=0)
        a, b = env.waypoints[1], env.waypoints[2]
        along = (b - a) / np.linalg.norm(b - a)
        side = np.array([-along[1], along[0]])
        assert env.would_pass(1, a + 0.006 * side + 0.001 * along, 2.5)  # wide, and past
        assert not env.would_pass(1, a + 0.006 * side + 0.001 * along, 1.0)
        assert not env.would_pass(1, a + 0.006 * side - 0.003 * along, 2.5)  # not yet past
    finally:
        env.close()
    strict = build_config(
        "library",
        {**OPEN, "task.strict_reach": True, "shaping": [{"kind": "miss_penalty", "penalty": 15.0}]},
    )
    for evaluation, factor, pricing_factor in ((False, 1.0, 2.5), (True, 2.5, None)):
        env = make_training_env(strict, evaluation=evaluation)
        try:
            assert _painting(env).pass_radius_factor == factor  # evaluation keeps the rule
            priced = env.get_wrapper_attr("pricing")
            assert priced.scored_pass_factor == pricing_factor
            assert priced.miss_penalty == (None if evaluation else 15.0)
        finally:
            env.close()
    with pytest.raises(ConfigFileError, match="task.strict_reach"):
        build_config("library", {"task.strict_reach": True})


def test_failure_scale_prices_every_failure_in_both_learners(
    tiny_sac: dict, tiny_eval: dict
) -> None:
    # reward.failure_scale 25: a workspace failure costs 2500 in ACORD's Eq. 2 and in the
    # style library's reward.
    acord = make_painting_acord(
        build_config("acord", {**OPEN, "reward.failure_scale": 25.0}),
        sac_kwargs=tiny_sac,
        eval_kwargs=tiny_eval,
    )
    try:
        assert acord.reward.failure_scale == 25.0
    finally:
        acord.close()
    env = _library_env(
        load_styles().presets[0], build_config("library", {**OPEN, "reward.failure_scale": 25.0})
    )
    shaped, info = 0.0, {}
    try:
        env.reset(seed=0)
        for _ in range(200):
            _, shaped, terminated, _, info = env.step(np.array([0.0, 0.0, 1.0, 0.0], np.float32))
            if terminated:
                break
        assert info["failure"] == "workspace" and shaped == pytest.approx(-2500.0)
    finally:
        env.close()
    with pytest.raises(ConfigFileError, match="reward.failure_scale.*positive"):
        build_config("acord", {"reward.failure_scale": 0.0})


def test_tracing_rules_are_part_of_the_policy_in_training_and_in_the_controllers(
    tmp_path: Path, tiny_sac: dict, tiny_eval: dict
) -> None:
    # head.corner_hold and settle_first: the training env and its evaluation twin apply no
    # x-y before the brush touches the paper, the manifest records the rules and the
    # controller serves them; under paper they are refused.
    from acord_bench.controllers.acord import AcordController
    from acord_bench.controllers.base import TaskInfo

    config = build_config(
        "acord",
        {**OPEN, "head.corner_hold": True, "head.settle_first": True, "head.corner_turns": "path"},
        steps=150,
    )
    extra = policy_extra(config)
    assert (extra["corner_hold"], extra["settle_first"], extra["corner_turns"]) == (
        True,
        True,
        "path",
    )
    for evaluation in (False, True):
        env = make_training_env(config, evaluation=evaluation)
        try:
            assert isinstance(env, gym.Wrapper) and isinstance(env.env, TrainingHead)
            obs, _ = env.reset(seed=4)
            moved = False
            for _ in range(40):
                tip_z = float(obs[LAYOUT["tip_position"]][2])
                down = -0.5 if tip_z > -0.2 else 0.0  # (scaled: 2 mm into the paper)
                rel = np.asarray(obs[LAYOUT["waypoints"]][:2], dtype=float)
                toward = 0.4 * rel / max(float(np.linalg.norm(rel)), 1e-9)
                obs, _, terminated, truncated, info = env.step(
                    np.array([*toward, down, 0.0], dtype=np.float32)
                )
                applied = np.asarray(_painting(env).previous_action[:2], dtype=float)
                if tip_z > 0.0:
                    assert np.allclose(applied, 0.0)
                else:
                    moved = moved or bool(np.abs(applied).max() > 0.0)
                assert not (terminated or truncated), info.get("failure")
            assert moved
        finally:
            env.close()
    with pytest.raises(ConfigFileError, match="head.corner_hold"):
        build_config("acord", {"head.corner_hold": True})
    with pytest.raises(ConfigFileError, match="head.corner_turns.*corner_hold"):
        build_config("acord", {**OPEN, "head.corner_turns": "path"})
    manifest = train_painting_acord(
        config,
        tmp_path / "r",
        progress_bar=False,
        sac_kwargs=tiny_sac,
        eval_kwargs=tiny_eval,
        discriminator_kwargs={"hidden_sizes": (8, 8)},
    )
    assert json.loads(manifest.read_text(encoding="utf-8"))["extra"]["corner_turns"] == "path"
    controller = AcordController(policy=manifest)
    env = PaintingEnv("heart")
    try:
        obs, _ = env.reset(seed=0)
        controller.reset(TaskInfo.from_env(env), seed=0)
        assert float(obs[LAYOUT["tip_position"]][2]) > 0.0
        assert np.allclose(controller.act(obs, np.array([0.5, 0.5]))[:2], 0.0)
    finally:
        env.close()


def test_library_from_run_takes_the_runs_styles_and_the_shipped_rest(tmp_path: Path) -> None:
    from acord_bench.controllers.library import StyleLibraryController

    # A run that trained one style, told apart from the shipped policy by its command.
    donor = shipped_policy_path(library_policy_name("heavy-tilted")).with_suffix(".json")
    run = tmp_path / "run"
    trained = copy_policy(donor, run / "heavy-tilted" / "policy")
    manifest = json.loads(trained.read_text(encoding="utf-8"))
    manifest["training"]["command"] = "acord-bench train library --style heavy-tilted"
    trained.write_text(json.dumps(manifest), encoding="utf-8")
    shipped = library_from_run(run, tmp_path / "lib")
    styles = [s.name for s in load_styles().presets]
    assert sorted(shipped) == sorted(set(styles) - {"heavy-tilted"})
    taken = json.loads((tmp_path / "lib" / "library-heavy-tilted.json").read_text(encoding="utf-8"))
    assert taken["training"]["command"] == manifest["training"]["command"]
    assert [m.name for m in StyleLibraryController(tmp_path / "lib").menu()] == styles
    with pytest.raises(FileNotFoundError, match="train library"):
        library_from_run(tmp_path / "nowhere", tmp_path / "lib")


def test_the_acord_gate_refuses_a_policy_that_does_not_finish_whole_shapes() -> None:
    shipped = json.loads(
        shipped_policy_path("acord").with_suffix(".json").read_text(encoding="utf-8")
    )
    assert acord_gate(shipped) == []  # the shipped open ACORD finishes its shapes
    # A manifest written before completion was measured is not held to it.
    before = json.loads(json.dumps(shipped))
    del before["evaluation"]["scores"]["completion"]
    assert acord_gate(before) == []
    stalled = json.loads(json.dumps(shipped))
    stalled["evaluation"]["scores"]["completion"] = 0.0
    assert any("whole shapes finished 0.00" in p for p in acord_gate(stalled))


def test_steps_to_reach_is_the_rate_limited_time_to_the_band() -> None:
    # 0.5 rad/s at 20 Hz is 0.025 rad a step; 0.3 rad away with 0.05 tolerance: 10 steps.
    assert steps_to_reach((0.005, 0.3), (0.005, 0.0), (0.0005, 0.05), (0.02, 0.5), 0.05) == 10
    assert steps_to_reach((0.005, 0.01), (0.005, 0.0), (0.0005, 0.05), (0.02, 0.5), 0.05) == 0
    # the slower axis decides: 8 mm at 1 mm a step, less the 0.5 mm band
    assert steps_to_reach((-0.003, 0.0), (0.005, 0.0), (0.0005, 0.05), (0.02, 0.5), 0.05) == 8


def test_library_held_share_never_judges_steps_the_rate_limits_rule_out() -> None:
    style = load_styles().get("medium-upright")
    env = _library_env(style, build_config("library", OPEN), evaluation=True)
    try:
        windows = {}
        for seed in range(40):
            env.reset(seed=seed)
            press, pitch = env.get_wrapper_attr("start_style")
            windows[seed] = (math.degrees(pitch), hold_from_step(env, style, 20))
    finally:
        env.close()
    for start_deg, hold in windows.values():
        least = math.ceil((start_deg - 2.0) / math.degrees(0.5 * 0.05) - 1e-9)
        assert hold == max(20, least)  # from 40 deg an upright preset is 27 steps away
    assert any(hold > 20 for _, hold in windows.values())
    assert any(hold == 20 for _, hold in windows.values())
