"""Coverage and consistency on synthetic rasters drawn here with numpy."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from acord_bench.scoring import Alignment, align_painting, best_alignment, consistency, coverage

SHAPE = (520, 520)
RES = 0.0005
TEMPLATE_HALF_WIDTH = 1.5  # px: the 1.5 mm red line at 0.5 mm a pixel
STROKE_HALF_WIDTH = 2.5  # px: a brush stroke a little wider than the line

# A house outline (walls, roof and one diagonal) in (row, col) pixels; no symmetry that
# would let a rotation or shift map it onto itself.
HOUSE = np.array(
    [[450, 90], [450, 420], [210, 420], [70, 250], [210, 90], [450, 90], [210, 420]],
    dtype=np.float64,
)

Raster = npt.NDArray[np.bool_]


def polyline(shape: tuple[int, int], vertices: npt.ArrayLike, half_width: float) -> Raster:
    """Pixels within ``half_width`` of the polyline through ``vertices`` (row, col)."""
    v = np.asarray(vertices, dtype=np.float64)
    rr, cc = np.indices(shape, dtype=np.float64)
    dist = np.full(shape, np.inf)
    for (r0, c0), (r1, c1) in zip(v[:-1], v[1:], strict=True):
        dr, dc = r1 - r0, c1 - c0
        t = np.clip(((rr - r0) * dr + (cc - c0) * dc) / (dr * dr + dc * dc), 0.0, 1.0)
        dist = np.minimum(dist, np.hypot(rr - r0 - t * dr, cc - c0 - t * dc))
    return dist <= half_width


def ring(
    shape: tuple[int, int], center: tuple[float, float], radius: float, half_width: float
) -> Raster:
    rr, cc = np.indices(shape, dtype=np.float64)
    return np.abs(np.hypot(rr - center[0], cc - center[1]) - radius) <= half_width


def rotate(vertices: npt.ArrayLike, center: npt.ArrayLike, angle_deg: float) -> np.ndarray:
    """Rotate (row, col) points by ``angle_deg`` with the scorer's sign convention."""
    a = math.radians(angle_deg)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    c = np.asarray(center, dtype=np.float64)
    return (np.asarray(vertices, dtype=np.float64) - c) @ rot.T + c


def centroid(mask: Raster) -> np.ndarray:
    return np.argwhere(mask).mean(axis=0)


def prefixes(piece: np.ndarray, dtype: type) -> tuple[np.ndarray, np.ndarray]:
    """The tables the compiled search reads of a 0/1 piece, in ``dtype``: row-wise sums
    ``P[r, c]`` (painted pixels of row r left of column c) and column-wise ``Q[r, c]``
    (painted pixels of column c above row r)."""
    h, w = piece.shape
    rows, cols = np.zeros((h, w + 1), dtype=dtype), np.zeros((h + 1, w), dtype=dtype)
    rows[:, 1:], cols[1:] = np.cumsum(piece, axis=1), np.cumsum(piece, axis=0)
    return rows, cols


@pytest.fixture(scope="module")
def house() -> Raster:
    return polyline(SHAPE, HOUSE, TEMPLATE_HALF_WIDTH)


@pytest.fixture(scope="module")
def circle() -> Raster:
    return ring(SHAPE, (260.0, 260.0), 180.0, TEMPLATE_HALF_WIDTH)


# --- plain cases ------------------------------------------------------------------------


def test_perfect_painting_scores_one(house: Raster) -> None:
    stroke = polyline(SHAPE, HOUSE, STROKE_HALF_WIDTH)
    for paint in (house, stroke):
        assert coverage(paint, house) == 1.0
        a = best_alignment(paint, house)
        assert a.consistency == 1.0
        # Nothing to correct, so the tie rule keeps the identity.
        assert a.shift_px == (0, 0)
        assert a.angle_deg == 0.0


def test_empty_canvas_scores_zero(house: Raster) -> None:
    empty = np.zeros(SHAPE, dtype=bool)
    assert coverage(empty, house) == 0.0
    assert consistency(empty, house) == 0.0


