"""The compiled brush step (:mod:`acord_bench.scenarios.paint_kernels`, issue 38) gives the
Python step's bits: the same contact, the same state and the same painted pixels, step by
step, on random strokes; and CPython's ``math.hypot`` to the bit."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.scenarios import paint, raster
from acord_bench.scenarios.paint import Brush, BrushParams, Canvas, Contact

kernels = pytest.importorskip("acord_bench.scenarios.paint_kernels")


def _fields(c: Contact) -> tuple[Any, ...]:
    # Floats compared by their bits (a -0.0 is not 0.0 here).
    values = (*c.patch_xy.tolist(), *c.semi_axes, c.angle, *c.drag_offset.tolist(), c.press)
    return (c.in_contact, *(float(v).hex() for v in values))


def _run(
    steps: list[tuple[float, ...]], params: BrushParams, compiled: bool
) -> tuple[list[tuple[Any, ...]], list[list[float]], np.ndarray]:
    """Every step's contact and state, and the painting, with one path or the other."""
    brush, canvas = Brush(params), Canvas((0.55, 0.0), (0.08, 0.08))
    contacts, states = [], []
    with pytest.MonkeyPatch.context() as mp:
        if not compiled:
            mp.setattr(raster, "_kernels", lambda: None)
        assert (paint._brush_kernels() is not None) == compiled
        for tx, ty, height, pitch, lx, ly, dt in steps:
            contact = brush.step((tx, ty), height, pitch, (lx, ly), dt, canvas)
            contacts.append(_fields(contact))
            states.append([v.hex() for v in brush._state.tolist()])
    return contacts, states, canvas.paint


def _same_both_ways(steps: list[tuple[float, ...]], params: BrushParams) -> None:
    if raster._kernels() is None:
        pytest.skip("numba is not installed: only the Python step runs here")
    compiled, python = _run(steps, params, True), _run(steps, params, False)
    assert compiled[0] == python[0]
    assert compiled[1] == python[1]
    assert np.array_equal(compiled[2], python[2])


_step = st.tuples(
    st.floats(-0.003, 0.003),  # tip x move (m)
    st.floats(-0.003, 0.003),  # tip y move
    st.floats(-0.012, 0.003),  # height: pressed in to lifted
    st.floats(-0.8, 0.8),  # pitch
    st.sampled_from([(-1.0, 0.0), (1.0, 0.0), (0.0, 0.0), (0.6, -0.8), (1e-13, 0.0)]),
    st.sampled_from([0.05, 0.05, 0.03, 0.011]),
)


def _strokes(moves: list[tuple[Any, ...]]) -> list[tuple[float, ...]]:
    x, y, out = 0.55, 0.0, []
    for dx, dy, height, pitch, (lx, ly), dt in moves:
        x, y = x + dx, y + dy
        out.append((x, y, height, pitch, lx, ly, dt))
    return out


@settings(max_examples=60, deadline=None)
@given(
    moves=st.lists(_step, min_size=1, max_size=40),
    drag=st.booleans(),
    stiffness=st.sampled_from([1.0, 4.0, 30.0]),
    belly=st.sampled_from([0.0, 1.0, 2.5]),
    damping=st.sampled_from([0.05, 1.0]),
)
def test_the_compiled_step_gives_the_python_steps_bits(
    moves: list[tuple[Any, ...]], drag: bool, stiffness: float, belly: float, damping: float
) -> None:
    params = BrushParams(
        drag=drag,
        stiffness_ratio=stiffness,
        belly_gain=belly,
        damping_ratio=damping,
        speed_drag=0.002,
    )
    _same_both_ways(_strokes(moves), params)


def test_a_real_stroke_paints_the_same_both_ways() -> None:
    # Around a circle at 4 cm/s, pressing and tilting in turn, off the canvas's edge too:
    # every stamp (the swept ellipse, the near-same footprint, the hull) and the drag limit.
    steps = []
    for k in range(160):
        th = 0.05 * k
        press = 0.008 * (0.5 + 0.5 * math.sin(0.3 * k)) if k % 37 > 3 else -0.001
        pitch = 0.5 * math.sin(0.11 * k)
        lean = (-1.0, 0.0) if pitch >= 0 else (1.0, 0.0)
        steps.append(
            (0.55 + 0.045 * math.cos(th), 0.045 * math.sin(th), -press, pitch, *lean, 0.05)
        )
    # A lightly damped tuft overshoots to its bend limit now and then.
    _same_both_ways(steps, BrushParams(drag_max_frac=0.9, speed_drag=0.002, damping_ratio=0.05))


