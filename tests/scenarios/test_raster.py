from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.scenarios import raster
from acord_bench.scenarios.raster import (
    same_ellipse,
    stamp_swept_ellipse,
    stamp_swept_ellipses,
    stroke_polyline,
)

Point = Sequence[float] | np.ndarray
Axes = tuple[float, float, float]


def _centres(shape: tuple[int, int]) -> np.ndarray:
    rr, cc = np.mgrid[0 : shape[0], 0 : shape[1]]
    return np.stack([rr + 0.5, cc + 0.5], axis=-1)


def _capsule_reference(
    shape: tuple[int, int], p0: Point, p1: Point, a: float, b: float, ang: float
) -> tuple[np.ndarray, np.ndarray]:
    """Brute force over every pixel: distance from the segment in the normalised frame.

    Returns the mask and the margin |dist - 1| so tests can skip pixels on the boundary.
    """
    x = _centres(shape) - np.asarray(p0, float)
    ca, sa = math.cos(ang), math.sin(ang)

    def norm(v: np.ndarray) -> np.ndarray:
        return np.stack(
            [(v[..., 0] * ca + v[..., 1] * sa) / a, (-v[..., 0] * sa + v[..., 1] * ca) / b], axis=-1
        )

    u = norm(x)
    s = norm(np.asarray(p1, float) - np.asarray(p0, float))
    s2 = float(s @ s)
    t = np.clip((u @ s) / s2, 0.0, 1.0) if s2 > 0 else np.zeros(shape)
    d = np.linalg.norm(u - t[..., None] * s, axis=-1)
    return d <= 1.0, np.abs(d - 1.0)


def test_disc_area_within_three_percent() -> None:
    for r in (5.0, 12.0, 20.0):
        m = np.zeros((64, 64), bool)
        stamp_swept_ellipse(m, (32.2, 31.7), (32.2, 31.7), r, r, 0.0)
        assert abs(m.sum() - math.pi * r * r) / (math.pi * r * r) < 0.03


def test_rotated_ellipse_area_and_orientation() -> None:
    m = np.zeros((80, 80), bool)
    a, b, ang = 25.0, 8.0, 0.6
    stamp_swept_ellipse(m, (40.0, 40.0), (40.0, 40.0), a, b, ang)
    assert abs(m.sum() - math.pi * a * b) / (math.pi * a * b) < 0.03
    rr, cc = np.nonzero(m)
    cov = np.cov(np.stack([rr, cc]))
    w, v = np.linalg.eigh(cov)
    major = v[:, 1]
    assert abs(abs(major @ np.array([math.cos(ang), math.sin(ang)])) - 1.0) < 1e-2


def test_swept_disc_area_is_capsule_area() -> None:
    m = np.zeros((200, 200), bool)
    r, p0, p1 = 6.0, (30.0, 20.0), (150.0, 170.0)
    stamp_swept_ellipse(m, p0, p1, r, r, 0.0)
    length = math.dist(p0, p1)
    expect = math.pi * r * r + 2 * r * length
    assert abs(m.sum() - expect) / expect < 0.03


@pytest.mark.parametrize("case", range(6))
def test_matches_brute_force_exactly(case: int) -> None:
    rng = np.random.default_rng(case)
    shape = (90, 110)
    p0 = rng.uniform(10, 80, 2)
    p1 = p0 + rng.normal(0, 25, 2)
    a, b, ang = rng.uniform(1, 15), rng.uniform(1, 15), rng.uniform(-3, 3)
    m = np.zeros(shape, bool)
    stamp_swept_ellipse(m, p0, p1, a, b, ang)
    ref, margin = _capsule_reference(shape, p0, p1, a, b, ang)
    sure = margin > 1e-6
    assert np.array_equal(m[sure], ref[sure])


def test_long_fast_stroke_has_no_gaps() -> None:
    m = np.zeros((300, 400), bool)
    p0, p1 = np.array([5.3, 7.1]), np.array([290.2, 393.9])
    stamp_swept_ellipse(m, p0, p1, 1.0, 1.0, 0.0)
    # Every pixel the centre line passes through has its centre within 1/sqrt(2) < 1 of it.
    for t in np.linspace(0.0, 1.0, 4000):
        r, c = p0 + t * (p1 - p0)
        assert m[int(r), int(c)]


