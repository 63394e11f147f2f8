"""The cheaper centre-line measures (issue 38) find what the code before them found, to the
bit: the cross-sections read from a per-template probe layout, and the centre raster drawn
pixel by pixel, compiled (numba) and in numpy, on drawn paintings.

``reference_cross_sections`` and ``reference_centre_raster`` below are the two functions as
they were before that work (ownership asked of a k-d tree for the painted probes of each
painting; the centre raster as a binary dilation and a k-d tree query), kept here, not in the
package, as the references; the cross-sections' with the retrace rule that came after it
(:mod:`acord_bench.centreline`'s docstring).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from acord_bench import centreline, scoring, scoring_templates
from acord_bench.centreline import (
    OWN_MM,
    PROBE_STEP_PX,
    REACH_MM,
    SAMPLE_STEP_MM,
    SEARCH_MM,
    TemplateSamples,
    centre_raster,
    centreline_scores,
    cross_sections,
    line_distances,
    probe_layout,
    template_samples,
)
from acord_bench.scenarios.raster import stroke_polyline

RES = 0.0005


# -- the code before issue 38 -----------------------------------------------------------------


def reference_cross_sections(
    paint: np.ndarray, samples: TemplateSamples, resolution: float
) -> npt.NDArray[np.float64]:
    from scipy.spatial import KDTree

    p = paint.astype(bool)
    px_per_mm = 1.0 / (resolution * 1000.0)
    k = math.ceil(REACH_MM * px_per_mm / PROBE_STEP_PX)
    s = (np.arange(-k, k) + 0.5) * PROBE_STEP_PX
    probes = samples.points[:, None, :] + s[None, :, None] * samples.normals[:, None, :]
    idx = np.floor(probes).astype(np.intp)
    rows, cols = idx[..., 0], idx[..., 1]
    inside = (rows >= 0) & (rows < p.shape[0]) & (cols >= 0) & (cols < p.shape[1])
    painted = np.zeros(rows.shape, dtype=bool)
    painted[inside] = p[rows[inside], cols[inside]]
    where = np.argwhere(painted)
    if len(where):
        flat = rows[painted] * p.shape[1] + cols[painted]
        pixels, back = np.unique(flat, return_inverse=True)
        centres = np.stack([pixels // p.shape[1], pixels % p.shape[1]], axis=1) + 0.5
        nearest = np.asarray(KDTree(samples.points).query(centres)[1], dtype=np.intp)
        apart = np.abs(samples.arc[nearest[back]] - samples.arc[where[:, 0]])
        if samples.closed:
            apart = np.minimum(apart, samples.length - apart)
        own = OWN_MM * px_per_mm + 1e-9
        # since: the retrace rule (a pass of the line over the same place: the nearest
        # sample lies on this sample's line and this one on its, running the same way)
        mine, theirs = samples.points[where[:, 0]], samples.points[nearest[back]]
        n_mine, n_theirs = samples.normals[where[:, 0]], samples.normals[nearest[back]]
        gap = theirs - mine
        retraced = (
            (np.linalg.norm(gap, axis=1) <= own)
            & (np.abs(np.einsum("ij,ij->i", gap, n_mine)) <= PROBE_STEP_PX)
            & (np.abs(np.einsum("ij,ij->i", gap, n_theirs)) <= PROBE_STEP_PX)
            & (np.abs(np.einsum("ij,ij->i", n_mine, n_theirs)) >= math.cos(math.radians(30.0)))
        )
        painted[where[:, 0], where[:, 1]] = (apart <= own) | retraced
    n, m = len(samples.points), len(s)  # painted's shape
    near = painted & (np.abs(s)[None, :] <= SEARCH_MM * px_per_mm + 1e-9)
    offsets = np.full(n, np.nan)
    hit = near.any(axis=1)
    if hit.any():
        cols_m = np.arange(m)
        dist = np.where(near, np.abs(s)[None, :], np.inf)
        k0 = dist.argmin(axis=1)
        gaps = ~painted
        lo = np.where(gaps & (cols_m[None, :] < k0[:, None]), cols_m[None, :], -1).max(axis=1)
        hi = np.where(gaps & (cols_m[None, :] > k0[:, None]), cols_m[None, :], m).min(axis=1)
        mid = (s[np.clip(lo + 1, 0, m - 1)] + s[np.clip(hi - 1, 0, m - 1)]) / 2
        offsets[hit] = mid[hit]
    return offsets


def reference_centre_raster(
    centres: np.ndarray, shape: tuple[int, int], resolution: float, width_mm: float
) -> np.ndarray:
    from scipy.ndimage import binary_dilation
    from scipy.spatial import KDTree

    out = np.zeros(shape, dtype=bool)
    if not len(centres):
        return out
    radius = width_mm / 2 / (resolution * 1000.0)
    idx = np.floor(centres).astype(np.intp)
    inside = (idx[:, 0] >= 0) & (idx[:, 0] < shape[0]) & (idx[:, 1] >= 0) & (idx[:, 1] < shape[1])
    seeds = np.zeros(shape, dtype=bool)
    seeds[idx[inside, 0], idx[inside, 1]] = True
    r = math.ceil(radius) + 1
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    candidates = np.argwhere(binary_dilation(seeds, structure=(yy**2 + xx**2) <= r * r))
    if len(candidates):
        d, _ = KDTree(centres).query(candidates + 0.5)
        keep = candidates[d <= radius + 1e-9]
        out[keep[:, 0], keep[:, 1]] = True
    return out


# -- the package's two paths ------------------------------------------------------------------


@pytest.fixture(params=["compiled", "numpy"])
def path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """Each test runs with the compiled kernels and with the numpy code."""
    if request.param == "compiled":
        if centreline._kernels() is None:
            pytest.skip("numba is not installed: only the numpy code runs here")
    else:
        monkeypatch.setattr(centreline, "_kernels", lambda: None)
        monkeypatch.setattr(scoring, "_kernels", lambda: None)
    yield request.param


def test_the_compiled_kernels_are_there_where_numba_is() -> None:
    pytest.importorskip("numba")
    from acord_bench.kernel_loader import NUMPY_KERNELS_ENV, numpy_kernels_asked

    if numpy_kernels_asked():
        pytest.skip(f"{NUMPY_KERNELS_ENV} asks for the numpy references")
    assert centreline._kernels() is not None


@st.composite
def paintings(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A template polyline (open, closed or going back over itself, through sharp turns), its
    raster, and a painting
    near it: a moved, widened, holed copy of the line, noise, or next to nothing."""
    h, w = draw(st.integers(40, 110)), draw(st.integers(40, 110))
    n = draw(st.integers(2, 6))
    coords = st.tuples(st.floats(4.0, h - 4.0), st.floats(4.0, w - 4.0))
    vertices = np.array(draw(st.lists(coords, min_size=n, max_size=n)))
    shape = draw(st.sampled_from(["open", "closed", "retraced"]))
    if shape == "closed":
        vertices = np.vstack([vertices, vertices[:1]])
    elif shape == "retraced":  # back over itself to a vertex on the way: a stem, a T
        back = draw(st.integers(0, n - 2))
        vertices = np.vstack([vertices, vertices[-2 : back - 1 if back else None : -1]])
    assume(np.linalg.norm(np.diff(vertices, axis=0), axis=1).sum() > 4.0)
    template = np.zeros((h, w), dtype=bool)
    stroke_polyline(template, vertices, 1.5)
    assume(template.any())
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    paint = np.zeros((h, w), dtype=bool)
    kind = draw(st.sampled_from(["moved", "moved", "noise", "speck"]))
    if kind == "moved":
        moved = vertices + rng.normal(0.0, 3.0, size=2) + rng.normal(0.0, 1.0, vertices.shape)
        stroke_polyline(paint, moved, draw(st.floats(0.5, 12.0)))
        paint &= rng.random((h, w)) > draw(st.floats(0.0, 0.3))
    elif kind == "noise":
        paint = rng.random((h, w)) < draw(st.floats(0.01, 0.6))
    else:
        paint[rng.integers(0, h), rng.integers(0, w)] = True
    return paint, template, vertices


