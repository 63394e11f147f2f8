"""The policy head's per-step work (issue 38): the command on plain floats and the tracing
rules' observation give the array functions' results to the bit, on any action and any
observation; a malformed output or head is refused."""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.policies import head_command
from acord_bench.policies.head import (
    PolicyCommand,
    PolicyHead,
    TracingRules,
    cap_speed,
    low_pass,
    observation_scale,
    previous_action,
    waypoint_frame_to_world,
)
from acord_bench.scenarios.corners import CornerMemory
from acord_bench.scenarios.env import observation_layout

LAYOUT = observation_layout(2)
SIZE = LAYOUT["progress"].stop

#: float32 entries, with the values the steps branch on: exact zeros, both signs, beyond the
#: [-1, 1] clip, and NaN.
entry = st.one_of(
    st.floats(-3.0, 3.0, width=32), st.sampled_from([0.0, -0.0, 1.0, -1.0, 0.5, float("nan")])
)
#: A waypoint offset (m): on the waypoint, millimetres away, or centimetres.
offset = st.one_of(
    st.just(0.0),
    st.floats(-0.003, 0.003).map(lambda v: float(np.float32(v))),
    st.floats(-0.05, 0.05),
)
commands = st.builds(
    PolicyCommand,
    action_filter=st.sampled_from([0.0, 0.5, 0.3, 0.9]),
    speed_cap=st.sampled_from([None, 0.5, 1.0, 0.05]),
    filter_axes=st.sampled_from([None, (0, 1), (2, 3), (1,), (0, 0, 3)]),
    action_frame=st.sampled_from(["world", "waypoint"]),
)


def _observation(waypoint: list[float], previous: list[float]) -> np.ndarray:
    obs = np.zeros(SIZE, dtype=np.float32)
    obs[LAYOUT["waypoints"]] = waypoint
    obs[LAYOUT["previous_action"]] = previous
    return obs


def _reference(command: PolicyCommand, action: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """The command as the array functions make it (the head's steps before issue 38)."""
    out = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
    if command.action_frame == "waypoint":
        out = waypoint_frame_to_world(out, obs)
    return low_pass(
        cap_speed(out, command.speed_cap),
        previous_action(obs),
        command.action_filter,
        command.filter_axes,
    )


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@settings(max_examples=400, deadline=None)
@given(
    command=commands,
    action=st.lists(entry, min_size=4, max_size=4),
    waypoint=st.lists(offset, min_size=4, max_size=4),
    previous=st.lists(entry.filter(lambda v: v == v), min_size=4, max_size=4),
)
def test_the_command_on_floats_is_the_array_steps_to_the_bit(
    command: PolicyCommand, action: list[float], waypoint: list[float], previous: list[float]
) -> None:
    obs = _observation(waypoint, previous)
    act = np.array(action, dtype=np.float32)
    want = _reference(command, act, obs)
    assert _same(command(act, obs), want)
    scaled = obs * observation_scale()  # the head reads the scaled observation as well
    assert _same(command(act, scaled), _reference(command, act, scaled))
    # the compiled command and the Python path alike (a float64 observation takes the
    # Python path)
    with mock.patch.object(head_command, "_kernels", lambda: None):
        assert _same(command(act, obs), want)
    assert _same(command(act, obs.astype(np.float64)), want)


@settings(max_examples=100, deadline=None)
@given(
    output=st.lists(entry, min_size=2, max_size=2),
    waypoint=st.lists(offset, min_size=4, max_size=4),
)
def test_a_style_only_output_is_padded_with_zero_x_y(
    output: list[float], waypoint: list[float]
) -> None:
    head = PolicyHead(tuple(observation_scale().tolist()), action_dim=2)
    run = head.start()
    obs = _observation(waypoint, [0.0] * 4)
    padded = np.array([0.0, 0.0, *output], dtype=np.float32)
    assert _same(
        run.command(np.array(output, np.float32), obs), _reference(PolicyCommand(), padded, obs)
    )


class _ArrayRules:
    """TracingRules.observe as it was written on arrays (before issue 38)."""

    def __init__(self, corner_turns: str) -> None:
        self.corners = CornerMemory(release_on_pass=True, path_turns=corner_turns == "path")
        self.touched = False

    def observe(self, observation: np.ndarray) -> np.ndarray:
        obs = np.array(observation, dtype=np.float32).reshape(-1)
        tip = obs[LAYOUT["tip_position"]].astype(float)
        if tip[2] <= 0.0:
            self.touched = True
        ahead = obs[LAYOUT["waypoints"]].astype(float).reshape(-1, 2)
        aim = self.corners.aim(tip[:2], tip[:2] + ahead[0])
        if self.corners.holding:
            shown = np.concatenate([[aim - tip[:2]], ahead[:-1]]).reshape(-1)
            obs[LAYOUT["waypoints"]] = shown.astype(np.float32)
        return obs


@settings(max_examples=60, deadline=None)
@given(
    turns=st.sampled_from(["tip", "path"]),
    seed=st.integers(0, 2**32 - 1),
    length=st.integers(1, 60),
)
def test_the_tracing_rules_show_what_the_array_rules_showed(
    turns: str, seed: int, length: int
) -> None:
    # A tip walking a zig-zag path whose next waypoint the env moves on a few mm early, so
    # corners are remembered, held, reached and passed.
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.uniform(-0.01, 0.01, size=(length + 2, 2)), axis=0)
    rules, reference = (
        TracingRules(corner_hold=True, settle_first=True, corner_turns=turns),
        _ArrayRules(turns),
    )
    tip = np.zeros(3)
    index = 0
    for _ in range(4 * length):
        if index < length and np.linalg.norm(path[index] - tip[:2]) < rng.uniform(0.0, 0.006):
            index += 1
        obs = np.zeros(SIZE, dtype=np.float32)
        obs[LAYOUT["tip_position"]] = tip
        obs[LAYOUT["waypoints"]] = (path[index : index + 2] - tip[:2]).reshape(-1)
        shown = rules.observe(obs)
        assert _same(shown, reference.observe(obs))
        assert rules.touched == reference.touched
        step = shown[LAYOUT["waypoints"]][:2].astype(float)
        tip[:2] += 0.6 * step + rng.normal(0.0, 0.0005, 2)
        tip[2] = rng.choice([0.002, -0.001])