def test_empty_template_raises() -> None:
    empty = np.zeros((40, 40), dtype=bool)
    paint = np.ones((40, 40), dtype=bool)
    with pytest.raises(ValueError, match="template has no pixels"):
        coverage(paint, empty)
    with pytest.raises(ValueError, match="template has no pixels"):
        best_alignment(paint, empty)


def test_bad_inputs_raise(house: Raster) -> None:
    with pytest.raises(ValueError, match="same shape"):
        coverage(np.zeros((10, 10), dtype=bool), house)
    with pytest.raises(ValueError, match="2-D"):
        coverage(np.zeros(5, dtype=bool), np.ones(5, dtype=bool))
    with pytest.raises(ValueError, match="resolution"):
        best_alignment(house, house, resolution=0.0)
    with pytest.raises(ValueError, match="angle_step_deg"):
        best_alignment(house, house, angle_step_deg=0.0)


def test_a_kept_template_aligns_as_its_raster(house: Raster) -> None:
    """Aligning onto a template kept by the caller (one read of the raster for several
    paintings) gives the alignment of the raster itself; a painting of another shape or
    type is refused, naming what it is."""
    from acord_bench.scoring import kept_alignment
    from acord_bench.scoring_templates import template_of

    kept = template_of(house)
    assert kept.shape == SHAPE
    for paint in (np.roll(house, (3, -2), axis=(0, 1)), np.zeros(SHAPE, dtype=bool), house):
        assert kept_alignment(paint, kept, resolution=RES) == best_alignment(
            paint, house, resolution=RES
        )
    with pytest.raises(ValueError, match=r"template's shape \(520, 520\); got bool \(10, 10\)"):
        kept_alignment(np.zeros((10, 10), dtype=bool), kept)
    wrong: np.ndarray = house.astype(np.uint8)
    with pytest.raises(ValueError, match="boolean raster"):
        kept_alignment(wrong, kept)
    with pytest.raises(ValueError, match="resolution"):
        kept_alignment(house, kept, resolution=0.0)


def test_integer_masks_are_accepted(house: Raster) -> None:
    assert coverage(house.astype(np.uint8), house.astype(np.int64)) == 1.0
    assert consistency(house.astype(np.float32), house) == 1.0


def test_alignment_is_frozen_and_reports_metres(house: Raster) -> None:
    paint = polyline(SHAPE, HOUSE + [6, -4], TEMPLATE_HALF_WIDTH)
    a = best_alignment(paint, house, resolution=RES)
    assert isinstance(a, Alignment)
    assert a.shift_m == pytest.approx((a.shift_px[0] * RES, a.shift_px[1] * RES))
    assert a.shift_norm_m == pytest.approx(math.hypot(*a.shift_m))
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.angle_deg = 1.0  # type: ignore[misc]


# --- offsets the score must forgive, and one it must not --------------------------------


def test_three_mm_shift_is_forgiven(circle: Raster, house: Raster) -> None:
    c = (260.0, 260.0)
    shifted_circle = ring(SHAPE, (c[0] + 6.0, c[1]), 180.0, STROKE_HALF_WIDTH)
    d = 6.0 / math.sqrt(2.0)
    shifted_house = polyline(SHAPE, HOUSE + [d, -d], STROKE_HALF_WIDTH)
    for paint, template in ((shifted_circle, circle), (shifted_house, house)):
        cov = coverage(paint, template)
        a = best_alignment(paint, template)
        assert cov < 0.6
        assert a.consistency >= 0.97
        assert a.coverage == cov


def test_four_degree_rotation_is_forgiven(house: Raster) -> None:
    paint = polyline(SHAPE, rotate(HOUSE, centroid(house), 4.0), STROKE_HALF_WIDTH)
    cov = coverage(paint, house)
    a = best_alignment(paint, house)
    assert cov < 0.6
    assert a.consistency >= 0.97