SLOW = settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


@SLOW
@given(case=paintings())
def test_cross_sections_are_those_of_before(path: str, case: tuple) -> None:
    paint, _, line = case
    samples = template_samples(line, SAMPLE_STEP_MM / (RES * 1000))
    want = reference_cross_sections(paint, samples, RES)
    got = cross_sections(paint, samples, RES).offsets_px
    assert got.tobytes() == want.tobytes()


@st.composite
def centre_sets(draw: st.DrawFn) -> tuple[np.ndarray, tuple[int, int], float]:
    """Centre points anywhere on and off a raster, some on the quarter-pixel grid (exact
    distances on the radius), with a line width."""
    h, w = draw(st.integers(1, 50)), draw(st.integers(1, 50))
    k = draw(st.integers(0, 40))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    centres = rng.uniform(-6.0, max(h, w) + 6.0, size=(k, 2))
    if draw(st.booleans()):
        centres = np.round(centres * 4) / 4
    return centres, (h, w), draw(st.sampled_from([0.5, 1.0, 1.5, 2.0, 3.3]))


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(case=centre_sets())
def test_the_centre_raster_is_that_of_before(path: str, case: tuple) -> None:
    centres, shape, width = case
    want = reference_centre_raster(centres, shape, RES, width)
    got = centre_raster(centres, shape, RES, width)
    assert got.dtype == np.bool_ and got.shape == shape
    assert np.array_equal(got, want)