def test_what_the_compiled_step_cannot_take_goes_to_python_unchanged() -> None:
    # A sub-normal lean and a first hull of a new pair of angles: the same bits anyway.
    steps = [
        (0.55, 0.0, -0.004, 0.3, 1e-310, 0.0, 0.05),
        (0.551, 0.0, -0.005, 0.3, 0.3, 0.7, 0.05),
        (0.552, 0.001, -0.006, 0.45, -0.3, 0.7, 0.05),
    ]
    _same_both_ways(steps, BrushParams())


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize(
    "bad", [(math.nan, 0.0, -0.001, 0.0, 1.0, 0.0, 0.05), (0.55, 0.0, -0.001, 0.0, 1.0, 0.0, 0.0)]
)
def test_bad_numbers_are_refused_both_ways(compiled: bool, bad: tuple[float, ...]) -> None:
    if compiled and raster._kernels() is None:
        pytest.skip("numba is not installed")
    brush, canvas = Brush(), Canvas()
    tx, ty, height, pitch, lx, ly, dt = bad
    with pytest.MonkeyPatch.context() as mp:
        if not compiled:
            mp.setattr(raster, "_kernels", lambda: None)
        with pytest.raises(ValueError, match="Brush.step"):
            brush.step_values(tx, ty, height, pitch, lx, ly, dt, canvas)
    assert not canvas.paint.any() and not brush._state.any()


