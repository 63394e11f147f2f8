"""The compiled glance read in place (eye_kernels.glance_read_around, the window of the
canvas the env's view cuts round the brush, read on the canvas itself) reads what the
glance reads on the window's copies (perception.canvas_window, numpy's cut, then
eye_kernels.glance_read), to the bit: on random canvases, red lines, trails, tilts and
held widths, with windows inside the canvas, over its edges and wholly off it (nothing
read, the trail as it was)."""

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
from acord_bench.scenarios.perception import WINDOW_RADIUS, canvas_window
from acord_bench.scenarios.raster import stroke_polyline
from acord_bench.scenarios.styles import load_styles
from acord_bench.scenarios.user_eye import TIP_MEMORY
from acord_bench.scenarios.width_belief import example_widths

pytestmark = pytest.mark.skipif(
    not brush_trail.hypot_twin_holds(), reason="no compiled glance here (numba, hypot twin)"
)

BELIEF = example_widths(load_styles())
TABLES = tuple(
    np.array(v, dtype=np.float64)
    for v in (BELIEF.presses, BELIEF.pitches, BELIEF.along, BELIEF.across)
)


def _bits(value: Any) -> Any:
    if isinstance(value, float):
        return struct.pack("<d", value)
    if isinstance(value, (tuple, list)):
        return [_bits(v) for v in value]
    if hasattr(value, "__dataclass_fields__"):
        return _bits([getattr(value, f) for f in value.__dataclass_fields__])
    return value


@settings(max_examples=120, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    start=st.tuples(st.floats(-0.06, 0.06), st.floats(-0.05, 0.05)),
    moves=st.lists(
        st.tuples(st.sampled_from([0.0, 0.0004, 0.0015, 0.003]), st.floats(-math.pi, math.pi)),
        min_size=1,
        max_size=30,
    ),
    glance_every=st.integers(1, 6),
    held=st.sampled_from([math.nan, 0.002, 0.004]),
    weber=st.sampled_from([0.0, 0.1]),
    tilt=st.floats(-0.3, 0.9),
)
def test_the_glance_read_in_place_reads_what_the_glance_at_the_cut_window_reads(
    seed: int,
    start: tuple[float, float],
    moves: list[tuple[float, float]],
    glance_every: int,
    held: float,
    weber: float,
    tilt: float,
) -> None:
    from acord_bench.scenarios import eye_kernels

    rng = np.random.default_rng(seed)
    cv = Canvas(center_xy=(0.0, 0.0), size_m=(0.08, 0.06))
    template = np.zeros(cv.shape, dtype=bool)
    line = cv.world_to_pixel(rng.uniform(-0.05, 0.05, (3, 2)))
    stroke_polyline(template, line, float(rng.uniform(0.5, 3.0)))
    in_place, cut = BrushTrail(TIP_MEMORY), BrushTrail(TIP_MEMORY)
    x, y = start
    for i, (length, angle) in enumerate(moves):
        x, y = x + length * math.cos(angle), y + length * math.sin(angle)
        width = float(rng.uniform(0.001, 0.006))
        stroke_polyline(
            cv.paint, cv.world_to_pixel(np.array([[x, y], [x, y]])), width / cv.resolution
        )
        in_place.append((x, y))
        cut.append((x, y))
        if i % glance_every:
            continue
        extra = (held, weber, tilt, *TABLES)
        got = in_place.read_around(
            eye_kernels.glance_read_around,
            cv.paint,
            template,
            cv.x_max,
            cv.y_max,
            cv.resolution,
            (x, y),
            WINDOW_RADIUS,
            *extra,
        )
        window = canvas_window(cv, template, (x, y))
        want = cut.read_into(
            eye_kernels.glance_read,
            window.paint,
            window.template,
            window.x_max,
            window.y_max,
            window.resolution,
            *extra,
        )
        if window.paint.size == 0:  # off the canvas: nothing read in place either
            assert got is None and want is None
        else:
            assert got is not None and want is not None
            assert _bits(got) == _bits(want), i
        assert in_place.tips == cut.tips
        assert in_place._count == cut._count and in_place._head == cut._head
        if got is not None:
            assert (in_place._normals == cut._normals).all()
            assert (in_place._rows == cut._rows).all()
            assert np.array_equal(in_place._offsets, cut._offsets)
