"""What a person sees of the painting: the stroke measured on the raster near the brush, the
red line beside it, and the width belief learnt from the presets' example strokes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.scenarios.paint import Brush, BrushParams, Canvas
from acord_bench.scenarios.perception import (
    MAX_TURN_DEG,
    SECTIONS,
    Seen,
    WidthBelief,
    canvas_window,
    example_widths,
    glance,
    measure_stroke,
    sections_behind,
)
from acord_bench.scenarios.raster import stroke_polyline
from acord_bench.scenarios.styles import load_styles

STYLES = load_styles()


def canvas() -> Canvas:
    return Canvas(center_xy=(0.0, 0.0), size_m=(0.1, 0.1))


def band(cv: Canvas, start: np.ndarray, end: np.ndarray, width: float) -> np.ndarray:
    """A raster of ``cv``'s grid with a straight band of ``width`` (m) from start to end."""
    mask = np.zeros(cv.shape, dtype=bool)
    stroke_polyline(mask, cv.world_to_pixel(np.array([start, end])), width / 2.0 / cv.resolution)
    return mask


def path(start: np.ndarray, end: np.ndarray, n: int = 20) -> np.ndarray:
    return np.linspace(start, end, n)


def test_sections_lie_behind_the_brush_across_its_path():
    p = path(np.array([-0.02, 0.0]), np.array([0.02, 0.0]))
    centres, normals = sections_behind(p)
    assert len(centres) == SECTIONS
    assert np.all(centres[:, 0] < 0.02) and np.all(np.diff(centres[:, 0]) < 0)  # going back
    np.testing.assert_allclose(np.abs(normals), [[0.0, 1.0]] * SECTIONS, atol=1e-12)
    # a brush that has not moved: sections at itself, read across y
    still_c, still_n = sections_behind(np.zeros((5, 2)))
    np.testing.assert_allclose(still_c, 0.0)
    np.testing.assert_allclose(still_n, [[0.0, 1.0]] * SECTIONS)
    with pytest.raises(ValueError, match="at least one"):
        sections_behind(np.zeros((0, 2)))


def test_sections_stop_at_a_sharp_turn():
    """Past the heart's point a section normal to the path would cut the earlier stroke
    lengthwise: the glance reads back only to the turn."""
    down = path(np.array([0.0, 0.03]), np.array([0.0, 0.0]), 15)
    out = path(np.array([0.0, 0.0]), np.array([0.006, 0.0]), 5)[1:]
    centres, normals = sections_behind(np.vstack([down, out]))
    heading = np.stack([normals[:, 1], -normals[:, 0]], axis=1)
    assert 0 < len(centres) < SECTIONS
    assert np.all(heading @ heading[0] >= math.cos(math.radians(MAX_TURN_DEG)))


@settings(max_examples=40, deadline=None)
@given(
    width_mm=st.floats(2.0, 14.0), angle=st.floats(0.0, 2 * math.pi), shift_mm=st.floats(-0.5, 0.5)
)
def test_a_straight_stroke_measures_its_width(width_mm: float, angle: float, shift_mm: float):
    cv = canvas()
    d = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-d[1], d[0]])
    start, end = -0.03 * d + shift_mm / 1000 * n, 0.03 * d + shift_mm / 1000 * n
    paint = band(cv, start, end, width_mm / 1000)
    centres, normals = sections_behind(path(-0.03 * d, 0.02 * d))
    m = measure_stroke(paint, None, cv.x_max, cv.y_max, cv.resolution, centres, normals)
    # within a pixel and a half of the band (the raster is 0.5 mm a pixel)
    assert m.width == pytest.approx(width_mm / 1000, abs=1.5 * cv.resolution)
    np.testing.assert_allclose(m.heading, d, atol=1e-9)