def test_shift_beyond_range_is_not_forgiven(circle: Raster, house: Raster) -> None:
    far_circle = ring(SHAPE, (260.0 + 30.0, 260.0), 180.0, STROKE_HALF_WIDTH)
    d = 30.0 / math.sqrt(2.0)
    far_house = polyline(SHAPE, HOUSE + [d, d], STROKE_HALF_WIDTH)
    for paint, template in ((far_circle, circle), (far_house, house)):
        a = best_alignment(paint, template)  # 15 mm off, the search stops at 6 mm
        assert a.consistency < 0.6
        assert a.shift_norm_m <= 0.006 + 1e-12


def test_wrong_shape_is_not_forgiven(house: Raster) -> None:
    # Roof 30 px too low: shape error, not an offset.
    squat = HOUSE.copy()
    squat[3] += [30.0, 0.0]
    paint = polyline(SHAPE, squat, STROKE_HALF_WIDTH)
    assert consistency(paint, house) < 0.9


# --- what the search finds --------------------------------------------------------------


@pytest.mark.parametrize(
    ("shift", "angle"),
    [((5.0, -3.0), 0.0), ((0.0, 0.0), 3.0), ((-4.0, 2.0), -2.0), ((0.0, 0.0), -5.5)],
)
def test_recovers_the_inverse_motion(
    house: Raster, shift: tuple[float, float], angle: float
) -> None:
    # Paint the line exactly as wide as the template so the best motion is sharp.
    c = centroid(house)
    moved = rotate(HOUSE + np.asarray(shift), c, angle)
    paint = polyline(SHAPE, moved, TEMPLATE_HALF_WIDTH)
    a = best_alignment(paint, house)
    assert a.angle_deg == pytest.approx(-angle, abs=1.0)
    # The paint is p' = R(a)(p + s - c) + c; the scorer's motion R(b)(x + t - c) + c undoes
    # it for b = -a and t = -R(a) s.
    expected = -rotate(np.asarray(shift), (0.0, 0.0), angle)
    assert a.shift_px[0] == pytest.approx(expected[0], abs=1.0)
    assert a.shift_px[1] == pytest.approx(expected[1], abs=1.0)
    assert a.consistency >= 0.9


def test_align_painting_restores_coverage(house: Raster) -> None:
    c = centroid(house)
    paint = polyline(SHAPE, rotate(HOUSE + [4.0, 5.0], c, 2.5), STROKE_HALF_WIDTH)
    a = best_alignment(paint, house)
    aligned = align_painting(paint, a, house.shape)
    assert aligned.dtype == np.bool_
    assert aligned.shape == house.shape
    # Same backward map as the score, so the numbers agree exactly.
    assert coverage(aligned, house) == a.consistency
    assert coverage(aligned, house) >= 0.97 > 0.6 > a.coverage


def test_align_painting_identity_is_a_copy(house: Raster) -> None:
    a = best_alignment(house, house)
    assert np.array_equal(align_painting(house, a, house.shape), house)


def test_consistency_never_below_coverage() -> None:
    rng = np.random.default_rng(7)
    shape = (160, 160)
    template = ring(shape, (80.0, 80.0), 50.0, TEMPLATE_HALF_WIDTH)
    for _ in range(6):
        # Random strokes near the ring plus speckle, some of it on the line.
        verts = rng.uniform(20, 140, size=(rng.integers(2, 6), 2))
        paint = polyline(shape, verts, rng.uniform(1.0, 5.0))
        paint |= rng.random(shape) < rng.uniform(0.0, 0.2)
        cov = coverage(paint, template)
        a = best_alignment(paint, template)
        assert a.coverage == cov
        assert a.consistency >= cov
        assert coverage(align_painting(paint, a, shape), template) == a.consistency


# --- exactness against brute force ------------------------------------------------------