def _hypot_both(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    many: Callable[[np.ndarray, np.ndarray], np.ndarray] = _many_hypot()
    return many(x, y), np.array(list(map(math.hypot, x.tolist(), y.tolist())))


def _many_hypot() -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    from numba import njit

    @njit(cache=False)
    def many(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        out = np.empty(len(x))
        for i in range(len(x)):
            out[i] = kernels.py_hypot(x[i], y[i])
        return out

    return many


def test_the_compiled_hypot_is_cpythons_to_the_bit() -> None:
    rng = np.random.default_rng(7)
    n = 200_000
    x = rng.standard_normal(n) * 2.0 ** rng.integers(-40, 40, n)
    y = rng.standard_normal(n) * 2.0 ** rng.integers(-1060, 40, n)
    x[:100] = 0.0
    y[100:200] = -0.0
    x, y = np.concatenate([x, y]), np.concatenate([y, x])
    # Pairs whose larger magnitude is sub-normal go back to Python (tested below).
    keep = (np.maximum(abs(x), abs(y)) >= kernels._TINY) | ((x == 0.0) & (y == 0.0))
    got, want = _hypot_both(x[keep], y[keep])
    assert keep.sum() > 390_000 and np.array_equal(got, want)


@settings(max_examples=300, deadline=None)
@given(
    x=st.floats(allow_nan=False, allow_infinity=False, min_value=-1e300, max_value=1e300),
    y=st.floats(allow_nan=False, allow_infinity=False, min_value=-1e300, max_value=1e300),
)
def test_the_compiled_hypot_matches_on_any_finite_pair(x: float, y: float) -> None:
    if 0.0 < max(abs(x), abs(y)) < kernels._TINY:
        assert kernels._tiny(x, y)  # handed back to Python, never computed here
        return
    assert kernels.py_hypot(x, y) == math.hypot(x, y)


@settings(max_examples=40, deadline=None)
@given(
    moves=st.lists(_step, min_size=1, max_size=25),
    rule=st.sampled_from(["capped-bisector", "bisector"]),
)
def test_the_tracked_compiled_step_gives_the_python_steps_bits(
    moves: list[tuple[Any, ...]], rule: str
) -> None:
    """The env's step, one compiled call (``brush_step_track``: the brush's step and the
    waypoint tracker's update), gives the bits of the Python step and the Python tracker:
    the same touch, contact, state, painting, next waypoint and waypoints reached, step by
    step."""
    from acord_bench.scenarios import waypoints as waypoints_module
    from acord_bench.scenarios.waypoints import WaypointTracker

    if paint._brush_kernels() is None or waypoints_module._kernels() is None:
        pytest.skip("numba is not installed: only the Python step runs here")
    steps = _strokes(moves)
    waypoints = np.array([(0.55, 0.0), (0.552, 0.004), (0.556, 0.003), (0.551, -0.004)])
    trackers = [WaypointTracker(waypoints, 0.003, rule) for _ in range(2)]
    for tracker in trackers:
        tracker.start()
    brushes = (Brush(), Brush())
    canvases = (Canvas((0.55, 0.0), (0.08, 0.08)), Canvas((0.55, 0.0), (0.08, 0.08)))
    for tx, ty, height, pitch, lx, ly, dt in steps:
        args = (tx, ty, height, pitch, lx, ly, dt)
        compiled = brushes[0].touch_and_look(*args, canvases[0], trackers[0])
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(raster, "_kernels", lambda: None)
            mp.setattr(waypoints_module, "_kernels", lambda: None)
            python = brushes[1].touch_and_look(*args, canvases[1], trackers[1])
        assert compiled == python
        assert _fields(brushes[0].last_contact()) == _fields(brushes[1].last_contact())
        assert brushes[0]._state.tobytes() == brushes[1]._state.tobytes()
        assert np.array_equal(canvases[0].paint, canvases[1].paint)
        assert trackers[0].index == trackers[1].index
        assert np.array_equal(trackers[0].reached, trackers[1].reached)
        assert trackers[0].n_reached == trackers[1].n_reached
    assert canvases[0].paint.any() or not any(s[2] < 0 for s in steps)


@settings(max_examples=60, deadline=None)
@given(
    moves=st.lists(_step, min_size=1, max_size=25),
    offset=st.sampled_from([(0.0, 0.0), (0.035, 0.0), (0.0, -0.05), (0.2, 0.3)]),
    radius=st.sampled_from([0.03, 0.0004, 0.5]),
)
def test_the_view_after_a_compiled_step_is_canvas_windows(
    moves: list[tuple[Any, ...]], offset: tuple[float, float], radius: float
) -> None:
    """The window a person sees after the env's compiled step, as the env's view cuts it
    (:class:`.env_view.StepView`: the compiled ``cut_around``, at ``WINDOW_RADIUS``; the cut
    itself at other radii too): the same pixels, corner and template as ``canvas_window``
    cuts, on the canvas and off it (an empty window), in new arrays."""
    from acord_bench.scenarios import window_kernels
    from acord_bench.scenarios.env_view import StepView
    from acord_bench.scenarios.perception import canvas_window, window_of

    if paint._brush_kernels() is None:
        pytest.skip("numba is not installed")
    steps = [(x + offset[0], y + offset[1], *rest) for x, y, *rest in _strokes(moves)]
    canvas, brush = Canvas((0.55, 0.0), (0.08, 0.08)), Brush()
    template = np.random.default_rng(len(steps)).random(canvas.shape) < 0.2
    for tx, ty, height, pitch, lx, ly, dt in steps:
        brush.touch_and_look(tx, ty, height, pitch, lx, ly, dt, canvas)
        for got, want in (
            (StepView(canvas, template, tx, ty), canvas_window(canvas, template, (tx, ty))),
            (
                window_of(
                    canvas,
                    *_split(
                        window_kernels.cut_around(
                            canvas.paint,
                            template,
                            canvas.x_max,
                            canvas.y_max,
                            canvas.resolution,
                            tx,
                            ty,
                            radius,
                        )
                    ),
                ),
                canvas_window(canvas, template, (tx, ty), radius),
            ),
        ):
            assert got == want and (got.x_max, got.y_max) == (want.x_max, want.y_max)
            assert got.paint.shape == want.paint.shape
            assert got.template is not None and got.template.shape == want.paint.shape
            assert got.paint.flags.c_contiguous and got.paint.flags.writeable
            assert not np.shares_memory(got.paint, canvas.paint)
            assert not np.shares_memory(got.template, template)


def _split(cut: tuple[np.ndarray, int, int]) -> tuple[np.ndarray, np.ndarray, int, int]:
    """``cut_around``'s (2, rows, columns) copies and corner as ``window_of`` takes them."""
    both, r0, c0 = cut
    return both[0], both[1], r0, c0


def test_the_python_step_knows_when_the_compiled_one_finished() -> None:
    assert paint._FINISHED == kernels.FINISHED


@settings(max_examples=80, deadline=None)
@given(
    shape=st.tuples(st.integers(1, 40), st.integers(1, 40)),
    rows=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)),
    cols=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)),
    seed=st.integers(0, 2**16),
)
def test_the_compiled_window_cut_is_the_two_slices_copied(
    shape: tuple[int, int], rows: tuple[float, float], cols: tuple[float, float], seed: int
) -> None:
    """The window the compiled step cuts (row by row, memcpy): the paint's and the
    template's pixels in the box, in one new array, at the canvas's edges and empty too."""
    from acord_bench.scenarios import window_kernels

    rng = np.random.default_rng(seed)
    raster, template = rng.random(shape) < 0.5, rng.random(shape) < 0.3
    (r0, r1), (c0, c1) = (
        sorted(round(f * n) for f in pair) for pair, n in zip((rows, cols), shape)
    )
    window = window_kernels.cut_window(raster, template, r0, r1, c0, c1)
    assert window.dtype == np.bool_ and window.shape == (2, r1 - r0, c1 - c0)
    assert window.flags.c_contiguous and window.flags.writeable
    assert np.array_equal(window[0], raster[r0:r1, c0:c1])
    assert np.array_equal(window[1], template[r0:r1, c0:c1])
    assert not np.shares_memory(window, raster) and not np.shares_memory(window, template)


def test_a_template_off_the_canvas_grid_is_refused() -> None:
    from acord_bench.scenarios import window_kernels

    with pytest.raises(ValueError, match="canvas's grid"):
        window_kernels.cut_window(np.zeros((5, 6), bool), np.zeros((5, 7), bool), 0, 2, 0, 2)
