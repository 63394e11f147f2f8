"""The run-based consistency search (issue 38) finds exactly what the gather search before it
found: the same best alignment and the same value, on random rasters and on real paintings.

``reference_alignment`` below is ``best_alignment`` as it was before that work (the numpy
gather over every shift of every angle), kept here, not in the package, as the reference.
Both of the package's searches are held to it: the compiled one (numba) and the numpy one
it falls back to.
"""

from __future__ import annotations

import importlib.util
import json
import math
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from numpy.lib.stride_tricks import sliding_window_view

from acord_bench import scoring
from acord_bench.scenarios.raster import stroke_polyline

Result = tuple[tuple[int, int], float, float, float, tuple[float, float]]


# -- the search before issue 38 ---------------------------------------------------------------


def _sources(points: np.ndarray, center: np.ndarray, angle_deg: float) -> np.ndarray:
    a = math.radians(angle_deg)
    cos, sin = math.cos(a), math.sin(a)
    d = points - center
    rows = cos * d[:, 0] + sin * d[:, 1] + center[0]
    cols = -sin * d[:, 0] + cos * d[:, 1] + center[1]
    return np.rint(np.stack([rows, cols], axis=1)).astype(np.intp)


def _counts(
    padded: np.ndarray, pad: int, sources: np.ndarray, base: tuple[int, int], reach: int, step: int
) -> np.ndarray:
    span = 2 * reach * step + 1
    windows = sliding_window_view(padded, (span, span))[:, :, ::step, ::step]
    top = sources[:, 0] + (pad - base[0] - reach * step)
    left = sources[:, 1] + (pad - base[1] - reach * step)
    total = np.zeros((2 * reach + 1) ** 2, dtype=np.int64)
    for start in range(0, len(sources), 65535):
        gathered = windows[top[start : start + 65535], left[start : start + 65535]]
        total += np.add.reduce(gathered.reshape(len(gathered), -1), axis=0, dtype=np.uint16)
    return total.reshape(2 * reach + 1, 2 * reach + 1)[::-1, ::-1]


def _best(candidates: list[tuple[int, float, int, int]]) -> tuple[int, float, int, int]:
    return min(
        candidates, key=lambda c: (-c[0], abs(c[1]), c[2] ** 2 + c[3] ** 2, c[1], c[2], c[3])
    )


def _window(
    counts: np.ndarray,
    base: tuple[int, int],
    reach: int,
    step: int,
    max_shift_px: float,
    angle: float,
) -> tuple[int, float, int, int] | None:
    offsets = np.arange(-reach, reach + 1) * step
    drow = base[0] + offsets[:, None]
    dcol = base[1] + offsets[None, :]
    inside = drow**2 + dcol**2 <= max_shift_px**2 + 1e-9
    if not inside.any():
        return None
    masked = np.where(inside, counts, -1)
    top = masked.max()
    ties = np.argwhere(masked == top)
    return _best([(int(top), angle, int(drow[i, 0]), int(dcol[0, j])) for i, j in ties])


def reference_alignment(
    paint: np.ndarray,
    template: np.ndarray,
    *,
    resolution: float = 0.0005,
    max_shift_m: float = 0.006,
    max_angle_deg: float = 6.0,
    angle_step_deg: float = 1.0,
    shift_step_px: int = 1,
    refine_step_deg: float | None = 0.1,
) -> Result:
    p, t = paint.astype(bool), template.astype(bool)
    points = np.argwhere(t).astype(np.float64)
    center = points.mean(axis=0)
    n = len(points)
    cov = float(np.count_nonzero(p & t)) / n
    center_px = (float(center[0]), float(center[1]))
    if not p.any():
        return (0, 0), 0.0, 0.0, 0.0, center_px
    max_shift_px = max_shift_m / resolution
    reach = math.floor(max_shift_px / shift_step_px + 1e-9)
    radius = float(np.sqrt(((points - center) ** 2).sum(axis=1)).max())
    sweep = math.ceil(math.radians(max_angle_deg) * radius) + 1
    pad = 2 * reach * shift_step_px + sweep
    padded = np.pad(p.view(np.uint8), pad)
    candidates = []
    m = math.floor(max_angle_deg / angle_step_deg + 1e-9)
    for angle in [k * angle_step_deg for k in range(-m, m + 1)]:
        counts = _counts(padded, pad, _sources(points, center, angle), (0, 0), reach, shift_step_px)
        found = _window(counts, (0, 0), reach, shift_step_px, max_shift_px, angle)
        if found is not None:
            candidates.append(found)
    best = _best(candidates)
    if refine_step_deg is not None and refine_step_deg < angle_step_deg:
        half = angle_step_deg / 2
        local = min(math.ceil(math.radians(half) * radius / shift_step_px) + 1, reach)
        n_fine = math.floor(half / refine_step_deg + 1e-9)
        for k in range(-n_fine, n_fine + 1):
            angle = round(best[1] + k * refine_step_deg, 10)
            if k == 0 or abs(angle) > max_angle_deg + 1e-9:
                continue
            base = (best[2], best[3])
            counts = _counts(
                padded, pad, _sources(points, center, angle), base, local, shift_step_px
            )
            found = _window(counts, base, local, shift_step_px, max_shift_px, angle)
            if found is not None:
                candidates.append(found)
        best = _best(candidates)
    count, angle, drow, dcol = best
    return (drow, dcol), angle, count / n, cov, center_px


