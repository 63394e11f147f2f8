"""The forward pass as one compiled call (issue 38): where torch is an MKL build, a
controller's step runs torch's own BLAS and tanh kernels without torch's dispatch, and so
gives torch's action to the bit; where it would not (another activation, the kernels
switched off, a pass that disagrees on the probe), torch runs the pass as before."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from acord_bench.kernel_loader import NUMPY_KERNELS_ENV, numpy_kernels_asked
from acord_bench.policies import actor as actor_module
from acord_bench.policies.serving import (
    ACORD_PAPER_POLICY_NAME,
    ACORD_POLICY_NAME,
    library_policy_name,
    load_painting_policy,
)
from acord_bench.scenarios.styles import load_styles

torch = pytest.importorskip("torch")
kernels = pytest.importorskip("acord_bench.policies.actor_kernels")
needs_mkl = pytest.mark.skipif(
    kernels.torch_blas() is None or numpy_kernels_asked(),
    reason=f"torch here is not an MKL build, or {NUMPY_KERNELS_ENV} asks for torch's pass",
)


def _shipped() -> list[str]:
    first_style = load_styles().presets[0].name
    return [
        ACORD_POLICY_NAME,
        ACORD_PAPER_POLICY_NAME,
        library_policy_name(first_style, "open"),
        library_policy_name(first_style, "paper"),
    ]


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float32).tobytes()


@needs_mkl
@pytest.mark.parametrize("name", _shipped())
def test_a_shipped_policy_runs_compiled_with_torchs_bits(name: str) -> None:
    actor = load_painting_policy(None, name)
    run = actor.run()
    assert run._compiled is not None, "a shipped policy should take the compiled pass here"
    rng = np.random.default_rng(7)
    for _ in range(2000):
        obs = (rng.normal(size=run.x.shape) * rng.choice([0.01, 1.0, 10.0, 300.0])).astype(
            np.float32
        )
        run.x[:] = obs
        got = run()
        assert got.dtype == np.float32 and got.shape == (actor.action_dim,)
        assert _bits(got) == _bits(run._torch_pass()) == _bits(actor.act(obs))


@needs_mkl
@settings(max_examples=300, deadline=None)
@given(
    obs=arrays(
        np.float32,
        26,
        elements=st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False, width=32),
    )
)
def test_any_finite_observation_gives_torchs_action(obs: np.ndarray) -> None:
    actor = load_painting_policy(None, ACORD_POLICY_NAME)
    run = actor.run()
    run.x[:] = obs
    assert _bits(run()) == _bits(actor.act(obs))


@needs_mkl
def test_each_call_returns_a_new_array_and_what_is_not_rewritten_stays() -> None:
    actor = load_painting_policy(None, ACORD_POLICY_NAME)
    run = actor.run()
    obs = np.random.default_rng(3).normal(size=(2, run.x.shape[0])).astype(np.float32)
    run.x[:] = obs[0]
    first = run()
    kept = first.copy()
    run.x[:-2] = obs[1][:-2]  # the k's (last two entries) not written again
    second = run()
    assert first is not second and _bits(first) == _bits(kept)
    mixed = np.concatenate((obs[1][:-2], obs[0][-2:]))
    assert _bits(second) == _bits(actor.act(mixed))


@needs_mkl
def test_the_action_is_numpy_s_own_float32_array() -> None:
    # The head's fast paths take an output whose dtype is numpy's float32 itself (a returned
    # numba array carries an unpickled copy of it): the compiled pass gives such an array.
    run = load_painting_policy(None, ACORD_POLICY_NAME).run()
    assert run._compiled is not None
    got = run()
    assert got.dtype is np.dtype(np.float32) and got.flags.owndata


@needs_mkl
def test_weights_loaded_in_place_show_through() -> None:
    torch.manual_seed(0)
    actor = actor_module.DeterministicActor(6, 3, (16, 16), "relu", [-1, 0, -2], [1, 2, 0.5])
    run = actor.run()
    assert run._compiled is not None
    obs = np.linspace(-2, 2, 6, dtype=np.float32)
    run.x[:] = obs
    before = run()
    torch.manual_seed(1)
    other = actor_module.DeterministicActor(6, 3, (16, 16), "relu", [-1, 0, -2], [1, 2, 0.5])
    actor.load_state_dict(other.state_dict())  # an in-place copy into the same storage
    after = run()
    assert _bits(after) != _bits(before)
    assert _bits(after) == _bits(other.act(obs))


@pytest.mark.parametrize("activation", sorted(set(actor_module.ACTIVATIONS) - {"relu"}))
def test_another_hidden_activation_runs_through_torch(activation: str) -> None:
    torch.manual_seed(0)
    actor = actor_module.DeterministicActor(5, 3, (16, 8), activation, [-1, 0, -2], [1, 2, 0.5])
    run = actor.run()
    assert run._compiled is None
    obs = np.random.default_rng(1).normal(size=5).astype(np.float32)
    run.x[:] = obs
    assert _bits(run()) == _bits(actor.act(obs))


def test_the_kernels_switch_leaves_the_pass_to_torch(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ACORD_BENCH_NUMPY_KERNELS", "1")
    actor = load_painting_policy(None, ACORD_POLICY_NAME)
    run = actor.run()
    assert run._compiled is None
    obs = np.full(run.x.shape, 0.25, np.float32)
    run.x[:] = obs
    assert _bits(run()) == _bits(actor.act(obs))


@needs_mkl
def test_a_pass_that_disagrees_on_the_probe_is_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    exact = kernels.CompiledPass.__call__

    def off_by_one_ulp(self: object) -> np.ndarray:
        return np.nextafter(exact(self), np.float32(np.inf))

    monkeypatch.setattr(kernels.CompiledPass, "__call__", off_by_one_ulp)
    monkeypatch.setattr(kernels, "_PROBED", {})
    torch.manual_seed(0)
    actor = actor_module.DeterministicActor(7, 2, (8,), "relu", [-1, -1], [1, 1])
    run = actor.run()
    assert run._compiled is None
    assert not run.x.any() and not np.signbit(run.x).any()  # the probe put back the zeros
    obs = np.arange(7, dtype=np.float32) / 7
    run.x[:] = obs
    assert _bits(run()) == _bits(actor.act(obs))
