"""An ``open`` policy's step as its tracing rules then one compiled call (issue 38): the
network input's scaling, the forward pass and the command (the waypoint frame, the cap, the
filter and the settle-first hold) give the head's own serve to the bit, step after step
(the rules' corner memory and touch included), for the shipped open-protocol policies on
any observation; a held decision, a pass torch runs, or a step that disagrees on its probe
is served by the head."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from acord_bench.kernel_loader import NUMPY_KERNELS_ENV, numpy_kernels_asked
from acord_bench.policies.head import PolicyHead
from acord_bench.policies.head_observation import layout
from acord_bench.policies.serving import (
    ACORD_POLICY_NAME,
    PolicyStep,
    library_policy_name,
    load_painting_policy,
    painting_head,
)
from acord_bench.scenarios.styles import load_styles

pytest.importorskip("torch")
kernels = pytest.importorskip("acord_bench.policies.actor_kernels")
head_kernels = pytest.importorskip("acord_bench.policies.head_step_kernels")
needs_mkl = pytest.mark.skipif(
    kernels.torch_blas() is None or numpy_kernels_asked(),
    reason=f"torch here is not an MKL build, or {NUMPY_KERNELS_ENV} asks for torch's pass",
)

_OPEN = (ACORD_POLICY_NAME, library_policy_name(load_styles().presets[4].name, "open"))


def _pair(name: str, head: PolicyHead | None = None) -> tuple[PolicyStep, PolicyStep]:
    """Two steps of the shipped policy ``name`` (its own head, or ``head``): one compiled,
    one served by its head."""
    actor = load_painting_policy(None, name)
    if head is None:
        head = painting_head(actor, 24 if name == ACORD_POLICY_NAME else None)
    compiled, served = PolicyStep(head.start(), actor.run()), PolicyStep(head.start(), actor.run())
    served._ruled = None
    return compiled, served


_ENTRY = st.floats(width=32, allow_nan=True, allow_infinity=True) | st.floats(
    -0.0625, 0.0625, width=32
)


def _painting(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """Observations of a stroke: the tip lowered onto the paper and moving along waypoint
    offsets that turn sharply now and then (so the corner memory holds and lets go), with
    previous commands in [-1, 1]."""
    named = layout()
    tip, waypoints = named["tip_position"], named["waypoints"]
    previous = named["previous_action"]
    out, heading, x, y = [], 0.0, 0.0, 0.0
    for i in range(n):
        raw = rng.normal(0.0, 0.05, 24).astype(np.float32)
        if i % 7 == 0:
            heading += rng.choice([0.3, 2.4])  # a gentle turn or a sharp corner
        x, y = x + 0.002 * np.cos(heading), y + 0.002 * np.sin(heading)
        raw[tip.start], raw[tip.start + 1] = x, y
        raw[tip.start + 2] = 0.01 - 0.0005 * i  # lowered: touches after 20 steps
        for j in range(waypoints.start, waypoints.stop, 2):
            step = 0.004 * (1 + (j - waypoints.start) // 2)
            raw[j], raw[j + 1] = step * np.cos(heading), step * np.sin(heading)
        raw[previous] = rng.uniform(-1.0, 1.0, previous.stop - previous.start)
        out.append(raw)
    return out


@needs_mkl
@pytest.mark.parametrize("name", _OPEN)
def test_an_open_policy_s_step_is_the_head_s_serve_through_a_stroke(name: str) -> None:
    compiled, served = _pair(name)
    assert compiled._plain is None and compiled._ruled is not None, "the one-call path"
    rng = np.random.default_rng(38)
    for episode in range(3):
        for step in (compiled, served):
            step.head.reset()
            step.run.x[:] = 0.25  # what the head does not write (ACORD's k) stays
        for raw in _painting(rng, 60):
            got, want = compiled(raw), served(raw)
            assert got.dtype == np.float32 and got.shape == (4,)
            assert got.tobytes() == want.tobytes(), episode
            assert compiled.head.rules.touched == served.head.rules.touched
            assert compiled.head.rules.corners.holding == served.head.rules.corners.holding
            assert compiled.run.x.tobytes() == served.run.x.tobytes()


@needs_mkl
@pytest.mark.parametrize("name", _OPEN)
@settings(max_examples=200, deadline=None)
@given(raws=st.lists(arrays(np.float32, 24, elements=_ENTRY), min_size=1, max_size=4))
def test_an_open_policy_s_step_is_the_head_s_serve_to_the_bit(
    name: str, raws: list[np.ndarray]
) -> None:
    compiled, served = _pair(name)
    for step in (compiled, served):
        step.head.reset()
    with np.errstate(all="ignore"):
        for raw in raws:
            got, want = compiled(raw), served(raw)
            assert got.tobytes() == want.tobytes()
            assert compiled.head.rules.touched == served.head.rules.touched


@needs_mkl
@pytest.mark.parametrize(
    "changes",
    [
        {"action_frame": "world"},
        {"speed_cap": None},
        {"action_filter": 0.0, "filter_axes": None},
        {"filter_axes": None},
        {"corner_hold": False, "settle_first": False},
        {"action_frame": "world", "speed_cap": None, "action_filter": 0.0},
    ],
)
def test_each_part_of_the_command_is_the_head_s(changes: dict[str, object]) -> None:
    # the open policy's weights under heads with one part or another off: each is served
    # by the one call (its probe passed) and gives the head's bits
    actor = load_painting_policy(None, ACORD_POLICY_NAME)
    head = dataclasses.replace(painting_head(actor, 24), **changes)  # pyright: ignore[reportArgumentType]
    compiled, served = _pair(ACORD_POLICY_NAME, head)
    assert compiled._plain is None and compiled._ruled is not None
    rng = np.random.default_rng(7)
    for raw in _painting(rng, 40):
        assert compiled(raw).tobytes() == served(raw).tobytes()


def test_a_held_decision_is_served_by_the_head() -> None:
    actor = load_painting_policy(None, ACORD_POLICY_NAME)
    head = dataclasses.replace(painting_head(actor, 24), action_repeat=2)
    assert head.start().step_inputs() is None
    assert PolicyStep(head.start(), actor.run())._ruled is None


@needs_mkl
def test_a_step_that_disagrees_on_its_probe_is_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(head_kernels, "_PROBED", {})
    monkeypatch.setattr(head_kernels, "_agrees", lambda step, head, run: False)
    compiled, served = _pair(ACORD_POLICY_NAME)
    assert compiled._ruled is None
    raw = np.full(24, 0.01, np.float32)
    assert compiled(raw).tobytes() == served(raw).tobytes()


@needs_mkl
def test_the_probe_catches_other_bits() -> None:
    compiled, _ = _pair(ACORD_POLICY_NAME)
    step = compiled._ruled
    assert step is not None
    head, run = compiled.head, compiled.run
    assert head_kernels._agrees(step, head, run)
    off = [
        head_kernels.HeadStep(
            step.compiled,
            step.head,
            np.nextafter(step.factors, np.float32(np.inf)),
            step.floats,
            step.shape,
        ),
        head_kernels.HeadStep(
            step.compiled, step.head, step.factors, step.floats * [1, 1, 0.5, 1, 1], step.shape
        ),
    ]
    for other in off:
        assert not head_kernels._agrees(other, head, run)


def test_without_the_compiled_pass_the_head_serves(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ACORD_BENCH_NUMPY_KERNELS", "1")
    actor = load_painting_policy(None, ACORD_POLICY_NAME)
    head = painting_head(actor, 24)
    step = PolicyStep(head.start(), actor.run())
    assert step._plain is None and step._ruled is None
    raw = np.full(24, 0.01, np.float32)
    want = np.array(head.start().serve(raw, actor.run()), dtype=np.float32)
    assert step(raw).tobytes() == want.tobytes()