def brute_force(
    paint: Raster, template: Raster, max_shift_px: float, angles: list[float], shift_step: int = 1
) -> tuple[int, float, int, int]:
    """Best (count, angle, drow, dcol) by scoring every candidate on its own."""
    pts = np.argwhere(template).astype(np.float64)
    c = pts.mean(axis=0)
    h, w = paint.shape
    reach = int(max_shift_px // shift_step)
    best: tuple[int, float, int, int] | None = None
    best_key: tuple[int, float, int, float, int, int] | None = None
    for angle in angles:
        a = math.radians(angle)
        d = pts - c
        src_r = np.rint(math.cos(a) * d[:, 0] + math.sin(a) * d[:, 1] + c[0]).astype(int)
        src_c = np.rint(-math.sin(a) * d[:, 0] + math.cos(a) * d[:, 1] + c[1]).astype(int)
        for i in range(-reach, reach + 1):
            for j in range(-reach, reach + 1):
                dr, dc = i * shift_step, j * shift_step
                if dr * dr + dc * dc > max_shift_px**2 + 1e-9:
                    continue
                r, q = src_r - dr, src_c - dc
                ok = (r >= 0) & (r < h) & (q >= 0) & (q < w)
                count = int(paint[r[ok], q[ok]].sum())
                key = (-count, abs(angle), dr * dr + dc * dc, angle, dr, dc)
                if best_key is None or key < best_key:
                    best_key, best = key, (count, angle, dr, dc)
    assert best is not None
    return best


def small_case(seed: int) -> tuple[Raster, Raster]:
    rng = np.random.default_rng(seed)
    shape = (64, 72)
    verts = np.array([[50, 10], [50, 60], [20, 62], [8, 35], [22, 12]], dtype=np.float64)
    template = polyline(shape, verts, TEMPLATE_HALF_WIDTH)
    moved = rotate(verts + rng.uniform(-4, 4, size=2), centroid(template), rng.uniform(-4, 4))
    paint = polyline(shape, moved, rng.uniform(1.0, 3.0))
    paint ^= rng.random(shape) < 0.05  # holes and speckle, so counts differ shift to shift
    return paint, template


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("shift_step", [1, 2])
def test_grid_search_equals_brute_force(seed: int, shift_step: int) -> None:
    paint, template = small_case(seed)
    a = best_alignment(
        paint,
        template,
        max_shift_m=0.003,
        max_angle_deg=4.0,
        angle_step_deg=1.0,
        shift_step_px=shift_step,
        refine_step_deg=None,
    )
    count, angle, dr, dc = brute_force(
        paint, template, 6.0, [float(k) for k in range(-4, 5)], shift_step
    )
    n = int(template.sum())
    assert a.consistency == count / n
    assert (a.angle_deg, a.shift_px) == (angle, (dr, dc))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_refinement_lies_between_grid_and_full_fine_search(seed: int) -> None:
    paint, template = small_case(seed)
    coarse, fine = (
        best_alignment(
            paint,
            template,
            max_shift_m=0.003,
            max_angle_deg=4.0,
            angle_step_deg=1.0,
            refine_step_deg=refine,
        )
        for refine in (None, 0.1)
    )
    fine_angles = [
        round(coarse.angle_deg + k * 0.1, 10)
        for k in range(-5, 6)
        if abs(coarse.angle_deg + k * 0.1) <= 4.0 + 1e-9
    ]
    full = brute_force(paint, template, 6.0, fine_angles)
    n = int(template.sum())
    assert coarse.consistency <= fine.consistency <= full[0] / n
    assert abs(fine.angle_deg - coarse.angle_deg) <= 0.5 + 1e-9
    # The reported motion is the one that was scored.
    assert coverage(align_painting(paint, fine, template.shape), template) == fine.consistency


def test_a_template_of_more_than_65535_pixels_is_counted_past_uint16() -> None:
    # The compiled search counts in uint16 below 2^16 template pixels; this one has more,
    # and its best count is above 2^16 too.
    shape = (300, 300)
    template = np.zeros(shape, dtype=bool)
    template[15:285, 15:285] = True  # 72900 pixels
    rng = np.random.default_rng(3)
    paint = np.roll(template, (1, -2), axis=(0, 1)) & (rng.random(shape) > 0.03)
    a = best_alignment(paint, template, max_shift_m=0.0015, max_angle_deg=1.0, refine_step_deg=None)
    count, angle, dr, dc = brute_force(paint, template, 3.0, [-1.0, 0.0, 1.0])
    assert count > 2**16
    assert a.consistency == count / int(template.sum())
    assert (a.angle_deg, a.shift_px) == (angle, (dr, dc)) == (0.0, (-1, 2))


def test_mixed_runs_hold_every_pixel_once_and_count_as_row_runs() -> None:
    # The compiled search splits a rotated template between row and column runs (fewer
    # runs, the same pixels) and counts in uint16 or int32: every way counts the same.
    from acord_bench import scoring

    kernels = scoring._kernels()
    if kernels is None:
        pytest.skip("numba is not installed: the compiled search is not used here")
    rng = np.random.default_rng(11)
    for _ in range(30):
        piece = (rng.random((90, 100)) < rng.uniform(0.05, 0.9)).astype(np.uint8)
        points = np.argwhere(polyline((60, 70), rng.uniform(5, 65, size=(4, 2)), 1.5))
        d = (points - points.mean(axis=0)).astype(np.float64)
        a = math.radians(rng.uniform(-6, 6))
        args = (np.ascontiguousarray(d[:, 0]), np.ascontiguousarray(d[:, 1]), 35.0, 40.0)
        rows = kernels.rotated_runs(*args, math.cos(a), math.sin(a))
        mixed = kernels.mixed_runs(*args, math.cos(a), math.sin(a))
        pixels = sorted(
            [(r, c) for r, lo, hi in zip(*mixed[:3], strict=True) for c in range(lo, hi)]
            + [(r, c) for c, lo, hi in zip(*mixed[3:], strict=True) for r in range(lo, hi)]
        )
        assert pixels == sorted(
            (r, c) for r, lo, hi in zip(*rows, strict=True) for c in range(lo, hi)
        )
        assert len(pixels) == len(points)
        none = np.empty(0, dtype=np.int64)
        step = int(rng.integers(1, 3))
        got = []
        for dtype in (np.uint16, np.int32):
            tables = (*prefixes(piece, dtype), 10, 10)
            window = (1, -1, 4 // step, step, 20.0)
            got.append(kernels.runs_best(tables, mixed, window))
            got.append(kernels.runs_best(tables, (*rows, none, none, none), window))
        assert got[0][0] >= 0
        assert got == [got[0]] * 4


@settings(max_examples=60, deadline=None)
@given(
    h=st.integers(1, 40),
    w=st.integers(1, 40),
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.01, 1.0),
    layout=st.sampled_from(["C", "F", "strided"]),
)
def test_what_a_template_keeps_is_what_its_raster_gives(
    h: int, w: int, seed: int, density: float, layout: str
) -> None:
    """A kept template's pixels, box and painted count are those of the raster itself
    (``argwhere``, its min and max, ``count_nonzero(p & t)``), whatever the painting's
    memory layout."""
    from acord_bench.scoring_templates import Template

    rng = np.random.default_rng(seed)
    t = rng.random((h, w)) < density
    assume(t.any())
    big = rng.random((2 * h, 2 * w)) < 0.5
    p = {"C": big[:h, :w].copy(), "F": np.asfortranarray(big[:h, :w]), "strided": big[::2, ::2]}
    template = Template(t)
    assert np.array_equal(template.points, np.argwhere(t).astype(np.float64))
    assert template.low == tuple(np.argwhere(t).min(axis=0))
    assert template.high == tuple(np.argwhere(t).max(axis=0))
    assert template.painted(p[layout]) == np.count_nonzero(p[layout] & t)
    with pytest.raises(ValueError, match="read-only"):
        template.points[0, 0] = -1.0


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.02, 0.95),
    angles=st.lists(
        st.sampled_from([0.0, -0.3, 0.5, 1.0, -1.0, 2.0, -4.5, 6.0]), min_size=1, max_size=6
    ),
    base=st.tuples(st.integers(-3, 3), st.integers(-3, 3)),
    reach=st.integers(0, 9),
    step=st.integers(1, 2),
    radius=st.sampled_from([0.0, 3.5, 7.0, 12.0]),
    prior=st.sampled_from([-1, 0, 150, 400]),
    settle=st.booleans(),
)
def test_every_angle_in_one_call_is_each_angle_in_turn(
    seed: int,
    density: float,
    angles: list[float],
    base: tuple[int, int],
    reach: int,
    step: int,
    radius: float,
    prior: int,
    settle: bool,
) -> None:
    """``grid_best`` (a stage's angles in one compiled call, the runs of every angle packed
    end to end; windows of 15 shift rows and more by branch and bound) finds what
    ``runs_best`` of each angle in turn finds (every shift counted), best by the search's
    key, with the prior best among the candidates and the stop after a whole angle 0; a
    painting over the whole line makes many shifts and angles tie."""
    from acord_bench import scoring
    from acord_bench.scoring_templates import Template

    kernels = scoring._kernels()
    if kernels is None:
        pytest.skip("numba is not installed: the compiled search is not used here")
    assume(step == 1 or reach <= 4)  # the piece holds shifts up to 15 pixels
    rng = np.random.default_rng(seed)
    t = polyline((70, 80), rng.uniform(20, 60, size=(4, 2)), 1.5)
    template = Template(t)
    n = len(template.points)
    painted = rng.random((70, 80)) < density
    paint = np.where(rng.random() < 0.3, painted | t, painted & ~t)
    piece = np.zeros((110, 120), dtype=np.uint8)
    piece[20:90, 20:100] = paint
    dtype = np.uint16 if seed % 2 else np.int32
    prefix, cols = prefixes(piece, dtype)
    limit = (radius * step) ** 2 + 1e-9
    best: tuple[int, float, int, int] = (
        (-1, 0.0, 0, 0) if prior < 0 else (min(prior, n), 1.0, 1, -1)
    )
    stop = n if settle else -1
    runs, starts = template.packed(kernels, tuple(angles))
    got = kernels.grid_best(
        prefix, cols, 20, 20, runs, starts, np.array(angles), *base, reach, step, limit, best, stop
    )
    candidates: list[tuple[int, float, int, int]] = [best] if best[0] >= 0 else []
    rotations = template.rotations(kernels)
    for angle in angles:
        tables, window = (prefix, cols, 20, 20), (*base, reach, step, limit)
        count, dr, dc = kernels.runs_best(tables, rotations(angle), window)
        if count >= 0:
            candidates.append((count, angle, dr, dc))
            if angle == 0.0 and count == stop:
                break
    want = scoring._best(candidates) if candidates else (-1, 0.0, 0, 0)
    assert tuple(got) == want


