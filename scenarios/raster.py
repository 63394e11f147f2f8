"""Boolean raster primitives for the paint model and the template line.

All functions work in continuous pixel coordinates ``(row, col)``: pixel ``(i, j)`` covers
``[i, i + 1) x [j, j + 1)`` and its centre is ``(i + 0.5, j + 0.5)``. A pixel is painted when
its centre lies in the shape. Each function touches only the bounding box of the shape,
clipped to the raster, so shapes that run off the edge (or lie wholly outside it) are fine.

The ellipse convention: semi-axis ``a`` lies along the direction ``(cos angle, sin angle)``
in ``(row, col)`` space, semi-axis ``b`` across it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache, lru_cache
from types import ModuleType

import numpy as np

from acord_bench.kernel_loader import load_kernels
from acord_bench.stable_float import hypot

# Outer normals of the polygon that stands in for the hull of two ellipses (see
# stamp_swept_ellipses). A multiple of 4, so that the polygon has edges square to the axes.
_HULL_DIRECTIONS = 64

PointRC = Sequence[float] | np.ndarray
Axes = tuple[float, float, float]


def _kernels() -> ModuleType | None:
    """The compiled stamps (:mod:`.raster_kernels`, imported on the first stamp), or None
    where :func:`~acord_bench.kernel_loader.load_kernels` runs numpy (numba missing, or
    ``ACORD_BENCH_NUMPY_KERNELS=1``). Both paint the same bits."""
    return load_kernels("acord_bench.scenarios.raster_kernels")


def _check_mask(mask: np.ndarray) -> None:
    if not isinstance(mask, np.ndarray) or mask.ndim != 2 or mask.dtype != np.bool_:
        raise ValueError("mask must be a 2-D numpy array of dtype bool")


def _half_extents(a: float, b: float, angle: float) -> tuple[float, float]:
    """Half-size of the axis-aligned box around an ellipse centred at the origin."""
    ca, sa = math.cos(angle), math.sin(angle)
    return hypot(a * ca, b * sa), hypot(a * sa, b * ca)


def _index_range(lo: float, hi: float, size: int) -> tuple[int, int]:
    """Indices ``i`` in ``[0, size)`` whose centre ``i + 0.5`` lies in ``[lo, hi]``.

    Returns ``(start, stop)`` for slicing; empty when ``start >= stop``.
    """
    start = max(0, math.ceil(lo - 0.5))
    stop = min(size, math.floor(hi - 0.5) + 1)
    return start, stop


def stamp_swept_ellipse(
    mask: np.ndarray, p0_rc: PointRC, p1_rc: PointRC, a_px: float, b_px: float, angle_rad: float
) -> None:
    """OR into ``mask`` the region an ellipse sweeps when translated from ``p0`` to ``p1``.

    Exact: in the ellipse's normalised frame (where it is the unit disc) translation stays a
    straight segment, so the swept region is the set of points within distance 1 of that
    segment, a capsule, tested for every pixel of the bounding box at once. ``p0 == p1``
    stamps the ellipse alone. Non-positive semi-axes stamp nothing.
    """
    _check_mask(mask)
    a, b, ang = float(a_px), float(b_px), float(angle_rad)
    r0, c0 = float(p0_rc[0]), float(p0_rc[1])
    r1, c1 = float(p1_rc[0]), float(p1_rc[1])
    if not math.isfinite(a + b + ang + r0 + c0 + r1 + c1):
        raise ValueError("stamp_swept_ellipse: positions, axes and angle must be finite")
    if a <= 0.0 or b <= 0.0:
        return
    sweep_ellipse(mask, r0, c0, r1, c1, a, b, ang)


def sweep_ellipse(
    mask: np.ndarray, r0: float, c0: float, r1: float, c1: float, a: float, b: float, ang: float
) -> None:
    """:func:`stamp_swept_ellipse` without its checks, for callers that made the numbers
    themselves (the brush, every step): a 2-D bool ``mask``, finite floats, ``a, b > 0``."""
    er, ec = _half_extents(a, b, ang)
    i0, i1 = _index_range(min(r0, r1) - er, max(r0, r1) + er, mask.shape[0])
    j0, j1 = _index_range(min(c0, c1) - ec, max(c0, c1) + ec, mask.shape[1])
    if i0 >= i1 or j0 >= j1:
        return
    ca, sa = math.cos(ang), math.sin(ang)
    dr, dc = r1 - r0, c1 - c0
    su, sv = (dr * ca + dc * sa) / a, (-dr * sa + dc * ca) / b
    seg2 = su * su + sv * sv
    kernels = _kernels()
    if kernels is not None:
        segment = seg2 > 1e-18
        kernels.capsule(
            mask,
            i0,
            i1,
            j0,
            j1,
            0.5 - r0,
            0.5 - c0,
            ca / a,
            sa / a,
            -sa / b,
            ca / b,
            segment,
            su,
            sv,
            su / seg2 if segment else 0.0,
            sv / seg2 if segment else 0.0,
        )
        return
    rows = np.arange(i0, i1) + (0.5 - r0)
    cols = np.arange(j0, j1) + (0.5 - c0)
    # Normalised frame: u along the major axis scaled by 1/a, v across it scaled by 1/b.
    u = (rows * (ca / a))[:, None] + (cols * (sa / a))[None, :]
    v = (rows * (-sa / b))[:, None] + (cols * (ca / b))[None, :]
    if seg2 > 1e-18:
        t = u * (su / seg2)
        t += v * (sv / seg2)
        np.clip(t, 0.0, 1.0, out=t)
        u -= t * su
        v -= t * sv
    u *= u
    v *= v
    u += v
    mask[i0:i1, j0:j1] |= u <= 1.0


@cache
def _hull_directions() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Normals n_k (row and col parts) and the vertex orders of the right and left chains
    of the polygon they span: normals 0 .. pi point towards +col and run bottom to top,
    pi .. 2 pi towards -col and run top to bottom; each chain is listed top to bottom."""
    k = np.arange(_HULL_DIRECTIONS)
    theta = k * (2.0 * math.pi / _HULL_DIRECTIONS)
    half = _HULL_DIRECTIONS // 2
    right = np.arange(half, -1, -1)
    left = np.append(np.arange(half, _HULL_DIRECTIONS), 0)
    return np.cos(theta), np.sin(theta), right, left