@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(case=centre_sets(), seed=st.integers(0, 2**32 - 1))
def test_the_centre_raster_of_centres_all_on_it_is_that_of_before(
    path: str, case: tuple, seed: int
) -> None:
    """Centres all on the raster (a painting's, away from the canvas's edge): the candidates
    are not marked, every pixel near a centre being one."""
    centres, shape, width = case
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0.0, 1.0, size=centres.shape) * np.asarray(shape) * (1 - 1e-9)
    if rng.random() < 0.5:
        centres = np.floor(centres * 4) / 4
    want = reference_centre_raster(centres, shape, RES, width)
    assert np.array_equal(centre_raster(centres, shape, RES, width), want)


def reference_line_distances(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, b = line[:-1], line[1:]
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    out = np.full(len(points), np.inf)
    for start in range(0, len(points), 1024):
        q = points[start : start + 1024, None, :]
        t = np.einsum("psk,sk->ps", q - a[None], ab) / np.where(length2 > 0, length2, 1.0)
        foot = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
        out[start : start + 1024] = np.sqrt(((q - foot) ** 2).sum(axis=2)).min(axis=1)
    return out


@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_line=st.integers(2, 40),
    n_points=st.integers(0, 2500),
    grid=st.booleans(),
)
def test_line_distances_are_those_of_before(
    path: str, seed: int, n_line: int, n_points: int, grid: bool
) -> None:
    rng = np.random.default_rng(seed)
    line = rng.uniform(0.0, 300.0, size=(n_line, 2))
    line[rng.integers(0, n_line)] = line[0]  # a repeated point is no segment
    points = rng.uniform(-50.0, 350.0, size=(n_points, 2))
    if grid:  # feet on segment ends and exact distances
        line, points = np.round(line), np.round(points * 2) / 2
    got = line_distances(points, line)
    assert got.tobytes() == reference_line_distances(points, line).tobytes()


