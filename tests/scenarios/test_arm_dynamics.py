"""The dynamic arm: a press and a tilt disturb the tracing, deterministically, and the
kinematic arm is untouched by it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.protocol import load_protocol
from acord_bench.rollout import EpisodeSeeds, rollout, run_episode
from acord_bench.scenarios.arm_dynamics import ArmDynamics, brush_force
from acord_bench.scenarios.env import PaintingEnv
from acord_bench.scenarios.world import PaintingWorld

DYNAMIC = load_protocol("paper-dynamic")


def _tracking_mm(trace: dict[str, np.ndarray], start: int = 30) -> np.ndarray:
    tip = np.stack([trace["tip_x"], trace["tip_y"]], axis=1)
    cmd = np.stack([trace["cmd_x"], trace["cmd_y"]], axis=1)
    return 1000.0 * np.linalg.norm(tip - cmd, axis=1)[start:]


def _fields(info: Mapping[str, Any]) -> dict[str, Any]:
    from acord_bench.rollout_trace import painting_fields

    return {
        **painting_fields(info),
        "cmd_x": info["commanded_xy"][0],
        "cmd_y": info["commanded_xy"][1],
    }


def _tracer(press_mm: float, protocol: str = "paper-dynamic", steps: int = 120) -> dict:
    from acord_bench.controllers.tracer import TracerController

    env = PaintingEnv("heart", max_steps=steps, **load_protocol(protocol).env_kwargs())
    try:
        record = rollout(
            env,
            TracerController(press=press_mm / 1000.0, pitch=0.0),
            seeds=EpisodeSeeds(3),
            fields=_fields,
        )
    finally:
        env.close()
    return record.trace


def test_brush_force_is_the_tufts_spring_and_viscous_friction() -> None:
    dyn = ArmDynamics()
    assert brush_force(dyn, -0.001, (0.04, 0.0)) == (0.0, 0.0, 0.0)  # above the paper
    fx, fy, fz = brush_force(dyn, 0.004, (0.04, -0.02))
    assert fz == pytest.approx(dyn.tuft_stiffness * 0.004)
    # against the motion, proportional to its speed and to the press
    assert fx < 0 < fy and fx / fy == pytest.approx(-2.0)
    fx2, _, _ = brush_force(dyn, 0.008, (0.04, -0.02))
    fx3, _, _ = brush_force(dyn, 0.004, (0.08, -0.04))
    assert fx2 == pytest.approx(2 * fx) and fx3 == pytest.approx(2 * fx)
    assert fx == pytest.approx(-dyn.friction_coefficient * fz)  # at the reference speed


def test_a_heavier_press_makes_a_larger_tracking_error_on_the_same_path() -> None:
    light, heavy = _tracer(2.0), _tracer(8.0)
    np.testing.assert_allclose(light["cmd_x"][:60], heavy["cmd_x"][:60])  # the same path
    assert _tracking_mm(heavy).mean() > 2.0 * _tracking_mm(light).mean()
    assert _tracking_mm(heavy).mean() > 0.5
    # on the kinematic arm the tip is where it was told, whatever the press
    assert _tracking_mm(_tracer(8.0, "paper")).max() < 0.01


def test_an_abrupt_pitch_step_gives_a_tip_transient_that_a_constant_pitch_does_not() -> None:
    """A pitch about the tip swings the whole wrist; the servos lag it, so the dynamic tip
    leaves the kinematic arm's for a moment, then settles (pressed in at the new tilt, the
    tuft's spring holds it a steady fraction of a millimetre away)."""

    def tips(arm: str, step: bool) -> np.ndarray:
        with PaintingWorld(arm=arm) as world:
            world.reset(world.paper_center, -0.004, 0.0)
            out = []
            for i in range(40):
                tilt = 4.0 if step and 10 <= i < 12 else 0.0  # 0.4 rad, as fast as it goes
                world.apply((0.0, 0.0, 0.0, tilt), 0.05)
                out.append(world.tip_state().position[:2].copy())
        return np.array(out)

    def gap_mm(step: bool) -> np.ndarray:
        return 1000.0 * np.linalg.norm(tips("dynamic", step) - tips("kinematic", step), axis=1)

    steady, stepped = gap_mm(False), gap_mm(True)
    assert steady.max() < 0.1
    assert stepped[10:22].max() > 1.0
    assert stepped[-10:].std() < 0.01 and stepped[-1] < 0.5 * stepped.max()  # it died away


