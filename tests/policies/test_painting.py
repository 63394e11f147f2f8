"""The painting ACORD instance and the style library: declarations, rewards, smoke training."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from acord_bench.errors import CheckpointError
from acord_bench.policies.checkpoint import load_discriminators
from acord_bench.policies.painting_acord import train_painting_acord
from acord_bench.policies.painting_task import (
    PAINTING_REWARD_KWARGS,
    ScaledObservation,
    TrainingOptions,
    copy_policy,
    library_from_run,
    make_painting_env,
    painting_failure,
    painting_features,
    painting_progress,
    policy_extra,
    steps_to_reach,
)
from acord_bench.policies.serving import (
    library_policy_name,
    load_policy,
    observation_scale,
    shipped_policy_path,
)
from acord_bench.policies.style_library import (
    HOLD_TOLERANCE,
    StyleRewardWrapper,
    _library_env,
    hold_excess,
    hold_from_step,
    train_library_policy,
)
from acord_bench.scenarios.env import PaintingEnv, observation_layout
from acord_bench.scenarios.styles import load_styles

LAYOUT = observation_layout(2)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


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


def test_style_reward_follows_eq2_terms() -> None:
    style = load_styles().get("medium-upright")
    env = StyleRewardWrapper(make_painting_env("heart"), style)
    try:
        obs, _ = env.reset(seed=0)
        rel = obs[LAYOUT["waypoints"]][:2]
        toward = np.concatenate([rel / np.linalg.norm(rel), [0.0, 0.0]])
        _, reward, *_ , info = env.step(toward)
        expected = -PAINTING_REWARD_KWARGS["discriminator_scale"] * math.log(
            info["style_error"] + PAINTING_REWARD_KWARGS["log_eps"])
        assert reward == pytest.approx(expected)
        _, reward, *_ = env.step(-toward)
        assert reward == -PAINTING_REWARD_KWARGS["progress_penalty"]
    finally:
        env.close()


def test_hold_penalty_prices_the_style_beyond_half_the_band() -> None:
    press, pitch = HOLD_TOLERANCE
    assert hold_excess(np.array([press / 2, -pitch / 2])) == 0.0  # within half the band
    assert hold_excess(np.array([press, 0.0])) == pytest.approx(1.0)
    assert hold_excess(np.array([0.75 * press, 0.0])) == pytest.approx(0.5)
    assert hold_excess(np.array([-3 * press, 9 * pitch])) == pytest.approx(2.0)  # bounded
    style = load_styles().get("heavy-tilted")
    plain = StyleRewardWrapper(make_painting_env("heart"), style)
    held = StyleRewardWrapper(make_painting_env("heart"), style, hold_penalty=3.0)
    try:
        obs, _ = plain.reset(seed=0)
        held.reset(seed=0)
        rel = obs[LAYOUT["waypoints"]][:2]
        toward = np.concatenate([rel / np.linalg.norm(rel), [0.0, 0.0]])
        _, r_plain, *_, info = plain.step(toward)
        _, r_held, *_ = held.step(toward)
        excess = hold_excess(np.array([info["press"], info["pitch"]]) - style.as_array())
        assert excess > 0  # the episode starts far from the heaviest, tilted preset
        assert r_plain - r_held == pytest.approx(3.0 * excess)
    finally:
        plain.close()
        held.close()
    assert "--hold-penalty 2" in " ".join(TrainingOptions(hold_penalty=2.0).cli_args())
    with pytest.raises(ValueError, match="hold_penalty"):
        TrainingOptions(hold_penalty=-1.0)
    from acord_bench.policies.painting_acord import make_painting_acord

    with pytest.raises(ValueError, match="style-library switch"):
        make_painting_acord(options=TrainingOptions(hold_penalty=1.0))


def test_acord_smoke_training_writes_a_loadable_policy_and_resumes(
        tmp_path: Path, tiny_sac: dict, tiny_eval: dict) -> None:
    out = tmp_path / "acord"
    manifest = train_painting_acord(300, seed=1, out_dir=out, progress_bar=False,
                                    sac_kwargs=tiny_sac, eval_kwargs=tiny_eval,
                                    discriminator_kwargs={"hidden_sizes": (8, 8)},
                                    ship_to=tmp_path / "shipped" / "acord")
    actor = load_policy(manifest)
    data = json.loads(manifest.read_text())
    assert data["training"]["steps"] == 300 and data["training"]["seed"] == 1
    assert data["extra"]["observation_scale"] == pytest.approx(observation_scale().tolist())
    assert [f["name"] for f in data["behavior"]["features"]] == ["press", "pitch"]
    scores = data["evaluation"]["scores"]
    assert 0.0 <= scores["completion"] <= 1.0 and scores["completion_episodes"] == 4
    assert actor.obs_dim == observation_scale().size + 2
    assert load_discriminators(manifest).n_features == 2
    action = actor.act(np.zeros(actor.obs_dim, np.float32))
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)  # paper: height, pitch rates
    # Refuses to overwrite a run, continues it with resume.
    with pytest.raises(CheckpointError, match="resume"):
        train_painting_acord(400, seed=1, out_dir=out, progress_bar=False,
                             sac_kwargs=tiny_sac, eval_kwargs=tiny_eval)
    resumed = train_painting_acord(400, seed=1, out_dir=out, resume=True, progress_bar=False,
                                   sac_kwargs=tiny_sac, eval_kwargs=tiny_eval,
                                   discriminator_kwargs={"hidden_sizes": (8, 8)})
    training = json.loads(resumed.read_text())["training"]
    assert training["steps"] == 400 and len(training["phases"]) == 1
    # Other switches on a resume: refused unless it is asked to fine-tune.
    with pytest.raises(CheckpointError, match="--fine-tune"):
        train_painting_acord(500, seed=1, out_dir=out, resume=True, progress_bar=False,
                             sac_kwargs=tiny_sac, eval_kwargs=tiny_eval,
                             discriminator_kwargs={"hidden_sizes": (8, 8)},
                             options=TrainingOptions(anchor_weight=0.0))
    tuned = train_painting_acord(500, seed=1, out_dir=out, resume=True, fine_tune=True,
                                 progress_bar=False, sac_kwargs=tiny_sac, eval_kwargs=tiny_eval,
                                 discriminator_kwargs={"hidden_sizes": (8, 8)},
                                 options=TrainingOptions(anchor_weight=0.0))
    phases = json.loads(tuned.read_text())["training"]["phases"]
    assert [(p["from_step"], p["to_step"]) for p in phases] == [(0, 400), (400, 500)]
    assert [p["training_options"]["anchor_weight"] for p in phases] == [1.0, 0.0]


def test_library_smoke_training_writes_a_loadable_policy(tmp_path: Path, tiny_sac: dict) -> None:
    manifest = train_library_policy("heavy-tilted", 300, seed=2, out_dir=tmp_path / "lib",
                                    eval_freq=0, eval_episodes=1, progress_bar=False,
                                    sac_kwargs=tiny_sac, ship_to=tmp_path / "shipped")
    # The default protocol is paper: shipped as library-paper-<style>.
    assert manifest == tmp_path / "shipped" / "library-paper-heavy-tilted.json"
    actor = load_policy(manifest)
    data = actor.manifest
    assert data["extra"]["style"] == "heavy-tilted"
    assert data["extra"]["protocol"] == "paper"
    assert "--protocol paper" in data["training"]["command"]
    assert {"press_error_m", "pitch_error_rad", "within_0.5mm_2deg"} <= set(
        data["evaluation"]["scores"])
    assert data["training"]["steps"] == 300
    assert {"completion", "style_error"} <= set(data["evaluation"]["scores"])
    assert actor.obs_dim == observation_scale().size


def test_train_parser_has_the_three_commands(tmp_path: Path) -> None:
    import argparse

    from acord_bench.cli.train import add_parser

    parser = argparse.ArgumentParser(prog="acord-bench")
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["train", "acord", "--steps", "10", "--seed", "3",
                              "--out", str(tmp_path), "--resume", "--ship"])
    assert (args.steps, args.seed, args.out, args.resume, args.ship) == (10, 3, tmp_path,
                                                                          True, True)
    args = parser.parse_args(["train", "library", "--style", "light-upright",
                              "--style", "heavy-tilted"])
    assert args.style == ["light-upright", "heavy-tilted"] and not args.resume
    assert args.eval_episodes == 4  # the final evaluation's shapes, which the gate reads
    assert parser.parse_args(["train", "library", "--eval-episodes", "12"]).eval_episodes == 12
    with pytest.raises(SystemExit):
        parser.parse_args(["train", "library", "--eval-episodes", "0"])
    assert parser.parse_args(["train", "walker", "--steps", "5"]).steps == 5
    for args in (parser.parse_args(["train", w]) for w in ("acord", "library", "walker")):
        assert callable(args.func)


def test_library_training_resumes_through_the_one_checkpoint_scheme(
        tmp_path: Path, tiny_sac: dict) -> None:
    run = dict(seed=2, out_dir=tmp_path / "lib", eval_freq=0, eval_episodes=1,
               progress_bar=False, sac_kwargs=tiny_sac)
    train_library_policy("heavy-tilted", 300, checkpoint_every=150, **run)
    state = json.loads((tmp_path / "lib" / "heavy-tilted" / "checkpoint" / "state.json")
                       .read_text())
    assert state["kind"] == "acord-bench/training-checkpoint"
    assert state["fingerprint"]["style"] == "heavy-tilted" and state["num_timesteps"] == 300
    with pytest.raises(CheckpointError, match="resume"):
        train_library_policy("heavy-tilted", 400, **run)
    manifest = train_library_policy("heavy-tilted", 400, resume=True, **run)
    data = json.loads(manifest.read_text())
    assert data["training"]["steps"] == 400
    assert [e["timesteps"] for e in data["evaluation"]["scores"]["history"]] == [300, 400]
    assert data["evaluation"]["scores"]["episodes"] == 1
    # Resumed at the steps already done, it re-evaluates on more shapes without training.
    manifest = train_library_policy("heavy-tilted", 400, resume=True,
                                    **{**run, "eval_episodes": 2})
    data = json.loads(manifest.read_text())
    assert data["training"]["steps"] == 400 and data["evaluation"]["scores"]["episodes"] == 2
    # Resumes with the run's switches are one phase, from its first command.
    [phase] = data["training"]["phases"]
    assert (phase["from_step"], phase["to_step"]) == (0, 400)
    assert "--resume" not in phase["command"]


def test_a_resume_with_other_switches_needs_fine_tune_and_records_both_phases(
        tmp_path: Path, tiny_sac: dict) -> None:
    run = dict(seed=2, out_dir=tmp_path / "lib", eval_freq=0, eval_episodes=1,
               progress_bar=False, sac_kwargs=tiny_sac)
    train_library_policy("light-upright", 200, **run)
    smoother = TrainingOptions(smoothness=0.5)
    with pytest.raises(CheckpointError, match=r"smoothness: 0\.0 -> 0\.5.*--fine-tune"):
        train_library_policy("light-upright", 300, resume=True, options=smoother, **run)
    manifest = train_library_policy("light-upright", 300, resume=True, fine_tune=True,
                                    options=smoother, command="second", **run)
    data = json.loads(manifest.read_text())
    first, second = data["training"]["phases"]
    assert (first["from_step"], first["to_step"], second["from_step"], second["to_step"]) == (
        0, 200, 200, 300)
    assert first["training_options"]["smoothness"] == 0.0
    assert second["training_options"]["smoothness"] == 0.5 and second["command"] == "second"
    # The manifest's top-level switches are the last phase's, which made the final weights.
    assert data["extra"]["training_options"]["smoothness"] == 0.5


# -- protocols and training switches ------------------------------------------------------


def test_training_options_under_paper_and_open() -> None:
    from acord_bench.policies.painting_task import (
        MIN_PROGRESS_SPEED,
        PAPER_MIN_PRESS,
        PRESS_ANCHOR_LOW,
        TrainingOptions,
    )

    paper = TrainingOptions()
    assert paper.protocol == "paper" and not paper.controls_xy
    assert paper.threshold == PAPER_MIN_PRESS
    progress = paper.progress()
    obs = np.zeros(LAYOUT["progress"].stop)
    # Under paper "progress" is painting: pressed past the threshold, whatever the x-y action.
    assert progress(obs, np.zeros(4), obs, {"press": 0.002}) > 0
    assert progress(obs, np.ones(4), obs, {"press": 0.0001}) <= 0
    press, _ = paper.features()
    assert press.low == PRESS_ANCHOR_LOW
    assert press.value(obs, {"press": -0.0095}) == pytest.approx(PRESS_ANCHOR_LOW - 0.001)
    env = paper.env()
    try:
        assert env.unwrapped.reference_speed == pytest.approx(0.04)
    finally:
        env.close()
    open_ = TrainingOptions(protocol="open", anchor_weight=0.0, soft_clip=False,
                            progress_threshold=0.5, smoothness=0.2, press_anchor=False)
    assert open_.controls_xy and open_.threshold == 0.5 != MIN_PROGRESS_SPEED
    raw_press, _ = open_.features()
    assert raw_press.low == 0.0 and raw_press.value(obs, {"press": -0.02}) == -0.02
    record = open_.as_dict()
    assert record["smoothness"] == 0.2 and record["soft_clip"] is False
    assert open_.cli_args() == ["--protocol", "open", "--anchor-weight", "0", "--no-soft-clip",
                                "--progress-threshold", "0.5", "--smoothness", "0.2",
                                "--no-press-anchor"]
    with pytest.raises(Exception, match="protocol"):
        TrainingOptions(protocol="nonesuch")


def test_smoothness_penalty_is_recorded_per_step_and_subtracted() -> None:
    from acord_bench.policies.acord_reward import AcordReward
    from acord_bench.policies.acord_wrapper import INFO_KEY, BehaviorParameterWrapper
    from acord_bench.policies.painting_task import TrainingOptions

    for options, pad in ((TrainingOptions(protocol="open"), [0.0, 0.0]), (TrainingOptions(), [])):
        # Under paper the policy's action is (height rate, pitch rate) only.
        env = BehaviorParameterWrapper(options.env(), options.features(), options.progress(),
                                       smoothness=0.5, smooth_axes=options.smooth_axes)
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
    reward = AcordReward(progress_penalty=5.0, log_eps=0.05)
    args = (torch.tensor([[0.5, 0.5]]), torch.tensor([[0.5, 0.5]]), torch.tensor([False]),
            torch.tensor([0.0]), torch.tensor([1.0]))
    plain = reward.compute(*args)
    assert reward.compute(*args, penalty=torch.tensor([0.3])) == pytest.approx(plain - 0.3)


def test_paper_smoke_training_records_its_switches(
        tmp_path: Path, tiny_sac: dict, tiny_eval: dict) -> None:
    from acord_bench.policies.painting_task import TrainingOptions

    options = TrainingOptions(anchor_weight=0.0, soft_clip=False, smoothness=0.3)
    manifest = train_painting_acord(250, seed=1, out_dir=tmp_path / "a", progress_bar=False,
                                    sac_kwargs=tiny_sac, eval_kwargs=tiny_eval,
                                    discriminator_kwargs={"hidden_sizes": (8, 8)},
                                    options=options)
    data = json.loads(manifest.read_text())
    recorded = data["extra"]["training_options"]
    assert data["extra"]["protocol"] == "paper"
    assert recorded["anchor_weight"] == 0.0 and recorded["smoothness"] == 0.3
    assert recorded["soft_clip"] is False and recorded["protocol_spec"]["xy"] == "reference"
    assert "--no-soft-clip" in data["training"]["command"]
    assert {"command", "seed", "steps", "wall_time_s"} <= set(data["training"])


def test_train_parser_offers_the_frames_the_controllers_serve() -> None:
    # The CLI spells the choices out (it imports no policy module at start-up); a frame added
    # to serving.ACTION_FRAMES must be offered by both trainings.
    import argparse

    from acord_bench.cli.train import add_parser
    from acord_bench.policies.serving import ACTION_FRAMES

    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    for command in ("acord", "library"):
        for frame in ACTION_FRAMES:
            assert parser.parse_args(["train", command, "--action-frame", frame]).action_frame \
                == frame


def test_train_parser_takes_the_protocol_and_reward_switches() -> None:
    import argparse

    from acord_bench.cli.train import _options, add_parser

    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    args = parser.parse_args(["train", "acord"])
    assert args.protocol == "paper" and args.soft_clip and args.smoothness == 0.0
    args = parser.parse_args(["train", "acord", "--protocol", "open", "--anchor-weight", "0",
                              "--no-soft-clip", "--progress-threshold", "0.4",
                              "--smoothness", "0.5"])
    options = _options(args)
    assert (options.protocol, options.anchor_weight, options.soft_clip) == ("open", 0.0, False)
    assert (options.progress_threshold, options.smoothness) == (0.4, 0.5)
    args = parser.parse_args(["train", "library", "--protocol", "paper", "--smoothness", "1"])
    assert _options(args).smoothness == 1.0
    args = parser.parse_args(["train", "library", "--hold-penalty", "2"])
    assert _options(args).hold_penalty == 2.0
    with pytest.raises(SystemExit):  # a library switch: ACORD holds no fixed style
        parser.parse_args(["train", "acord", "--hold-penalty", "2"])


def test_train_command_switches_land_in_the_manifest(tmp_path: Path) -> None:
    # Through the command line itself: each switch must reach the run and its manifest, the
    # ones the ablations vary and those the shipped paper policy was trained with alike.
    from acord_bench.cli import main
    from acord_bench.policies.painting_task import PRESS_ANCHOR_LOW

    runs = {"a": ["--anchor-weight", "0.5", "--soft-clip", "--press-anchor",
                  "--progress-threshold", "0.001", "--smoothness", "0.7",
                  "--ent-coef", "auto_0.1", "--workspace-guard", "--min-slope", "0.5"],
            "b": ["--anchor-weight", "0", "--no-soft-clip", "--no-press-anchor"],
            "c": ["--protocol", "open", "--smoothness", "0.5", "--smooth-xy",
                  "--action-filter", "0.8", "--strict-reach", "--paint-progress",
                  "--lateral-penalty", "3", "--action-repeat", "2",
                  "--action-frame", "waypoint"]}
    for name, switches in runs.items():
        assert main(["train", "acord", "--steps", "150", "--seed", "2", "--no-progress",
                     "--out", str(tmp_path / name), *switches]) == 0
    a, b, c = (json.loads((tmp_path / n / "policy.json").read_text()) for n in runs)
    opts_a, opts_b = (d["extra"]["training_options"] for d in (a, b))
    assert (opts_a["anchor_weight"], opts_a["soft_clip"], opts_a["press_anchor"]) == (
        0.5, True, True)
    assert opts_a["progress_threshold"] == opts_a["progress_threshold_used"] == 0.001
    assert (opts_a["smoothness"], opts_a["ent_coef"]) == (0.7, "auto_0.1")
    assert (opts_b["anchor_weight"], opts_b["soft_clip"], opts_b["press_anchor"]) == (
        0.0, False, False)
    assert opts_b["smoothness"] == 0.0 and opts_b["ent_coef"] is None
    # The switches act on what training ran with, as the manifest's own config records it.
    config_a, config_b = (d["behavior"]["config"] for d in (a, b))
    assert config_a["sac"]["ent_coef"] == "auto_0.1"
    assert config_a["discriminator"]["anchor_weight"] == 0.5
    assert config_b["discriminator"]["anchor_weight"] == 0.0
    assert a["behavior"]["features"][0]["low"] == PRESS_ANCHOR_LOW
    assert b["behavior"]["features"][0]["low"] == 0.0
    opts_c = c["extra"]["training_options"]
    assert c["extra"]["protocol"] == "open" and opts_c["smooth_xy"] is True
    assert opts_c["smooth_axes"] == [0, 1, 2, 3] and opts_a["smooth_axes"] == [0, 1]
    assert opts_a["smooth_xy"] is False
    assert opts_a["workspace_guard"] is True and opts_b["workspace_guard"] is False
    assert config_a["discriminator"]["min_slope"] == 0.5
    assert config_b["discriminator"]["min_slope"] == 0.0
    assert (opts_c["action_filter"], opts_c["strict_reach"], opts_c["paint_progress"]) == (
        0.8, True, True)
    assert c["extra"]["action_filter"] == 0.8 and "action_filter" not in a["extra"]
    assert opts_c["lateral_penalty"] == 3.0 and opts_a["lateral_penalty"] == 0.0
    assert opts_c["action_repeat"] == c["extra"]["action_repeat"] == 2
    assert opts_a["action_repeat"] == 1 and "action_repeat" not in a["extra"]
    assert opts_c["action_frame"] == c["extra"]["action_frame"] == "waypoint"
    assert opts_a["action_frame"] == "world" and "action_frame" not in a["extra"]
    for data, switches in zip((a, b, c), runs.values()):
        assert all(word in data["training"]["command"] for word in switches)


def test_smooth_xy_puts_the_x_y_axes_under_the_action_rate_penalty() -> None:
    from acord_bench.policies.acord_wrapper import INFO_KEY, BehaviorParameterWrapper
    from acord_bench.policies.painting_task import TrainingOptions

    options = TrainingOptions(protocol="open", smoothness=0.5, smooth_xy=True)
    env = BehaviorParameterWrapper(options.env(), options.features(), options.progress(),
                                   smoothness=0.5, smooth_axes=options.smooth_axes)
    try:
        env.reset(seed=0)
        env.step(np.zeros(4))
        *_, info = env.step(np.array([1.0, -1.0, 0.0, 0.0]))  # x-y changes now cost
        assert info[INFO_KEY]["penalty"] == pytest.approx(0.5 * 2.0 / 4)
    finally:
        env.close()
    assert "--smooth-xy" in options.cli_args()
    with pytest.raises(ValueError, match="smooth_xy"):
        TrainingOptions(smooth_xy=True)  # paper: the env moves x-y


@pytest.mark.parametrize("protocol", ["paper", "open"])
def test_workspace_guard_turns_a_workspace_failure_into_a_penalised_clipped_step(
        protocol: str) -> None:
    # Driving the brush straight down ends an unguarded training episode on the press limit;
    # behind the guard the tip stops just inside the limit, every clipped step reports the
    # penalty, and no step fails.
    from acord_bench.policies.acord_wrapper import INFO_KEY, BehaviorParameterWrapper
    from acord_bench.policies.painting_task import GUARD_PENALTY, TrainingOptions
    from acord_bench.scenarios.world import HEIGHT_RANGE

    for guard in (False, True):
        options = TrainingOptions(protocol=protocol, workspace_guard=guard)
        env = BehaviorParameterWrapper(options.env(), options.features(), options.progress(),
                                       is_failure=painting_failure)
        down = np.zeros(env.action_space.shape, dtype=np.float32)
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


def test_path_end_truncates_makes_the_paper_paths_end_a_time_limit() -> None:
    # Under paper the env decides when the path ends: with the switch the end truncates (SAC
    # bootstraps through it) instead of terminating; failures still terminate; under open,
    # where the controller decides, the switch is refused.
    from acord_bench.policies.painting_task import TrainingOptions

    ends = {}
    for flag in (False, True):
        env = TrainingOptions(protocol="paper", path_end_truncates=flag).env()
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
    assert "--path-end-truncates" in TrainingOptions(path_end_truncates=True).cli_args()
    with pytest.raises(ValueError, match="path_end_truncates"):
        TrainingOptions(protocol="open", path_end_truncates=True)


def test_action_filter_low_passes_the_command_the_env_applies() -> None:
    # The env applies beta * (its last command) + (1 - beta) * (the policy's): a full reversal
    # of the policy's output moves the applied command only a fifth of the way at beta 0.8.
    from acord_bench.policies.painting_task import TrainingOptions

    options = TrainingOptions(protocol="open", action_filter=0.8)
    env = options.env()
    try:
        env.reset(seed=0)
        base = env.unwrapped
        applied = []
        for sign in (1.0, 1.0, -1.0):
            env.step(np.array([sign, 0.0, 0.0, 0.0], dtype=np.float32))
            applied.append(float(base.previous_action[0]))
    finally:
        env.close()
    assert np.allclose(applied, [0.2, 0.36, 0.088], atol=1e-6)
    # Part of the policy: the evaluation env filters too, and the manifest records it.
    eval_env = options.eval_env()
    try:
        eval_env.reset(seed=0)
        eval_env.step(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32))
        assert np.isclose(eval_env.unwrapped.previous_action[0], 0.2)
    finally:
        eval_env.close()
    assert policy_extra(options)["action_filter"] == 0.8
    assert "action_filter" not in policy_extra(TrainingOptions())
    assert options.cli_args()[-2:] == ["--action-filter", "0.8"]
    with pytest.raises(ValueError, match="action_filter"):
        TrainingOptions(action_filter=1.0)


def test_xy_only_smoothing_leaves_the_style_axes_unpenalised_and_unfiltered() -> None:
    # --xy-only-smoothing: the action-rate penalty counts x-y changes only, and the filter
    # smooths x-y while a press / pitch command lands at once, in training and evaluation;
    # the manifest names the filtered entries so the controllers filter the same ones.
    from acord_bench.policies.acord_wrapper import INFO_KEY, BehaviorParameterWrapper
    from acord_bench.policies.painting_task import TrainingOptions

    options = TrainingOptions(protocol="open", smoothness=0.5, action_filter=0.5,
                              xy_only_smoothing=True)
    assert options.smooth_axes == (0, 1) and options.filter_axes == (0, 1)
    for make in (options.env, options.eval_env):
        env = make()
        try:
            env.reset(seed=0)
            env.step(np.array([0.6, 0.0, 0.8, -0.6], dtype=np.float32))
            applied = np.asarray(env.unwrapped.previous_action)
            assert np.allclose(applied, [0.3, 0.0, 0.8, -0.6], atol=1e-6)
        finally:
            env.close()
    env = BehaviorParameterWrapper(options.env(), options.features(), options.progress(),
                                   smoothness=0.5, smooth_axes=options.smooth_axes)
    try:
        env.reset(seed=0)
        env.step(np.zeros(4))
        *_, info = env.step(np.array([0.0, 0.0, 1.0, -1.0]))  # style changes cost nothing
        assert info[INFO_KEY]["penalty"] == pytest.approx(0.0)
        *_, info = env.step(np.array([0.4, 0.0, 1.0, -1.0]))
        assert info[INFO_KEY]["penalty"] == pytest.approx(0.5 * 0.4 / 2)
    finally:
        env.close()
    assert policy_extra(options)["action_filter_axes"] == [0, 1]
    assert "action_filter_axes" not in policy_extra(
        TrainingOptions(protocol="open", action_filter=0.5))
    assert options.cli_args()[-1] == "--xy-only-smoothing"
    with pytest.raises(ValueError, match="xy_only_smoothing"):
        TrainingOptions(protocol="paper", smoothness=0.5, xy_only_smoothing=True)
    with pytest.raises(ValueError, match="smoothness or action_filter"):
        TrainingOptions(protocol="open", xy_only_smoothing=True)  # nothing to restrict


def test_speed_cap_bounds_the_x_y_command_before_the_filter() -> None:
    # --speed-cap 0.5: a full diagonal command reaches the env at half of full speed, its
    # direction kept and the style axes untouched; behind a filter, the capped command is
    # what is filtered. Part of the policy: evaluation caps too and the manifest records it.
    from acord_bench.policies.painting_task import TrainingOptions

    options = TrainingOptions(protocol="open", speed_cap=0.5, action_filter=0.5)
    for make in (options.env, options.eval_env):
        env = make()
        try:
            env.reset(seed=0)
            env.step(np.array([1.0, 1.0, 0.4, 0.0], dtype=np.float32))
            applied = np.asarray(env.unwrapped.previous_action)
            assert np.allclose(applied, 0.5 * np.array([0.5 / np.sqrt(2), 0.5 / np.sqrt(2),
                                                        0.4, 0.0]), atol=1e-6)
        finally:
            env.close()
    assert policy_extra(options)["speed_cap"] == 0.5
    assert "speed_cap" not in policy_extra(TrainingOptions(protocol="open"))
    assert options.cli_args()[-4:] == ["--action-filter", "0.5", "--speed-cap", "0.5"]
    with pytest.raises(ValueError, match="speed_cap"):
        TrainingOptions(protocol="open", speed_cap=0.2)  # under h's threshold of 0.3
    with pytest.raises(ValueError, match="speed_cap"):
        TrainingOptions(protocol="paper", speed_cap=0.5)


def _wraps(env: gym.Env, kind: type) -> bool:
    """Whether a wrapper of ``kind`` is anywhere in ``env``'s stack."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, kind):
            return True
        env = env.env
    return False