@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_line=st.integers(2, 40),
    n_points=st.integers(1, 600),
    spread=st.sampled_from([0.0, 0.5, 3.0, 40.0]),
    offset=st.sampled_from([0.0, 0.5, 9.99e5, 1e6, 3e6, 1e12]),
    odd=st.sampled_from(["none", "nan point", "inf point", "nan line"]),
)
def test_line_distances_of_points_along_the_line_are_those_of_before(
    path: str, seed: int, n_line: int, n_points: int, spread: float, offset: float, odd: str
) -> None:
    """Points that follow the line, as a stroke's centres do (the segment of the point before
    is tried first, the others skipped by their boxes), on and off the pixel grid, at
    coordinates on both sides of the limit where segments are skipped, NaN and inf too."""
    rng = np.random.default_rng(seed)
    line = np.cumsum(rng.normal(0.0, 20.0, size=(n_line, 2)), axis=0) + offset
    if rng.random() < 0.3:
        line[rng.integers(0, n_line)] = line[0]
    along = np.sort(rng.uniform(0, n_line - 1, n_points))
    i = np.minimum(along.astype(int), n_line - 2)
    f = (along - i)[:, None]
    points = line[i] * (1 - f) + line[i + 1] * f + rng.normal(0.0, spread, (n_points, 2))
    if spread == 0.5:
        line, points = np.round(line), np.round(points * 2) / 2
    if odd != "none":
        where = (rng.integers(0, n_line), rng.integers(0, 2))
        if odd == "nan line":
            line[where] = np.nan
        else:
            points[rng.integers(0, n_points), rng.integers(0, 2)] = (
                np.nan if odd == "nan point" else np.inf
            )
    with np.errstate(invalid="ignore"):
        want = reference_line_distances(points, line)
    got = line_distances(points, line)
    # NaN where numpy has NaN (its sign bit, which numpy and the loop set apart, aside)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    assert got[~np.isnan(got)].tobytes() == want[~np.isnan(want)].tobytes()


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=paintings())
def test_compiled_and_numpy_scores_agree_to_the_bit(case: tuple) -> None:
    if centreline._kernels() is None:
        pytest.skip("numba is not installed: only the numpy code runs here")
    paint, template, line = case
    compiled = centreline_scores(paint, template, line, RES)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(centreline, "_kernels", lambda: None)
        mp.setattr(scoring, "_kernels", lambda: None)
        numpy = centreline_scores(paint, template, line, RES)
    assert compiled.keys() == numpy.keys()
    for key in compiled:
        assert np.float64(compiled[key]).tobytes() == np.float64(numpy[key]).tobytes(), key


def test_a_layout_is_made_once_per_template_and_canvas() -> None:
    line = np.array([[10.0, 10.0], [10.0, 50.0], [40.0, 50.0]])
    samples = template_samples(line, 1.0)
    first = probe_layout(samples, (60, 60), RES)
    assert probe_layout(samples, (60, 60), RES) is first
    other = probe_layout(samples, (60, 61), RES)
    assert other is not first and other.pixels.max() < 60 * 61
    moved = template_samples(line + 1.0, 1.0)
    assert probe_layout(moved, (60, 60), RES) is not first


def test_a_layout_reads_no_pixel_outside_the_raster() -> None:
    line = np.array([[2.0, 2.0], [2.0, 30.0]])  # its probes run off the top edge
    layout = probe_layout(template_samples(line, 1.0), (20, 40), RES)
    assert (layout.pixels >= -1).all() and layout.pixels.max() < 20 * 40
    assert (layout.pixels == -1).any()


