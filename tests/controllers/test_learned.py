"""The learned controllers: shipped policies load (sha256-checked) and run in the runner."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from acord_bench.controllers.acord import AcordController
from acord_bench.controllers.base import InputKind, TaskInfo
from acord_bench.controllers.library import StyleLibraryController
from acord_bench.controllers.registry import controller_class
from acord_bench.errors import AcordBenchError, CheckpointError
from acord_bench.policies.serving import shipped_policy_path
from acord_bench.rollout import run_episode
from acord_bench.scenarios.env import PaintingEnv, observation_layout
from acord_bench.scenarios.styles import load_styles

TRAINED = shipped_policy_path("acord").parent


def _copy_trained(tmp_path: Path) -> Path:
    target = tmp_path / "trained"
    shutil.copytree(TRAINED, target)
    return target


def _served_copy(
    tmp_path: Path, which: str
) -> tuple[Path, dict, Callable[[], AcordController | StyleLibraryController]]:
    """A copy of the shipped policies; the manifest (path and data) of the one ``which``
    controller serves first, and a constructor of that controller from the copy."""
    trained = _copy_trained(tmp_path)
    name = "acord" if which == "acord" else "library-light-upright"
    path = trained / f"{name}.json"

    def build() -> AcordController | StyleLibraryController:
        if which == "acord":
            return AcordController(policy=trained / "acord", paper_policy=trained / "acord")
        return StyleLibraryController(policy_dir=trained)

    return path, json.loads(path.read_text(encoding="utf-8")), build


def test_registered_under_their_names() -> None:
    assert controller_class("acord") is AcordController
    assert controller_class("library") is StyleLibraryController
    assert AcordController.input_kind is InputKind.SLIDERS
    assert StyleLibraryController.input_kind is InputKind.MENU


def test_acord_runs_an_episode_with_a_slider_user() -> None:
    result = run_episode("acord", "heart", "steps", seed=0)
    assert result.config["input_kind"] == "sliders"
    assert not str(result.scores["failure"] or "").startswith("controller_error")
    assert result.scores["steps"] > 0
    assert np.isfinite(result.trace["input"]).all()


def test_library_runs_an_episode_with_a_menu_user() -> None:
    result = run_episode("library", "house", "steady", seed=0)
    assert result.config["input_kind"] == "menu"
    assert result.config["menu_choice"] in range(6)
    assert not str(result.scores["failure"] or "").startswith("controller_error")
    assert result.scores["steps"] > 0


def test_library_menu_is_the_shared_presets_and_needs_a_choice() -> None:
    controller = StyleLibraryController()
    assert [s.name for s in controller.menu()] == load_styles().names()
    env = PaintingEnv("heart", paint=False)
    try:
        obs, _ = env.reset(seed=0)
        task = TaskInfo.from_env(env)
        with pytest.raises(AcordBenchError, match="choice"):
            controller.reset(task, 0, None)
        with pytest.raises(AcordBenchError, match="out of range"):
            controller.reset(task, 0, 6)
        controller.reset(task, 0, 2)
        action = controller.act(obs, None)
        assert action.shape == (4,) and np.all(np.abs(action) <= 1)
    finally:
        env.close()


def test_sliders_out_of_range_are_clipped_with_a_warning() -> None:
    controller = AcordController()
    env = PaintingEnv("heart", paint=False)
    try:
        obs, _ = env.reset(seed=0)
        controller.reset(TaskInfo.from_env(env), 0)
        with pytest.warns(UserWarning, match="outside"):
            clipped = controller.act(obs, np.array([1.5, -0.2]))
        np.testing.assert_array_equal(controller.k, [1.0, 0.0])
        inside = controller.act(obs, np.array([1.0, 0.0]))
        np.testing.assert_allclose(clipped, inside)
        assert np.all(np.abs(inside) <= 1)
    finally:
        env.close()


@pytest.mark.parametrize("damage", ["flip", "truncate", "missing"])
def test_acord_damaged_policy_is_a_checkpoint_error(tmp_path: Path, damage: str) -> None:
    trained = _copy_trained(tmp_path)
    weights = trained / "acord.pt"
    data = weights.read_bytes()
    if damage == "flip":
        middle = len(data) // 2
        weights.write_bytes(data[:middle] + bytes([data[middle] ^ 0xFF]) + data[middle + 1 :])
    elif damage == "truncate":
        weights.write_bytes(data[: len(data) // 3])
    else:
        weights.unlink()
    with pytest.raises(CheckpointError):
        AcordController(policy=trained / "acord")


@pytest.mark.parametrize("damage", ["tamper", "missing"])
def test_library_damaged_policy_is_a_checkpoint_error(tmp_path: Path, damage: str) -> None:
    trained = _copy_trained(tmp_path)
    weights = trained / "library-medium-tilted.pt"
    if damage == "tamper":
        weights.write_bytes(weights.read_bytes() + b"\0")
    else:
        (trained / "library-medium-tilted.json").unlink()
    with pytest.raises(CheckpointError):
        StyleLibraryController(policy_dir=trained)


def test_each_protocol_gets_its_own_shipped_policies() -> None:
    acord, library = AcordController(), StyleLibraryController()
    for reference_speed, protocol in ((0.04, "paper"), (None, "open")):
        env = PaintingEnv("heart", paint=False, reference_speed=reference_speed)
        try:
            obs, _ = env.reset(seed=0)
            task = TaskInfo.from_env(env)
            acord.reset(task, seed=0)
            library.reset(task, seed=0, choice=1)
            assert acord.actor.manifest["extra"].get("protocol", "open") == protocol
            for actor, served in zip(
                library.policies, library.policy_protocol[protocol == "open"], strict=True
            ):
                # Under paper a style without a paper-protocol policy falls back to the open one.
                assert actor.manifest["extra"].get("protocol", "open") == served
                assert served == protocol or protocol == "paper"
            a, b = acord.act(obs, np.array([0.3, 0.7])), library.act(obs, None)
            if protocol == "paper":  # the env moves x-y: the controllers command style only
                assert np.all(a[:2] == 0) and np.all(b[:2] == 0)
        finally:
            env.close()


def test_library_feeds_a_style_observation_policy_the_entries_its_manifest_names(
    tmp_path: Path, tiny_sac: dict, one_torch_thread: None
) -> None:
    # A paper-protocol policy trained on tip height and pitch alone: the controller must give
    # it exactly those entries of the scaled observation, and a manifest whose entries do not
    # fit is a checkpoint error.

    from acord_bench.errors import ConfigFileError
    from acord_bench.policies.config_files import build_config
    from acord_bench.policies.serving import load_policy, observation_scale
    from acord_bench.policies.style_library import train_library_policy

    config = build_config("library", {"head.observation": "style"})
    trained = _copy_trained(tmp_path)
    manifest = train_library_policy(
        "light-upright",
        config,
        tmp_path / "run",
        steps=200,
        progress_bar=False,
        eval_episodes=1,
        sac_kwargs=tiny_sac,
        ship_to=trained,
        force=True,
    )
    data = json.loads(manifest.read_text(encoding="utf-8"))
    assert data["extra"]["observation_entries"] == [2, 3]
    actor = load_policy(manifest)
    assert actor.obs_dim == 2
    library = StyleLibraryController(policy_dir=trained)
    env = PaintingEnv("heart", paint=False, reference_speed=0.04)
    try:
        obs, _ = env.reset(seed=0)
        library.reset(TaskInfo.from_env(env), seed=0, choice=0)
        assert library.policy_protocol[False][0] == "paper"
        expected = actor.act((obs * observation_scale())[[2, 3]].astype(np.float32))
        action = library.act(obs, None)
        assert np.allclose(action[2:], np.clip(expected, -1, 1)) and np.all(action[:2] == 0)
    finally:
        env.close()
    data["extra"]["observation_entries"] = [2, 99]
    manifest.write_text(json.dumps(data), encoding="utf-8")
    with pytest.raises(CheckpointError, match="observation_entries"):
        StyleLibraryController(policy_dir=trained)
    with pytest.raises(ConfigFileError, match="head.observation.*waypoints"):
        build_config("library", {"task.protocol": "open", "head.observation": "style"})


@pytest.mark.parametrize("which", ["acord", "library"])
def test_controllers_apply_the_speed_cap_and_action_filter_a_manifest_records(
    tmp_path: Path, which: str
) -> None:
    # A policy trained behind a low-pass filter (extra["action_filter"]) is served behind the
    # same filter, fed with the command the env applied last; a beta outside [0, 1) is a
    # checkpoint error.
    path, data, make = _served_copy(tmp_path, which)

    # Served as recorded: start from a manifest that records neither (the shipped open
    # acord was trained behind both), nor the tracing rules (settle_first would hold this
    # first step's x-y at zero: the brush starts above the paper).
    for key in (
        "action_filter",
        "action_filter_axes",
        "speed_cap",
        "corner_hold",
        "settle_first",
        "corner_turns",
    ):
        data["extra"].pop(key, None)
    path.write_text(json.dumps(data), encoding="utf-8")
    plain = make()
    data["extra"]["action_filter"] = 0.5
    path.write_text(json.dumps(data), encoding="utf-8")
    filtered = make()
    env = PaintingEnv("heart", paint=False)
    try:
        obs, _ = env.reset(seed=0)
        task = TaskInfo.from_env(env)
        for controller in (plain, filtered):
            controller.reset(task, seed=0, choice=0)
        obs, *_ = env.step(np.array([0.6, -0.4, 0.2, -0.8], dtype=np.float32))
        k = np.array([0.3, 0.7]) if which == "acord" else None
        raw, out = plain.act(obs, k), filtered.act(obs, k)
        assert np.allclose(out, 0.5 * np.array([0.6, -0.4, 0.2, -0.8]) + 0.5 * raw, atol=1e-6)
    finally:
        env.close()
    # A speed cap (extra["speed_cap"]) comes first: the x-y command is scaled down to the
    # cap's length, then filtered; the style axes are untouched by the cap.
    data["extra"]["speed_cap"] = 0.1
    path.write_text(json.dumps(data), encoding="utf-8")
    capped = make()
    env = PaintingEnv("heart", paint=False)
    try:
        obs, _ = env.reset(seed=0)
        capped.reset(TaskInfo.from_env(env), seed=0, choice=0)
        plain.reset(TaskInfo.from_env(env), seed=0, choice=0)
        obs, *_ = env.step(np.zeros(4, dtype=np.float32))
        k = np.array([0.3, 0.7]) if which == "acord" else None
        raw, out = plain.act(obs, k), capped.act(obs, k)
        speed = float(np.hypot(*raw[:2]))
        expected = raw.copy()
        if speed > 0.1:
            expected[:2] *= 0.1 / speed
        assert np.allclose(out, 0.5 * expected, atol=1e-6)  # previous command: zeros
        assert np.hypot(*out[:2]) <= 0.05 + 1e-6
    finally:
        env.close()
    # extra["action_filter_axes"] (--xy-only-smoothing): only those entries are filtered.
    data["extra"].pop("speed_cap")
    data["extra"]["action_filter_axes"] = [0, 1]
    path.write_text(json.dumps(data), encoding="utf-8")
    xy_filtered = make()
    env = PaintingEnv("heart", paint=False)
    try:
        obs, _ = env.reset(seed=0)
        for controller in (plain, xy_filtered):
            controller.reset(TaskInfo.from_env(env), seed=0, choice=0)
        obs, *_ = env.step(np.array([0.6, -0.4, 0.2, -0.8], dtype=np.float32))
        k = np.array([0.3, 0.7]) if which == "acord" else None
        raw, out = plain.act(obs, k), xy_filtered.act(obs, k)
        assert np.allclose(out[:2], 0.5 * np.array([0.6, -0.4]) + 0.5 * raw[:2], atol=1e-6)
        assert np.allclose(out[2:], raw[2:], atol=1e-6)
    finally:
        env.close()
    for key, bad in (("action_filter", 1.5), ("speed_cap", 0.0), ("action_filter_axes", [0, 7])):
        data["extra"].update(
            {"action_filter": 0.5, "speed_cap": 0.1, "action_filter_axes": [0, 1], key: bad}
        )
        path.write_text(json.dumps(data), encoding="utf-8")
        with pytest.raises(CheckpointError, match=key):
            make()


@pytest.mark.parametrize("which", ["acord", "library"])
def test_controllers_hold_each_decision_for_the_action_repeat_a_manifest_records(
    tmp_path: Path, which: str
) -> None:
    # A policy trained with --action-repeat N (extra["action_repeat"]) decides on the first
    # step after a reset and every N-th step after; in between its last decision stands,
    # whatever the observation (and ACORD's sliders) did. A repeat that is no integer in
    # 1..8 is a checkpoint error.
    path, data, build = _served_copy(tmp_path, which)
    # Without a frame (which turns a held decision with each step's waypoint direction).
    for key in (
        "action_filter",
        "action_filter_axes",
        "speed_cap",
        "action_repeat",
        "action_frame",
    ):
        data["extra"].pop(key, None)

    def make(repeat: int | None) -> AcordController | StyleLibraryController:
        if repeat is not None:
            data["extra"]["action_repeat"] = repeat
        path.write_text(json.dumps(data), encoding="utf-8")
        return build()

    plain, held = make(None), make(3)
    env = PaintingEnv("heart", paint=False)
    try:
        env.reset(seed=0)
        task = TaskInfo.from_env(env)
        rng = np.random.default_rng(0)
        for episode in range(2):  # a reset starts a new decision
            for controller in (plain, held):
                controller.reset(task, seed=episode, choice=0)
            decided = None
            for step in range(7):
                obs, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
                k = rng.uniform(0, 1, 2) if which == "acord" else None
                fresh, out = plain.act(obs, k), held.act(obs, k)
                if step % 3 == 0:
                    decided = fresh
                assert decided is not None
                assert np.allclose(out, decided, atol=1e-6), (episode, step)
                if step % 3:
                    assert not np.allclose(fresh, decided, atol=1e-4)  # the policy moved on
    finally:
        env.close()
    for bad in (0, 9, 1.5, True):
        with pytest.raises(CheckpointError, match="action_repeat"):
            make(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("which", ["acord", "library"])
def test_controllers_turn_a_waypoint_frame_action_into_world_x_y(
    tmp_path: Path, which: str
) -> None:
    # A policy trained with --action-frame waypoint (extra["action_frame"]) outputs x-y along
    # and across the line to the next waypoint: the controller turns it into the env's x-y
    # before the speed cap and the filter, keeping its length; an unknown frame is refused.
    path, data, build = _served_copy(tmp_path, which)
    for key in (
        "action_filter",
        "action_filter_axes",
        "speed_cap",
        "action_repeat",
        "action_frame",
    ):
        data["extra"].pop(key, None)

    def make(frame: str | None) -> AcordController | StyleLibraryController:
        if frame is not None:
            data["extra"]["action_frame"] = frame
        path.write_text(json.dumps(data), encoding="utf-8")
        return build()

    world, framed = make(None), make("waypoint")
    env = PaintingEnv("heart", paint=False)
    try:
        obs, _ = env.reset(seed=0)
        for controller in (world, framed):
            controller.reset(TaskInfo.from_env(env), seed=0, choice=0)
        obs, *_ = env.step(np.array([0.3, -0.2, 0.0, 0.0], dtype=np.float32))
        k = np.array([0.3, 0.7]) if which == "acord" else None
        raw, out = world.act(obs, k), framed.act(obs, k)
        rel = obs[observation_layout(2)["waypoints"]][:2]
        along = rel / np.linalg.norm(rel)
        across = np.array([-along[1], along[0]])
        expected = raw[0] * along + raw[1] * across
        expected /= max(1.0, float(np.linalg.norm(expected)))
        assert np.allclose(out[:2], expected, atol=1e-5)
        assert np.allclose(out[2:], raw[2:], atol=1e-6)
    finally:
        env.close()
    with pytest.raises(CheckpointError, match="action_frame"):
        make("polar")


#: Shipped manifests whose heads differ: the open ACORD (waypoint frame, cap, x-y filter,
#: tracing rules), the paper ACORD (a two-entry output), an open library policy, and a paper
#: library policy that sees two entries of the observation.
HEADS = ["acord", "acord-paper", "library-heavy-tilted", "library-paper-light-upright"]


@pytest.mark.parametrize("name", HEADS)
def test_the_training_head_and_the_controller_send_the_same_command_bit_for_bit(name: str) -> None:
    # One head, built from the manifest: training's wrapper (TrainingHead, what SB3 steps)
    # and the controller that serves the shipped policy turn the same network output into
    # the same command, bit for bit, over an episode of the policy's own decisions.
    from acord_bench.policies.head import PolicyHead
    from acord_bench.policies.painting_task import TrainingHead
    from acord_bench.policies.serving import load_policy
    from acord_bench.protocol import load_protocol

    actor = load_policy(shipped_policy_path(name))
    head = PolicyHead.from_manifest(actor.manifest)
    protocol = actor.manifest["extra"].get("protocol", "open")
    kwargs = load_protocol(protocol).env_kwargs()
    acord = name.startswith("acord")
    if acord:
        controller: AcordController | StyleLibraryController = AcordController(
            policy=shipped_policy_path(name), paper_policy=shipped_policy_path(name)
        )
    else:
        controller = StyleLibraryController()
    style = actor.manifest["extra"].get("style")
    choice = None if acord else load_styles().names().index(style)
    env = PaintingEnv("heart", paint=False, **kwargs)
    wrapper = TrainingHead(PaintingEnv("heart", paint=False, **kwargs), head)
    k = np.array([0.3, 0.8], dtype=np.float32)
    try:
        obs, _ = env.reset(seed=5)
        seen, _ = wrapper.reset(seed=5)
        controller.reset(TaskInfo.from_env(env), seed=5, choice=choice)
        for _ in range(150):
            output = actor.act(np.concatenate([seen, k]) if acord else seen)
            trained = wrapper.command(output)
            served = controller.act(obs, k if acord else None)
            assert trained.dtype == served.dtype and np.array_equal(trained, served)
            seen, *_, term, trunc, _ = wrapper.step(output)
            obs, *_, done, cut, _ = env.step(served)
            assert (term, trunc) == (done, cut)
            if done or cut:
                break
        base = env.unwrapped
        assert isinstance(base, PaintingEnv)
        assert base.steps > 100  # long enough to turn corners and hold them
    finally:
        env.close()
        wrapper.close()