def test_clipping_at_edges_and_outside() -> None:
    shape = (40, 50)
    offset = (-30.0, -30.0)
    big = (shape[0] + 60, shape[1] + 60)
    cases = [
        ((-10.0, 25.0), (20.0, 60.0), 8.0, 4.0, 0.3),  # crosses two edges
        ((-50.0, -50.0), (-20.0, -45.0), 5.0, 5.0, 0.0),  # wholly outside
        ((39.0, 49.0), (39.0, 49.0), 30.0, 2.0, 1.2),  # corner, bigger than canvas
        ((20.0, 25.0), (20.0, 25.0), 0.0, 3.0, 0.0),
    ]  # zero axis: nothing
    for p0, p1, a, b, ang in cases:
        m = np.zeros(shape, bool)
        stamp_swept_ellipse(m, p0, p1, a, b, ang)
        ref_big = np.zeros(big, bool)
        stamp_swept_ellipse(ref_big, np.subtract(p0, offset), np.subtract(p1, offset), a, b, ang)
        assert np.array_equal(m, ref_big[30 : 30 + shape[0], 30 : 30 + shape[1]])


def test_nothing_outside_shape_at_any_position() -> None:
    shape = (30, 30)
    for p in [(-3.0, 15.0), (15.0, 33.0), (0.0, 0.0), (29.9, 29.9)]:
        m = np.zeros(shape, bool)
        stamp_swept_ellipse(m, p, (p[0] + 4.0, p[1] - 3.0), 6.0, 3.0, 0.9)
        ref, margin = _capsule_reference(shape, p, (p[0] + 4.0, p[1] - 3.0), 6.0, 3.0, 0.9)
        assert not np.any(m & ~ref & (margin > 1e-6))


def test_rejects_bad_input() -> None:
    with pytest.raises(ValueError):
        stamp_swept_ellipse(np.zeros((5, 5), np.uint8), (1, 1), (2, 2), 1, 1, 0)
    with pytest.raises(ValueError):
        stamp_swept_ellipse(np.zeros((5, 5), bool), (math.nan, 1), (2, 2), 1, 1, 0)
    with pytest.raises(ValueError):
        stamp_swept_ellipses(np.zeros((5, 5), bool), (1, 1), (2, 2), (1, 1, 0), (1, math.inf, 0))
    with pytest.raises(ValueError):
        stroke_polyline(np.zeros((5, 5), bool), np.zeros((3, 3)), 1.0)


def _hull_reference(shape: tuple[int, int], p0: Point, e0: Axes, p1: Point, e1: Axes) -> np.ndarray:
    from scipy.spatial import ConvexHull, Delaunay

    th = np.linspace(0.0, 2 * math.pi, 3000, endpoint=False)
    pts = []
    for p, (a, b, g) in ((p0, e0), (p1, e1)):
        x, y = a * np.cos(th), b * np.sin(th)
        pts.append(
            np.stack(
                [
                    p[0] + x * math.cos(g) - y * math.sin(g),
                    p[1] + x * math.sin(g) + y * math.cos(g),
                ],
                axis=1,
            )
        )
    pts = np.vstack(pts)
    tri = Delaunay(pts[ConvexHull(pts).vertices])
    return (tri.find_simplex(_centres(shape).reshape(-1, 2)) >= 0).reshape(shape)


@pytest.mark.parametrize("case", range(8))
def test_changing_ellipse_sweep_is_the_convex_hull(case: int) -> None:
    rng = np.random.default_rng(100 + case)
    shape = (100, 100)
    e0 = (rng.uniform(1.5, 20), rng.uniform(1.5, 20), rng.uniform(0, math.pi))
    e1 = (rng.uniform(1.5, 20), rng.uniform(1.5, 20), rng.uniform(0, math.pi))
    p0 = rng.uniform(35, 65, 2)
    p1 = p0 + rng.normal(0, 12, 2)
    m = np.zeros(shape, bool)
    stamp_swept_ellipses(m, p0, p1, e0, e1)
    ref = _hull_reference(shape, p0, e0, p1, e1)
    assert np.count_nonzero(m ^ ref) <= 3
    # Both end ellipses are always inside, whatever the tangent search does.
    for p, (a, b, g) in ((p0, e0), (p1, e1)):
        end = np.zeros(shape, bool)
        stamp_swept_ellipse(end, p, p, a, b, g)
        assert not np.any(end & ~m)