@pytest.mark.parametrize("cap", [None, 0.5, 0.05, 1.0])
def test_an_x_y_at_the_cap_or_at_full_speed_is_shortened_as_np_hypot_decides(
    cap: float | None,
) -> None:
    # Lengths within a few float32 ulps of the cap (or of 1, the waypoint frame's full
    # speed), where a shortcut on the sum of squares would decide wrongly if it were too bold.
    rng = np.random.default_rng(7)
    frame = PolicyCommand(speed_cap=cap, action_frame="waypoint")
    world = PolicyCommand(speed_cap=cap)
    for k in range(-60, 61):
        for angle in rng.uniform(0.0, 2 * np.pi, 8):
            length = (1.0 if cap is None else cap) * (1.0 + k * 1e-8)
            xy = [length * np.cos(angle), length * np.sin(angle)]
            action = np.array([*xy, 0.25, -0.5], dtype=np.float32)
            obs = _observation([0.01, 0.003, 0.02, 0.0], [0.0] * 4)
            assert _same(world(action, obs), _reference(world, action, obs))
            assert _same(frame(action, obs), _reference(frame, action, obs))
            # the frame's own shortening, against np.hypot taken every time
            r0, r1 = (float(v) for v in obs[LAYOUT["waypoints"]][:2])
            al0, al1 = r0 / float(np.hypot(r0, r1)), r1 / float(np.hypot(r0, r1))
            a0, a1 = (float(v) for v in action[:2])
            x, y = a0 * al0 + a1 * -al1, a0 * al1 + a1 * al0
            speed = float(np.hypot(x, y))
            if speed > 1.0:
                x, y = x / speed, y / speed
            turned = waypoint_frame_to_world(action, obs)
            assert turned[:2].tolist() == np.array([x, y], dtype=np.float32).tolist()


