from __future__ import annotations

import math

import numpy as np
import pytest

from acord_bench.scenarios.paint import Brush, BrushParams, Canvas

CENTRE = np.array([0.55, 0.0])
LEAN_FAR = (-1.0, 0.0)  # what the world passes for pitch > 0


def _trace_circle(
    brush: Brush,
    canvas: Canvas,
    press: float,
    radius: float = 0.04,
    speed: float = 0.04,
    dt: float = 0.05,
) -> None:
    omega = speed / radius
    steps = math.ceil(2 * math.pi / omega / dt) + 1
    for k in range(steps):
        th = omega * dt * k
        tip = CENTRE + radius * np.array([math.cos(th), math.sin(th)])
        brush.step(tip, -press, 0.0, LEAN_FAR, dt, canvas)


def _painted_centroid(canvas: Canvas) -> np.ndarray:
    rr, cc = np.nonzero(canvas.paint)
    return canvas.pixel_to_world(np.array([rr.mean() + 0.5, cc.mean() + 0.5]))


def _line(
    brush: Brush,
    canvas: Canvas,
    press: float,
    pitch: float = 0.0,
    lean: tuple[float, float] = LEAN_FAR,
    step_m: float = 0.002,
) -> None:
    """A straight stroke from (0.55, 0.05) to (0.56, -0.05): nearly along y, slanted so
    that it crosses pixel rows at every sub-pixel offset."""
    for y in np.arange(0.05, -0.05 - 1e-12, -step_m):
        brush.step((0.55 + 0.1 * (0.05 - y), y), -press, pitch, lean, 0.05, canvas)


