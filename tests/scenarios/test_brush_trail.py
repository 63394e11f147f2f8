"""A simulated user's brush trail: its glance (the compiled walk behind the brush and section
reader) measures what the Python walk (sections_behind) and measure_stroke measure, to the bit,
on random paths (still spells, sharp turns, more positions than it keeps) and random canvases."""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.scenarios import brush_trail
from acord_bench.scenarios.brush_trail import BrushTrail
from acord_bench.scenarios.paint import Canvas
from acord_bench.scenarios.raster import stroke_polyline
from acord_bench.scenarios.stroke_measure import measure_stroke, sections_behind
from acord_bench.scenarios.user_eye import TIP_MEMORY


def _bits(value: Any) -> Any:
    """A measure's numbers by their bits."""
    if isinstance(value, float):
        return struct.pack("<d", value)
    if isinstance(value, tuple):
        return tuple(_bits(v) for v in value)
    if hasattr(value, "__dataclass_fields__"):
        return tuple(_bits(getattr(value, f)) for f in value.__dataclass_fields__)
    return value


def _canvas(seed: int, speckle: float, red: bool) -> tuple[Canvas, np.ndarray, np.ndarray | None]:
    rng = np.random.default_rng(seed)
    cv = Canvas(center_xy=(0.0, 0.0), size_m=(0.06, 0.06))
    paint = rng.random(cv.shape) < speckle
    for _ in range(3):  # strokes across the middle, a few mm wide
        ends = rng.uniform(-0.03, 0.03, (2, 2))
        stroke_polyline(paint, cv.world_to_pixel(ends), rng.uniform(0.001, 0.004) / cv.resolution)
    template = None
    if red:
        template = np.zeros(cv.shape, dtype=bool)
        line = cv.world_to_pixel(np.array([[-0.03, -0.005], [0.03, 0.005]]))
        stroke_polyline(template, line, 0.00075 / cv.resolution)
    return cv, paint, template


_moves = st.lists(
    st.tuples(st.sampled_from([0.0, 0.0003, 0.001, 0.002, 0.004]), st.floats(-math.pi, math.pi)),
    min_size=0,
    max_size=40,
)


@settings(max_examples=150, deadline=None)
@given(
    moves=_moves,
    seed=st.integers(0, 2**32 - 1),
    speckle=st.sampled_from([0.0, 0.05, 0.3]),
    red=st.booleans(),
)
def test_a_glance_measures_what_the_walk_and_the_reader_measure(
    moves: list[tuple[float, float]], seed: int, speckle: float, red: bool
) -> None:
    cv, paint, template = _canvas(seed, speckle, red)
    trail = BrushTrail(TIP_MEMORY)
    x, y = 0.003, -0.002
    trail.append((x, y))
    for length, angle in moves:
        x, y = x + length * math.cos(angle), y + length * math.sin(angle)
        trail.append((x, y))
        tips = list(trail.tips)
        assert len(tips) == min(len(trail), TIP_MEMORY)
        args = (paint, template, cv.x_max, cv.y_max, cv.resolution)
        want = measure_stroke(*args, *sections_behind(tips))
        assert _bits(trail.measure(*args)) == _bits(want)


def test_without_numba_the_trail_runs_the_python_walk(monkeypatch: pytest.MonkeyPatch) -> None:
    cv, paint, template = _canvas(1, 0.0, True)
    monkeypatch.setattr(brush_trail, "_kernels", lambda: None)
    trail = BrushTrail(TIP_MEMORY)
    for i in range(12):
        trail.append((-0.01 + 0.002 * i, 0.001 * i))
    args = (paint, template, cv.x_max, cv.y_max, cv.resolution)
    assert _bits(trail.measure(*args)) == _bits(
        measure_stroke(*args, *sections_behind(list(trail.tips)))
    )


def test_a_trail_needs_room_for_a_segment() -> None:
    with pytest.raises(ValueError, match="two positions"):
        BrushTrail(1)