@settings(max_examples=80, deadline=None)
@given(
    h=st.integers(1, 30),
    w=st.integers(1, 30),
    top=st.integers(-12, 35),
    left=st.integers(-12, 35),
    height=st.integers(1, 25),
    wide=st.integers(0, 25),
    extra=st.integers(0, 17),
    seed=st.integers(0, 2**32 - 1),
    dtype=st.sampled_from([np.uint16, np.int32]),
)
def test_the_piece_tables_in_one_pass_are_those_of_the_piece(
    h: int, w: int, top: int, left: int, height: int, wide: int, extra: int, seed: int, dtype: type
) -> None:
    """``piece_prefixes`` (the search's prefix tables read from the painting itself) gives
    ``row_prefix_into`` and ``col_prefix_into`` of the piece cut as before: the painting at
    ``(top, left)`` on, zero outside it and in the ``extra`` columns past ``wide``."""
    from acord_bench import scoring

    kernels = scoring._kernels()
    if kernels is None:
        pytest.skip("numba is not installed: the compiled search is not used here")
    paint = np.random.default_rng(seed).random((h, w)) < 0.5
    width = wide + extra
    piece = np.zeros((height, width), dtype=np.uint8)
    for r in range(height):
        for c in range(wide):
            if 0 <= top + r < h and 0 <= left + c < w:
                piece[r, c] = paint[top + r, left + c]
    rows = np.full((height, width + 1), 7, dtype=dtype)
    cols = np.full((height + 1, width), 7, dtype=dtype)
    kernels.piece_prefixes(paint.view(np.uint8), top, left, wide, rows, cols)
    want_rows, want_cols = prefixes(piece, dtype)
    assert np.array_equal(rows, want_rows)
    assert np.array_equal(cols, want_cols)
