"""Protocols: under ``paper`` one painting policy moves x-y for every controller; ``open``
rows are their own section; protocol files are validated."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from acord_bench.controllers.base import Controller, InputKind
from acord_bench.errors import ConfigFileError, UnknownNameError
from acord_bench.protocol import builtin_protocols, load_protocol
from acord_bench.rollout import run_episode


class Wild(Controller):
    """A controller that tries to steer x-y far off the path and holds a light press."""

    name = "wild"
    input_kind = InputKind.NONE

    def act(self, obs, user_input):
        assert self.task is not None, "the rollout resets a controller before it acts"
        z = float(obs[self.task.layout["tip_position"]][2])
        return np.array([1.0, -1.0, np.clip(8.0 * (-0.002 - z) / 0.02, -1, 1), 0.0])


def test_builtin_protocols_are_paper_and_open() -> None:
    assert {"paper", "open"} <= set(builtin_protocols())
    paper, open_ = load_protocol("paper"), load_protocol("open")
    assert paper.xy == "reference" and paper.env_kwargs()["reference_speed"] == 0.04
    assert open_.xy == "controller" and open_.env_kwargs() == {}


@pytest.mark.parametrize("seed", [0, 3])
def test_paper_gives_every_controller_the_same_path_and_length(seed: int) -> None:
    paths, steps = {}, {}
    for controller in ("tracer", "shared_autonomy", "library", "acord", Wild()):
        record = run_episode(controller, "house", "steps", seed=seed, protocol="paper")
        name = record.controller
        paths[name] = np.stack([record.trace["tip_x"], record.trace["tip_y"]], axis=1)
        steps[name] = record.steps
        assert record.success, (name, record.failure)
    assert len(set(steps.values())) == 1, steps
    ref = paths["tracer"]
    for name, xy in paths.items():
        # The commanded x-y is identical; IK leaves the achieved tip within a fraction of a mm.
        assert np.max(np.linalg.norm(xy - ref, axis=1)) < 5e-4, name


def test_open_lets_the_controller_steer_and_success_needs_every_waypoint() -> None:
    record = run_episode(
        Wild(), "heart", "steady", seed=0, protocol="open", env_kwargs={"max_steps": 60}
    )
    assert not record.success
    xy = np.stack([record.trace["tip_x"], record.trace["tip_y"]], axis=1)
    assert np.linalg.norm(xy[-1] - xy[0]) > 0.05  # it went where it wanted


def test_protocol_is_recorded_with_the_result() -> None:
    record = run_episode(
        "tracer", "heart", "steady", seed=0, protocol="paper", env_kwargs={"max_steps": 400}
    )
    assert record.config["protocol"] == "paper"
    assert record.config["protocol_definition"]["reference_speed_mm_s"] == 40.0


def test_protocol_files_are_validated(tmp_path: Path) -> None:
    good = tmp_path / "slow.toml"
    good.write_text(
        '[protocol]\nname = "slow"\nxy = "reference"\nreference_speed_mm_s = 20.0\n',
        encoding="utf-8",
    )
    assert load_protocol(str(good)).env_kwargs()["reference_speed"] == pytest.approx(0.02)
    bad = tmp_path / "bad.toml"
    bad.write_text('[protocol]\nname = "bad"\nxy = "sideways"\n', encoding="utf-8")
    with pytest.raises(ConfigFileError, match=r"bad.toml.*protocol.xy"):
        load_protocol(str(bad))
    with pytest.raises(UnknownNameError, match="paper"):
        load_protocol("papr")


def test_open_and_paper_rows_get_their_own_sections(tmp_path: Path) -> None:
    from acord_bench.sweep.leaderboard_run import run_leaderboard

    out = tmp_path / "lb"
    run_leaderboard(
        out=out,
        controllers=["tracer"],
        scenarios=["heart"],
        users=["steady"],
        seeds=[0],
        protocols=["paper", "open"],
        workers=1,
        report=False,
        progress=False,
        quiet=True,
    )
    text = (out / "leaderboard.md").read_text(encoding="utf-8")
    assert "## Protocol `paper`" in text and "## Protocol `open`" in text
    lines = (out / "results.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("protocol,controller,scenario")
    assert {line.split(",")[0] for line in lines[1:]} == {"paper", "open"}


@pytest.mark.parametrize("speed", [81.0, 1e9, 0.5, 1e-6])
def test_a_reference_speed_outside_what_the_arm_is_driven_at_is_a_field_error(
    tmp_path: Path, speed: float
) -> None:
    """Above the action scale's 80 mm/s it was a bare ValueError from the env; at 1e-6 mm/s the
    reference path was 7.5 billion points (56 GiB) before any check."""
    f = tmp_path / "p.toml"
    f.write_text(
        f'[protocol]\nname = "x"\nxy = "reference"\nreference_speed_mm_s = {speed!r}\n',
        encoding="utf-8",
    )
    with pytest.raises(ConfigFileError, match=r"p.toml.*protocol.reference_speed_mm_s"):
        load_protocol(str(f))


@pytest.mark.parametrize(
    ("key", "value"),
    [("damping_ratio", 1e12), ("damping_ratio", 0.0), ("friction_reference_speed", 1e-300)],
)
def test_a_dynamic_arm_constant_far_outside_physics_is_a_field_error(
    tmp_path: Path, key: str, value: float
) -> None:
    """Accepted before, and the episode failed with 'workspace' within six steps."""
    f = tmp_path / "d.toml"
    f.write_text(
        '[protocol]\nname = "d"\nxy = "reference"\narm = "dynamic"\n'
        f"[protocol.dynamics]\n{key} = {value!r}\n",
        encoding="utf-8",
    )
    with pytest.raises(ConfigFileError, match=rf"d.toml.*protocol.dynamics.{key}"):
        load_protocol(str(f))


@pytest.mark.parametrize(
    ("kwargs", "says"),
    [
        ({"xy": "refrence"}, "xy must be 'reference' or 'controller'"),
        ({"xy": "reference", "reference_speed_mm_s": 1e-6}, "reference_speed_mm_s must be"),
        ({"xy": "reference", "settle_s": 1e7}, "settle_s must be"),
        ({"xy": "reference", "arm": "wobbly"}, "arm must be"),
    ],
)
def test_a_protocol_made_in_code_is_checked_as_its_file_would_be(kwargs: dict, says: str) -> None:
    """A typo in xy ran the open protocol without a word; a speed of 1e-6 asked for 24 GiB."""
    from acord_bench.protocol import Protocol

    with pytest.raises(ValueError, match=says):
        Protocol(name="mine", description="", **kwargs)


def test_an_arm_made_in_code_keeps_to_the_files_ranges() -> None:
    from acord_bench.scenarios.arm_dynamics import ArmDynamics

    with pytest.raises(ValueError, match="physics_hz must be between 240 and 10000"):
        ArmDynamics(physics_hz=1e9)


@pytest.mark.parametrize("seed", [3.7, "3", -1, True])
def test_run_episode_takes_a_whole_seed_only(seed: object) -> None:
    """3.7 ran seed 3 and was recorded as 3.7; -1 was numpy's error."""
    from acord_bench.rollout import run_episode

    with pytest.raises(ValueError, match="seed must be a whole number"):
        run_episode("tracer", "house", "steady", seed)  # pyright: ignore[reportArgumentType]


