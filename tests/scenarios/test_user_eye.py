"""A simulated user's eye: its compiled glance (the glance behind the brush, the width's JND
and the press read through the width belief in one call, eye_kernels.glance_read) sees what
the Python glance sees, to the bit, on random paths, canvases, tilts, lifts, JNDs and
beliefs; and where it cannot (no numba, no hypot twin, another belief) the eye reads as
before."""

from __future__ import annotations

import dataclasses
import math
import struct
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.scenarios import brush_trail
from acord_bench.scenarios.paint import Canvas
from acord_bench.scenarios.perception import Seen, canvas_window
from acord_bench.scenarios.raster import stroke_polyline
from acord_bench.scenarios.styles import load_styles
from acord_bench.scenarios.user_eye import Eye
from acord_bench.scenarios.users import load_persona
from acord_bench.scenarios.width_belief import WidthBelief, example_widths

STYLES = load_styles()
BELIEF = example_widths(STYLES)
LOW, HIGH = (
    (STYLES.press_range[0], STYLES.pitch_range[0]),
    (STYLES.press_range[1], STYLES.pitch_range[1]),
)

pytestmark = pytest.mark.skipif(
    not brush_trail.hypot_twin_holds(), reason="no compiled glance here (numba, hypot twin)"
)


def _bits(value: Any) -> Any:
    if isinstance(value, float):
        return struct.pack("<d", value)
    if isinstance(value, (tuple, list)):
        return [_bits(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _bits(dataclasses.astuple(value))
    return value


def _eyes(persona: Any, belief: WidthBelief) -> tuple[Eye, Eye]:
    compiled = Eye(persona, belief, None, LOW, HIGH)
    plain = Eye(persona, belief, None, LOW, HIGH)
    plain._reading = None  # the Python glance: the trail's measure, then belief.press
    return compiled, plain


@st.composite
def _beliefs(draw: Any) -> WidthBelief:
    """A belief of its own: example widths that grow with press, at one to three tilts."""
    presses = sorted(set(draw(st.lists(st.floats(0.0005, 0.012), min_size=2, max_size=5))))
    if len(presses) < 2:
        presses = [0.001, 0.006]
    pitches = sorted(set(draw(st.lists(st.floats(0.0, 0.8), min_size=1, max_size=3))))
    rows = []
    for _ in range(2 * len(pitches)):
        start = draw(st.floats(0.0005, 0.004))
        n = len(presses) - 1
        steps = draw(st.lists(st.floats(1e-5, 0.004), min_size=n, max_size=n))
        rows.append(tuple(np.cumsum([start, *steps]).tolist()))
    k = len(pitches)
    return WidthBelief(tuple(presses), tuple(pitches), tuple(rows[:k]), tuple(rows[k:]))


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    steps=st.lists(
        st.tuples(
            st.sampled_from([0.0, 0.0004, 0.0015, 0.003]),  # how far the brush moves
            st.floats(-math.pi, math.pi),  # which way
            st.floats(-0.3, 0.9),  # its tilt
            st.sampled_from([0.0, 0.0, 0.0, 0.002]),  # lifted now and then
        ),
        min_size=1,
        max_size=40,
    ),
    red=st.booleans(),
    own_belief=st.booleans(),
    data=st.data(),
)
def test_the_compiled_glance_sees_what_the_python_glance_sees(
    seed: int,
    steps: list[tuple[float, float, float, float]],
    red: bool,
    own_belief: bool,
    data: st.DataObject,
) -> None:
    rng = np.random.default_rng(seed)
    cv = Canvas(center_xy=(0.0, 0.0), size_m=(0.08, 0.08))
    template = None
    if red:
        template = np.zeros(cv.shape, dtype=bool)
        line = cv.world_to_pixel(np.array([[-0.035, -0.01], [0.035, 0.012]]))
        stroke_polyline(template, line, 0.00075 / cv.resolution)
    persona = load_persona("careful")
    persona = dataclasses.replace(persona, width_weber=float(rng.choice([0.0, 0.05, 0.1, 0.3])))
    belief = data.draw(_beliefs()) if own_belief else BELIEF
    compiled, plain = _eyes(persona, belief)
    assert compiled._reading is not None
    x, y = float(rng.uniform(-0.01, 0.01)), float(rng.uniform(-0.01, 0.01))
    for i, (length, angle, pitch, lift) in enumerate(steps):
        x, y = x + length * math.cos(angle), y + length * math.sin(angle)
        width = float(rng.uniform(0.001, 0.006))
        stroke_polyline(
            cv.paint, cv.world_to_pixel(np.array([[x, y], [x, y]])), width / cv.resolution
        )
        seen = Seen(0.05 * i, 0.0, 0.0, lift, pitch, (x, y), canvas_window(cv, template, (x, y)))
        got, want = compiled.look(seen), plain.look(seen)
        assert _bits(got) == _bits(want), i
        assert _bits(compiled.last_measure) == _bits(plain.last_measure), i
        assert _bits((compiled.held_width, compiled.held_tilt)) == _bits(
            (plain.held_width, plain.held_tilt)
        )


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    steps=st.lists(
        st.tuples(
            st.sampled_from([0.0, 0.0015, 0.003, 0.01]),  # how far the brush moves
            st.floats(-math.pi, math.pi),  # which way
            st.floats(-0.3, 0.9),  # its tilt
        ),
        min_size=1,
        max_size=40,
    ),
)
def test_an_eye_at_the_envs_uncut_views_sees_what_it_sees_at_their_copies(
    seed: int, steps: list[tuple[float, float, float]]
) -> None:
    """The env's view (env_view.StepView) not yet cut: the eye reads its window in place on
    the canvas (Eye.glance_at, eye_kernels.glance_read_around) and leaves it uncut; the same
    look as at the window's copies, to the bit, the brush on the canvas, over its edge and
    off it."""
    from acord_bench.scenarios.env_view import StepView

    rng = np.random.default_rng(seed)
    cv = Canvas(center_xy=(0.0, 0.0), size_m=(0.06, 0.06))
    template = np.zeros(cv.shape, dtype=bool)
    stroke_polyline(template, cv.world_to_pixel(rng.uniform(-0.04, 0.04, (3, 2))), 1.5)
    persona = dataclasses.replace(load_persona("careful"), glance_interval=0.0)
    in_place, copies = Eye(persona, BELIEF, None, LOW, HIGH), Eye(persona, BELIEF, None, LOW, HIGH)
    x, y = float(rng.uniform(-0.035, 0.035)), float(rng.uniform(-0.035, 0.035))
    for i, (length, angle, pitch) in enumerate(steps):
        x, y = x + length * math.cos(angle), y + length * math.sin(angle)
        width = float(rng.uniform(0.001, 0.006))
        stroke_polyline(
            cv.paint, cv.world_to_pixel(np.array([[x, y], [x, y]])), width / cv.resolution
        )
        view = StepView(cv, template, x, y)
        got = in_place.look(Seen(0.05 * i, 0.0, 0.0, 0.0, pitch, (x, y), view))
        want = copies.look(
            Seen(0.05 * i, 0.0, 0.0, 0.0, pitch, (x, y), canvas_window(cv, template, (x, y)))
        )
        assert _bits(got) == _bits(want), i
        assert _bits(in_place.last_measure) == _bits(copies.last_measure), i
        assert _bits(in_place.held_width) == _bits(copies.held_width), i
        assert in_place.trail.tips == copies.trail.tips
        # read in place (no copies cut) wherever the window holds any pixel
        assert view.cut == (view.paint.size == 0) or not in_place.trail.fused


