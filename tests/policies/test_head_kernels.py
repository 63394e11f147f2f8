"""The policy head's compiled lengths (issue 38): each is ``np.hypot`` to the bit, on any
two floats (infinities, NaN, signed zeros, subnormals), and numpy's is taken where asked.
(The compiled command is held to the array steps in ``test_head.py``.)"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.kernel_loader import load_kernels
from acord_bench.policies import head_command, head_kernels

SPECIAL = [0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan, 5e-324, 1e-310, 1e308, 3.4e38, 1e-45]


def _bits(value: float) -> bytes:
    return np.float64(value).tobytes()


@settings(max_examples=500, deadline=None)
@given(
    x=st.one_of(st.floats(), st.sampled_from(SPECIAL)),
    y=st.one_of(st.floats(), st.sampled_from(SPECIAL)),
)
def test_the_compiled_float64_length_is_np_hypot_to_the_bit(x: float, y: float) -> None:
    with np.errstate(over="ignore"):
        want = float(np.hypot(x, y))
    assert _bits(head_kernels.hypot64(x, y)) == _bits(want)


@settings(max_examples=500, deadline=None)
@given(
    x=st.one_of(st.floats(width=32), st.sampled_from(SPECIAL)),
    y=st.one_of(st.floats(width=32), st.sampled_from(SPECIAL)),
)
def test_the_compiled_float32_length_is_np_hypot_of_float32_to_the_bit(x: float, y: float) -> None:
    with np.errstate(over="ignore"):
        x32, y32 = float(np.float32(x)), float(np.float32(y))  # float32 values, as the head has
        want = float(np.hypot(np.float32(x32), np.float32(y32)))
    assert _bits(head_kernels.hypot32(x32, y32)) == _bits(want)


def test_many_lengths_of_every_scale_agree() -> None:
    rng = np.random.default_rng(38)
    x = rng.normal(size=20000) * np.exp(rng.uniform(-30, 30, 20000))
    y = rng.normal(size=20000) * np.exp(rng.uniform(-30, 30, 20000))
    got = np.array([head_kernels.hypot64(a, b) for a, b in zip(x.tolist(), y.tolist())])
    assert got.tobytes() == np.hypot(x, y).tobytes()
    x32, y32 = x.astype(np.float32), y.astype(np.float32)
    got32 = np.array(
        [head_kernels.hypot32(a, b) for a, b in zip(x32.tolist(), y32.tolist())], np.float32
    )
    with np.errstate(over="ignore"):
        assert got32.tobytes() == np.hypot(x32, y32).tobytes()


def test_numpy_s_lengths_where_the_compiled_kernels_are_turned_off(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    load_kernels.cache_clear()
    try:
        monkeypatch.setenv("ACORD_BENCH_NUMPY_KERNELS", "1")
        assert head_command._kernels() is None
        assert head_command._hypots() == (head_command._np_hypot64, head_command._np_hypot32)
        load_kernels.cache_clear()
        monkeypatch.delenv("ACORD_BENCH_NUMPY_KERNELS")
        assert head_command._kernels() is head_kernels
        assert head_command._hypots() == (head_kernels.hypot64, head_kernels.hypot32)
    finally:
        load_kernels.cache_clear()