def test_the_same_seed_gives_the_same_painting_on_the_dynamic_arm() -> None:
    a = run_episode("shared_autonomy", "heart", "steps", 4, protocol="paper-dynamic")
    b = run_episode("shared_autonomy", "heart", "steps", 4, protocol="paper-dynamic")
    assert a.paint is not None and b.paint is not None
    assert np.array_equal(a.paint, b.paint)
    assert {k: v for k, v in a.scores.items() if k != "wall_time_s"} == {
        k: v for k, v in b.scores.items() if k != "wall_time_s"
    }


def test_a_reused_world_gives_the_same_episodes_on_either_arm_as_a_new_one() -> None:
    """A sweep worker lends one world to every episode, of any protocol: no episode may
    depend on what that world ran before (physics state, motors, solver caches)."""
    fresh_kin = run_episode("tracer", "house", "steady", 2, protocol="paper")
    fresh_dyn = run_episode("tracer", "house", "steps", 2, protocol="paper-dynamic")
    with PaintingWorld() as world:
        run_episode("tracer", "heart", "steady", 5, protocol="open-dynamic", world=world)
        kin = run_episode("tracer", "house", "steady", 2, protocol="paper", world=world)
        assert world.arm == "kinematic"
        dyn = run_episode("tracer", "house", "steps", 2, protocol="paper-dynamic", world=world)
        assert world.arm == "dynamic"
        # Dynamic after dynamic: the physical arm's client is kept from episode to episode.
        run_episode("acord", "heart", "sweep", 3, protocol="open-dynamic", world=world)
        again = run_episode("tracer", "house", "steps", 2, protocol="paper-dynamic", world=world)
    for fresh, reused in ((fresh_kin, kin), (fresh_dyn, dyn), (fresh_dyn, again)):
        assert fresh.paint is not None and reused.paint is not None
        assert np.array_equal(fresh.paint, reused.paint)
        assert fresh.scores["coverage"] == reused.scores["coverage"]
        assert np.array_equal(fresh.trace["tip_x"], reused.trace["tip_x"])


def test_a_reused_world_follows_the_dynamics_each_episode_asks_for() -> None:
    """The physical arm is kept across episodes only while its constants stay the same: a
    softer servo in the next episode gets a drive with that servo, and moves as the arm of a
    new world with that servo does."""
    from acord_bench.scenarios.arm_dynamics import ArmDynamics

    soft = ArmDynamics(joint_bandwidth_hz=3.0)

    def tilt(world: PaintingWorld) -> np.ndarray:
        world.reset(world.paper_center, -0.004, 0.0)
        out = []
        for i in range(16):
            world.apply((0.0, 0.0, 0.0, 4.0 if 4 <= i < 6 else 0.0), 0.05)
            out.append(world.tip_state().position.copy())
        return np.array(out)

    with PaintingWorld(arm="dynamic") as stiff_world:
        stiff = tilt(stiff_world)
    with PaintingWorld(arm="dynamic", dynamics=soft) as soft_world:
        want = tilt(soft_world)
    assert not np.array_equal(stiff, want)  # the servo's constants show in the motion
    with PaintingWorld(arm="dynamic") as world:
        assert np.array_equal(tilt(world), stiff)
        world.set_arm("dynamic", soft)
        assert world.dynamics == soft
        assert np.array_equal(tilt(world), want)
        world.set_arm("dynamic")
        assert np.array_equal(tilt(world), stiff)


