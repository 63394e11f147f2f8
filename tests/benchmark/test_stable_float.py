"""``acord_bench.stable_float``: CPython 3.11's ``sum``, ``math.hypot`` and ``math.dist``, to
the bit, on every Python the package allows (the digests in ``tests/data/`` were made on
3.11). On 3.10 and 3.11 the plain-Python versions are held to the built-ins on generated
inputs; on every Python, to bits 3.11.7 gave on inputs where 3.12 on gives others."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench import stable_float as sf
from acord_bench.kernel_loader import load_kernels

native = pytest.mark.skipif(
    not sf.NATIVE, reason="the built-ins are 3.11's on CPython 3.10 and 3.11 only"
)

#: Values where sums and norms round hard: signed zeros, infinities, NaN, the smallest and
#: largest doubles, subnormals and values of every scale side by side.
SPECIAL = [
    0.0,
    -0.0,
    math.inf,
    -math.inf,
    math.nan,
    5e-324,
    -5e-324,
    2.2250738585072014e-308,
    1e-310,
    1.7976931348623157e308,
    -1.7976931348623157e308,
    1e16,
    -1e16,
    1.0,
    0.1,
    1e-16,
]
floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
    st.floats(min_value=-1e-300, max_value=1e-300, allow_subnormal=True),
    st.sampled_from(SPECIAL),
)
numbers = st.one_of(floats, floats, floats, st.integers(-(2**70), 2**70), st.booleans())


def bits(v: object) -> tuple[str, object]:
    """A value's type and exact bits (the sign of zero included); every NaN alike (3.10's
    ``math.hypot`` gives a NaN with the sign bit set where 3.11's gives one without: no
    result can tell them apart, ``repr``, comparisons and JSON alike)."""
    if isinstance(v, float):
        return type(v).__name__, "nan" if v != v else struct.pack("<d", v)
    return type(v).__name__, v


@native
@settings(max_examples=600, deadline=None)
@given(st.lists(numbers, max_size=24))
def test_left_sum_is_3_11_sum_bit_for_bit(values: list[float]) -> None:
    assert bits(sf.left_sum_311(values)) == bits(sum(values))


@native
@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-(2.0**100), 2.0**100, width=32), max_size=16))
def test_left_sum_of_numpy_floats_is_3_11_sum(values: list[float]) -> None:
    """numpy scalars add through their own ``__add__`` in both (the type is kept too)."""
    items = list(np.asarray(values, dtype=np.float32)) + [np.float64(0.1)]
    assert bits(sf.left_sum_311(items)) == bits(sum(items))
    assert type(sf.left_sum_311(items)) is type(sum(items))


@native
@settings(max_examples=800, deadline=None)
@given(st.lists(floats, max_size=6))
def test_hypot_311_is_3_11_hypot_bit_for_bit(values: list[float]) -> None:
    assert bits(sf.hypot_311(*values)) == bits(math.hypot(*values))


@native
@settings(max_examples=300, deadline=None)
@given(
    st.integers(1, 4).flatmap(
        lambda n: st.tuples(
            st.lists(floats, min_size=n, max_size=n), st.lists(floats, min_size=n, max_size=n)
        )
    )
)
def test_dist_311_is_3_11_dist_bit_for_bit(pq: tuple[list[float], list[float]]) -> None:
    p, q = pq
    assert bits(sf.dist_311(p, q)) == bits(math.dist(p, q))


def test_on_3_10_and_3_11_the_built_ins_themselves() -> None:
    """Where the built-ins are 3.11's they are used as they are (no cost a call)."""
    if sf.NATIVE:
        assert sf.left_sum is sum and sf.hypot is math.hypot and sf.dist is math.dist
    else:
        assert sf.left_sum is sf.left_sum_311 and sf.hypot is sf.hypot_311
        assert sf.dist is sf.dist_311


# Bits CPython 3.11.7 gave (3.12.1 and 3.13.0 give others: a compensated sum, and the norm of
# subnormals taken another way); held on every Python.
SUMS_3_11 = [
    ([0.1] * 10, "0x1.fffffffffffffp-1"),
    ([1e16, 1.0, -1e16], "0x0.0p+0"),
    ([-0.0], "0x0.0p+0"),
    ([-0.0, -0.0], "0x0.0p+0"),
    ([1e100, 1.0, -1e100, 1e-100], "0x1.bff2ee48e0530p-333"),
]
HYPOTS_3_11 = [
    ((-6.4474518e-316, -4.96656875434347e-309), "0x0.39243c5ad9a09p-1022"),
    ((3.27944369573e-313, 3.241374833255216e-309), "0x0.254af3d08dcc5p-1022"),
    ((1.64457886329109e-309, -9.260562e-317), "0x0.12ebd83902e8dp-1022"),
    ((-0.1284, -0.0535), "0x1.1ce075f6fd21fp-3"),
]


@pytest.mark.parametrize(("values", "want"), SUMS_3_11)
def test_left_sum_gives_3_11_bits_on_every_python(values: list[float], want: str) -> None:
    got = sf.left_sum(values)
    assert isinstance(got, float) and got.hex() == want
    assert math.copysign(1.0, got) == math.copysign(1.0, float.fromhex(want))


@pytest.mark.parametrize(("xy", "want"), HYPOTS_3_11)
def test_hypot_gives_3_11_bits_on_every_python(xy: tuple[float, float], want: str) -> None:
    assert sf.hypot(*xy).hex() == want
    assert sf.hypot_311(*xy).hex() == want
    assert sf.dist(xy, (0.0, 0.0)).hex() == want


def test_hypot_and_dist_refuse_what_the_built_ins_refuse() -> None:
    with pytest.raises(TypeError, match="hypot"):
        sf.hypot_311("1.0", 2.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="same number of dimensions"):
        sf.dist_311((1.0, 2.0), (1.0,))
    assert sf.hypot_311() == 0.0 and sf.hypot_311(-3) == 3.0


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(floats, floats), min_size=1, max_size=40))
def test_compiled_twin_is_hypot_311(pairs: list[tuple[float, float]]) -> None:
    """The glance's compiled twin (:func:`.stroke_kernels.py_hypot`) is 3.11's hypot on
    every Python (so :func:`.brush_trail.hypot_twin_holds` can hold off 3.11 as well)."""
    k = load_kernels("acord_bench.scenarios.stroke_kernels")
    if k is None:
        pytest.skip("numba is not installed or ACORD_BENCH_NUMPY_KERNELS=1 asks for numpy")
    x = np.array([p[0] for p in pairs])
    y = np.array([p[1] for p in pairs])
    want = np.array([sf.hypot_311(a, b) for a, b in zip(x.tolist(), y.tolist(), strict=True)])
    got = k.py_hypots(x, y)
    same = (got.view(np.uint64) == want.view(np.uint64)) | (np.isnan(got) & np.isnan(want))
    assert same.all()