def _eval_env_wraps(options: TrainingOptions, wrapper_type: type) -> bool:
    """Whether the options' evaluation env has a ``wrapper_type`` anywhere in its stack."""
    env = options.eval_env()
    try:
        return _wraps(env, wrapper_type)
    finally:
        env.close()


def test_lateral_penalty_prices_the_applied_command_across_the_line_to_the_waypoint() -> None:
    # --lateral-penalty 2: a step costs 2 x the speed (share of full) of the command the env
    # applied, after the cap and filter, across the line from the tip to the next waypoint.
    # Pointing at the waypoint costs nothing; pointing beside it costs in proportion.
    from acord_bench.policies.painting_task import LateralPenalty, TrainingOptions

    options = TrainingOptions(protocol="open", lateral_penalty=2.0, speed_cap=0.5,
                              action_filter=0.5)
    assert options.cli_args()[-2:] == ["--lateral-penalty", "2"]

    def charged(turn_deg: float) -> tuple[float, float, float]:
        env = options.env()
        try:
            obs, _ = env.reset(seed=0)
            rel = np.asarray(obs)[LAYOUT["waypoints"]][:2].astype(float)
            d = rel / np.linalg.norm(rel)
            c, s = np.cos(np.radians(turn_deg)), np.sin(np.radians(turn_deg))
            command = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], 0.0, 0.0])
            info = env.step(command.astype(np.float32))[4]
            applied = np.asarray(env.unwrapped.previous_action, dtype=float)[:2]
            across = abs(applied[0] * d[1] - applied[1] * d[0])
            return info["training_penalty"], info["across_speed"], across
        finally:
            env.close()

    on_line, beside = charged(0.0), charged(90.0)
    assert on_line[1] == pytest.approx(on_line[2], abs=1e-6)
    assert beside[1] == pytest.approx(beside[2], abs=1e-6) and beside[1] > 0.1
    assert beside[0] == pytest.approx(2.0 * beside[1], abs=1e-6)
    assert on_line[0] < 0.1 * beside[0]
    assert not _eval_env_wraps(options, LateralPenalty)  # the benchmark's env, unpriced
    with pytest.raises(ValueError, match="lateral_penalty"):
        TrainingOptions(protocol="paper", lateral_penalty=1.0)
    with pytest.raises(ValueError, match="lateral_penalty"):
        TrainingOptions(protocol="open", lateral_penalty=-1.0)