def test_dynamic_protocols_load_and_the_kinematic_ones_keep_their_store_keys() -> None:
    paper, dyn, open_dyn = (load_protocol(n) for n in ("paper", "paper-dynamic", "open-dynamic"))
    # A kinematic protocol's recorded definition (part of every store key) is what it was
    # before the dynamic arm existed, so committed results keep their keys.
    assert set(paper.as_dict()) == {"name", "description", "xy", "reference_speed_mm_s", "settle_s"}
    assert "arm" not in paper.env_kwargs()
    assert dyn.as_dict()["arm"] == "dynamic" and dyn.xy == "reference"
    assert dyn.dynamics == open_dyn.dynamics == ArmDynamics().as_dict()
    assert open_dyn.env_kwargs()["arm"] == "dynamic" and open_dyn.xy == "controller"


def test_bad_dynamics_in_a_protocol_file_name_the_file_and_field(tmp_path) -> None:
    from acord_bench.errors import ConfigFileError

    base = '[protocol]\nname = "mine"\nxy = "reference"\n'
    cases = {
        "kinematic.toml": (base + "[protocol.dynamics]\nphysics_hz = 480.0\n", "dynamics"),
        "fast.toml": (
            base + 'arm = "dynamic"\n[protocol.dynamics]\njoint_bandwidth_hz = 60.0\n',
            "too fast",
        ),
        "typo.toml": (base + 'arm = "dynamic"\n[protocol.dynamics]\nstiffnes = 1.0\n', "stiffnes"),
        "arm.toml": (base + 'arm = "floppy"\n', "arm"),
    }
    for name, (text, expected) in cases.items():
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        with pytest.raises(ConfigFileError, match=expected) as err:
            load_protocol(path)
        assert name in str(err.value)


def test_arm_dynamics_refuses_an_unstable_servo() -> None:
    with pytest.raises(ValueError, match="too fast"):
        ArmDynamics(joint_bandwidth_hz=40.0)
    with pytest.raises(ValueError, match="physics_hz"):
        ArmDynamics(physics_hz=100.0)
    assert ArmDynamics().substeps(0.05) == 12
    assert math.isclose(ArmDynamics(physics_hz=1000.0).substeps(0.05), 50)