def test_the_compiled_reading_is_the_beliefs_press_at_every_tilt_and_heading() -> None:
    from acord_bench.scenarios.eye_kernels import belief_press

    rng = np.random.default_rng(5)
    tables = [
        np.array(v, dtype=float)
        for v in (BELIEF.presses, BELIEF.pitches, BELIEF.along, BELIEF.across)
    ]
    for _ in range(3000):
        width = float(rng.choice([rng.uniform(0.0, 0.02), rng.uniform(-0.001, 0.0), math.nan]))
        pitch = float(rng.uniform(-1.2, 1.2))
        angle = float(rng.uniform(-math.pi, math.pi))
        cx, cy = math.cos(angle), math.sin(angle)
        want = BELIEF.press(width, pitch, (cx, cy))
        got = belief_press(width, pitch, cx, cy, *tables)
        assert _bits(got) == _bits(want), (width, pitch, angle)


def test_another_belief_or_no_twin_keeps_the_python_glance(monkeypatch: pytest.MonkeyPatch) -> None:
    class Doubting(WidthBelief):
        pass

    persona = load_persona("careful")
    doubting = Doubting(BELIEF.presses, BELIEF.pitches, BELIEF.along, BELIEF.across)
    assert Eye(persona, doubting, None, LOW, HIGH)._reading is None
    monkeypatch.setattr(brush_trail, "hypot_twin_holds", lambda: False)
    assert Eye(persona, BELIEF, None, LOW, HIGH)._reading is None