@cache
def _next_index() -> np.ndarray:
    return np.roll(np.arange(_HULL_DIRECTIONS), -1)


def _support_point(
    p_r: float, p_c: float, a: float, b: float, angle: float, n_r: float, n_c: float
) -> tuple[float, float]:
    """The point of an ellipse farthest along direction n (where n is its outer normal)."""
    ca, sa = math.cos(angle), math.sin(angle)
    along, across = n_r * ca + n_c * sa, -n_r * sa + n_c * ca
    s = math.sqrt((a * along) ** 2 + (b * across) ** 2)
    ua, ub = a * a * along / s, b * b * across / s
    return p_r + ua * ca - ub * sa, p_c + ua * sa + ub * ca


def _support_points(
    dr: float, dc: float, e0: Axes, e1: Axes
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At every hull normal n, for ``e0`` centred at the origin and ``e1`` at ``(dr, dc)``:
    the support values max over each ellipse of n.x and the points where they are reached
    (rows, cols); each of shape (2, normals)."""
    nr, nc = _hull_directions()[:2]
    ca0, sa0, ca1, sa1 = math.cos(e0[2]), math.sin(e0[2]), math.cos(e1[2]), math.sin(e1[2])
    ca = np.array([[ca0], [ca1]])
    sa = np.array([[sa0], [sa1]])
    along = nr * ca + nc * sa
    across = nc * ca - nr * sa
    ua = along * np.array([[e0[0] * e0[0]], [e1[0] * e1[0]]])
    ub = across * np.array([[e0[1] * e0[1]], [e1[1] * e1[1]]])
    h = np.sqrt(ua * along + ub * across)
    qr = (ua * ca - ub * sa) / h
    qc = (ua * sa + ub * ca) / h
    h[1] += nr * dr + nc * dc
    qr[1] += dr
    qc[1] += dc
    return h, qr, qc


def _ellipse_spans(
    x: np.ndarray, dr: float, dc: float, e0: Axes, e1: Axes
) -> tuple[np.ndarray, np.ndarray]:
    """Where each row line ``x`` crosses ``e0`` (centred at the origin) and ``e1`` (centred
    at ``(dr, dc)``): column bounds ``(lo, hi)`` of shape (2, rows), ``(inf, -inf)`` for
    rows that miss."""
    g = np.array([e0[2], e1[2]])
    ca, sa = np.cos(g), np.sin(g)
    ia2 = 1.0 / np.array([e0[0], e1[0]]) ** 2
    ib2 = 1.0 / np.array([e0[1], e1[1]]) ** 2
    # Each ellipse is A x^2 + 2 B x y + C y^2 <= 1, and A C - B^2 = ia2 * ib2.
    bb = ca * sa * (ia2 - ib2)
    cc = sa * sa * ia2 + ca * ca * ib2
    xs = np.stack([x, x - dr])
    disc = cc[:, None] - (ia2 * ib2)[:, None] * (xs * xs)
    half = np.sqrt(np.maximum(disc, 0.0)) / cc[:, None]
    mid = xs * (-bb / cc)[:, None]
    mid[1] += dc
    miss = disc < 0.0
    lo = mid - half
    hi = mid + half
    lo[miss] = np.inf
    hi[miss] = -np.inf
    return lo, hi


def stamp_swept_ellipses(
    mask: np.ndarray, p0_rc: PointRC, p1_rc: PointRC, axes0: Axes, axes1: Axes
) -> None:
    """OR into ``mask`` the sweep of an ellipse that moves from ``p0`` to ``p1`` while its
    shape changes from ``axes0`` to ``axes1`` (each ``(a_px, b_px, angle_rad)``).

    The shape is taken to change by Minkowski interpolation, ``(1-t) E0 + t E1``; for convex
    sets the union of those over ``t`` in [0, 1] is exactly the convex hull of ``E0`` and
    ``E1``, which holds both end ellipses and leaves no gap between them. It is drawn as
    ``E0`` and ``E1`` (exact) joined by the polygon through the hull's support points at 64
    evenly spread normals, which lie on the hull's outline, so the polygon falls short of
    it only by the sag of a chord, at most ``rho * (2 pi / 64)^2 / 2`` near the ends of
    the common tangents (``rho`` the largest radius of curvature: 0.05 px for a 10 px
    disc) and never paints outside it. The hull is convex, so each row of it is one span;
    the polygon's left and right chains are monotone in the row, so each row's span is one
    interpolation. Equal shapes go to the exact :func:`stamp_swept_ellipse`.
    """
    _check_mask(mask)
    a0, b0, g0 = float(axes0[0]), float(axes0[1]), float(axes0[2])
    a1, b1, g1 = float(axes1[0]), float(axes1[1]), float(axes1[2])
    r0, c0 = float(p0_rc[0]), float(p0_rc[1])
    r1, c1 = float(p1_rc[0]), float(p1_rc[1])
    # One check for all: a sum is finite only when every term is (barring overflow).
    if not math.isfinite(a0 + b0 + g0 + a1 + b1 + g1 + r0 + c0 + r1 + c1):
        raise ValueError("stamp_swept_ellipses: positions, axes and angles must be finite")
    if a0 <= 0.0 or b0 <= 0.0:
        stamp_swept_ellipse(mask, p1_rc, p1_rc, a1, b1, g1)
        return
    if a1 <= 0.0 or b1 <= 0.0:
        stamp_swept_ellipse(mask, p0_rc, p0_rc, a0, b0, g0)
        return
    if same_ellipse((a0, b0, g0), (a1, b1, g1)):
        stamp_swept_ellipse(mask, p0_rc, p1_rc, a0, b0, g0)
        return
    sweep_hull(mask, r0, c0, r1, c1, (a0, b0, g0), (a1, b1, g1))


def _array_trig(g0: float, g1: float) -> tuple[np.ndarray, np.ndarray]:
    """np.cos and np.sin of the array (g0, g1), as the numpy hull computes them (numpy's
    array routines may round otherwise than math's), kept for the last few pairs: the
    brush's angles are 0 or pi. The signs go in the key so that -0.0 is not 0.0."""
    return _array_trig_of(g0, g1, math.copysign(1.0, g0), math.copysign(1.0, g1))


@lru_cache(maxsize=16)
def _array_trig_of(g0: float, g1: float, s0: float, s1: float) -> tuple[np.ndarray, np.ndarray]:
    g = np.array([g0, g1])
    return np.cos(g), np.sin(g)


def sweep_hull(
    mask: np.ndarray, r0: float, c0: float, r1: float, c1: float, e0: Axes, e1: Axes
) -> None:
    """:func:`stamp_swept_ellipses` without its checks and special cases, for callers that
    made the numbers themselves: a 2-D bool ``mask``, finite floats, positive axes, two
    different shapes."""
    (a0, b0, g0), (a1, b1, g1) = e0, e1
    # Work relative to p0 so the products stay small and well conditioned.
    dr, dc = r1 - r0, c1 - c0
    kernels = _kernels()
    if kernels is not None:
        nr, nc, right, left = _hull_directions()
        gcos, gsin = _array_trig(g0, g1)
        status = kernels.hull(
            mask,
            r0,
            c0,
            dr,
            dc,
            a0,
            b0,
            a1,
            b1,
            math.cos(g0),
            math.sin(g0),
            math.cos(g1),
            math.sin(g1),
            nr,
            nc,
            right,
            left,
            gcos,
            gsin,
            2.0,
        )
        if status != kernels.UNSORTED:
            return
    _hull_numpy(mask, r0, c0, dr, dc, e0, e1)


def _hull_numpy(
    mask: np.ndarray, r0: float, c0: float, dr: float, dc: float, e0: Axes, e1: Axes
) -> None:
    """:func:`stamp_swept_ellipses` in numpy, for valid, different shapes."""
    (a0, b0, g0), (a1, b1, g1) = e0, e1
    right, left = _hull_directions()[2:]
    quarter = _HULL_DIRECTIONS // 4
    h, qr2, qc2 = _support_points(dr, dc, (a0, b0, g0), (a1, b1, g1))
    diff = h[0] - h[1]
    first = diff >= 0.0
    qr = np.where(first, qr2[0], qr2[1])
    qc = np.where(first, qc2[0], qc2[1])
    i0, i1 = _index_range(r0 + qr[2 * quarter], r0 + qr[0], mask.shape[0])
    j0, j1 = _index_range(c0 + qc[3 * quarter], c0 + qc[quarter], mask.shape[1])
    if i0 >= i1 or j0 >= j1:
        return
    # Between normals k and k + 1 where the dominant ellipse changes, the outline follows a
    # common tangent; a chord from q_k to q_k+1 would cut inside it. Move the two vertices
    # onto the tangent's ends (found where the support functions cross): the chords that
    # lead to them then lie inside the ellipses, which are drawn exactly.
    switches = np.flatnonzero(first != first[_next_index()]).tolist()
    step = 2.0 * math.pi / _HULL_DIRECTIONS
    for k in switches:
        k1 = (k + 1) % _HULL_DIRECTIONS
        d0, d1 = float(diff[k]), float(diff[k1])
        theta = (k + d0 / (d0 - d1)) * step
        n_r, n_c = math.cos(theta), math.sin(theta)
        t0 = _support_point(0.0, 0.0, a0, b0, g0, n_r, n_c)
        t1 = _support_point(dr, dc, a1, b1, g1, n_r, n_c)
        qr[k], qc[k] = t0 if d0 >= 0.0 else t1
        qr[k1], qc[k1] = t1 if d0 >= 0.0 else t0
    rows = np.arange(i0, i1) + (0.5 - r0)
    lo2, hi2 = _ellipse_spans(rows, dr, dc, (a0, b0, g0), (a1, b1, g1))
    # Rows past a chain's ends are left to the ellipses.
    lo = np.minimum(
        np.minimum(lo2[0], lo2[1]), np.interp(rows, qr[left], qc[left], left=np.inf, right=np.inf)
    )
    hi = np.maximum(
        np.maximum(hi2[0], hi2[1]),
        np.interp(rows, qr[right], qc[right], left=-np.inf, right=-np.inf),
    )
    cols = np.arange(j0, j1) + (0.5 - c0)
    mask[i0:i1, j0:j1] |= (cols >= lo[:, None]) & (cols <= hi[:, None])


def same_ellipse(e0: Axes, e1: Axes, tol: float = 1e-9) -> bool:
    """Whether two ``(a, b, angle)`` triples describe the same shape (angle modulo pi,
    and ignored for a circle)."""
    a0, b0, g0 = e0
    a1, b1, g1 = e1
    if abs(a0 - a1) > tol or abs(b0 - b1) > tol:
        return False
    if abs(a0 - b0) <= tol:
        return True
    d = (g0 - g1) % math.pi
    return min(d, math.pi - d) <= tol


def stroke_polyline(
    mask: np.ndarray,
    points_rc: np.ndarray | Sequence[PointRC],
    half_width_px: float,
    closed: bool = False,
) -> None:
    """OR into ``mask`` a line of half-width ``half_width_px`` along a polyline.

    Each segment is a capsule (a disc swept along it), so joints are round and there are
    no gaps. ``closed`` adds the segment from the last point back to the first. A single
    point draws a disc; no points draw nothing.
    """
    _check_mask(mask)
    pts = np.asarray(points_rc, dtype=float)
    if pts.size == 0:
        return
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points_rc must have shape (N, 2), got {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError("stroke_polyline: points must be finite")
    hw = float(half_width_px)
    if len(pts) == 1:
        stamp_swept_ellipse(mask, pts[0], pts[0], hw, hw, 0.0)
        return
    if closed:
        pts = np.vstack([pts, pts[:1]])
    for k in range(len(pts) - 1):
        stamp_swept_ellipse(mask, pts[k], pts[k + 1], hw, hw, 0.0)