def test_line_offset_is_the_distance_from_the_segment_being_traced() -> None:
    from acord_bench.policies.painting_task import line_offset

    wps = np.array([[0.0, 0.0], [0.01, 0.0], [0.01, 0.01]])
    assert line_offset(np.array([0.005, 0.002]), wps, 1) == pytest.approx(0.002)
    assert line_offset(np.array([-0.003, 0.004]), wps, 1) == pytest.approx(0.005)  # a's end
    assert line_offset(np.array([0.012, 0.005]), wps, 2) == pytest.approx(0.002)
    assert line_offset(np.array([0.012, 0.005]), wps, 3) == pytest.approx(0.002)  # past the end
    assert line_offset(np.array([0.003, 0.004]), wps, 0) == pytest.approx(0.005)


def test_offset_penalty_prices_the_tip_beside_the_shape_in_training_only() -> None:
    # --offset-penalty 3: a step costs 3 x the tip's distance from the shape's line, as a
    # share of the reach tolerance; evaluation is the benchmark's env, unpriced.
    from acord_bench.policies.painting_task import OffsetPenalty, TrainingOptions, line_offset

    options = TrainingOptions(protocol="open", offset_penalty=3.0)
    assert options.cli_args()[-2:] == ["--offset-penalty", "3"]
    env = options.env()
    try:
        env.reset(seed=0)
        for _ in range(5):
            info = env.step(np.array([0.0, 1.0, 0.0, 0.0], dtype=np.float32))[4]
        base = env.unwrapped
        offset = line_offset(np.asarray(info["tip_xy"]), base.waypoints,
                             int(info["waypoint_index"]))
        tolerance = base.scenario.reach_tolerance_mm / 1000.0
        assert info["line_offset"] == pytest.approx(offset) and offset > 0.001
        assert info["training_penalty"] == pytest.approx(3.0 * offset / tolerance)
    finally:
        env.close()
    assert not _eval_env_wraps(options, OffsetPenalty)
    with pytest.raises(ValueError, match="offset_penalty"):
        TrainingOptions(protocol="paper", offset_penalty=1.0)
    with pytest.raises(ValueError, match="offset_penalty"):
        TrainingOptions(protocol="open", offset_penalty=-1.0)