def test_a_glance_at_too_little_stroke_keeps_the_width_it_held() -> None:
    """At a stroke's first millimetres and just past a corner (where the glance reads the
    path back only to the turn) it finds paint in fewer than MIN_READ_SECTIONS sections and
    reads no width: the width held stays, in both glances. With enough stroke in view the
    width read is held (no JND here)."""
    from acord_bench.scenarios.stroke_measure import MIN_READ_SECTIONS

    cv = Canvas(center_xy=(0.0, 0.0), size_m=(0.1, 0.1))
    persona = dataclasses.replace(load_persona("careful"), width_weber=0.0, glance_interval=0.0)
    eyes = _eyes(persona, BELIEF)
    path = [(-0.03 + 0.0005 * i, 0.0, 0.003) for i in range(61)]  # 6 mm wide along +x
    path += [(0.0, 0.0005 * i, 0.001) for i in range(1, 41)]  # then 2 mm wide along +y
    held, short = math.nan, {"start": 0, "corner": 0}
    for i, (x, y, half_width) in enumerate(path):
        disc = cv.world_to_pixel(np.array([[x, y], [x, y]]))
        stroke_polyline(cv.paint, disc, half_width / cv.resolution)
        seen = Seen(0.05 * i, 0.0, 0.0, 0.0, 0.0, (x, y), canvas_window(cv, None, (x, y)))
        got = [eye.look(seen) for eye in eyes]
        assert _bits(got[0]) == _bits(got[1]), i
        assert _bits(eyes[0].held_width) == _bits(eyes[1].held_width), i
        eye, part = eyes[0], "start" if y == 0.0 else "corner"
        if eye.last_measure.sections < MIN_READ_SECTIONS:
            short[part] += 1
            assert _bits(eye.held_width) == _bits(held), i  # nan before the first reading
        else:
            assert eye.held_width == eye.last_measure.width, i
        held = eye.held_width
    assert short["start"] >= 3 and short["corner"] >= 3, short
    assert math.isfinite(held)


def test_with_no_width_held_a_glance_reads_what_stroke_there_is() -> None:
    """A brush just down and moving shows only its first millimetres: with no width held yet
    the glance reads them (both glances alike); keeping the lifted brush's percept instead
    would have the user press on into the paper."""
    from acord_bench.scenarios.stroke_measure import MIN_READ_SECTIONS

    cv = Canvas(center_xy=(0.0, 0.0), size_m=(0.1, 0.1))
    persona = dataclasses.replace(load_persona("careful"), width_weber=0.0, glance_interval=0.0)
    eyes = _eyes(persona, BELIEF)
    for eye in eyes:  # where the brush came down, seen before this first look
        eye.trail.append((-0.03, 0.0))
    x = -0.0275  # 2.5 mm of stroke, the brush moving
    stroke_polyline(cv.paint, cv.world_to_pixel(np.array([[-0.03, 0.0], [x, 0.0]])), 4.0)
    seen = Seen(0.05, 0.0, 0.0, 0.0, 0.0, (x, 0.0), canvas_window(cv, None, (x, 0.0)))
    assert all(math.isnan(eye.held_width) for eye in eyes)
    got = [eye.look(seen) for eye in eyes]
    assert _bits(got[0]) == _bits(got[1])
    eye = eyes[0]
    assert 0 < eye.last_measure.sections < MIN_READ_SECTIONS
    assert math.isfinite(eye.held_width) and eye.held_width == eye.last_measure.width
    assert _bits(eyes[1].held_width) == _bits(eye.held_width)