def test_changing_ellipse_sweep_special_cases() -> None:
    shape = (60, 60)
    # Same shape: identical to the exact capsule.
    a = np.zeros(shape, bool)
    b = np.zeros(shape, bool)
    stamp_swept_ellipses(a, (10, 10), (40, 45), (6, 3, 0.4), (6, 3, 0.4 + math.pi))
    stamp_swept_ellipse(b, (10, 10), (40, 45), 6, 3, 0.4)
    assert np.array_equal(a, b)
    # One ellipse holds the other: just the big one.
    a[:] = False
    b[:] = False
    stamp_swept_ellipses(a, (30, 30), (31, 30), (15, 15, 0.0), (3, 2, 1.0))
    stamp_swept_ellipse(b, (30, 30), (30, 30), 15, 15, 0.0)
    assert np.array_equal(a, b)
    # A degenerate end stamps the other end alone.
    a[:] = False
    b[:] = False
    stamp_swept_ellipses(a, (30, 30), (20, 20), (0.0, 0.0, 0.0), (5, 4, 0.2))
    stamp_swept_ellipse(b, (20, 20), (20, 20), 5, 4, 0.2)
    assert np.array_equal(a, b)
    # Off the raster: no error, nothing painted.
    a[:] = False
    stamp_swept_ellipses(a, (-100, -100), (-90, -95), (5, 4, 0.2), (7, 2, 1.0))
    assert not a.any()


def test_changing_ellipse_fast_sweep_has_no_gaps() -> None:
    m = np.zeros((200, 300), bool)
    p0, p1 = np.array([10.0, 10.0]), np.array([185.0, 290.0])
    stamp_swept_ellipses(m, p0, p1, (1.0, 1.0, 0.0), (6.0, 1.5, 2.0))
    for t in np.linspace(0.0, 1.0, 3000):
        r, c = p0 + t * (p1 - p0)
        assert m[int(r), int(c)]


def test_same_ellipse() -> None:
    assert same_ellipse((3.0, 2.0, 0.1), (3.0, 2.0, 0.1 + math.pi))
    assert same_ellipse((3.0, 3.0, 0.1), (3.0, 3.0, 1.2))  # circles ignore the angle
    assert not same_ellipse((3.0, 2.0, 0.1), (3.0, 2.0, 0.2))
    assert not same_ellipse((3.0, 2.0, 0.1), (3.0, 2.1, 0.1))


def test_stroke_polyline_matches_distance_to_polyline() -> None:
    shape = (80, 90)
    pts = np.array([[10.0, 10.0], [10.0, 70.0], [60.0, 75.0], [65.0, 12.0]])
    hw = 2.5
    for closed in (False, True):
        m = np.zeros(shape, bool)
        stroke_polyline(m, pts, hw, closed=closed)
        segs = list(zip(pts[:-1], pts[1:], strict=True))
        if closed:
            segs.append((pts[-1], pts[0]))
        x = _centres(shape)
        dist = np.full(shape, np.inf)
        for p, q in segs:
            t = np.clip(((x - p) @ (q - p)) / ((q - p) @ (q - p)), 0.0, 1.0)
            dist = np.minimum(dist, np.linalg.norm(x - p - t[..., None] * (q - p), axis=-1))
        sure = np.abs(dist - hw) > 1e-6
        assert np.array_equal(m[sure], (dist <= hw)[sure])


def test_stroke_polyline_degenerate_inputs() -> None:
    m = np.zeros((20, 20), bool)
    stroke_polyline(m, np.zeros((0, 2)), 2.0)
    assert not m.any()
    stroke_polyline(m, [[10.0, 10.0]], 3.0)
    ref = np.zeros((20, 20), bool)
    stamp_swept_ellipse(ref, (10.0, 10.0), (10.0, 10.0), 3.0, 3.0, 0.0)
    assert np.array_equal(m, ref)
    stroke_polyline(m, [[-50.0, -50.0], [-40.0, -60.0]], 3.0)  # off the raster: fine
    assert np.array_equal(m, ref)