@SLOW
@given(case=paintings(), seed=st.integers(0, 2**32 - 1))
def test_the_outward_and_the_full_scan_of_the_probes_agree(case: tuple, seed: int) -> None:
    """A layout's probes lie in pairs about the line, so the compiled cross-sections read them
    outward (reversed too: ties then go to the other side, as the full scan has them); probes
    that do not (one moved) get the full scan; all give the numpy code's offsets."""
    pytest.importorskip("numba")
    from acord_bench import centreline_kernels

    paint, _, line = case
    samples = template_samples(line, SAMPLE_STEP_MM / (RES * 1000))
    layout = probe_layout(samples, paint.shape, RES)
    assert centreline_kernels._outward(layout.s, layout.near)
    flat = np.ascontiguousarray(paint).reshape(-1).view(np.uint8)
    rng = np.random.default_rng(seed)
    # reversed, they still lie in pairs (the lower index of a pair now the far side)
    backwards = (layout.s[::-1].copy(), layout.near[::-1].copy(), layout.pixels[:, ::-1].copy())
    assert centreline_kernels._outward(backwards[0], backwards[1])
    moved_s = layout.s.copy()
    moved_s[rng.integers(0, len(moved_s))] += 0.25
    assert not centreline_kernels._outward(moved_s, layout.near)
    for probes in (
        (layout.s, layout.near, layout.pixels),
        backwards,
        (moved_s, layout.near, layout.pixels),
    ):
        moved = centreline.ProbeLayout(probes[2], probes[0], probes[1], layout.shape)
        want = centreline._section_offsets(flat, moved)
        got = centreline_kernels.section_offsets(flat, probes[2], probes[0], probes[1])
        assert got.tobytes() == want.tobytes()


# -- the centres, the moved distances and the means, against the numpy code they replace -----


def _numpy_centres(offsets: np.ndarray, samples: TemplateSamples) -> np.ndarray:
    """``CrossSections.centres`` in numpy (the stroked samples' points moved along their
    normals), as it was."""
    ok = ~np.isnan(offsets)
    return samples.points[ok] + offsets[ok, None] * samples.normals[ok]


@settings(max_examples=100, deadline=None)
@given(
    n=st.integers(0, 60),
    seed=st.integers(0, 2**32 - 1),
    unstroked=st.floats(0.0, 1.0),
    quarter=st.booleans(),
)
def test_the_compiled_centres_are_those_of_numpy(
    n: int, seed: int, unstroked: float, quarter: bool
) -> None:
    """The stroke's centres compiled (``stroke_centres``) are numpy's to the bit, in the
    samples' order, with the unstroked (NaN) samples left out; the gap is the mean of the
    unstroked flags."""
    if centreline._kernels() is None:
        pytest.skip("numba is not installed: only the numpy code runs here")
    from acord_bench import centreline_kernels

    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.0, 2 * math.pi, n)
    samples = TemplateSamples(
        rng.uniform(-5.0, 300.0, (n, 2)),
        np.stack([np.cos(angle), np.sin(angle)], axis=1),
        np.arange(n, dtype=np.float64),
        float(n),
        False,
    )
    offsets = rng.uniform(-12.0, 12.0, n)
    if quarter:
        offsets = np.round(offsets * 4) / 4
    offsets[rng.random(n) < unstroked] = np.nan
    got = centreline_kernels.stroke_centres(offsets, samples.points, samples.normals)
    assert got.shape == (int(np.count_nonzero(~np.isnan(offsets))), 2)
    assert got.tobytes() == _numpy_centres(offsets, samples).tobytes()
    sections = centreline.CrossSections(offsets, RES)
    assert sections.centres(samples).tobytes() == got.tobytes()
    want_gap = float(np.mean(np.isnan(offsets))) if n else 1.0
    assert np.float64(sections.gap).tobytes() == np.float64(want_gap).tobytes()


