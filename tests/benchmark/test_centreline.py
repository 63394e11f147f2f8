"""The centre-line measures: a stroke's middle against the template line, which a wider stroke
does not bring closer (synthetic rasters, and the scripted tracer's real paintings)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from acord_bench.centreline import (
    SEARCH_MM,
    centreline_scores,
    cross_sections,
    moved_points,
    template_samples,
)
from acord_bench.scenarios.raster import stroke_polyline
from acord_bench.scoring import Alignment, align_painting, coverage

RES = 0.0005  # m per pixel, the canvas's
SHAPE = (240, 240)
#: A closed square (pixels, continuous (row, col)) and an open zigzag.
SQUARE = np.array([[60.0, 60.0], [60.0, 180.0], [180.0, 180.0], [180.0, 60.0], [60.0, 60.0]])
ZIGZAG = np.array([[120.0, 30.0], [80.0, 90.0], [160.0, 150.0], [120.0, 210.0]])


def line_raster(points: np.ndarray, width_mm: float) -> np.ndarray:
    mask = np.zeros(SHAPE, dtype=bool)
    stroke_polyline(mask, points, width_mm / 2 / (RES * 1000))
    return mask


def template(points: np.ndarray) -> np.ndarray:
    return line_raster(points, 1.5)


def offset_square(d_mm: float) -> np.ndarray:
    """The square grown outward by ``d_mm`` on every side (a stroke off the line by d)."""
    d = d_mm / (RES * 1000)
    c = 120.0
    return np.array(
        [[c + (p[0] - c) * (60 + d) / 60, c + (p[1] - c) * (60 + d) / 60] for p in SQUARE]
    )


def scores(paint: np.ndarray, points: np.ndarray) -> dict[str, float]:
    return centreline_scores(paint, template(points), points, RES)


@settings(max_examples=25, deadline=None)
@given(d=st.floats(0.5, 4.0), width=st.floats(2.0, 10.0))
@example(d=0.5625, width=9.5)  # measured 0.87 as painted: the raster's steps, a wide stroke
def test_a_stroke_grown_by_d_is_d_off_and_no_alignment_takes_it_out(d: float, width: float):
    got = scores(line_raster(offset_square(d), width), SQUARE)
    # The square grows on all four sides: no rigid motion takes that out, so the mean
    # distance stays at least d after the alignment (a shift that puts two sides on the line
    # puts the other two 2d off). As painted it is d to within the raster: the stroke's
    # edges fall on whole pixels (0.5 mm: up to 0.25 mm either way) and a wide stroke's
    # corners move its centres (measured over 300 random d and widths: -0.25 to +0.31 mm).
    assert got["centreline_offset_mm"] == pytest.approx(d, abs=0.4)
    assert d - 0.35 <= got["centreline_error_mm"] <= 2 * d + 0.35
    assert got["centreline_gap"] == 0.0


@settings(max_examples=25, deadline=None)
@given(d_row=st.floats(-3.0, 3.0), d_col=st.floats(-3.0, 3.0), width=st.floats(2.0, 10.0))
def test_a_shifted_stroke_is_its_shift_off_before_and_near_zero_after(
    d_row: float, d_col: float, width: float
):
    # Shifts up to 3 mm a side (4.2 mm long), the offsets the alignment is meant for. Wider
    # and further off, the corners' cross-sections are cut off-centre by the other branch,
    # and those centres stay off after the alignment (measured: 10 mm wide, 5.7 mm off,
    # 0.6 mm after against 0.26 on the line; the module docstring says so).
    shift = np.array([d_row, d_col]) / (RES * 1000)
    got = scores(line_raster(ZIGZAG + shift, width), ZIGZAG)
    # Each zigzag segment's normal offset is the shift's component across it; their mean is
    # what the measure reports before the alignment.
    seg = np.diff(ZIGZAG, axis=0)
    length = np.linalg.norm(seg, axis=1)
    normals = np.stack([-seg[:, 1], seg[:, 0]], axis=1) / length[:, None]
    expected = float(np.sum(np.abs(normals @ shift) * length) / length.sum()) * RES * 1000
    assert got["centreline_offset_mm"] == pytest.approx(expected, abs=0.3)
    # A rigid shift is what the alignment forgives: after it the stroke is as far off as the
    # same stroke painted on the line, up to the whole-pixel grid of the shifts (half a pixel,
    # 0.25 mm, on each axis).
    on_line = scores(line_raster(ZIGZAG, width), ZIGZAG)
    assert got["centreline_error_mm"] <= on_line["centreline_error_mm"] + 0.3
    # An open line's ends may be left bare by a shift along them, and its corners (where the
    # shifted paint lies nearer the other branch): at most the shift's length at each end
    # and each of the zigzag's two corners, nothing else.
    total_mm = float(length.sum()) * RES * 1000
    assert got["centreline_gap"] <= 4 * math.hypot(d_row, d_col) / total_mm + 0.01


@pytest.mark.parametrize("d", [1.0, 2.5])
def test_the_offset_of_a_stroke_along_the_line_is_d_and_the_width_does_not_matter(d: float):
    # A straight stroke parallel to a straight template, d mm to one side: widths 2 to 10 mm
    # give the same offset, and (a rigid shift) near zero after the alignment.
    line = np.array([[120.0, 30.0], [120.0, 210.0]])
    moved = line + [d / (RES * 1000), 0.0]
    results = [scores(line_raster(moved, w), line) for w in (2.0, 5.0, 10.0)]
    for got in results:
        assert got["centreline_offset_mm"] == pytest.approx(d, abs=0.15)
        assert got["centreline_error_mm"] < 0.3
    covered = [coverage(line_raster(moved, w), template(line)) for w in (2.0, 5.0, 10.0)]
    assert covered[0] <= 0.5 and covered[-1] == 1.0  # coverage is filled by width


def test_an_unpainted_stretch_is_reported_as_a_gap_not_skipped():
    paint = line_raster(SQUARE, 3.0)
    paint[:, 150:] = False  # a brush lift over the right side (a quarter of the square, more)
    got = scores(paint, SQUARE)
    share = (30 * 2 + 120) / 480  # the right 30 px of the top and bottom edges, the right edge
    assert got["centreline_gap"] == pytest.approx(share, abs=0.03)
    assert got["centreline_error_mm"] < 0.3  # the rest is on the line


def test_no_paint_is_all_gap_and_no_distance():
    got = scores(np.zeros(SHAPE, dtype=bool), SQUARE)
    assert got["centreline_gap"] == 1.0
    assert all(
        math.isnan(got[k])
        for k in ("centreline_offset_mm", "centreline_error_mm", "centreline_error_p95_mm")
    )


def test_paint_beyond_the_search_distance_is_no_stroke():
    far = SEARCH_MM + 2.0
    line = np.array([[120.0, 30.0], [120.0, 210.0]])
    paint = line_raster(line + [far / (RES * 1000), 0.0], 2.0)
    samples = template_samples(line, 1.0)
    assert not cross_sections(paint, samples, RES).stroked.any()


def test_the_inside_of_a_sharp_corner_is_not_measured_on_the_other_branch():
    # A V of 30 degrees painted 8 mm wide exactly on the line: near the tip the normals of
    # one branch run through the other branch's paint; the ownership rule cuts them there.
    tip = np.array([200.0, 120.0])
    half = math.radians(15)
    arm = 150.0
    v = np.array(
        [
            tip + arm * np.array([-math.cos(half), -math.sin(half)]),
            tip,
            tip + arm * np.array([-math.cos(half), math.sin(half)]),
        ]
    )
    got = scores(line_raster(v, 8.0), v)
    assert got["centreline_offset_mm"] < 0.4
    assert got["centreline_error_p95_mm"] < 1.5


#: Lines that go back over themselves: a stem drawn down and back up, a T whose bar starts at
#: its middle, a comb (two teeth drawn out and back from a spine).
OUT_AND_BACK = np.array([[40.0, 120.0], [200.0, 120.0], [40.0, 120.0]])
T_SHAPE = np.array([[40.0, 60.0], [40.0, 180.0], [40.0, 120.0], [200.0, 120.0]])
COMB = np.array(
    [[40.0, 40.0], [40.0, 200.0], [40.0, 160.0], [160.0, 160.0], [40.0, 160.0], [40.0, 80.0]]
    + [[160.0, 80.0]]
)


@pytest.mark.parametrize("line", [OUT_AND_BACK, T_SHAPE, COMB], ids=["out-and-back", "T", "comb"])
def test_a_line_that_retraces_itself_is_measured_on_every_pass(line: np.ndarray) -> None:
    """Where the line passes the same place twice, each pass's samples measure the stroke
    there: a stroke on the line has no gap and its centre lies on the line (the ownership
    rule once gave the probes to the other pass and reported half the line unstroked)."""
    got = scores(line_raster(line, 4.0), line)
    assert got["centreline_gap"] == 0.0
    assert got["centreline_offset_mm"] < 0.2 and got["centreline_error_p95_mm"] < 0.5


def test_the_two_arms_of_a_narrow_hairpin_are_still_measured_apart() -> None:
    """Two passes 4 mm apart are two stretches of line, not one: paint on one arm only
    leaves the other arm unstroked (its probes past the middle belong to the painted arm)."""
    gap = 4.0 / (RES * 1000)
    hairpin = np.array([[40.0, 120.0], [200.0, 120.0], [200.0, 120.0 + gap], [40.0, 120.0 + gap]])
    got = scores(line_raster(hairpin[:2], 2.0), hairpin)
    assert got["centreline_gap"] == pytest.approx(0.5, abs=0.05)


@settings(max_examples=30, deadline=None)
@given(
    row=st.floats(40, 200),
    col=st.floats(40, 200),
    drow=st.integers(-12, 12),
    dcol=st.integers(-12, 12),
    angle=st.floats(-6, 6),
)
def test_points_move_as_align_painting_moves_the_painting(
    row: float, col: float, drow: int, dcol: int, angle: float
):
    # A small disc painted at a point, moved by align_painting, lands where moved_points
    # sends the point (to the pixel grid's rounding: the disc's raster and the nearest-pixel
    # backward map each move its centroid by up to about half a pixel; 0.80 px is the most
    # seen in 3000 draws, and Hypothesis found 0.751).
    paint = line_raster(np.array([[row, col]]), 3.0)
    alignment = Alignment((drow, dcol), angle, 0.0, 0.0, (121.3, 117.8), RES)
    moved = align_painting(paint, alignment, SHAPE)
    centroid = np.argwhere(moved).mean(axis=0) + 0.5
    (expected,) = moved_points(np.array([[row, col]]), alignment)
    assert np.linalg.norm(centroid - expected) < 1.0


def test_bad_input_is_refused_with_what_was_wrong():
    with pytest.raises(ValueError, match="same shape"):
        centreline_scores(np.zeros((3, 3), bool), np.ones((4, 4), bool), SQUARE, RES)
    with pytest.raises(ValueError, match="no length"):
        template_samples(np.array([[1.0, 1.0], [1.0, 1.0]]), 1.0)
    with pytest.raises(ValueError, match=r"\(N >= 2, 2\)"):
        template_samples(np.array([1.0, 2.0]), 1.0)
    with pytest.raises(ValueError, match="resolution"):
        cross_sections(np.zeros(SHAPE, bool), template_samples(SQUARE, 1.0), 0.0)


# ---- the scripted tracer's paintings ----------------------------------------------------------


def _trace(scenario: str, press_mm: float, *, drag: bool):
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.rollout import EpisodeSeeds, rollout, score
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv(scenario, brush_kwargs={"drag": drag})
    try:
        record = rollout(
            env, TracerController(press=press_mm / 1000, pitch=0.0), seeds=EpisodeSeeds(env=0)
        )
        record.scores = score(record, env)
        base = env.unwrapped
        assert isinstance(base, PaintingEnv)
        line = base.canvas.world_to_pixel(base.path)
        return record, line
    finally:
        env.close()


@pytest.mark.parametrize("scenario", ["heart", "house"])
def test_the_tracer_at_2_and_8_mm_press_has_the_same_centre_line_error(scenario: str):
    """Without drag, 2 and 8 mm press differ only in stroke width: their centre lines are as
    close to the line, and moved 2.5 mm off it (the template drawn elsewhere) their coverages
    part while the centre-line error does not."""
    (thin, line), (wide, _) = (_trace(scenario, p, drag=False) for p in (2.0, 8.0))
    assert thin.paint is not None and wide.paint is not None and thin.template is not None
    assert np.count_nonzero(wide.paint) > 1.8 * np.count_nonzero(thin.paint)
    for record in (thin, wide):  # the scores every episode carries
        assert {
            "centreline_error_mm",
            "centreline_offset_mm",
            "centreline_error_p95_mm",
            "centreline_gap",
        } <= set(record.scores)
    assert abs(thin.scores["centreline_error_mm"] - wide.scores["centreline_error_mm"]) < 0.25
    assert wide.scores["centreline_error_mm"] < 0.6

    shift = (4, 3)  # pixels: 2.5 mm
    moved_template = np.roll(thin.template, shift, axis=(0, 1))
    moved_line = line + shift
    paints = [thin.paint, wide.paint]
    cov = [coverage(p, moved_template) for p in paints]
    got = [centreline_scores(p, moved_template, moved_line, RES) for p in paints]
    assert cov[1] - cov[0] > 0.1  # width fills coverage
    for g in got:
        assert g["centreline_offset_mm"] > 1.0
    assert abs(got[0]["centreline_offset_mm"] - got[1]["centreline_offset_mm"]) < 0.2
    assert abs(got[0]["centreline_error_mm"] - got[1]["centreline_error_mm"]) < 0.25
    assert max(g["centreline_error_mm"] for g in got) < 0.6


def test_with_drag_the_wider_stroke_is_never_closer_to_the_line():
    """With bristle drag the heavier press trails further (drag grows with press), so its
    centre line is further off: width buys coverage of the line, never a smaller error."""
    thin, _ = _trace("heart", 2.0, drag=True)
    wide, _ = _trace("heart", 8.0, drag=True)
    assert wide.scores["centreline_error_mm"] > thin.scores["centreline_error_mm"]


def test_a_lines_samples_are_made_once_and_kept_unchanged() -> None:
    first = template_samples(ZIGZAG, 1.0)
    assert template_samples(ZIGZAG.copy(), 1.0) is first
    assert template_samples(ZIGZAG, 0.5) is not first
    assert template_samples(ZIGZAG + 1.0, 1.0) is not first
    with pytest.raises(ValueError, match="read-only"):
        first.points[0, 0] = 0.0


@settings(max_examples=300, deadline=None)
@given(
    values=st.lists(
        st.one_of(
            st.floats(allow_nan=False, width=64),
            st.sampled_from([0.0, -0.0, 1.0, 2.5, math.inf, -math.inf]),
        ),
        min_size=1,
        max_size=60,
    ),
    percents=st.lists(
        st.one_of(st.integers(0, 100), st.floats(0.0, 100.0)), min_size=1, max_size=4
    ),
    nan=st.booleans(),
)
@example(values=[1.0, 2.0], percents=[50], nan=False)
@example(values=[math.inf, math.inf], percents=[95, 100], nan=False)
@example(values=[3.0], percents=[0, 5, 95], nan=False)
@example(values=[0.0, -0.0, 0.0, -0.0, 0.0], percents=[45], nan=False)
@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # inf - inf, numpy's too
def test_linear_percentiles_are_numpys_to_the_bit(
    values: list[float], percents: list[float], nan: bool
) -> None:
    """The scores' percentiles (the centre-line p95, the style range's 5th to 95th) are
    ``np.percentile``'s, bit for bit, NaN and infinities included."""
    from acord_bench.centreline import linear_percentiles

    a = np.array(values + ([math.nan] if nan else []), dtype=np.float64)
    want = np.percentile(a, percents)
    got = linear_percentiles(a.copy(), tuple(percents))
    assert np.array_equal(np.asarray(got).view(np.uint64), want.view(np.uint64))
    assert np.array_equal(a, np.array(values + ([math.nan] if nan else [])), equal_nan=True)
    # a column of a (rows, 2) array, as the style range takes them, is np.percentile's along
    # axis 0
    pairs = a[: len(a) // 2 * 2].reshape(-1, 2)
    if len(pairs):
        want = np.percentile(pairs, percents, axis=0)
        for k in range(2):
            got = linear_percentiles(pairs[:, k], tuple(percents))
            assert np.array_equal(np.asarray(got).view(np.uint64), want[:, k].view(np.uint64))
