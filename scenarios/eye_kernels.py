"""Compiled (numba) glance of a simulated user's eye (:meth:`.user_eye.Eye.glance`): the
glance behind the brush (:func:`.stroke_kernels.glance_ring`), the held width moved past its
JND, and the press read off it through the width belief
(:meth:`.width_belief.WidthBelief.press`), in one call.

Every line does the IEEE operations of the Python it mirrors, in its order (numba's default
``fastmath=False``): the belief's widths at the held tilt (linear in tilt between the
examples'), each expected width's oval extent by the twin of Python's ``math.hypot``
(:func:`.stroke_kernels.py_hypot`; :mod:`.brush_trail` uses this only where the twin holds),
the press linear between the example presses, CPython's ``bisect_left`` and Python's
``max`` of two floats. ``tests/scenarios/test_user_eye.py`` holds it to the Python glance on
random trails, canvases, tilts and beliefs; ``tests/benchmark/test_episode_equivalence.py``
on whole episodes.

Importing this module imports numba; :mod:`.user_eye` does so on the first eye made where
the compiled glance is in use.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)
from acord_bench.scenarios.stroke_kernels import glance_ring, py_hypot
from acord_bench.scenarios.stroke_measure import MIN_READ_SECTIONS
from acord_bench.scenarios.window_kernels import window_box


@njit(cache=True, nogil=True)
def _bisect_left(a: np.ndarray, x: float) -> int:
    """CPython's ``bisect_left(a, x)`` on a float array."""
    lo, hi = 0, a.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def belief_press(
    width: float,
    pitch: float,
    cx: float,
    cy: float,
    presses: np.ndarray,
    pitches: np.ndarray,
    along: np.ndarray,
    across: np.ndarray,
) -> float:
    """``WidthBelief.press(width, pitch, (cx, cy))`` of the belief with these tables
    (``presses`` (P,), ``pitches`` (Q,), ``along`` and ``across`` (Q, P))."""
    p = abs(pitch)  # WidthBelief.expected: the widths at this tilt (_widths_at_tilt)
    n = presses.shape[0]
    q = pitches.shape[0]
    w = np.empty(n, np.float64)
    if q == 1:
        for j in range(n):
            w[j] = py_hypot(along[0, j] * cx, across[0, j] * cy)
    else:
        k = _bisect_left(pitches, p) - 1
        k = min(max(k, 0), q - 2)
        f = (p - pitches[k]) / (pitches[k + 1] - pitches[k])
        for j in range(n):
            a = along[k, j] + f * (along[k + 1, j] - along[k, j])
            c = across[k, j] + f * (across[k + 1, j] - across[k, j])
            w[j] = py_hypot(a * cx, c * cy)
    k = min(max(_bisect_left(w, width) - 1, 0), n - 2)
    span = w[k + 1] - w[k]
    slope = (presses[k + 1] - presses[k]) / (1e-9 if span < 1e-9 else span)
    v = presses[k] + slope * (width - w[k])
    return v if v > 0.0 else 0.0


@njit(cache=True, nogil=True)
def glance_press(
    ring: np.ndarray,
    head: int,
    count: int,
    pending: np.ndarray,
    n_pending: int,
    sections: int,
    spacing: float,
    skip: float,
    reach: float,
    still_path: float,
    cos_turn: float,
    paint: np.ndarray,
    template: np.ndarray,
    with_template: bool,
    x_max: float,
    y_max: float,
    res: float,
    half: int,
    limit: int,
    margin: float,
    held_width: float,
    weber: float,
    held_tilt: float,
    presses: np.ndarray,
    pitches: np.ndarray,
    along: np.ndarray,
    across: np.ndarray,
) -> tuple[int, int, np.ndarray, int, np.ndarray, int, np.ndarray, int, int, int, float, float]:
    """:func:`.stroke_kernels.glance_ring` (the arguments up to ``margin``), then the eye's
    reading of it: the measured width (nan where no section found paint) moves the held
    width (``held_width``) where it differs by more than ``weber`` of it and the glance found
    paint in at least :data:`.stroke_measure.MIN_READ_SECTIONS` sections (or no width is
    held yet), and the press is read off the held width at the held tilt and the heading of
    the section nearest the brush. Returns what :func:`.stroke_kernels.glance_ring` returns,
    then the held width and the press (nan while no width is held)."""
    head, count, normals, found, rows, laid_sum, offsets, total, n_bare, line_seen = glance_ring(
        ring,
        head,
        count,
        pending,
        n_pending,
        sections,
        spacing,
        skip,
        reach,
        still_path,
        cos_turn,
        paint,
        template,
        with_template,
        x_max,
        y_max,
        res,
        half,
        limit,
        margin,
    )
    if found == 0:  # nothing seen: no width, the heading along x
        width, cx, cy = math.nan, 1.0, 0.0
    else:  # stroke_measure._measured's width and heading
        width = laid_sum / rows.shape[0] * res
        cx, cy = normals[0, 1], -normals[0, 0]
    readable = found >= MIN_READ_SECTIONS or not math.isfinite(held_width)
    if readable and math.isfinite(width) and not (abs(width - held_width) <= weber * held_width):
        held_width = width
    press = math.nan
    if math.isfinite(held_width):
        press = belief_press(held_width, held_tilt, cx, cy, presses, pitches, along, across)
    return (
        head,
        count,
        normals,
        found,
        rows,
        laid_sum,
        offsets,
        total,
        n_bare,
        line_seen,
        held_width,
        press,
    )