def test_action_repeat_holds_a_decision_for_n_control_steps_and_sums_what_they_cost() -> None:
    # --action-repeat 3: one policy step is three control steps of the same command; their
    # rewards and the training penalties inner wrappers charge are summed, the observation
    # is the last one's; an episode that ends inside a hold ends the step. The evaluation
    # env holds decisions too: the repeat is part of the policy.
    from acord_bench.policies.painting_task import ActionRepeat

    guarded = TrainingOptions(protocol="open", lateral_penalty=2.0)
    repeated = TrainingOptions(protocol="open", lateral_penalty=2.0, action_repeat=3)
    assert repeated.cli_args()[-2:] == ["--action-repeat", "3"]
    command = np.array([0.9, 0.9, -1.0, 1.0], dtype=np.float32)
    single, held = guarded.env(), repeated.env()
    try:
        single.reset(seed=4)
        held.reset(seed=4)
        rewards, penalties = [], []
        for _ in range(3):
            obs, reward, *_, info = single.step(command)
            rewards.append(float(reward))
            penalties.append(float(info.get("training_penalty", 0.0)))
        held_obs, held_reward, *_, held_info = held.step(command)
        assert np.allclose(held_obs, obs)
        assert held_reward == pytest.approx(sum(rewards))
        assert min(penalties) > 0  # the lateral penalty charged every step of the hold
        assert held_info["training_penalty"] == pytest.approx(sum(penalties))
        assert held.unwrapped.steps == 3
    finally:
        single.close()
        held.close()

    class EndsAtStep(gym.Wrapper):
        def __init__(self, env: gym.Env, at: int) -> None:
            super().__init__(env)
            self.at, self.count = at, 0

        def step(self, action):  # type: ignore[no-untyped-def]
            obs, reward, terminated, truncated, info = self.env.step(action)
            self.count += 1
            return obs, reward, terminated or self.count == self.at, truncated, info

    ending = ActionRepeat(EndsAtStep(make_painting_env(), 2), 3)
    try:
        ending.reset(seed=0)
        assert ending.step(np.zeros(4, dtype=np.float32))[2] is True
        assert ending.unwrapped.steps == 2  # the hold stopped where the episode ended
    finally:
        ending.close()
    assert _eval_env_wraps(repeated, ActionRepeat)
    assert "action_repeat" not in policy_extra(guarded)
    assert policy_extra(repeated)["action_repeat"] == 3
    for bad in (0, 9, True):
        with pytest.raises(ValueError, match="action_repeat"):
            TrainingOptions(protocol="open", action_repeat=bad)