class _Network:
    """A network for the head to serve (numpy, float32): its input in ``x``, as the actor's
    ``run()`` has it; ``of`` is the same map of an input given."""

    def __init__(self, inputs: int, outputs: int, rng: np.random.Generator) -> None:
        self.x = np.zeros(inputs, dtype=np.float32)
        self.weights = rng.normal(size=(outputs, inputs)).astype(np.float32)

    def of(self, x: np.ndarray) -> np.ndarray:
        return np.tanh(self.weights @ np.asarray(x, dtype=np.float32)).astype(np.float32)

    def __call__(self) -> np.ndarray:
        return self.of(self.x)


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    action_dim=st.sampled_from([2, 4]),
    entries=st.sampled_from([None, (2, 3), (0, 5, 2)]),
    extra=st.sampled_from([0, 2]),
    repeat=st.integers(1, 3),
    command=commands,
    corner_hold=st.booleans(),
    settle_first=st.booleans(),
)
def test_serving_into_the_network_s_buffer_is_act_to_the_bit(
    seed: int,
    action_dim: int,
    entries: tuple[int, ...] | None,
    extra: int,
    repeat: int,
    command: PolicyCommand,
    corner_hold: bool,
    settle_first: bool,
) -> None:
    rng = np.random.default_rng(seed)
    head = PolicyHead(
        tuple(observation_scale().tolist()),
        observation_entries=entries,
        action_dim=action_dim,
        action_frame=command.action_frame,
        speed_cap=command.speed_cap,
        action_filter=command.action_filter,
        filter_axes=command.filter_axes,
        action_repeat=repeat,
        corner_hold=corner_hold,
        settle_first=settle_first,
        corner_turns="path",
    )
    network = _Network(head.input_size + extra, action_dim, rng)
    acting, serving = head.start(), head.start()
    for run in (acting, serving):
        run.reset()
    for _ in range(12):
        obs = rng.normal(0.0, 0.01, SIZE).astype(np.float32)
        obs[LAYOUT["tip_position"]][2] = rng.choice([0.003, -0.001])
        obs[LAYOUT["previous_action"]] = rng.uniform(-1.0, 1.0, 4)
        tail = rng.uniform(0.0, 1.0, extra).astype(np.float32)  # ACORD's k, say
        network.x[head.input_size :] = tail
        expected = acting.act(obs, lambda seen, k=tail: network.of(np.concatenate((seen, k))))
        got = np.array(serving.serve(obs, network), dtype=np.float32)
        assert _same(got, expected)


def test_a_command_of_the_wrong_size_or_a_head_with_bad_axes_is_refused() -> None:
    obs = np.zeros(SIZE, dtype=np.float32)
    with pytest.raises(ValueError, match="4 entries, got 3"):
        PolicyCommand()(np.zeros(3, np.float32), obs)
    run = PolicyHead(tuple(observation_scale().tolist())).start()
    with pytest.raises(ValueError, match="has 3 entries; a painting head takes 2 or 4"):
        run.command(np.zeros(3, np.float32), obs)
    with pytest.raises(ValueError, match="filter_axes must be command entries in 0..3"):
        PolicyHead(tuple(observation_scale().tolist()), filter_axes=(4,))
    with pytest.raises(ValueError, match="action_frame must be one of"):
        PolicyCommand(action_frame="tool")


