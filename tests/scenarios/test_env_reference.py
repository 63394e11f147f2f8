"""The reference policy's per-step rates: the action x and y that move the brush along the
reference path, to the bit the step's own expressions on Python floats."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.scenarios.env_reference import (
    reference_path,
    reference_rates,
    reference_steps_bounds,
)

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


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 30),
    settle=st.integers(0, 40),
    speed=st.floats(0.005, 0.2),
    jitter=st.floats(0.0, 0.01),
    where=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
)
def test_step_bounds_hold_every_start_within_the_jitter(
    seed: int, n: int, settle: int, speed: float, jitter: float, where: tuple[float, float]
) -> None:
    """A sweep's plan refuses a scenario whose step limit is under the fewest steps any start
    takes, and tells the user a limit that holds every start: both must hold for the starts
    the env draws (uniform in x and y within the jitter), corners of that square included."""
    rng = np.random.default_rng(seed)
    waypoints = 0.5 + 0.08 * rng.standard_normal((n, 2))
    low, high = reference_steps_bounds(waypoints, speed, 0.05, settle, jitter)
    assert low <= high
    offsets = [rng.uniform(-jitter, jitter, size=2) for _ in range(8)]
    offsets += [
        np.array([sx * where[0], sy * where[1]]) * jitter for sx in (-1, 1) for sy in (-1, 1)
    ]
    offsets += [np.array([sx, sy]) * jitter for sx in (-1, 1) for sy in (-1, 1)]
    for offset in offsets:
        steps = len(reference_path(waypoints, waypoints[0] + offset, speed, 0.05, settle))
        assert low <= steps <= high, (offset, steps, low, high)