def test_waypoint_frame_reads_the_x_y_action_along_and_across_the_line_to_the_waypoint(
) -> None:
    # --action-frame waypoint: the env applies the policy's (along, across) turned into world
    # x-y, so a constant (1, 0) heads at each next waypoint in turn and traces the shape, as
    # the scripted tracer does; h of Eq. 2 reads the same turned command. Training's env and
    # the evaluation env both turn it (part of the policy); paper and unknown frames refused.
    from acord_bench.policies.painting_task import WaypointFrameAction

    framed = TrainingOptions(protocol="open", speed_cap=0.5, action_frame="waypoint")
    assert framed.cli_args()[-2:] == ["--action-frame", "waypoint"]
    assert policy_extra(framed)["action_frame"] == "waypoint"
    assert "action_frame" not in policy_extra(TrainingOptions(protocol="open"))
    for make in (framed.env, framed.eval_env):
        env = make()
        try:
            assert _wraps(env, WaypointFrameAction)
            obs, _ = env.reset(seed=3)
            waypoints = observation_layout(2)["waypoints"]
            for _ in range(120):
                rel = np.asarray(obs, dtype=float)[waypoints][:2]
                obs, _, terminated, truncated, _ = env.step(
                    np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32))
                applied = np.asarray(env.unwrapped.previous_action[:2], dtype=float)
                # Capped to 0.5 and pointing at the waypoint it saw.
                assert np.hypot(*applied) == pytest.approx(0.5, abs=1e-5)
                assert applied @ rel / np.linalg.norm(rel) == pytest.approx(0.5, abs=1e-5)
                if terminated or truncated:
                    break
            base = env.unwrapped
            assert base.waypoint_index > 20 and base.reached[:base.waypoint_index].all()
        finally:
            env.close()
    # h: across the line earns nothing toward the waypoint; along it earns its speed.
    h = framed.progress()
    obs = np.zeros(observation_layout(2)["progress"].stop, dtype=np.float32)
    obs[observation_layout(2)["waypoints"]] = [0.0, 0.02, 0.03, 0.02]
    info = {"press": 0.001}
    assert float(h(obs, np.array([0.8, 0.0, 0, 0]), obs, info)) == pytest.approx(0.5)
    assert float(h(obs, np.array([0.0, 0.8, 0, 0]), obs, info)) == pytest.approx(-0.3)
    for bad in ({"protocol": "paper", "action_frame": "waypoint"},
                {"protocol": "open", "action_frame": "polar"}):
        with pytest.raises(ValueError, match="action_frame"):
            TrainingOptions(**bad)  # type: ignore[arg-type]


