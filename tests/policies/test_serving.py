"""Serving: the learned controllers load and run their policies without any training code."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from acord_bench.errors import AcordBenchError, CheckpointError
from acord_bench.policies.serving import (
    ACORD_PAPER_POLICY_NAME,
    ACORD_POLICY_NAME,
    library_policy_name,
    load_policy,
    read_manifest,
    shipped_policy_path,
    waypoint_frame_to_world,
)
from acord_bench.scenarios.styles import load_styles


def test_learned_episodes_never_import_stable_baselines3() -> None:
    script = textwrap.dedent("""
        import sys
        from acord_bench.rollout import run_episode
        for controller, shape, user in (("acord", "heart", "steps"),
                                        ("library", "house", "steady")):
            record = run_episode(controller, shape, user, seed=0)
            assert record.steps > 0, controller
            failure = str(record.scores["failure"] or "")
            assert not failure.startswith("controller_error"), failure
        loaded = sorted(m for m in sys.modules if m.split(".")[0] == "stable_baselines3")
        assert "stable_baselines3" not in sys.modules, loaded
        print("ok")
    """)
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip().endswith("ok")


def test_planning_a_sweep_of_learned_controllers_loads_no_torch() -> None:
    """The sweep's parent plans and fingerprints (sha256-checks) every learned controller
    from manifests alone; only the workers that run their episodes import torch."""
    script = textwrap.dedent("""
        import sys
        from acord_bench.sweep.engine import plan
        jobs = plan(["acord", "library"], ["heart"], ["steps"], [0])
        assert all(j.controller_fingerprint.startswith("sha256") for j in jobs)
        assert "torch" not in sys.modules
        print("ok")
    """)
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip().endswith("ok")


def test_serving_imports_no_training_module() -> None:
    # What the controllers load: serving, the policy head it serves and the manifest checks
    # (no training code).
    script = (
        "import sys, acord_bench.policies.serving, acord_bench.controllers.acord, "
        "acord_bench.controllers.library\n"
        "bad = [m for m in sys.modules if m.split('.')[0] == 'stable_baselines3'"
        " or m.startswith('acord_bench.policies.') and m not in "
        "('acord_bench.policies.serving', 'acord_bench.policies.head', "
        "'acord_bench.policies.head_manifest', 'acord_bench.policies.head_observation', "
        "'acord_bench.policies.head_command', 'acord_bench.policies.tracing_rules', "
        "'acord_bench.policies.manifest')]"
        "\nassert not bad, bad"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]


def test_every_shipped_policy_verifies() -> None:
    names = [ACORD_POLICY_NAME, ACORD_PAPER_POLICY_NAME]
    names += [library_policy_name(n) for n in load_styles().names()]
    # Paper-protocol library policies ship where they beat the open ones under paper.
    names += [
        n
        for n in (library_policy_name(s, "paper") for s in load_styles().names())
        if shipped_policy_path(n).with_suffix(".json").is_file()
    ]
    for name in names:
        manifest, weights = read_manifest(shipped_policy_path(name))
        assert weights.is_file() and manifest["kind"] == "acord-bench/policy"
        assert load_policy(shipped_policy_path(name)).manifest == manifest
        training = manifest["training"]
        assert {"command", "seed", "steps", "wall_time_s"} <= set(training), name
        assert training["wall_time_s"] and manifest["weights"]["sha256"], name
        assert manifest["evaluation"]["scores"], name
        # The paper-protocol policies say so, in their manifest and their command.
        if "paper" in name:
            assert manifest["extra"]["protocol"] == "paper", name
            assert "--protocol paper" in training["command"], name


def test_a_tampered_manifest_kind_is_refused(tmp_path: Path) -> None:
    import json
    import shutil

    source = shipped_policy_path(ACORD_POLICY_NAME)
    for suffix in (".pt", ".json"):
        shutil.copyfile(source.with_name(source.name + suffix), tmp_path / f"p{suffix}")
    data = json.loads((tmp_path / "p.json").read_text(encoding="utf-8"))
    data["kind"] = "something-else"
    (tmp_path / "p.json").write_text(json.dumps(data), encoding="utf-8")
    with pytest.raises(CheckpointError, match="kind"):
        load_policy(tmp_path / "p")
    (tmp_path / "p.json").write_text("{ truncated", encoding="utf-8")
    with pytest.raises(CheckpointError, match="unreadable"):
        load_policy(tmp_path / "p")


def test_a_manifest_whose_head_is_malformed_names_its_file(tmp_path: Path) -> None:
    """The head's errors (observation_scale, observation_entries) named no file, and a
    controller loads several policies."""
    import json
    import shutil

    from acord_bench.policies.serving import painting_head

    source = shipped_policy_path(ACORD_POLICY_NAME)
    for suffix in (".pt", ".json"):  # the manifest names its weights by their file name
        shutil.copyfile(source.with_name(source.name + suffix), tmp_path / (source.name + suffix))
    manifest = tmp_path / (source.name + ".json")
    data = json.loads(manifest.read_text(encoding="utf-8"))
    data["extra"]["observation_scale"] = [-1.0] * len(data["extra"]["observation_scale"])
    manifest.write_text(json.dumps(data), encoding="utf-8")
    with pytest.raises(CheckpointError, match="observation_scale must be positive") as info:
        painting_head(load_policy(tmp_path / source.name))
    assert str(manifest) in str(info.value)


def test_walker_without_box2d_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    from acord_bench.policies.walker import make_walker_env

    monkeypatch.setitem(sys.modules, "Box2D", None)  # import Box2D now raises ImportError
    with pytest.raises(AcordBenchError, match=r"pip install 'acord-bench\[walker\]'"):
        make_walker_env()


def test_act_is_forward_bit_for_bit_for_one_observation_and_a_batch() -> None:
    import numpy as np
    import torch

    actor = load_policy(shipped_policy_path(ACORD_PAPER_POLICY_NAME))
    obs = np.random.default_rng(0).normal(size=(64, actor.obs_dim)).astype(np.float32)
    with torch.no_grad():
        one = [actor(torch.as_tensor(o).unsqueeze(0)).numpy()[0] for o in obs]
        batch = actor(torch.as_tensor(obs)).numpy()
    assert all(np.array_equal(actor.act(o), a) for o, a in zip(obs, one, strict=True))
    assert np.array_equal(actor.act(obs), batch)


def test_a_loaded_policy_is_reused_and_a_tampered_one_still_refused(tmp_path: Path) -> None:
    import shutil

    source = shipped_policy_path(ACORD_PAPER_POLICY_NAME)
    for suffix in (".pt", ".json"):
        shutil.copyfile(source.with_name(source.name + suffix), tmp_path / (source.name + suffix))
    copy = tmp_path / source.name
    first = load_policy(copy)
    assert load_policy(copy) is first  # a sweep worker reads the weights once
    weights = tmp_path / (source.name + ".pt")
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="does not match its manifest"):
        load_policy(copy)


def test_a_waypoint_frame_action_turns_into_world_x_y_and_keeps_its_direction() -> None:
    # (along, across) the line from the brush to the next waypoint; across is 90 deg
    # counter-clockwise. The turned x-y is shortened to full speed (never clipped per axis,
    # which would bend it); the style entries pass clipped; on the waypoint the frame is the
    # world's.
    import numpy as np

    from acord_bench.scenarios.env import observation_layout

    obs = np.zeros(observation_layout(2)["progress"].stop, dtype=np.float32)
    waypoints = observation_layout(2)["waypoints"]
    obs[waypoints] = [0.03, 0.04, 0.0, 0.0]  # the next waypoint 5 cm away, at (0.6, 0.8)
    out = waypoint_frame_to_world(np.array([0.5, 0.0, 2.0, -0.3]), obs)
    assert np.allclose(out, [0.3, 0.4, 1.0, -0.3], atol=1e-6)
    assert np.allclose(
        waypoint_frame_to_world(np.array([0.0, 0.5, 0, 0]), obs)[:2], [-0.4, 0.3], atol=1e-6
    )
    diagonal = waypoint_frame_to_world(np.array([1.0, 1.0, 0, 0]), obs)[:2]
    assert np.hypot(*diagonal) == pytest.approx(1.0)
    assert np.allclose(diagonal, np.array([0.6 - 0.8, 0.8 + 0.6]) / np.sqrt(2), atol=1e-6)
    obs[waypoints] = 0.0
    assert np.allclose(
        waypoint_frame_to_world(np.array([0.2, -0.7, 0, 0]), obs)[:2], [0.2, -0.7], atol=1e-6
    )


def test_tracing_rules_show_a_passed_sharp_corner_and_settle_before_moving_off() -> None:
    # corner_hold: while a sharp corner the env moved past is unreached, the policy is shown
    # it as the next waypoint and the env's next one after it; settle_first: no x-y command
    # before the tip first touches the paper. Neither changes anything when off.
    from types import SimpleNamespace

    import numpy as np

    from acord_bench.policies.serving import TracingRules
    from acord_bench.scenarios.env import observation_layout

    layout = observation_layout(2)

    def obs(tip: tuple[float, float, float], ahead: list[float]) -> np.ndarray:
        out = np.zeros(layout["progress"].stop, dtype=np.float32)
        out[layout["tip_position"]] = tip
        out[layout["waypoints"]] = ahead
        return out

    rules, plain = TracingRules(corner_hold=True, settle_first=True), TracingRules()
    first = obs((-0.010, 0.0, 0.002), [0.010, 0.0, 0.0, 0.004])  # the corner at the origin
    moved_on = obs((-0.004, 0.0, -0.001), [0.0, 0.004, 0.01, 0.004])  # a hairpin back
    for r in (rules, plain):
        r.reset()
    assert np.array_equal(rules.observe(first), first)
    command = np.array([0.5, -0.2, 0.3, 0.1], dtype=np.float32)
    assert np.allclose(rules.command(command), [0.0, 0.0, 0.3, 0.1])  # still in the air
    shown = rules.observe(moved_on)
    assert np.allclose(shown[layout["waypoints"]], [0.004, 0.0, 0.0, 0.004])
    assert np.allclose(rules.command(command), command)  # touching now
    assert np.array_equal(plain.observe(first), first)
    assert np.array_equal(plain.observe(moved_on), moved_on)
    assert np.allclose(plain.command(command), command)
    rules.reset()
    assert np.allclose(rules.command(command)[:2], 0.0)
    # The manifest says which; anything but true or false is refused.
    actor = SimpleNamespace(manifest={"extra": {"corner_hold": True}})
    loaded = TracingRules.of(actor)  # type: ignore[arg-type]
    assert (loaded.corner_hold, loaded.settle_first) == (True, False)
    assert loaded.corner_turns == "tip" and not loaded.corners.path_turns
    path = TracingRules.of(
        SimpleNamespace(  # type: ignore[arg-type]
            manifest={"extra": {"corner_hold": True, "corner_turns": "path"}}
        )
    )
    assert path.corner_turns == "path" and path.corners.path_turns
    with pytest.raises(CheckpointError, match="settle_first"):
        TracingRules.of(SimpleNamespace(manifest={"extra": {"settle_first": "yes"}}))  # type: ignore[arg-type]
    with pytest.raises(CheckpointError, match="corner_turns"):
        TracingRules.of(SimpleNamespace(manifest={"extra": {"corner_turns": "bend"}}))  # type: ignore[arg-type]
