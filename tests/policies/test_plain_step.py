"""A plain head's step as one compiled call (issue 38): the network input's scaling, the
forward pass and the clip in one call give the head's own serve to the bit (its command and
its touch), for the shipped paper-protocol policies on any observation; a head that is not
plain, a pass torch runs, or a step that disagrees on its probe is served by the head."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from acord_bench.kernel_loader import NUMPY_KERNELS_ENV, numpy_kernels_asked
from acord_bench.policies.head import PolicyHead
from acord_bench.policies.serving import (
    ACORD_PAPER_POLICY_NAME,
    ACORD_POLICY_NAME,
    PolicyStep,
    library_policy_name,
    load_painting_policy,
    painting_head,
)
from acord_bench.scenarios.styles import load_styles

pytest.importorskip("torch")
kernels = pytest.importorskip("acord_bench.policies.actor_kernels")
needs_mkl = pytest.mark.skipif(
    kernels.torch_blas() is None or numpy_kernels_asked(),
    reason=f"torch here is not an MKL build, or {NUMPY_KERNELS_ENV} asks for torch's pass",
)

_PAPER = (ACORD_PAPER_POLICY_NAME, library_policy_name(load_styles().presets[2].name, "paper"))


def _pair(name: str) -> tuple[PolicyStep, PolicyStep]:
    """Two steps of the shipped policy ``name`` (the base observation's size as its
    controller serves it): one compiled, one served by its head."""
    actor = load_painting_policy(None, name)
    base = 24 if name == ACORD_PAPER_POLICY_NAME else None
    head = painting_head(actor, base)
    compiled, served = PolicyStep(head.start(), actor.run()), PolicyStep(head.start(), actor.run())
    served._plain = None
    return compiled, served


_ENTRY = st.floats(width=32, allow_nan=True, allow_infinity=True) | st.floats(
    -0.0625, 0.0625, width=32
)


@needs_mkl
@pytest.mark.parametrize("name", _PAPER)
@settings(max_examples=300, deadline=None)
@given(raws=st.lists(arrays(np.float32, 24, elements=_ENTRY), min_size=1, max_size=4))
def test_a_plain_step_is_the_head_s_serve_to_the_bit(name: str, raws: list[np.ndarray]) -> None:
    compiled, served = _pair(name)
    assert compiled._plain is not None, "a shipped paper policy takes the compiled step here"
    for step in (compiled, served):
        step.head.reset()
        step.run.x[:] = 0.25  # what the head does not write (ACORD's k) stays
    with np.errstate(all="ignore"):
        for raw in raws:
            got, want = compiled(raw), served(raw)
            assert got.dtype == np.float32 and got.shape == (4,)
            assert got.tobytes() == want.tobytes()
            assert compiled.head.rules.touched == served.head.rules.touched
            assert compiled.run.x.tobytes() == served.run.x.tobytes()


@needs_mkl
def test_each_step_returns_a_new_command() -> None:
    compiled, _ = _pair(ACORD_PAPER_POLICY_NAME)
    raw = np.full(24, 0.01, np.float32)
    first = compiled(raw)
    kept = first.copy()
    second = compiled(raw)
    assert first is not second and first.tobytes() == kept.tobytes() == second.tobytes()


def test_a_head_with_rules_or_a_filter_is_served_by_the_head() -> None:
    # The open protocol's policy: the waypoint frame, the cap, the filter and the tracing
    # rules: not plain, no compiled step (the head serves it, as before).
    actor = load_painting_policy(None, ACORD_POLICY_NAME)
    head = painting_head(actor, 24).start()
    assert head.plain_inputs() is None
    assert PolicyStep(head, actor.run())._plain is None


def test_a_plain_head_says_what_the_network_is_given() -> None:
    scale = tuple(float(i + 1) for i in range(24))
    inputs = PolicyHead(scale, (2, 3), action_dim=2).start().plain_inputs()
    assert inputs is not None
    picks, factors, tip_z, size = inputs
    assert picks == (2, 3) and factors.tolist() == [3.0, 4.0] and size == 24
    assert tip_z == 2  # the tip position's z
    every = PolicyHead(scale).start().plain_inputs()
    assert every is not None and every[0] == tuple(range(24))


@needs_mkl
def test_a_step_that_disagrees_on_its_probe_is_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(kernels, "_PLAIN_PROBED", {})
    monkeypatch.setattr(kernels, "_plain_agrees", lambda step, head, run: False)
    compiled, served = _pair(ACORD_PAPER_POLICY_NAME)
    assert compiled._plain is None
    raw = np.full(24, 0.01, np.float32)
    assert compiled(raw).tobytes() == served(raw).tobytes()


@needs_mkl
def test_the_probe_catches_other_bits() -> None:
    compiled, _ = _pair(ACORD_PAPER_POLICY_NAME)
    step = compiled._plain
    assert step is not None
    head, run = compiled.head, compiled.run
    assert kernels._plain_agrees(step, head, run)
    factors = np.nextafter(step.factors, np.float32(np.inf))
    off = kernels.PlainStep(step.compiled, step.head, factors, step.shape)
    assert not kernels._plain_agrees(off, head, run)


def test_without_the_compiled_pass_the_head_serves(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ACORD_BENCH_NUMPY_KERNELS", "1")
    actor = load_painting_policy(None, ACORD_PAPER_POLICY_NAME)
    head = painting_head(actor, 24)
    step = PolicyStep(head.start(), actor.run())
    assert step._plain is None
    raw = np.full(24, 0.01, np.float32)
    want = np.array(head.start().serve(raw, actor.run()), dtype=np.float32)
    assert step(raw).tobytes() == want.tobytes()