def test_a_miss_penalty_under_strict_reach_prices_what_the_benchmark_would_miss() -> None:
    # Strict reach never moves past an unreached waypoint, so its miss penalty prices the
    # step on which the benchmark's rule (2.5 tolerances, past the bisector) would have: once
    # per waypoint, and the waypoint stays the target.
    from acord_bench.policies.painting_task import MissPenalty, TrainingOptions

    env = PaintingEnv("heart", paint=False, pass_radius_factor=1.0)
    try:
        env.reset(seed=0)
        a, b = env.waypoints[1], env.waypoints[2]
        along = (b - a) / np.linalg.norm(b - a)
        side = np.array([-along[1], along[0]])
        assert env.would_pass(1, a + 0.006 * side + 0.001 * along, 2.5)  # wide, and past
        assert not env.would_pass(1, a + 0.006 * side + 0.001 * along, 1.0)
        assert not env.would_pass(1, a + 0.006 * side - 0.003 * along, 2.5)  # not yet past
        assert not env.would_pass(1, a + 0.001 * along, 2.5)  # reached: no miss
        assert not env.would_pass(1, a + 0.012 * side + 0.001 * along, 2.5)  # too far
    finally:
        env.close()

    class Scripted(gym.Env):
        observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)

        def __init__(self) -> None:
            self.waypoint_index, self.reached = 0, np.zeros(3, dtype=bool)
            # (index after the step, reached now, would the benchmark's rule pass it)
            self.script = [(0, [], False), (0, [], True), (0, [], True), (1, [0], False),
                           (1, [], True)]
            self.asked: list[tuple[int, float]] = []

        def reset(self, *, seed=None, options=None):
            return np.zeros(1, np.float32), {}

        def would_pass(self, index, tip_xy, factor):
            self.asked.append((index, factor))
            return self.passing

        def step(self, action):
            self.waypoint_index, newly, self.passing = self.script.pop(0)
            self.reached[newly] = True
            return np.zeros(1, np.float32), 0.0, False, False, {"tip_xy": np.zeros(2)}

    scripted = Scripted()
    wrapped = MissPenalty(scripted, penalty=50.0, scored_pass_factor=2.5)
    wrapped.reset()
    charged = [wrapped.step(np.zeros(4, np.float32))[4]["missed_now"] for _ in range(5)]
    # Waypoint 0 is priced once though it is passable on two steps (and reached later);
    # waypoint 1 is priced on its own.
    assert charged == [0, 1, 0, 0, 1]
    assert {factor for _, factor in scripted.asked} == {2.5}
    options = TrainingOptions(protocol="open", strict_reach=True, miss_penalty=15.0)
    assert options.cli_args()[-3:] == ["--strict-reach", "--miss-penalty", "15"]
    env = options.env()
    try:
        while not isinstance(env, MissPenalty):
            env = env.env
        assert (env.penalty, env.scored_pass_factor) == (15.0, 2.5)
        assert env.unwrapped.pass_radius_factor == 1.0
    finally:
        env.close()
    # Without strict reach the env's own rule moves on, and that is what is priced.
    env = TrainingOptions(protocol="open", miss_penalty=15.0).env()
    try:
        while not isinstance(env, MissPenalty):
            env = env.env
        assert env.scored_pass_factor is None
    finally:
        env.close()