def test_a_missing_protocol_file_is_named_once() -> None:
    with pytest.raises(ConfigFileError) as caught:
        load_protocol("/nonexistent/p.toml")
    assert "p.toml: no such protocol file" in str(caught.value)
    assert "no such no such" not in str(caught.value)


def test_episode_names_a_protocol_file_named_like_a_built_in_by_its_content(tmp_path: Path) -> None:
    """``episode --protocol my/paper.toml`` (other speed) wrote ``"protocol": "paper"`` to
    scores.json: the label a sweep's rows give it, ``paper#<hash>``, tells the two apart."""
    import json

    from acord_bench.cli import main

    faster = tmp_path / "paper.toml"
    faster.write_text(
        '[protocol]\nname = "paper"\nxy = "reference"\nreference_speed_mm_s = 80.0\n'
        "settle_s = 1.0\n",
        encoding="utf-8",
    )
    argv = ["episode", "--controller", "tracer", "--scenario", "triangle", "--out"]
    labels = []
    for protocol in ("paper", str(faster)):
        out = tmp_path / f"out{len(labels)}"
        assert main([*argv, str(out), "--protocol", protocol]) == 0
        scores = json.loads((out / "scores.json").read_text(encoding="utf-8"))
        labels.append(scores["config"]["protocol"])
    assert labels[0] == "paper" and labels[1].startswith("paper#")


def test_a_copy_of_a_protocol_with_another_description_is_the_same_protocol(tmp_path: Path) -> None:
    """Its description made it a protocol of its own: both ran as ``paper``, every episode
    twice in one section. Its name and what it does are one protocol: refused, naming both."""
    from acord_bench.errors import AcordBenchError
    from acord_bench.sweep.engine import plan

    copy = tmp_path / "mine.toml"
    copy.write_text(
        '[protocol]\nname = "paper"\ndescription = "mine"\nxy = "reference"\n'
        "reference_speed_mm_s = 40.0\nsettle_s = 1.0\n",
        encoding="utf-8",
    )
    assert load_protocol(str(copy)).as_dict() | {"description": ""} == (
        load_protocol("paper").as_dict() | {"description": ""}
    )
    with pytest.raises(AcordBenchError, match="are the same"):
        plan(["tracer"], ["heart"], ["steady"], [0], protocols=["paper", str(copy)])