def test_the_red_line_is_judged_beside_the_stroke():
    cv = canvas()
    start, end = np.array([-0.03, 0.0]), np.array([0.03, 0.0])
    red = band(cv, start, end, 0.0015)
    brush = path(start, np.array([0.02, 0.0]))
    centres, normals = sections_behind(brush)
    args = (cv.x_max, cv.y_max, cv.resolution, centres, normals)
    # a stroke over the line covers it
    on = measure_stroke(band(cv, start, end, 0.006), red, *args)
    assert on.line_seen > 0 and on.uncovered == 0.0 and on.gap_xy == (0.0, 0.0)
    # a stroke drawn 4 mm to -y of it (as bristle drag leaves it) leaves it bare, and the
    # bare line lies to +y of the paint
    off = np.array([0.0, -0.004])
    beside = measure_stroke(band(cv, start + off, end + off, 0.005), red, *args)
    assert beside.uncovered == 1.0
    assert beside.gap_xy[1] == pytest.approx(0.004, abs=cv.resolution)
    assert abs(beside.gap_xy[0]) < 1e-9
    # half over it: partly bare
    part = np.array([0.0, -0.0025])
    half = measure_stroke(band(cv, start + part, end + part, 0.005), red, *args)
    assert 0.0 < half.uncovered < 1.0 and half.gap_xy[1] > 0.0
    # no paint near the brush: nothing seen
    nothing = measure_stroke(np.zeros(cv.shape, dtype=bool), red, *args)
    assert math.isnan(nothing.width) and nothing.sections == 0


def test_the_paint_models_strokes_read_back_at_their_width():
    """The brush, dragged along a curve, paints a stroke whose width the glance reads within
    a pixel or so of the footprint's, though the paint trails the brush tip."""
    prm = BrushParams()
    for press in (0.002, 0.005, 0.008):
        cv = canvas()
        brush = Brush(prm)
        tips = []
        for i in range(60):
            a = 0.5 * i * 0.05  # along an arc of 4 cm radius at about 4 cm/s
            xy = np.array([0.04 * math.cos(a) - 0.04, 0.04 * math.sin(a)])
            brush.step(xy, -press, 0.0, np.array([-1.0, 0.0]), 0.05, cv)
            tips.append(xy)
        m = glance(cv, tips[-24:])
        assert m.width == pytest.approx(prm.width(press), abs=2.5 * cv.resolution), press


def test_example_strokes_teach_a_monotone_belief():
    belief = example_widths(STYLES)
    assert belief.presses == (0.002, 0.005, 0.008)
    assert belief.pitches == pytest.approx((0.0, math.radians(30.0)))
    prm = BrushParams()
    for j, press in enumerate(belief.presses):  # measured, so close to the footprint's
        assert belief.along[0][j] == pytest.approx(prm.width(press), abs=0.0005)
    # tilted, the belly lies along x: a stroke going along y shows it, one along x does not
    assert all(c > a for a, c in zip(belief.along[1], belief.across[1], strict=True))
    for pitch in (0.0, 0.2, 0.6):
        for heading in ((1.0, 0.0), (0.0, 1.0), (0.6, 0.8)):
            widths = [belief.width(p, pitch, heading) for p in np.linspace(0.0005, 0.012, 30)]
            assert np.all(np.diff(widths) > 0)
            for p in (0.001, 0.0035, 0.0065, 0.01):  # press and width are each other's inverse
                w = belief.width(p, pitch, heading)
                assert belief.press(w, pitch, heading) == pytest.approx(p, abs=1e-12)
    assert belief.press(0.0001, 0.0, (1.0, 0.0)) == 0.0  # a hairline: not pressed
    assert example_widths(STYLES) is belief  # learnt once
    with pytest.raises(ValueError, match="grow with press"):
        WidthBelief((0.002, 0.005), (0.0,), ((0.004, 0.003),), ((0.004, 0.005),))


def test_the_env_hands_the_person_a_window_of_the_canvas_and_not_the_contact():
    """What the painting env's info gives a person: a small window of the canvas and the red
    line around the brush (copies: a new one every step) and where the brush is; the contact
    patch's width is not in it. A glance in the window reads the stroke as on the canvas."""
    from acord_bench.protocol import load_protocol
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv("heart", **load_protocol("paper").env_kwargs())
    try:
        _, info = env.reset(seed=0)
        assert "stroke_width" not in info
        tips = []
        before = info["view"]
        for i in range(50):  # press in (4 mm above to about 4 mm in), then hold
            before = info["view"]
            _, _, _, _, info = env.step(np.array([0.0, 0.0, -0.6 if i < 13 else 0.0, 0.0]))
            tips.append(info["tip_xy"].copy())
        assert info["press"] > 0.002
        assert info["view"].paint is not before.paint
        seen = Seen.from_info(2.5, info)
        win = seen.window
        assert win is not None and win.template is not None
        assert win.paint.size < env.canvas.paint.size / 10
        assert not np.shares_memory(win.paint, env.canvas.paint)
        assert seen.stroke_width == 0.0 and seen.tip_xy == tuple(info["tip_xy"])
        m = glance(win, tips[-24:])
        assert m == glance(env.canvas, tips[-24:], env.template)
        true = BrushParams().width(info["press"])
        assert m.width == pytest.approx(true, rel=0.15)
        assert m.line_seen > 0
    finally:
        env.close()