def test_strict_reach_only_moves_on_from_a_reached_waypoint() -> None:
    # Passing a waypoint 6 mm to the side (inside 2.5 x the 4 mm tolerance) moves the
    # benchmark's env on to the next one; with strict reach the missed one stays the target.
    from acord_bench.policies.painting_task import TrainingOptions

    def index_after_passing_wide(strict: bool) -> int:
        env = PaintingEnv("heart", paint=False, pass_radius_factor=1.0 if strict else 2.5)
        try:
            env.reset(seed=0)
            env.waypoint_index = 1
            a, b = env.waypoints[1], env.waypoints[2]
            along = (b - a) / np.linalg.norm(b - a)
            side = np.array([-along[1], along[0]])
            env._advance_waypoints(a + 0.006 * side + 0.001 * along)
            return env.waypoint_index
        finally:
            env.close()

    assert index_after_passing_wide(strict=False) == 2
    assert index_after_passing_wide(strict=True) == 1
    train = TrainingOptions(protocol="open", strict_reach=True)
    for env, factor in ((train.env(), 1.0), (train.eval_env(), 2.5)):
        try:
            assert env.unwrapped.pass_radius_factor == factor  # evaluation keeps the rule
        finally:
            env.close()
    with pytest.raises(ValueError, match="strict_reach"):
        TrainingOptions(protocol="paper", strict_reach=True)


def test_reach_margin_counts_a_waypoint_reached_only_inside_the_tolerance() -> None:
    # A tip 3.5 mm from a waypoint reaches it under the shape's 4 mm tolerance, not with a
    # 1.5 mm margin; training's env takes the margin, evaluation's never does.
    from acord_bench.policies.painting_task import TrainingOptions

    def reached_at(margin: float) -> bool:
        env = PaintingEnv("heart", paint=False, reach_margin_mm=margin)
        try:
            env.reset(seed=0)
            a, b = env.waypoints[5], env.waypoints[6]
            along = (b - a) / np.linalg.norm(b - a)
            env._mark_reached(a + 0.0035 * np.array([-along[1], along[0]]))
            return bool(env.reached[5])
        finally:
            env.close()

    assert reached_at(0.0)
    assert not reached_at(1.5)
    train = TrainingOptions(protocol="open", strict_reach=True, reach_margin=1.5)
    assert "--reach-margin" in train.cli_args()
    for env, tolerance in ((train.env(), 0.0025), (train.eval_env(), 0.004)):
        try:
            env.reset(seed=0)
            assert env.unwrapped._tolerance == pytest.approx(tolerance)
        finally:
            env.close()
    with pytest.raises(ValueError, match="reach_margin"):
        TrainingOptions(protocol="paper", reach_margin=1.0)
    with pytest.raises(ValueError, match="reach_margin"):
        TrainingOptions(protocol="open", reach_margin=4.0)  # nothing left of the tolerance
    with pytest.raises(ValueError, match="reach_margin_mm"):
        PaintingEnv("heart", paint=False, reach_margin_mm=-1.0)
    with pytest.raises(ValueError, match="leaves nothing of 'heart'"):
        PaintingEnv("heart", paint=False, reach_margin_mm=4.0).reset(seed=0)


def test_paint_progress_and_max_speed_narrow_what_counts_as_progress() -> None:
    from acord_bench.policies.painting_task import TrainingOptions

    obs = np.zeros(LAYOUT["progress"].stop, dtype=np.float32)
    obs[LAYOUT["waypoints"].start] = 0.01  # the next waypoint is 1 cm along +x
    toward = np.array([1.0, 0.0, 0.0, 0.0])
    heading = TrainingOptions(protocol="open").progress()
    painting = TrainingOptions(protocol="open", paint_progress=True).progress()
    for press, expected in ((0.002, True), (-0.003, False), (0.0001, False)):
        info = {"press": press}
        assert float(heading(obs, toward, obs, info)) > 0
        assert (float(painting(obs, toward, obs, info)) > 0) == expected
    with pytest.raises(ValueError, match="paint_progress"):
        TrainingOptions(protocol="paper", paint_progress=True)
    # A speed limit: heading at the waypoint faster than max_speed is no progress either.
    capped = TrainingOptions(protocol="open", max_speed=0.6).progress()
    info = {"press": 0.002}
    assert float(capped(obs, 0.5 * toward, obs, info)) > 0
    assert float(capped(obs, toward, obs, info)) <= 0
    assert "--max-speed" in TrainingOptions(protocol="open", max_speed=0.6).cli_args()
    with pytest.raises(ValueError, match="max_speed"):
        TrainingOptions(protocol="open", max_speed=0.2)  # below the 0.3 threshold
    # A heading cone: 0.5 toward the waypoint and 0.5 sideways (45 deg off) passes the plain
    # heading term but not a cone of arccos(0.95) = 18 deg.
    sideways = np.array([0.5, 0.5, 0.0, 0.0])
    coned = TrainingOptions(protocol="open", heading_cos=0.95).progress()
    assert float(heading(obs, sideways, obs, info)) > 0
    assert float(coned(obs, sideways, obs, info)) <= 0
    assert float(coned(obs, 0.5 * toward, obs, info)) > 0
    with pytest.raises(ValueError, match="heading_cos"):
        TrainingOptions(protocol="paper", heading_cos=0.9)


def test_miss_penalty_charges_each_waypoint_passed_without_being_reached() -> None:
    # The wrapper reads the env's waypoint index and reached flags around each step: a
    # scripted env moves on past an unreached waypoint (charged once), then past a reached
    # one (free), then past two unreached ones at once (charged twice).
    from acord_bench.policies.painting_task import MissPenalty, TrainingOptions

    class Scripted(gym.Env):
        observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)

        def __init__(self) -> None:
            self.waypoint_index, self.reached = 0, np.zeros(6, dtype=bool)
            self.script = [(1, []), (2, [1]), (4, []), (4, [])]

        def reset(self, *, seed=None, options=None):
            return np.zeros(1, np.float32), {}

        def step(self, action):
            self.waypoint_index, newly = self.script.pop(0)
            self.reached[newly] = True
            return np.zeros(1, np.float32), 0.0, False, False, {"training_penalty": 1.0}

    env = MissPenalty(Scripted(), penalty=50.0)
    env.reset()
    charged = [env.step(np.zeros(4, np.float32))[4] for _ in range(4)]
    assert [i["missed_now"] for i in charged] == [1, 0, 2, 0]
    # What an inner wrapper (the workspace guard) already charged is kept.
    assert [i["training_penalty"] for i in charged] == [51.0, 1.0, 101.0, 1.0]
    options = TrainingOptions(protocol="open", miss_penalty=50.0)
    assert options.cli_args()[-2:] == ["--miss-penalty", "50"]
    for env, expected in ((options.env(), [50.0]), (options.eval_env(), [])):
        try:
            stack, wrapper = [], env
            while isinstance(wrapper, gym.Wrapper):
                stack.append(wrapper)
                wrapper = wrapper.env
            # Training prices a miss; evaluation is the benchmark's env, unpriced.
            assert [w.penalty for w in stack if isinstance(w, MissPenalty)] == expected
        finally:
            env.close()
    with pytest.raises(ValueError, match="miss_penalty"):
        TrainingOptions(protocol="paper", miss_penalty=50.0)