def _stroke_width(canvas: Canvas) -> float:
    """Width of the stroke drawn by _line, from the painted rows of its middle 40 columns."""
    mid = canvas.paint[:, canvas.shape[1] // 2 - 40 : canvas.shape[1] // 2 + 40]
    return float(mid.sum(axis=0).mean()) * canvas.resolution / math.sqrt(1.01)


def _moments(canvas: Canvas) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroid (world), eigenvalues (ascending) and eigenvectors of the painted area's
    second moments, in world x-y."""
    rr, cc = np.nonzero(canvas.paint)
    xy = canvas.pixel_to_world(np.stack([rr + 0.5, cc + 0.5], axis=1))
    w, v = np.linalg.eigh(np.cov(xy.T))
    return xy.mean(axis=0), w, v


# ---------------------------------------------------------------------------- canvas


def test_canvas_geometry_and_orientation() -> None:
    cv = Canvas(center_xy=(0.55, 0.0), size_m=(0.26, 0.20), resolution=0.0005)
    assert cv.shape == (520, 400) and cv.paint.shape == cv.shape and cv.paint.dtype == bool
    # Row 0 is the far edge (max x), column 0 the left edge (max y).
    np.testing.assert_allclose(cv.world_to_pixel((0.68, 0.10)), (0.0, 0.0), atol=1e-9)
    np.testing.assert_allclose(cv.world_to_pixel((0.42, -0.10)), (520.0, 400.0), atol=1e-9)
    np.testing.assert_allclose(cv.world_to_pixel((0.55, 0.0)), (260.0, 200.0), atol=1e-9)
    pts = np.random.default_rng(0).uniform(-1, 1, (4, 3, 2))
    np.testing.assert_allclose(cv.pixel_to_world(cv.world_to_pixel(pts)), pts, atol=1e-12)
    xs, ys = cv.pixel_centers_world()
    assert xs[0] == pytest.approx(0.68 - 0.00025) and ys[0] == pytest.approx(0.10 - 0.00025)
    assert cv.contains((0.55, 0.0)) and not cv.contains((0.70, 0.0))


def test_canvas_clear_copy_snapshot() -> None:
    cv = Canvas(size_m=(0.05, 0.05))
    cv.paint[3, 4] = True
    dup = cv.copy()
    snap = cv.snapshot()
    cv.paint[5, 5] = True
    assert dup.paint.sum() == 1 and snap.sum() == 1 and cv.paint.sum() == 2
    cv.restore(snap)
    assert cv.paint.sum() == 1
    assert cv.painted_area_m2 == pytest.approx(0.0005**2)
    cv.clear()
    assert not cv.paint.any() and dup.paint[3, 4]
    with pytest.raises(ValueError):
        cv.restore(np.zeros((3, 3), bool))
    with pytest.raises(ValueError):
        Canvas(resolution=0.0)


# ---------------------------------------------------------------------------- brush


@pytest.mark.parametrize("drag", [True, False])
def test_nothing_painted_above_the_paper(drag: bool) -> None:
    cv, brush = Canvas(), Brush(BrushParams(drag=drag))
    for k, height in enumerate([0.01, 0.001, 1e-6, 0.0, 0.003]):
        c = brush.step((0.5 + 0.01 * k, 0.02), height, 0.3, LEAN_FAR, 0.05, cv)
        assert not c.in_contact and c.semi_axes == (0.0, 0.0)
    assert not cv.paint.any()
    c = brush.step((0.55, 0.02), -0.002, 0.0, LEAN_FAR, 0.05, cv)
    assert c.in_contact and cv.paint.any()


def test_drag_relaxes_when_lifted() -> None:
    cv, brush = Canvas(), Brush()
    for k in range(20):
        brush.step((0.5 + 0.003 * k, 0.0), -0.008, 0.0, LEAN_FAR, 0.05, cv)
    assert np.linalg.norm(brush.drag_offset) > 0.005
    painted = cv.snapshot()
    c = brush.step((0.56, 0.0), 0.01, 0.0, LEAN_FAR, 0.05, cv)
    for _ in range(19):
        c = brush.step((0.56, 0.0), 0.01, 0.0, LEAN_FAR, 0.05, cv)
    assert np.linalg.norm(c.drag_offset) < 1e-4
    assert np.array_equal(cv.paint, painted)


def test_width_grows_monotonically_with_press() -> None:
    widths = []
    presses = [0.05e-3, 0.5e-3, 1e-3, 2e-3, 4e-3, 6e-3, 8e-3, 10e-3, 14e-3]
    for press in presses:
        cv, brush = Canvas(), Brush(BrushParams(drag=False))
        _line(brush, cv, press)
        widths.append(_stroke_width(cv))
    assert all(b > a for a, b in zip(widths[:-1], widths[1:], strict=True))
    assert 0.8e-3 <= widths[0] <= 1.6e-3  # a touch: about 1 mm
    assert 9e-3 <= widths[presses.index(10e-3)] <= 12.5e-3
    # Saturating: the tuft splays, so the last 4 mm add less than the first 4 mm.
    assert widths[-1] - widths[presses.index(10e-3)] < widths[4] - widths[0]
    prm = BrushParams()
    assert prm.width(0.0) == 0.0 and prm.width(1e-9) == pytest.approx(prm.width_touch, rel=1e-4)


def test_width_does_not_depend_on_drag_for_a_straight_stroke() -> None:
    res = []
    for drag in (True, False):
        cv, brush = Canvas(), Brush(BrushParams(drag=drag))
        _line(brush, cv, 6e-3)
        res.append(_stroke_width(cv))
    assert res[0] == pytest.approx(res[1], abs=0.3e-3)


def test_tilted_footprint_elongates_along_lean_and_shifts_away() -> None:
    press, tip = 6e-3, (0.55, 0.0)
    for lean in ((-1.0, 0.0), (1.0, 0.0), (0.0, 1.0)):
        cv, brush = Canvas(), Brush()
        c = brush.step(tip, -press, 0.4, lean, 0.05, cv)
        centre, w, v = _moments(cv)
        major = v[:, 1]
        assert abs(major @ np.array(lean)) > 0.999
        assert math.sqrt(w[1] / w[0]) > 1.4  # elongated
        a, b = c.semi_axes
        assert a > 1.3 * b
        assert abs(abs(math.cos(c.angle - math.atan2(lean[1], lean[0]))) - 1.0) < 1e-9
        # The belly lies away from the handle: centre moves opposite lean_xy.
        shift = (centre - np.array(tip)) @ np.array(lean)
        assert shift < -1e-3
        np.testing.assert_allclose(centre, c.patch_xy, atol=2.5e-4)
    # Upright: round, centred on the tip, whatever lean_xy says.
    for lean in ((-1.0, 0.0), (0.3, 0.7), (0.0, 0.0)):
        cv, brush = Canvas(), Brush()
        c = brush.step(tip, -press, 0.0, lean, 0.05, cv)
        centre, w, _ = _moments(cv)
        assert math.sqrt(w[1] / w[0]) < 1.03
        assert c.semi_axes[0] == c.semi_axes[1]
        np.testing.assert_allclose(centre, tip, atol=1e-4)


def test_more_pitch_more_elongation() -> None:
    prm = BrushParams()
    ratios = [(lambda f: f[0] / f[1])(prm.footprint(6e-3, p)) for p in (0.0, 0.2, 0.4, 0.6)]
    assert ratios[0] == 1.0 and all(b > a for a, b in zip(ratios[:-1], ratios[1:], strict=True))
    assert prm.footprint(6e-3, 0.3) == prm.footprint(6e-3, -0.3)


def _centre_line_painted(canvas: Canvas, p0: np.ndarray, p1: np.ndarray) -> bool:
    for t in np.linspace(0.0, 1.0, 2000):
        r, c = canvas.world_to_pixel(p0 + t * (p1 - p0))
        if (
            0 <= r < canvas.shape[0]
            and 0 <= c < canvas.shape[1]
            and not canvas.paint[int(r), int(c)]
        ):
            return False
    return True


def _components(mask: np.ndarray) -> int:
    """The number of connected painted regions of ``mask``."""
    from scipy import ndimage

    found = ndimage.label(mask)  # (labels, count): no output array is given
    assert isinstance(found, tuple)
    return int(found[1])


def test_fast_stroke_has_no_gaps() -> None:
    # 2 m/s at dt = 0.05: 10 cm a step, with a footprint about a millimetre wide.
    p0, p1 = np.array([0.45, 0.12]), np.array([0.65, -0.12])
    for drag in (False, True):
        cv, brush = Canvas(), Brush(BrushParams(drag=drag))
        for t in np.linspace(0.0, 1.0, 4):
            brush.step(p0 + t * (p1 - p0), -0.1e-3, 0.0, LEAN_FAR, 0.05, cv)
        if not drag:
            assert _centre_line_painted(cv, p0, p1)
        assert _components(cv.paint) == 1
    # Footprint changing every step (press and pitch), still one connected stroke.
    cv, brush = Canvas(), Brush()
    for k, t in enumerate(np.linspace(0.0, 1.0, 9)):
        brush.step(
            p0 + t * (p1 - p0),
            -(0.1e-3 + 6e-3 * (k % 2)),
            0.5 if k % 3 == 0 else 0.0,
            LEAN_FAR,
            0.05,
            cv,
        )
    assert _components(cv.paint) == 1


def test_deterministic_and_reset() -> None:
    rng = np.random.default_rng(7)
    tips = CENTRE + np.cumsum(rng.normal(0, 0.003, (80, 2)), axis=0)
    heights = rng.uniform(-0.01, 0.002, 80)
    pitches = rng.uniform(-0.5, 0.5, 80)

    def run(brush: Brush) -> np.ndarray:
        cv = Canvas()
        for tip, h, p in zip(tips, heights, pitches, strict=True):
            brush.step(tip, h, p, (-math.copysign(1.0, p), 0.0), 0.05, cv)
        return cv.paint

    first = run(Brush())
    assert first.any()
    assert np.array_equal(first, run(Brush()))
    used = Brush()
    run(used)
    used.reset()
    assert np.array_equal(first, run(used))


def test_drag_trails_the_tip() -> None:
    cv, brush = Canvas(), Brush()
    c = brush.step((0.5, 0.0), -0.008, 0.0, LEAN_FAR, 0.05, cv)
    for k in range(1, 20):
        c = brush.step((0.5 + 0.002 * k, 0.0), -0.008, 0.0, LEAN_FAR, 0.05, cv)
    # Moving +x at 4 cm/s: the tuft tip bends back, towards -x, by a good part of the tuft.
    assert c.drag_offset[0] < -0.5 * BrushParams().drag_max_frac * BrushParams().tuft_length
    np.testing.assert_allclose(c.patch_xy, np.array([0.5 + 0.038, 0.0]) + c.drag_offset)
    assert np.linalg.norm(c.drag_offset) <= BrushParams().drag_max_frac * 0.022 + 1e-12


def test_drag_gives_a_persistent_offset_along_the_curl() -> None:
    cv = Canvas()
    _trace_circle(Brush(BrushParams(drag=True)), cv, press=8e-3)
    offset = _painted_centroid(cv) - CENTRE
    curl = np.array(BrushParams().curl_xy)
    assert np.linalg.norm(offset) > 2e-3
    assert offset @ curl > 2e-3


def test_no_offset_without_drag() -> None:
    cv = Canvas()
    _trace_circle(Brush(BrushParams(drag=False)), cv, press=8e-3)
    assert np.linalg.norm(_painted_centroid(cv) - CENTRE) < 0.3e-3


def test_small_offset_at_light_press() -> None:
    cv = Canvas()
    _trace_circle(Brush(BrushParams(drag=True)), cv, press=1e-3)
    assert np.linalg.norm(_painted_centroid(cv) - CENTRE) < 1e-3


def test_curl_direction_sets_the_offset_direction() -> None:
    cv = Canvas()
    _trace_circle(Brush(BrushParams(curl_xy=(1.0, 0.0))), cv, press=8e-3)
    offset = _painted_centroid(cv) - CENTRE
    assert offset[0] > 2e-3


def test_rejects_bad_input() -> None:
    cv, brush = Canvas(), Brush()
    with pytest.raises(ValueError):
        brush.step((0.5, 0.0), -0.001, 0.0, LEAN_FAR, 0.0, cv)
    with pytest.raises(ValueError):
        brush.step((math.nan, 0.0), -0.001, 0.0, LEAN_FAR, 0.05, cv)
    with pytest.raises(ValueError):
        BrushParams(width_max=-1.0)
    with pytest.raises(ValueError):
        BrushParams(stiffness_ratio=0.5)
    with pytest.raises(ValueError):
        BrushParams(curl_xy=(0.0, 0.0))