# -- the package's searches -------------------------------------------------------------------


def _as_result(a: scoring.Alignment) -> Result:
    return a.shift_px, a.angle_deg, a.consistency, a.coverage, a.center_px


@pytest.fixture(params=["compiled", "numpy"])
def search(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """Each test runs with the compiled search and with the numpy one."""
    if request.param == "compiled":
        if scoring._kernels() is None:
            pytest.skip("numba is not installed: only the numpy search runs here")
    else:
        monkeypatch.setattr(scoring, "_kernels", lambda: None)
    yield request.param


def test_the_compiled_search_is_there_where_numba_is() -> None:
    try:
        import numba  # noqa: F401
    except ImportError:
        pytest.skip("numba is not installed")
    from acord_bench.kernel_loader import NUMPY_KERNELS_ENV, numpy_kernels_asked

    if numpy_kernels_asked():
        pytest.skip(f"{NUMPY_KERNELS_ENV} asks for the numpy references")
    assert isinstance(scoring._kernels(), ModuleType)


@st.composite
def rasters(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, dict[str, float | int | None]]:
    """A thin template line and a painting near it (a moved, widened, holed copy, or noise),
    with search ranges of every kind the keywords allow."""
    h, w = draw(st.integers(24, 72)), draw(st.integers(24, 72))
    n = draw(st.integers(1, 6))
    coords = st.tuples(st.floats(2.0, h - 2.0), st.floats(2.0, w - 2.0))
    vertices = np.array(draw(st.lists(coords, min_size=n, max_size=n)))
    template = np.zeros((h, w), dtype=bool)
    stroke_polyline(template, vertices, draw(st.floats(0.4, 2.0)))
    assume(template.any())  # a line thinner than a pixel can miss every pixel centre
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    paint = np.zeros((h, w), dtype=bool)
    kind = draw(st.sampled_from(["moved", "noise", "empty-ish"]))
    if kind == "moved":
        moved = vertices + rng.normal(0.0, 3.0, size=2) + rng.normal(0.0, 0.7, vertices.shape)
        stroke_polyline(paint, moved, draw(st.floats(0.5, 5.0)))
        paint &= rng.random((h, w)) > draw(st.floats(0.0, 0.3))
    elif kind == "noise":
        paint = rng.random((h, w)) < draw(st.floats(0.01, 0.6))
    else:
        paint[rng.integers(0, h), rng.integers(0, w)] = True
    keywords: dict[str, float | int | None] = {
        "max_shift_m": draw(st.sampled_from([0.0, 0.0007, 0.002, 0.004, 0.006])),
        "max_angle_deg": draw(st.sampled_from([0.0, 2.0, 6.0, 9.0])),
        "angle_step_deg": draw(st.sampled_from([0.5, 1.0, 3.0])),
        "shift_step_px": draw(st.sampled_from([1, 1, 2, 3])),
        "refine_step_deg": draw(st.sampled_from([None, 0.1, 0.25])),
    }
    return paint, template, keywords


@settings(
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(case=rasters())
def test_random_rasters_align_as_before(search: str, case: tuple) -> None:
    paint, template, keywords = case
    got = _as_result(scoring.best_alignment(paint, template, **keywords))  # type: ignore[arg-type]
    assert got == reference_alignment(paint, template, **keywords)  # type: ignore[arg-type]


def test_a_whole_painting_covering_the_line_stops_at_the_identity(search: str) -> None:
    # Every template pixel painted without a motion: nothing can beat it, and it is what
    # the full search finds.
    template = np.zeros((120, 120), dtype=bool)
    stroke_polyline(template, np.array([[20.0, 20.0], [90.0, 60.0], [30.0, 100.0]]), 1.5)
    paint = np.zeros_like(template)
    stroke_polyline(paint, np.array([[20.0, 20.0], [90.0, 60.0], [30.0, 100.0]]), 8.0)
    got = _as_result(scoring.best_alignment(paint, template))
    assert got == reference_alignment(paint, template)
    assert got[:3] == ((0, 0), 0.0, 1.0)


DATA = Path(__file__).resolve().parents[1] / "data"


def _paintings() -> list[dict[str, object]]:
    return json.loads((DATA / "paint_digests.json").read_text(encoding="utf-8"))["episodes"]


def _maker() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "make_paint_digests", DATA / "make_paint_digests.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _painting(episode: dict[str, object]) -> tuple[np.ndarray, np.ndarray]:
    """The painting and template of a recorded episode, replayed through the env."""
    from acord_bench.protocol import load_protocol
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv(
        str(episode["scenario"]), **load_protocol(str(episode["protocol"])).env_kwargs()
    )
    try:
        env.reset(seed=int(episode["env_seed"]))  # type: ignore[call-overload]
        for action in episode["actions"]:  # type: ignore[attr-defined]
            *_, terminated, truncated, _ = env.step(np.asarray(action))
            if terminated or truncated:
                break
        return env.canvas.paint.copy(), env.template.copy()
    finally:
        env.close()


@pytest.mark.parametrize(
    "episode",
    [e for e in _paintings() if e["protocol"] != "paper-dynamic"],
    ids=lambda e: f"{e['controller']}-{e['scenario']}-{e['protocol']}",
)
def test_real_paintings_align_as_before(search: str, episode: dict[str, object]) -> None:
    paint, template = _painting(episode)
    assert _maker().raster_digest(paint) == episode["painting"]
    got = _as_result(scoring.best_alignment(paint, template))
    assert got == reference_alignment(paint, template)
    assert got[2] == episode["scores"]["consistency"]  # type: ignore[index]
    # A harder case from the same painting: a third of it wiped, so no motion covers the line.
    holed = paint.copy()
    holed[: paint.shape[0] // 3] = False
    assert _as_result(scoring.best_alignment(holed, template)) == reference_alignment(
        holed, template
    )


@pytest.mark.parametrize("reach", [3, 7, 12])  # 7 and 12: counted by branch and bound
@pytest.mark.parametrize("kind", ["row", "column"])
def test_a_broken_prefix_bound_is_an_error_not_a_wrong_count(reach: int, kind: str) -> None:
    # Tables too small for the window: the whole count says so, and the bounds (which read
    # unchecked) never run on them.
    kernels = scoring._kernels()
    if kernels is None:
        pytest.skip("numba is not installed")
    one, none = np.array([0]), np.empty(0, dtype=np.int64)
    runs = (one, one * 0, one + 1, none, none, none)
    if kind == "column":
        runs = runs[3:] + runs[:3]
    starts = (np.array([0, len(runs[0])]), np.array([0, len(runs[3])]))
    prefix, cols = (np.ones(shape, dtype=np.int32) for shape in [(8, 9), (9, 8)])
    with pytest.raises(IndexError, match="outside the prefix"):
        kernels.grid_best(
            prefix, cols, 0, 0, runs, starts, np.zeros(1), 0, 0, reach, 1, 9.0, (-1, 0.0, 0, 0), -1
        )


@st.composite
def aligned_cases(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """A template line and a painting for the default search (the shift window that branch
    and bound prunes): the line itself or a moved, holed or widened copy (full or nearly
    full coverage, and many motions that cover it all: ties), straight lines along an axis
    (ties along them), paint only off the line or out of reach, or none at all."""
    h, w = draw(st.integers(40, 90)), draw(st.integers(40, 90))
    kind = draw(st.sampled_from(["copy", "moved", "holed", "broad", "axis", "off", "empty"]))
    template = np.zeros((h, w), dtype=bool)
    n = draw(st.integers(2, 5))
    coords = st.tuples(st.floats(8.0, h - 8.0), st.floats(8.0, w - 8.0))
    vertices = np.array(draw(st.lists(coords, min_size=n, max_size=n)))
    if kind == "axis":  # a straight row or column of the raster
        axis = draw(st.integers(0, 1))
        vertices[:, axis] = vertices[0, axis]
    stroke_polyline(template, vertices, draw(st.floats(0.6, 2.0)))
    assume(template.any())
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    paint = np.zeros_like(template)
    shift = rng.integers(-14, 15, size=2)
    if kind in ("copy", "holed", "axis"):
        paint = np.roll(template, shift if kind != "copy" else (0, 0), axis=(0, 1))
        if kind == "holed":
            paint &= rng.random(paint.shape) > draw(st.floats(0.0, 0.05))
    elif kind in ("moved", "broad"):
        moved = vertices + shift * (kind == "moved") + rng.normal(0.0, 0.4, vertices.shape)
        stroke_polyline(paint, moved, draw(st.floats(1.5, 4.0)) * (1 + 2 * (kind == "broad")))
    elif kind == "off":
        near = np.zeros_like(template)
        stroke_polyline(near, vertices, 8.0)
        paint = (rng.random(paint.shape) < draw(st.floats(0.05, 0.5))) & ~near
    return paint, template


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(case=aligned_cases())
def test_the_pruned_search_finds_what_every_shift_finds(search: str, case: tuple) -> None:
    """The default search (shifts of a 12-pixel disc, where whole blocks of shift rows are
    left out when their bound cannot win) is the gather over every shift of every angle,
    to the alignment and ties included."""
    paint, template = case
    assert _as_result(scoring.best_alignment(paint, template)) == reference_alignment(
        paint, template
    )