@settings(max_examples=60, deadline=None)
@given(
    memory=st.integers(2, 30),
    points=st.lists(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)), max_size=80),
    every=st.integers(1, 70),
)
def test_the_trail_keeps_the_last_positions_oldest_first(
    memory: int, points: list[tuple[float, float]], every: int
) -> None:
    # read after every few positions (those since the last read wait to go into the ring)
    trail, again = BrushTrail(memory), BrushTrail(memory)
    for i, p in enumerate(points):
        trail.append(p)
        again.append(p)
        kept = points[max(0, i + 1 - memory) : i + 1]
        assert len(trail) == len(kept)
        if i % every == every - 1:
            assert trail.tips == kept
        again.flush()  # the ring one position at a time: the same segment lengths
    trail.flush()
    assert trail._ring.tobytes() == again._ring.tobytes()


_finite = st.floats(allow_nan=False, allow_infinity=False)
_any_float = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)


@pytest.mark.skipif(not brush_trail.hypot_twin_holds(), reason="no compiled hypot twin here")
@settings(max_examples=2000, deadline=None)
@given(x=_any_float, y=_any_float, scale=st.integers(-60, 60))
def test_the_compiled_hypot_gives_pythons_bits(x: float, y: float, scale: int) -> None:
    from acord_bench.scenarios.stroke_kernels import py_hypot

    for a, b in ((x, y), (x, x * 2.0**scale if math.isfinite(x) else y), (y, -x)):
        got, want = py_hypot(a, b), math.hypot(a, b)
        assert _bits(got) == _bits(want) or (math.isnan(got) and math.isnan(want)), (a, b)


@pytest.mark.skipif(not brush_trail.hypot_twin_holds(), reason="no compiled hypot twin here")
def test_the_compiled_hypot_gives_pythons_bits_on_a_million_pairs_of_every_scale() -> None:
    from acord_bench.scenarios.stroke_kernels import py_hypots

    rng = np.random.default_rng(2026)
    n = 250_000
    parts = [
        (rng.normal(0.0, 1e-3, n), rng.normal(0.0, 1e-3, n)),  # a brush's steps, metres
        (rng.integers(-2000, 2000, n) * 1e-4, rng.integers(-2000, 2000, n) * 1e-4),
        tuple(rng.standard_normal(n) * np.exp2(rng.integers(-1074, 1000, n)) for _ in "xy"),
        tuple(rng.integers(0, 2**64, n, dtype=np.uint64).view(np.float64) for _ in "xy"),
    ]
    for x, y in parts:
        want = np.array(list(map(math.hypot, x.tolist(), y.tolist())))
        got = py_hypots(x, y)
        same = (got.view(np.uint64) == want.view(np.uint64)) | (np.isnan(got) & np.isnan(want))
        assert same.all(), (x[~same][:3], y[~same][:3])


def test_a_python_whose_hypot_differs_keeps_the_glance_on_pythons_hypot(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    cv, paint, template = _canvas(4, 0.05, True)
    monkeypatch.setattr(brush_trail, "hypot_twin_holds", lambda: False)
    trail = BrushTrail(TIP_MEMORY)
    assert not trail.fused
    for i in range(15):
        trail.append((-0.01 + 0.0015 * i, 0.0007 * i * i))
    args = (paint, template, cv.x_max, cv.y_max, cv.resolution)
    assert _bits(trail.measure(*args)) == _bits(
        measure_stroke(*args, *sections_behind(list(trail.tips)))
    )


@settings(max_examples=100, deadline=None)
@given(moves=_moves, seed=st.integers(0, 2**32 - 1), red=st.booleans(), every=st.integers(1, 30))
def test_a_glance_after_several_unread_positions_measures_what_the_walk_measures(
    moves: list[tuple[float, float]], seed: int, red: bool, every: int
) -> None:
    # positions wait, unread, between glances (as a user's steps between looks): the one
    # compiled glance puts them into the ring and measures; the walk reads them all
    cv, paint, template = _canvas(seed, 0.05, red)
    trail = BrushTrail(TIP_MEMORY)
    x, y = 0.003, -0.002
    path = [(x, y)]
    trail.append((x, y))
    args = (paint, template, cv.x_max, cv.y_max, cv.resolution)
    for i, (length, angle) in enumerate(moves):
        x, y = x + length * math.cos(angle), y + length * math.sin(angle)
        trail.append((x, y))
        path.append((x, y))
        if i % every == every - 1:
            want = measure_stroke(*args, *sections_behind(path[-TIP_MEMORY:]))
            assert _bits(trail.measure(*args)) == _bits(want)
    assert trail.tips == path[-TIP_MEMORY:]
