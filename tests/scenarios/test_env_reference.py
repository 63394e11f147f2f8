"""The reference policy's per-step rates: the action x and y that move the brush along the
reference path, to the bit the step's own expressions on Python floats."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.scenarios.env_reference import reference_path, reference_rates

_COORD = st.floats(-1.0, 1.0, allow_nan=False, allow_subnormal=True)


def _scalar_rates(points: list[list[float]], dt: float, sx: float, sy: float) -> list:
    """The expressions a step evaluated, one pair of Python floats at a time."""
    return [
        ((x1 - x0) / (dt * sx), (y1 - y0) / (dt * sy))
        for (x0, y0), (x1, y1) in zip(points, points[1:], strict=False)
    ]


@settings(max_examples=60, deadline=None)
@given(
    points=st.lists(st.tuples(_COORD, _COORD), min_size=1, max_size=40),
    dt=st.floats(1e-3, 0.2),
    sx=st.floats(1e-3, 1.0),
    sy=st.floats(1e-3, 1.0),
)
def test_rates_are_the_steps_own_expressions(points, dt, sx, sy) -> None:
    listed = [list(p) for p in points]
    got = reference_rates(np.asarray(listed, dtype=float), dt, sx, sy)
    want = _scalar_rates(listed, dt, sx, sy)
    assert [tuple(map(float.hex, r)) for r in got] == [tuple(map(float.hex, r)) for r in want]
    assert all(type(v) is float for r in got for v in r)
    assert reference_rates(listed, dt, sx, sy) == got  # a list of points gives the same


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), settle=st.integers(0, 30))
def test_rates_along_a_reference_path(seed: int, settle: int) -> None:
    rng = np.random.default_rng(seed)
    waypoints = 0.5 + 0.05 * rng.standard_normal((12, 2))
    path = reference_path(waypoints, waypoints[0] + 0.001, 0.02, 0.05, settle)
    got = reference_rates(path, 0.05, 0.05, 0.05)
    assert got == _scalar_rates(path.tolist(), 0.05, 0.05, 0.05)
    assert got[:settle] == [(0.0, 0.0)] * settle  # the brush holds still, then moves