@settings(
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    k=st.integers(0, 40),
    seed=st.integers(0, 2**32 - 1),
    angle=st.sampled_from([0.0, 0.1, -0.3, 1.0, -2.7, 6.0, 5.9]),
    shift=st.tuples(st.integers(-12, 12), st.integers(-12, 12)),
)
def test_moved_distances_are_those_of_the_moved_points(
    path: str, k: int, seed: int, angle: float, shift: tuple[int, int]
) -> None:
    """Points moved by an alignment and measured against the line in one call are
    ``line_distances(moved_points(...))`` to the bit, compiled and in numpy."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-10.0, 250.0, (k, 2))
    line = np.cumsum(rng.uniform(-30.0, 30.0, (6, 2)), axis=0) + 100.0
    center = (float(rng.uniform(50.0, 150.0)), float(rng.uniform(50.0, 150.0)))
    alignment = scoring.Alignment(shift, angle, 0.5, 0.5, center, RES)
    want = line_distances(centreline.moved_points(points, alignment), line)
    assert centreline.moved_distances(points, alignment, line).tobytes() == want.tobytes()


@given(values=st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=200))
def test_the_mean_is_numpys(values: list[float]) -> None:
    """The distances' mean is ``np.mean``'s to the bit (its pairwise sum over the count)."""
    x = np.asarray(values, dtype=np.float64)
    assert np.float64(centreline._mean(x)).tobytes() == np.float64(x.mean()).tobytes()


def test_a_kept_samples_key_is_its_content() -> None:
    """A layout found through the key kept with a line's samples is the one its content
    gives (samples made by hand with the same points find it too); the keys kept are no
    more than the samples kept."""
    line = np.array([[12.0, 10.0], [12.0, 50.0], [42.0, 50.0]])
    samples = template_samples(line, 1.0)
    first = probe_layout(samples, (60, 60), RES)
    by_hand = TemplateSamples(
        samples.points.copy(),
        samples.normals.copy(),
        samples.arc.copy(),
        samples.length,
        samples.closed,
    )
    assert probe_layout(by_hand, (60, 60), RES) is first
    for k in range(2 * scoring_templates._SAMPLES_KEPT):
        template_samples(line + k + 1.0, 1.0)
    assert (
        len(scoring_templates._SAMPLE_KEYS)
        == len(scoring_templates._SAMPLES)
        <= scoring_templates._SAMPLES_KEPT
    )
    assert all(
        kept is scoring_templates._SAMPLE_KEYS[id(kept)][0]
        for kept in scoring_templates._SAMPLES.values()
    )


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=paintings())
def test_the_scores_with_the_template_kept_are_those_without(case: tuple) -> None:
    """Scoring with the caller's kept template (``kept=``) gives the scores of scoring the
    raster alone."""
    from acord_bench.scoring_templates import template_of

    paint, template, line = case
    alone = centreline_scores(paint, template, line, RES)
    kept = centreline_scores(paint, template, line, RES, kept=template_of(template))
    assert {k: np.float64(v).tobytes() for k, v in alone.items()} == {
        k: np.float64(v).tobytes() for k, v in kept.items()
    }


# -- the line's index: the distances through it are those of every segment --------------------


@st.composite
def lines_and_points(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """A polyline of long and short segments (repeated points too) and points on it, near it,
    far from it and off its grid; some on the half-pixel grid."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n_line = draw(st.integers(2, 60))
    scale = draw(st.sampled_from([0.3, 3.0, 40.0, 400.0]))
    line = np.cumsum(rng.normal(0.0, scale, (n_line, 2)), axis=0) + draw(
        st.sampled_from([0.0, 150.0, -80.0, 9.99e5])
    )
    if n_line > 2 and draw(st.booleans()):
        line[rng.integers(1, n_line)] = line[rng.integers(0, n_line)]
    n_points = draw(st.integers(1, 400))
    along = rng.uniform(0, n_line - 1, n_points)
    if draw(st.booleans()):
        along = np.sort(along)
    i = np.minimum(along.astype(int), n_line - 2)
    f = (along - i)[:, None]
    spread = draw(st.sampled_from([0.0, 1.0, 6.0, 60.0, 3000.0]))
    points = line[i] * (1 - f) + line[i + 1] * f + rng.normal(0.0, spread, (n_points, 2))
    if draw(st.booleans()):
        line, points = np.round(line * 2) / 2, np.round(points * 2) / 2
    return line, points


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=lines_and_points())
def test_distances_through_the_line_index_are_those_of_every_segment(case: tuple) -> None:
    """Each point's distance read through the line's grid of segments is the numpy code's
    (every segment of the line) and the plain compiled loop's, to the bit."""
    if centreline._kernels() is None:
        pytest.skip("numba is not installed: only the numpy code runs here")
    from acord_bench import centreline_kernels

    line, points = case
    index = centreline_kernels.line_index(line)
    got = centreline_kernels.indexed_line_distances(points, line, index)
    assert got.tobytes() == reference_line_distances(points, line).tobytes()
    assert got.tobytes() == centreline_kernels.line_distances(points, line).tobytes()