def test_a_window_at_the_edge_is_clipped_to_the_canvas():
    cv = canvas()
    cv.paint[:5, :5] = True
    corner = (cv.x_max, cv.y_max)  # the far-left corner
    win = canvas_window(cv, None, corner, radius=0.005)
    assert win.paint.shape == (11, 11)  # from the corner out to the radius, 10 px and one
    assert win.paint[:5, :5].all() and not win.paint[5:].any() and win.template is None
    assert (win.x_max, win.y_max) == (cv.x_max, cv.y_max)
    off = canvas_window(cv, None, (cv.x_max + 1.0, 0.0), radius=0.005)
    assert off.paint.size == 0
    m = glance(off, [(cv.x_max + 1.0, 0.0), (cv.x_max + 1.01, 0.0)])
    assert m.sections == 0


# ---- the compiled section reader against the numpy code -------------------------------------


def _bits(m: object) -> tuple[object, ...]:
    """A measure's fields, floats by their bits (nan equal to nan)."""
    out: list[object] = []
    for v in vars(m).values():
        for x in v if isinstance(v, tuple) else (v,):
            out.append(float(x).hex() if isinstance(x, float) else x)
    return tuple(out)


@settings(max_examples=300, deadline=None)
@given(
    size=st.integers(8, 90),
    bands=st.lists(
        st.tuples(
            st.floats(-0.03, 0.03),
            st.floats(-0.03, 0.03),
            st.floats(0.0, 2 * math.pi),
            st.floats(0.0005, 0.012),
        ),
        max_size=3,
    ),
    speckle=st.floats(0.0, 0.3),
    red=st.booleans(),
    sections=st.lists(
        st.tuples(st.floats(-0.04, 0.04), st.floats(-0.04, 0.04), st.floats(0.0, 2 * math.pi)),
        min_size=1,
        max_size=12,
    ),
    nearest=st.integers(1, 12),
    half_span=st.floats(0.001, 0.02),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_compiled_reader_measures_what_the_numpy_code_measures(
    size: int,
    bands: list[tuple[float, float, float, float]],
    speckle: float,
    red: bool,
    sections: list[tuple[float, float, float]],
    nearest: int,
    half_span: float,
    seed: int,
) -> None:
    from acord_bench.scenarios import stroke_measure

    if stroke_measure._kernels() is None:
        pytest.skip("numba is not installed: only the numpy code runs here")
    rng = np.random.default_rng(seed)
    cv = Canvas(center_xy=(0.0, 0.0), size_m=(size * 0.0005, size * 0.0005))
    paint = rng.random(cv.shape) < speckle
    for x, y, angle, width in bands:
        d = 0.05 * np.array([math.cos(angle), math.sin(angle)])
        paint |= band(cv, np.array([x, y]) - d, np.array([x, y]) + d, width)
    template = band(cv, np.array([-0.03, 0.0]), np.array([0.03, 0.01]), 0.0015) if red else None
    centres = np.array([[x, y] for x, y, _ in sections])
    normals = np.array([[math.cos(a), math.sin(a)] for _, _, a in sections])
    res = cv.resolution
    half = max(1, int(round(half_span / res)))
    want = stroke_measure._measure_numpy(
        paint, template, cv.x_max, cv.y_max, res, centres, normals, half, nearest
    )
    got = measure_stroke(
        paint, template, cv.x_max, cv.y_max, res, centres, normals, half_span, nearest
    )
    assert _bits(got) == _bits(want)


def test_sections_and_a_template_off_the_paints_grid_are_refused():
    cv = canvas()
    paint = np.zeros(cv.shape, dtype=bool)
    args = (cv.x_max, cv.y_max, cv.resolution)
    with pytest.raises(ValueError, match=r"\(k, 2\)"):
        measure_stroke(paint, None, *args, np.zeros((3, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="paint's grid"):
        measure_stroke(paint, paint[1:], *args, np.zeros((3, 2)), np.ones((3, 2)))


def _sections_of_the_full_walk(
    pts: list[tuple[float, float]], count: int, spacing: float, skip: float
) -> tuple[np.ndarray, np.ndarray]:
    """``sections_behind`` before it stopped its walk at the sections' reach."""
    pts = pts[::-1]
    arc = [0.0]
    for (x0, y0), (x1, y1) in zip(pts, pts[1:], strict=False):
        arc.append(arc[-1] + math.hypot(x1 - x0, y1 - y0))
    total = arc[-1]
    if total < 0.002:
        x, y = float(pts[0][0]), float(pts[0][1])
        return np.tile([x, y], (count, 1)), np.tile([0.0, 1.0], (count, 1))
    n = sum(1 for j in range(count) if skip + spacing * j <= total) or 1
    grid, i = [], 1
    for j in range(n + 2):
        d = min(max(skip + (j - 1) * spacing, 0.0), total)
        while i < len(arc) - 1 and arc[i] < d:
            i += 1
        seg = arc[i] - arc[i - 1]
        f = (d - arc[i - 1]) / seg if seg > 0.0 else 0.0
        (x0, y0), (x1, y1) = pts[i - 1], pts[i]
        grid.append((x0 + f * (x1 - x0), y0 + f * (y1 - y0)))
    centres, normals = [], []
    first: tuple[float, float] | None = None
    for j in range(n):
        hx, hy = grid[j][0] - grid[j + 2][0], grid[j][1] - grid[j + 2][1]
        norm = math.hypot(hx, hy)
        hx, hy = (hx / norm, hy / norm) if norm > 1e-12 else (1.0, 0.0)
        if first is None:
            first = (hx, hy)
        elif hx * first[0] + hy * first[1] < math.cos(math.radians(MAX_TURN_DEG)):
            break
        centres.append(grid[j + 1])
        normals.append((-hy, hx))
    return np.array(centres), np.array(normals)


@settings(max_examples=400, deadline=None)
@given(
    steps=st.lists(
        st.tuples(st.floats(0.0, 0.006), st.floats(-math.pi, math.pi)), min_size=0, max_size=30
    ),
    count=st.integers(1, 14),
    spacing=st.floats(-0.001, 0.004),
    skip=st.floats(0.0, 0.03),
)
def test_the_walk_behind_the_brush_stops_where_the_sections_end(
    steps: list[tuple[float, float]], count: int, spacing: float, skip: float
) -> None:
    pts, x, y = [(0.01, -0.02)], 0.01, -0.02
    for length, angle in steps:
        x, y = x + length * math.cos(angle), y + length * math.sin(angle)
        pts.append((x, y))
    want = _sections_of_the_full_walk(pts, count, spacing, skip)
    got = sections_behind(pts, count, spacing, skip)
    assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()


@settings(max_examples=60, deadline=None)
@given(
    x=st.floats(-1.0, 1.0),
    y=st.floats(-1.0, 1.0),
    form=st.sampled_from(["float64", "float32", "tuple", "list", "ints", "column"]),
)
def test_a_view_of_an_info_holds_the_brush_position_as_two_python_floats(
    x: float, y: float, form: str
) -> None:
    tip: object = {
        "float64": np.array((x, y)),
        "float32": np.array((x, y), dtype=np.float32),
        "tuple": (x, y),
        "list": [x, y],
        "ints": (int(x * 100), int(y * 100)),
        "column": np.array([[x], [y]])[:, 0],  # a strided view
    }[form]
    info = {"progress": 0.5, "lift": 0.0, "pitch": 0.1, "tip_xy": tip}
    seen = Seen.from_info(1.0, info)
    assert seen.tip_xy is not None
    assert all(type(v) is float for v in seen.tip_xy)
    want = np.asarray(tip, dtype=float).tolist()
    assert list(seen.tip_xy) == want
    assert Seen.from_info(1.0, {**info, "tip_xy": None}).tip_xy is None
