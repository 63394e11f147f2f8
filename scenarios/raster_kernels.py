"""Compiled (numba) loops for the paint deposit's two stamps in :mod:`.raster`.

Each loop does, pixel by pixel, the same floating-point operations in the same order as the
numpy code it stands in for (no fused multiply-add, no reassociation: numba's default
``fastmath=False``), so it paints the same bits; ``tests/scenarios/test_raster.py`` holds
them equal on random stamps and ``tests/scenarios/test_paint_speed_equivalence.py`` on whole
episodes. The values whose numpy and C-library routines may round differently (``np.cos``
over arrays, ``x ** 2``) come in as arguments, computed as the numpy code computes them, or
go through the same C library call (``math.pow`` with a run-time exponent, ``math.cos``).

Importing this module imports numba; :mod:`.raster` does so only on the first stamp, and
falls back to its numpy code when numba is missing or ``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)

#: Statuses of :func:`hull`.
DONE, OUTSIDE, UNSORTED = 0, 1, 2


@njit(cache=True, nogil=True)
def capsule(
    mask: np.ndarray,
    i0: int,
    i1: int,
    j0: int,
    j1: int,
    off_r: float,
    off_c: float,
    ua_r: float,
    ua_c: float,
    va_r: float,
    va_c: float,
    segment: bool,
    su: float,
    sv: float,
    tu: float,
    tv: float,
) -> None:
    """Set ``mask[i, j]`` for the box's pixels within distance 1 of the segment ``(0, 0)``
    to ``(su, sv)`` in the ellipse's normalised frame (see ``stamp_swept_ellipse``)."""
    for i in range(i0, i1):
        row = i + off_r
        ur = row * ua_r
        vr = row * va_r
        for j in range(j0, j1):
            col = j + off_c
            u = ur + col * ua_c
            v = vr + col * va_c
            if segment:
                t = u * tu
                t += v * tv
                if t < 0.0:
                    t = 0.0
                elif t > 1.0:
                    t = 1.0
                u -= t * su
                v -= t * sv
            if u * u + v * v <= 1.0:
                mask[i, j] = True


@njit(cache=True, nogil=True)
def _support_point(
    p_r: float,
    p_c: float,
    a: float,
    b: float,
    ca: float,
    sa: float,
    n_r: float,
    n_c: float,
    two: float,
) -> tuple[float, float]:
    along, across = n_r * ca + n_c * sa, -n_r * sa + n_c * ca
    s = math.sqrt(math.pow(a * along, two) + math.pow(b * across, two))
    ua, ub = a * a * along / s, b * b * across / s
    return p_r + ua * ca - ub * sa, p_c + ua * sa + ub * ca


@njit(cache=True, nogil=True)
def _minimum(x: float, y: float) -> float:
    # np.minimum: NaN wins, else the smaller.
    return x if (x <= y or x != x) else y


@njit(cache=True, nogil=True)
def _maximum(x: float, y: float) -> float:
    return x if (x >= y or x != x) else y


@njit(cache=True, nogil=True)
def _interp(
    x: float,
    xp: np.ndarray,
    fp: np.ndarray,
    order: np.ndarray,
    outside: float,
    start: int | np.int64,
) -> tuple[float, int | np.int64]:
    """np.interp(x, xp[order], fp[order], left=outside, right=outside) for a non-decreasing
    ``xp[order]``, searching from ``start``; returns the value and the index found."""
    n = len(order)
    if x != x:
        return x, start
    if x > xp[order[n - 1]] or x < xp[order[0]]:
        return outside, start
    j = start
    while j > 0 and xp[order[j]] > x:
        j -= 1
    while j + 1 < n and xp[order[j + 1]] <= x:
        j += 1
    if j == n - 1:
        return float(fp[order[j]]), j
    x0, x1 = xp[order[j]], xp[order[j + 1]]
    y0, y1 = fp[order[j]], fp[order[j + 1]]
    if x0 == x:
        return float(y0), j
    slope = (y1 - y0) / (x1 - x0)
    y = slope * (x - x0) + y0
    if y != y:
        y = slope * (x - x1) + y1
        if y != y and y0 == y1:
            y = y0
    return float(y), j