@settings(max_examples=100, deadline=None)
@given(case=lines_and_points())
def test_a_line_index_lists_each_segment_round_all_its_points(case: tuple) -> None:
    """A segment is listed in every cell within three quarters of a cell of any of its
    points (what the distances read through the index rely on)."""
    if centreline._kernels() is None:
        pytest.skip("numba is not installed: only the numpy code runs here")
    from acord_bench import centreline_kernels

    line, _ = case
    assume(np.abs(line).max() <= centreline_kernels.PRUNE_LIMIT)
    starts, segments, top, left, cell, rows, cols = centreline_kernels.line_index(line)
    assert rows > 0 and cols > 0 and cell >= centreline_kernels.INDEX_CELL_PX
    listed = {
        (r, c): set(segments[starts[r * cols + c] : starts[r * cols + c + 1]].tolist())
        for r in range(rows)
        for c in range(cols)
    }
    rng = np.random.default_rng(len(line))
    for i in range(len(line) - 1):
        for f in rng.uniform(0.0, 1.0, 5).tolist() + [0.0, 1.0]:
            x = line[i] + f * (line[i + 1] - line[i])
            for dr in (-0.749, 0.0, 0.749):
                for dc in (-0.749, 0.0, 0.749):
                    r = math.floor((x[0] + dr * cell - top) / cell)
                    c = math.floor((x[1] + dc * cell - left) / cell)
                    assert 0 <= r < rows and 0 <= c < cols
                    assert i in listed[(r, c)]


def test_a_line_beyond_the_skipping_limit_has_no_index_and_is_read_whole() -> None:
    """A line with a coordinate past the limit (or NaN) gets no index; its distances are
    every segment's, as the plain loop has them."""
    pytest.importorskip("numba")
    from acord_bench import centreline_kernels

    points = np.array([[1.0, 2.0], [5.0, 5.0], [np.nan, 1.0]])
    for line in (np.array([[0.0, 0.0], [3e6, 0.0]]), np.array([[0.0, 0.0], [np.nan, 1.0]])):
        index = centreline_kernels.line_index(line)
        assert index[5] == 0
        got = centreline_kernels.indexed_line_distances(points, line, index)
        want = centreline_kernels.line_distances(points, line)
        assert np.array_equal(got, want, equal_nan=True)


def test_a_lines_index_is_made_once_and_follows_its_points() -> None:
    """The index kept per line is keyed on its points: the same line finds it, an edited
    array gets its own, and no more than the bound are kept."""
    kernels = centreline._kernels()
    if kernels is None:
        pytest.skip("numba is not installed: only the numpy code runs here")
    line = np.array([[10.0, 10.0], [10.0, 90.0], [60.0, 90.0]])
    first = centreline._line_index(kernels, line)
    assert centreline._line_index(kernels, line.copy()) is first
    line[1] = [50.0, 10.0]
    assert centreline._line_index(kernels, line) is not first
    points = np.array([[30.0, 12.0], [10.0, 50.0]])
    assert (
        line_distances(points, line).tobytes() == reference_line_distances(points, line).tobytes()
    )
    assert line_distances(points, line)[0] == pytest.approx(2.0)
    for k in range(2 * centreline._LINE_INDEXES_KEPT):
        centreline._line_index(kernels, line + k)
    assert len(centreline._LINE_INDEXES) <= centreline._LINE_INDEXES_KEPT