@njit(cache=True, nogil=True)
def glance_read(
    ring: np.ndarray,
    head: int,
    count: int,
    pending: np.ndarray,
    n_pending: int,
    sections: int,
    spacing: float,
    skip: float,
    reach: float,
    still_path: float,
    cos_turn: float,
    paint: np.ndarray,
    template: np.ndarray,
    with_template: bool,
    x_max: float,
    y_max: float,
    res: float,
    half: int,
    limit: int,
    margin: float,
    held_width: float,
    weber: float,
    held_tilt: float,
    presses: np.ndarray,
    pitches: np.ndarray,
    along: np.ndarray,
    across: np.ndarray,
    out_normals: np.ndarray,
    out_rows: np.ndarray,
    out_offsets: np.ndarray,
) -> tuple[int, int, int, int, int, int, int, int, float, float, float, float]:
    """:func:`glance_press` with its arrays written into ``out_normals`` (the sections'
    normals, ``(sections, 2)``), ``out_rows`` and ``out_offsets`` (``(limit,)`` and
    ``(limit, 2 * half + 1)``: the rows laid in full and their bare samples' offsets) from
    their first row on, not returned (each array a compiled call returns costs the call
    more than its glance). Returns the ring's head row and count, how many sections found
    paint and how many were laid in full, the laid runs' length sum, the red, bare and
    red-seeing section counts, the heading of the section nearest the brush (``(1, 0)``
    where none found paint), then the held width and the press."""
    head, count, normals, found, rows, laid_sum, offsets, total, n_bare, line_seen, held, press = (
        glance_press(
            ring,
            head,
            count,
            pending,
            n_pending,
            sections,
            spacing,
            skip,
            reach,
            still_path,
            cos_turn,
            paint,
            template,
            with_template,
            x_max,
            y_max,
            res,
            half,
            limit,
            margin,
            held_width,
            weber,
            held_tilt,
            presses,
            pitches,
            along,
            across,
        )
    )
    h0, h1 = 1.0, 0.0
    if found:
        h0, h1 = normals[0, 1], -normals[0, 0]  # stroke_measure._measured's heading
    out_normals[: normals.shape[0]] = normals
    n_laid = rows.shape[0]
    out_rows[:n_laid] = rows
    out_offsets[: offsets.shape[0]] = offsets
    return head, count, found, n_laid, laid_sum, total, n_bare, line_seen, h0, h1, held, press


@njit(cache=True, nogil=True)
def glance_read_around(
    ring: np.ndarray,
    head: int,
    count: int,
    pending: np.ndarray,
    n_pending: int,
    sections: int,
    spacing: float,
    skip: float,
    reach: float,
    still_path: float,
    cos_turn: float,
    canvas_paint: np.ndarray,
    canvas_template: np.ndarray,
    canvas_x_max: float,
    canvas_y_max: float,
    res: float,
    tip_x: float,
    tip_y: float,
    radius: float,
    half: int,
    limit: int,
    margin: float,
    held_width: float,
    weber: float,
    held_tilt: float,
    presses: np.ndarray,
    pitches: np.ndarray,
    along: np.ndarray,
    across: np.ndarray,
    out_normals: np.ndarray,
    out_rows: np.ndarray,
    out_offsets: np.ndarray,
) -> tuple[int, int, int, int, int, int, int, int, float, float, float, float]:
    """:func:`glance_read` on the window of the canvas that the env's view
    (:class:`.env_view.StepView`) cuts round the brush at (``tip_x``, ``tip_y``)
    (:func:`.window_kernels.cut_around`'s rows and columns within ``radius``, its corner
    as :func:`.perception.window_of` makes it), read in place in ``canvas_paint`` and
    ``canvas_template`` (two boolean rasters of one shape) instead of from copies: the same
    pixels, so the same glance. An empty window reads nothing: ``found`` is -1 and nothing
    is changed (the caller glances as before, at the cut window)."""
    if canvas_template.shape != canvas_paint.shape:
        raise ValueError("the template must be a raster on the canvas's grid")
    r0, r1, c0, c1 = window_box(
        canvas_paint.shape, canvas_x_max, canvas_y_max, res, tip_x, tip_y, radius
    )
    if r1 <= r0 or c1 <= c0:
        return head, count, -1, 0, 0, 0, 0, 0, 1.0, 0.0, held_width, math.nan
    return glance_read(
        ring,
        head,
        count,
        pending,
        n_pending,
        sections,
        spacing,
        skip,
        reach,
        still_path,
        cos_turn,
        canvas_paint[r0:r1, c0:c1],
        canvas_template[r0:r1, c0:c1],
        True,
        canvas_x_max - r0 * res,
        canvas_y_max - c0 * res,
        res,
        half,
        limit,
        margin,
        held_width,
        weber,
        held_tilt,
        presses,
        pitches,
        along,
        across,
        out_normals,
        out_rows,
        out_offsets,
    )


__all__ = ["belief_press", "glance_press", "glance_read", "glance_read_around"]