@njit(cache=True, nogil=True)
def hull(
    mask: np.ndarray,
    r0: float,
    c0: float,
    dr: float,
    dc: float,
    a0: float,
    b0: float,
    a1: float,
    b1: float,
    ca0: float,
    sa0: float,
    ca1: float,
    sa1: float,
    nr: np.ndarray,
    nc: np.ndarray,
    right: np.ndarray,
    left: np.ndarray,
    gcos: np.ndarray,
    gsin: np.ndarray,
    two: float,
) -> int:
    """The hull of two ellipses, as ``stamp_swept_ellipses`` paints it (the same steps, one
    pixel at a time). Returns :data:`DONE`, :data:`OUTSIDE` (nothing on the raster) or
    :data:`UNSORTED` (a polygon chain is not monotone in the row, where np.interp's answer
    depends on its search: nothing painted, the caller runs the numpy code)."""
    m = len(nr)
    quarter = m // 4
    h = np.empty(m)
    qr = np.empty(m)
    qc = np.empty(m)
    first = np.empty(m, dtype=np.bool_)
    a0s, b0s, a1s, b1s = a0 * a0, b0 * b0, a1 * a1, b1 * b1
    for k in range(m):
        # _support_points, ellipse 0 (at the origin) and 1 (at (dr, dc)).
        al0 = nr[k] * ca0 + nc[k] * sa0
        ac0 = nc[k] * ca0 - nr[k] * sa0
        ua0 = al0 * a0s
        ub0 = ac0 * b0s
        h0 = math.sqrt(ua0 * al0 + ub0 * ac0)
        qr0 = (ua0 * ca0 - ub0 * sa0) / h0
        qc0 = (ua0 * sa0 + ub0 * ca0) / h0
        al1 = nr[k] * ca1 + nc[k] * sa1
        ac1 = nc[k] * ca1 - nr[k] * sa1
        ua1 = al1 * a1s
        ub1 = ac1 * b1s
        h1 = math.sqrt(ua1 * al1 + ub1 * ac1)
        qr1 = (ua1 * ca1 - ub1 * sa1) / h1
        qc1 = (ua1 * sa1 + ub1 * ca1) / h1
        h1 += nr[k] * dr + nc[k] * dc
        qr1 += dr
        qc1 += dc
        d = h0 - h1
        h[k] = d
        first[k] = d >= 0.0
        qr[k] = qr0 if first[k] else qr1
        qc[k] = qc0 if first[k] else qc1
    n_rows, n_cols = mask.shape
    i0 = max(0, math.ceil(r0 + qr[2 * quarter] - 0.5))
    i1 = min(n_rows, math.floor(r0 + qr[0] - 0.5) + 1)
    j0 = max(0, math.ceil(c0 + qc[3 * quarter] - 0.5))
    j1 = min(n_cols, math.floor(c0 + qc[quarter] - 0.5) + 1)
    if i0 >= i1 or j0 >= j1:
        return OUTSIDE
    step = 2.0 * math.pi / m
    for k in range(m):
        k1 = (k + 1) % m
        if first[k] == first[k1]:
            continue
        d0, d1 = h[k], h[k1]
        theta = (k + d0 / (d0 - d1)) * step
        n_r, n_c = math.cos(theta), math.sin(theta)
        t0r, t0c = _support_point(0.0, 0.0, a0, b0, ca0, sa0, n_r, n_c, two)
        t1r, t1c = _support_point(dr, dc, a1, b1, ca1, sa1, n_r, n_c, two)
        if d0 >= 0.0:
            qr[k], qc[k], qr[k1], qc[k1] = t0r, t0c, t1r, t1c
        else:
            qr[k], qc[k], qr[k1], qc[k1] = t1r, t1c, t0r, t0c
    for chain in (left, right):
        for k in range(len(chain) - 1):
            if not qr[chain[k]] <= qr[chain[k + 1]]:
                return UNSORTED
    # _ellipse_spans: each ellipse as A x^2 + 2 B x y + C y^2 <= 1.
    ia0, ia1 = 1.0 / (a0 * a0), 1.0 / (a1 * a1)
    ib0, ib1 = 1.0 / (b0 * b0), 1.0 / (b1 * b1)
    bb0 = gcos[0] * gsin[0] * (ia0 - ib0)
    bb1 = gcos[1] * gsin[1] * (ia1 - ib1)
    cc0 = gsin[0] * gsin[0] * ia0 + gcos[0] * gcos[0] * ib0
    cc1 = gsin[1] * gsin[1] * ia1 + gcos[1] * gcos[1] * ib1
    det0, det1 = ia0 * ib0, ia1 * ib1
    mid0, mid1 = -bb0 / cc0, -bb1 / cc1
    off_r, off_c = 0.5 - r0, 0.5 - c0
    inf = np.inf
    jl = np.int64(0)
    jr = np.int64(0)
    for i in range(i0, i1):
        x = i + off_r
        x1 = x - dr
        disc0 = cc0 - det0 * (x * x)
        disc1 = cc1 - det1 * (x1 * x1)
        if disc0 < 0.0:
            lo0, hi0 = inf, -inf
        else:
            half0 = math.sqrt(disc0) / cc0
            m0 = x * mid0
            lo0, hi0 = m0 - half0, m0 + half0
        if disc1 < 0.0:
            lo1, hi1 = inf, -inf
        else:
            half1 = math.sqrt(disc1) / cc1
            m1 = x1 * mid1 + dc
            lo1, hi1 = m1 - half1, m1 + half1
        il, jl = _interp(x, qr, qc, left, inf, jl)
        ir, jr = _interp(x, qr, qc, right, -inf, jr)
        lo = _minimum(_minimum(lo0, lo1), il)
        hi = _maximum(_maximum(hi0, hi1), ir)
        for j in range(j0, j1):
            col = j + off_c
            if col >= lo and col <= hi:
                mask[i, j] = True
    return DONE