def test_failure_scale_prices_every_failure_in_both_learners(tiny_sac, tiny_eval) -> None:
    # --failure-scale 25: a workspace failure costs 2500 in ACORD's Eq. 2 and in the style
    # library's reward (more than -c = -5 a step can ever sum to at a discount of 0.99).
    from acord_bench.policies.painting_acord import make_painting_acord
    from acord_bench.policies.painting_task import TrainingOptions
    from acord_bench.policies.style_library import StyleRewardWrapper, _library_env
    from acord_bench.scenarios.styles import load_styles

    options = TrainingOptions(protocol="open", failure_scale=25.0)
    assert options.cli_args()[-2:] == ["--failure-scale", "25"]
    assert "--failure-scale" not in TrainingOptions(protocol="open").cli_args()
    acord = make_painting_acord(sac_kwargs=tiny_sac, eval_kwargs=tiny_eval, options=options)
    try:
        assert acord.reward.failure_scale == 25.0
    finally:
        acord.close()
    env = _library_env(load_styles().presets[0], options)
    try:
        wrapper = env
        while not isinstance(wrapper, StyleRewardWrapper):
            wrapper = wrapper.env
        assert wrapper.failure_scale == 25.0
        env.reset(seed=0)
        # Straight up at full rate leaves the workspace: that step's reward is 25 x -100.
        for _ in range(200):
            _, shaped, terminated, _, info = env.step(np.array([0.0, 0.0, 1.0, 0.0], np.float32))
            if terminated:
                break
        assert info["failure"] == "workspace" and shaped == pytest.approx(-2500.0)
    finally:
        env.close()
    with pytest.raises(ValueError, match="failure_scale"):
        TrainingOptions(failure_scale=0.0)


def test_library_from_run_takes_the_runs_styles_and_the_shipped_rest(tmp_path: Path) -> None:
    from acord_bench.controllers.library import StyleLibraryController

    # A run that trained one style, told apart from the shipped policy by its command.
    donor = shipped_policy_path(library_policy_name("heavy-tilted")).with_suffix(".json")
    run = tmp_path / "run"
    trained = copy_policy(donor, run / "heavy-tilted" / "policy")
    manifest = json.loads(trained.read_text())
    manifest["training"]["command"] = "acord-bench train library --style heavy-tilted"
    trained.write_text(json.dumps(manifest))
    shipped = library_from_run(run, tmp_path / "lib")
    styles = [s.name for s in load_styles().presets]
    assert sorted(shipped) == sorted(set(styles) - {"heavy-tilted"})
    taken = json.loads((tmp_path / "lib" / "library-heavy-tilted.json").read_text())
    assert taken["training"]["command"] == manifest["training"]["command"]
    assert [m.name for m in StyleLibraryController(tmp_path / "lib").menu()] == styles


def test_library_from_run_names_a_missing_run(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="train library"):
        library_from_run(tmp_path / "nowhere", tmp_path / "lib")


def test_the_acord_gate_refuses_a_policy_that_does_not_finish_whole_shapes() -> None:
    from acord_bench.policies.painting_task import acord_gate

    shipped = json.loads(shipped_policy_path("acord").with_suffix(".json").read_text())
    assert acord_gate(shipped) == []  # the shipped open ACORD finishes its shapes
    # A manifest written before completion was measured is not held to it.
    before = json.loads(json.dumps(shipped))
    del before["evaluation"]["scores"]["completion"]
    assert acord_gate(before) == []
    finishing = json.loads(json.dumps(before))
    finishing["evaluation"]["scores"]["completion"] = 1.0
    assert acord_gate(finishing) == []
    # A perfect map with no failures, painting in place until the time limit.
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
    env = _library_env(style, TrainingOptions(protocol="open"), evaluation=True)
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


def test_tracing_rules_are_part_of_the_policy_in_training_and_in_the_controllers(
        tmp_path: Path) -> None:
    # --corner-hold --settle-first: training's env and its evaluation env put the rules
    # innermost (the env applies no x-y before the brush touches the paper), the manifest
    # records them and the controller serves them; under paper they are refused.
    from acord_bench.cli import main
    from acord_bench.controllers.acord import AcordController
    from acord_bench.controllers.base import TaskInfo
    from acord_bench.policies.painting_task import TracingRulesWrapper

    options = TrainingOptions(protocol="open", corner_hold=True, settle_first=True)
    assert options.cli_args()[-2:] == ["--corner-hold", "--settle-first"]
    assert TrainingOptions(protocol="open", corner_hold=True, corner_turns="path").cli_args()[
        -3:] == ["--corner-hold", "--corner-turns", "path"]
    extra = policy_extra(options)
    assert extra["corner_hold"] is True and extra["settle_first"] is True
    assert "corner_hold" not in policy_extra(TrainingOptions(protocol="open"))
    for make in (options.env, options.eval_env):
        env = make()
        try:
            assert _wraps(env, TracingRulesWrapper)
            obs, _ = env.reset(seed=4)
            moved = False
            for _ in range(40):
                tip_z = float(obs[LAYOUT["tip_position"]][2])
                down = -0.5 if tip_z > -0.2 else 0.0  # (scaled: 2 mm into the paper)
                rel = np.asarray(obs[LAYOUT["waypoints"]][:2], dtype=float)
                toward = 0.4 * rel / max(float(np.linalg.norm(rel)), 1e-9)
                obs, _, terminated, truncated, info = env.step(
                    np.array([*toward, down, 0.0], dtype=np.float32))
                applied = np.asarray(env.unwrapped.previous_action[:2], dtype=float)
                if tip_z > 0.0:
                    assert np.allclose(applied, 0.0)
                else:
                    moved = moved or bool(np.abs(applied).max() > 0.0)
                assert not (terminated or truncated), info.get("failure")
            assert moved
        finally:
            env.close()
    with pytest.raises(ValueError, match="corner_hold"):
        TrainingOptions(protocol="paper", corner_hold=True)
    with pytest.raises(ValueError, match="corner_hold"):
        TrainingOptions(protocol="open", corner_turns="path")
    assert main(["train", "acord", "--steps", "150", "--seed", "2", "--no-progress",
                 "--protocol", "open", "--corner-hold", "--settle-first", "--corner-turns",
                 "path", "--out", str(tmp_path / "r")]) == 0
    manifest = json.loads((tmp_path / "r" / "policy.json").read_text())
    assert manifest["extra"]["corner_hold"] is True
    assert manifest["extra"]["corner_turns"] == "path"
    assert "--corner-hold --settle-first --corner-turns path" in manifest["training"]["command"]
    controller = AcordController(policy=tmp_path / "r" / "policy.json")
    env = PaintingEnv("heart")
    try:
        obs, _ = env.reset(seed=0)
        controller.reset(TaskInfo.from_env(env), seed=0)
        assert float(obs[LAYOUT["tip_position"]][2]) > 0.0
        assert np.allclose(controller.act(obs, [0.5, 0.5])[:2], 0.0)
    finally:
        env.close()