@settings(max_examples=40, deadline=None)
@given(
    turns=st.sampled_from(["tip", "path"]),
    corner_hold=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_showing_a_flat_float32_observation_is_observing_it_without_the_copy(
    turns: str, corner_hold: bool, seed: int
) -> None:
    # The same walk as above: show (the serving path) and observe (a copy every time) show
    # the same entries and keep the same state; show hands back the raw observation itself
    # where the rules change nothing, and never writes into it.
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.uniform(-0.01, 0.01, size=(32, 2)), axis=0)
    showing, observing = (
        TracingRules(corner_hold=corner_hold, settle_first=True, corner_turns=turns)
        for _ in range(2)
    )
    tip, index, held = np.zeros(3), 0, 0
    for _ in range(120):
        if index < 30 and np.linalg.norm(path[index] - tip[:2]) < rng.uniform(0.0, 0.006):
            index += 1
        raw = np.zeros(SIZE, dtype=np.float32)
        raw[LAYOUT["tip_position"]] = tip
        raw[LAYOUT["waypoints"]] = (path[index : index + 2] - tip[:2]).reshape(-1)
        before = raw.copy()
        shown = showing.show(raw)
        assert _same(shown, observing.observe(raw))
        assert _same(raw, before)
        assert showing.touched == observing.touched
        assert showing.corners.holding == observing.corners.holding
        if showing.corners.holding:
            held += 1
            assert shown is not raw
        else:
            assert shown is raw
        step = shown[LAYOUT["waypoints"]][:2].astype(float)
        tip[:2] += 0.6 * step + rng.normal(0.0, 0.0005, 2)
        tip[2] = rng.choice([0.002, -0.001])


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    action_dim=st.sampled_from([2, 4]),
    entries=st.sampled_from([None, (2, 3), (0, 5, 2)]),
    extra=st.sampled_from([0, 2]),
    outputs=st.lists(st.lists(entry, min_size=4, max_size=4), min_size=1, max_size=8),
)
def test_a_plain_head_serves_its_step_as_act_does_to_the_bit(
    seed: int,
    action_dim: int,
    entries: tuple[int, ...] | None,
    extra: int,
    outputs: list[list[float]],
) -> None:
    # A head with no rule, no repeat and a command that only clips (the paper protocol's
    # learned policies) takes serve's one-call path; the network's outputs include NaN, -0.0
    # and values past the clip.
    rng = np.random.default_rng(seed)
    head = PolicyHead(
        tuple(observation_scale().tolist()), observation_entries=entries, action_dim=action_dim
    )
    network = _Network(head.input_size + extra, action_dim, rng)
    acting, serving = head.start(), head.start()
    assert serving._plain  # the one-call path
    for wanted in outputs:
        out = np.array(wanted[:action_dim], dtype=np.float32)
        obs = rng.normal(0.0, 0.01, SIZE).astype(np.float32)
        obs[LAYOUT["tip_position"]][2] = rng.choice([0.003, -0.001])
        network.x[head.input_size :] = rng.uniform(0.0, 1.0, extra).astype(np.float32)
        seen: list[np.ndarray] = []

        def decide(
            x: np.ndarray, seen: list[np.ndarray] = seen, out: np.ndarray = out
        ) -> np.ndarray:
            seen.append(np.asarray(x, dtype=np.float32).copy())
            return out

        expected = acting.act(obs, decide)
        served = _ServedNetwork(network.x, out)
        got = np.array(serving.serve(obs, served), dtype=np.float32)
        assert _same(got, expected)
        assert _same(served.x[: head.input_size], seen[0])
        assert serving.rules.touched == acting.rules.touched


class _ServedNetwork:
    """A network whose answer is given (``out``), its input buffer ``x``."""

    def __init__(self, x: np.ndarray, out: np.ndarray) -> None:
        self.x, self.out = x, out

    def __call__(self) -> np.ndarray:
        return self.out.copy()


@pytest.mark.parametrize("frame", ["world", "waypoint"])
@pytest.mark.parametrize("axes", [None, (0, 1), (3,)])
def test_the_compiled_command_is_the_python_path_s_on_many_steps(
    frame: str, axes: tuple[int, ...] | None, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Policy outputs around full speed and the cap (the lengths and the shortening decide
    # there), waypoints near and far; NaN and -0.0 compared as bits.
    rng = np.random.default_rng(11)
    command = PolicyCommand(0.5, 0.5, axes, frame)
    cases = []
    for _ in range(2000):
        obs = _observation(rng.normal(0.0, 0.01, 4).tolist(), rng.uniform(-1, 1, 4).tolist())
        action = rng.uniform(-1.5, 1.5, 4).astype(np.float32)
        action[: rng.integers(0, 3)] = rng.choice([0.0, -0.0, np.nan, 1.0])
        cases.append((action.tolist(), obs))
    compiled = [np.array(command.values(a, obs), np.float32).tobytes() for a, obs in cases]
    monkeypatch.setattr(head_command, "_kernels", lambda: None)
    python = [np.array(command.values(a, obs), np.float32).tobytes() for a, obs in cases]
    assert compiled == python


@pytest.mark.parametrize(
    "scale", [["x"] * 24, [None] * 24, [float("nan")] * 24, [1e300] * 23 + [-1.0], [True] * 24]
)
def test_a_manifests_observation_scale_must_be_positive_finite_numbers(scale: list) -> None:
    """A scale of text or nothing was a raw ValueError or TypeError; NaN loaded and made every
    action NaN (each episode then a controller_error); a negative factor turns a feature."""
    from acord_bench.errors import CheckpointError

    manifest = {"extra": {"observation_scale": scale}, "architecture": {"actor": {"action_dim": 4}}}
    with pytest.raises(CheckpointError, match="observation_scale must be positive finite"):
        PolicyHead.from_manifest(manifest)


def test_the_shipped_scale_is_a_manifests_scale() -> None:
    scale = observation_scale().tolist()
    manifest = {"extra": {"observation_scale": scale}, "architecture": {"actor": {"action_dim": 4}}}
    assert PolicyHead.from_manifest(manifest).observation_scale == tuple(scale)