def _dynamic_maker():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "data" / "make_dynamic_episode_digests.py"
    spec = importlib.util.spec_from_file_location("make_dynamic_episode_digests", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_dynamic_episodes_run_to_the_bits_recorded_before_the_drive_was_made_cheaper() -> None:
    """Every trace entry, the painting, the final info and the scores of full dynamic-arm
    episodes (``tests/data/dynamic_episode_digests.json``, made by
    ``tests/data/make_dynamic_episode_digests.py`` before issue 38's work on the env step and
    the drive) come out to the bit."""
    import json
    from pathlib import Path

    maker = _dynamic_maker()
    episode_maker = maker.episode_maker()
    data = Path(__file__).resolve().parents[1] / "data" / "dynamic_episode_digests.json"
    recorded = json.loads(data.read_text(encoding="utf-8"))["episodes"]
    assert {e["protocol"] for e in recorded} == {"paper-dynamic", "open-dynamic"}
    assert [
        (e["controller"], e["scenario"], e["user"], e["seed"], e["protocol"]) for e in recorded
    ] == maker.EPISODES
    with PaintingWorld() as world:
        for e in recorded:
            got = episode_maker.run(
                e["controller"], e["scenario"], e["user"], e["seed"], e["protocol"], world
            )
            want = e["digest"]
            differ = [k for k in want if k != "trace" and want[k] != got[k]]
            differ += [k for k in want["trace"] if want["trace"][k] != got["trace"].get(k)]
            assert differ == [], (e["controller"], e["protocol"], differ)


_angle = st.floats(-3.0, 3.0)


@settings(max_examples=200, deadline=None)
@given(
    start=st.lists(_angle, min_size=7, max_size=7),
    end=st.lists(_angle, min_size=7, max_size=7),
    n=st.integers(1, 40),
    kp=st.floats(1.0, 1e5),
    kd=st.floats(0.0, 1e3),
    dt=st.floats(1e-3, 0.2),
)
def test_the_compiled_plan_gains_are_numpys_bits(
    start: list[float], end: list[float], n: int, kp: float, kd: float, dt: float
) -> None:
    from acord_bench.scenarios import arm_dynamics

    kernels = arm_dynamics._kernels()
    if kernels is None:
        pytest.skip("numba is not installed: only the numpy gains run here")
    a, b = np.array(start), np.array(end)
    fractions = np.arange(1, n + 1, dtype=float) / n
    step = b - a
    want = kp * (a + fractions[:, None] * step) + kd * (step / dt)
    got = kernels.plan_gains(a, b, fractions, kp, kd, dt)
    assert got.shape == want.shape and got.tobytes() == want.tobytes()


def test_the_drive_moves_the_arm_to_the_same_bits_with_numpy_or_compiled(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A pressed, tilting stretch of a dynamic episode: every joint angle and the painting
    the same with the drive's compiled arithmetic and with numpy's."""
    from acord_bench.scenarios import arm_dynamics

    if arm_dynamics._kernels() is None:
        pytest.skip("numba is not installed")

    def run() -> tuple[list[float], bytes]:
        env = PaintingEnv("heart", **DYNAMIC.env_kwargs())
        try:
            env.reset(seed=4)
            angles: list[float] = []
            for k in range(40):
                env.step(np.array([0.0, 0.0, -0.5 if k < 12 else 0.0, 0.4 * math.sin(k / 5)]))
                angles += env.world.joint_positions().tolist()
            return angles, env.canvas.paint.tobytes()
        finally:
            env.close()

    compiled = run()
    # the torques in Python (the plan's gains still compiled), then everything numpy's
    monkeypatch.setattr(arm_dynamics, "_drive_kernels", lambda: None)
    assert run() == compiled
    monkeypatch.setattr(arm_dynamics, "_kernels", lambda: None)
    assert run() == compiled


@pytest.mark.parametrize("steps", [1, 2, 12])
def test_a_pressed_drive_ends_at_the_same_bits_compiled_or_in_python(
    steps: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The drive alone, its tip pressed 4 mm into the paper and driven along a plan, with
    one, two or twelve physics steps a control step (one: numpy's product is kept for the
    plan, as numpy's matmul takes another routine there): every joint angle the same with
    the compiled arithmetic as with Python's and numpy's, and a renewed drive chooses its
    arithmetic again."""
    import pybullet as p

    from acord_bench.scenarios import arm_dynamics
    from acord_bench.scenarios.arm_dynamics import JointImpedanceDrive
    from acord_bench.scenarios.world import PAPER_TOP

    if arm_dynamics._drive_kernels() is None:
        pytest.skip("numba is not installed")
    with PaintingWorld() as world:
        brush = world.brush
    q0 = [0.0, 0.35, math.pi, -2.0, 0.0, 1.0, math.pi / 2]
    dt = steps / 240.0

    def run(drive: JointImpedanceDrive) -> list[float]:
        drive.place(q0)
        tip = p.getLinkState(drive.body, drive.tip_link, 0, 1, physicsClientId=drive.cid)
        drive.paper_top = tip[4][2] + 0.004
        angles: list[float] = []
        q = list(q0)
        for k in range(30):
            target = [a + 0.002 * math.sin(k / 4 + j) for j, a in enumerate(q)]
            angles += drive.follow(q, target, dt)
            q = target
        return angles

    drive = JointImpedanceDrive(brush, PAPER_TOP, ArmDynamics())
    try:
        compiled = run(drive)
        assert drive._servo is not None and drive._servo[0] is not None
        # the compiled plan rows where numpy's matmul calls dgemm (two steps or more)
        assert (drive._frames[dt][3] is None) == (steps == 1)
        monkeypatch.setattr(arm_dynamics, "_drive_kernels", lambda: None)
        monkeypatch.setattr(arm_dynamics, "_kernels", lambda: None)
        drive.renew()
        assert run(drive) == compiled
        assert drive._servo == (None, 0)
    finally:
        drive.close()
    assert len(compiled) == 30 * 7 and all(map(math.isfinite, compiled))