# -- the compiled stamps paint the numpy stamps' bits (issue 38) ----------------------------

_coord = st.floats(-15.0, 75.0, allow_nan=False)
_axis = st.floats(0.05, 25.0)
_angle = st.floats(-7.0, 7.0)


def _both(
    monkeypatch: pytest.MonkeyPatch,
    paint: Callable[[np.ndarray], None],
    shape: tuple[int, int],
    seed: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The same stamp with the compiled loops and with numpy, on the same painted raster."""
    start = np.random.default_rng(seed).random(shape) < 0.05
    kernels = raster._kernels()
    if kernels is None:
        pytest.skip("numba is not installed: only the numpy stamps run here")
    compiled, plain = start.copy(), start.copy()
    paint(compiled)
    with monkeypatch.context() as m:
        m.setattr(raster, "_kernels", lambda: None)
        paint(plain)
    return compiled, plain


@settings(max_examples=300, deadline=None)
@given(
    r0=_coord,
    c0=_coord,
    dr=st.floats(-9.0, 9.0),
    dc=st.floats(-9.0, 9.0),
    a=_axis,
    b=_axis,
    ang=_angle,
    h=st.integers(1, 64),
    w=st.integers(1, 64),
    seed=st.integers(0, 99),
)
def test_compiled_capsule_paints_the_numpy_bits(
    r0: float,
    c0: float,
    dr: float,
    dc: float,
    a: float,
    b: float,
    ang: float,
    h: int,
    w: int,
    seed: int,
) -> None:
    with pytest.MonkeyPatch.context() as mp:
        compiled, plain = _both(
            mp,
            lambda m: stamp_swept_ellipse(m, (r0, c0), (r0 + dr, c0 + dc), a, b, ang),
            (h, w),
            seed,
        )
    assert np.array_equal(compiled, plain)


@settings(max_examples=400, deadline=None)
@given(
    r0=_coord,
    c0=_coord,
    dr=st.floats(-9.0, 9.0),
    dc=st.floats(-9.0, 9.0),
    a0=_axis,
    b0=_axis,
    g0=_angle,
    da=st.floats(0.6, 1.6),
    db=st.floats(0.6, 1.6),
    dg=st.floats(-0.5, 0.5),
    h=st.integers(1, 64),
    w=st.integers(1, 64),
    seed=st.integers(0, 99),
)
def test_compiled_hull_paints_the_numpy_bits(
    r0: float,
    c0: float,
    dr: float,
    dc: float,
    a0: float,
    b0: float,
    g0: float,
    da: float,
    db: float,
    dg: float,
    h: int,
    w: int,
    seed: int,
) -> None:
    e0, e1 = (a0, b0, g0), (a0 * da, b0 * db, g0 + dg)
    with pytest.MonkeyPatch.context() as mp:
        compiled, plain = _both(
            mp,
            lambda m: stamp_swept_ellipses(m, (r0, c0), (r0 + dr, c0 + dc), e0, e1),
            (h, w),
            seed,
        )
    assert np.array_equal(compiled, plain)


def test_compiled_hull_hands_an_unsorted_chain_back_to_numpy() -> None:
    # A chain not monotone in the row is where np.interp's answer depends on its search:
    # the compiled hull paints nothing and says so, and the stamp falls back to numpy.
    kernels = raster._kernels()
    if kernels is None:
        pytest.skip("numba is not installed")
    nr, nc, right, left = raster._hull_directions()
    mask = np.zeros((40, 40), dtype=bool)
    g = np.array([0.0, 0.0])
    scrambled = right[::-1].copy()  # rows now run bottom to top
    status = kernels.hull(
        mask,
        20.0,
        20.0,
        1.0,
        0.5,
        6.0,
        3.0,
        7.0,
        3.5,
        1.0,
        0.0,
        1.0,
        0.0,
        nr,
        nc,
        scrambled,
        left,
        np.cos(g),
        np.sin(g),
        2.0,
    )
    assert status == kernels.UNSORTED and not mask.any()
