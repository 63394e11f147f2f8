"""The brush's whole control step compiled (numba): :meth:`.paint.Brush.step`'s bristle drag,
footprint and deposit in one call, where the Python step made some forty calls.

Every value is the Python step's to the bit: the same floating-point operations in the same
order (numba's default ``fastmath=False``: no fused multiply-add, no reassociation), the same
C library calls for ``exp``, ``sin``, ``cos``, ``tanh``, ``atan2``, ``sqrt`` and ``pow`` (the
power of two comes in as an argument, so that it is not folded into a product), and
:func:`py_hypot`, CPython's own algorithm for ``math.hypot`` (the C library's rounds
otherwise in about one case in two hundred). Python's ``max(a, b)`` and ``min(a, b)`` keep
their first argument on a tie, as written out here. The stamps are :mod:`.raster_kernels`'.

What the compiled step does not do it hands back, with nothing changed: inputs that are not
finite, a non-positive ``dt``, a hypotenuse of sub-normal numbers (:data:`PYTHON`), and a hull
whose ``np.cos`` and ``np.sin`` pair is not in the table it is given or whose polygon is not
monotone (:data:`HULL`: the state is updated and the caller stamps the hull with
:func:`.raster.sweep_hull`). ``tests/scenarios/test_paint_kernels.py`` holds the two steps
equal.

Importing this module imports numba; :mod:`.paint` does so only on the first brush step where
:func:`.raster._kernels` gives the compiled stamps.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)
from acord_bench.scenarios.raster_kernels import DONE, OUTSIDE, capsule, hull
from acord_bench.scenarios.waypoint_kernels import update

#: What :func:`brush_step` returns: the step is done; the caller must stamp the hull from
#: ``out`` (the state is the step's); the caller must run the Python step (nothing changed).
FINISHED, HULL, PYTHON = 0, 1, 2

#: The brush state array: bend along / across the curl, their rates, whether there is a
#: last tip and where, whether there is a last patch and its (x, y, a, b, angle).
STATE_SIZE = 13
#: The constants array: BrushParams' width_touch, width_max, press_width, tuft_length,
#: belly_gain, belly_shift, drag (1 or 0), drag_max_frac, press_drag, speed_drag; the brush's
#: soft and stiff spring, bend limit and damping; max_substep; 2.0; the unit curl (x, y).
CONSTANTS_SIZE = 18
#: The output array: in contact, patch x and y, a, b, angle, bend x and y, press, then the
#: hull's r0, c0, r1, c1, a0, b0, angle0, a1, b1, angle1 (rows and pixels).
OUT_SIZE = 19

_DBL_MIN = 2.2250738585072014e-308
_TINY = 4.0 * _DBL_MIN  # below it (and above 0) a hypotenuse goes back to Python
_SPLIT = 134217729.0  # 2 ** 27 + 1, Veltkamp's constant


@njit(cache=True, nogil=True)
def _square(x: float) -> tuple[float, float]:
    """x * x and its exact rounding error (Dekker's product with Veltkamp's split)."""
    z = x * x
    t = x * _SPLIT
    hi = t - (t - x)
    lo = x - hi
    return z, hi * hi - z + hi * lo + lo * hi + lo * lo


@njit(cache=True, nogil=True)
def py_hypot(x: float, y: float) -> float:
    """``math.hypot(x, y)`` for finite x and y whose larger magnitude is 0 or at least
    :data:`_TINY`: CPython's vector norm (lossless scaling, exact squares, compensated sum,
    a corrected square root)."""
    x, y = abs(x), abs(y)
    biggest = y if y > x else x
    if biggest == 0.0:
        return biggest
    _, e = math.frexp(biggest)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (x * scale, y * scale):
        hi, lo = _square(v)
        total = csum + hi
        frac2 += csum - total + hi
        csum = total
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _square(h)
    total = csum - hi
    frac2 += csum - total - hi
    csum = total
    frac1 -= lo
    rest = csum - 1.0 + (frac1 + frac2)
    h += rest / (2.0 * h)
    return h / scale


@njit(cache=True, nogil=True)
def _tiny(x: float, y: float) -> bool:
    """Whether :func:`py_hypot` cannot take (x, y) (both sub-normal or nearly, not both 0)."""
    x, y = abs(x), abs(y)
    biggest = y if y > x else x
    return 0.0 < biggest < _TINY


@njit(cache=True, nogil=True)
def _py_max(a: float, b: float) -> float:
    return b if b > a else a


@njit(cache=True, nogil=True)
def _py_min(a: float, b: float) -> float:
    return b if b < a else a


@njit(cache=True, nogil=True)
def _same(a0: float, b0: float, g0: float, a1: float, b1: float, g1: float) -> bool:
    """:func:`.raster.same_ellipse` with its default tolerance."""
    tol = 1e-9
    if abs(a0 - a1) > tol or abs(b0 - b1) > tol:
        return False
    if abs(a0 - b0) <= tol:
        return True
    d = (g0 - g1) % math.pi
    return _py_min(d, math.pi - d) <= tol


@njit(cache=True, nogil=True)
def _nearly(a0: float, b0: float, g0: float, a1: float, b1: float, g1: float) -> bool:
    """:func:`.paint._nearly_same` with its default tolerance."""
    tol = 0.1
    if abs(a0 - a1) > tol or abs(b0 - b1) > tol:
        return False
    d = (g0 - g1) % math.pi
    return _py_min(d, math.pi - d) * _py_max(a0, a1) <= tol


@njit(cache=True, nogil=True)
def _index_range(lo: float, hi: float, size: int) -> tuple[int, int]:
    start = math.ceil(lo - 0.5)
    stop = math.floor(hi - 0.5) + 1
    return (0 if start < 0 else start), (size if stop > size else stop)


@njit(cache=True, nogil=True)
def _sweep_box(
    shape: tuple[int, int],
    r0: float,
    c0: float,
    r1: float,
    c1: float,
    a: float,
    b: float,
    ang: float,
) -> tuple[int, int, int, int]:
    """:func:`.raster.sweep_ellipse`'s box of rows and columns (``i0 = -1``: go back to
    Python, a sub-normal hypotenuse)."""
    ca, sa = math.cos(ang), math.sin(ang)
    if _tiny(a * ca, b * sa) or _tiny(a * sa, b * ca):
        return -1, 0, 0, 0
    er, ec = py_hypot(a * ca, b * sa), py_hypot(a * sa, b * ca)
    i0, i1 = _index_range(_py_min(r0, r1) - er, _py_max(r0, r1) + er, shape[0])
    j0, j1 = _index_range(_py_min(c0, c1) - ec, _py_max(c0, c1) + ec, shape[1])
    return i0, i1, j0, j1


@njit(cache=True, nogil=True)
def _sweep(
    mask: np.ndarray,
    box: tuple[int, int, int, int],
    r0: float,
    c0: float,
    r1: float,
    c1: float,
    a: float,
    b: float,
    ang: float,
) -> None:
    """:func:`.raster.sweep_ellipse` with the compiled capsule in ``box``
    (:func:`_sweep_box`'s)."""
    i0, i1, j0, j1 = box
    if i0 >= i1 or j0 >= j1:
        return
    ca, sa = math.cos(ang), math.sin(ang)
    dr, dc = r1 - r0, c1 - c0
    su, sv = (dr * ca + dc * sa) / a, (-dr * sa + dc * ca) / b
    seg2 = su * su + sv * sv
    segment = seg2 > 1e-18
    capsule(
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


@njit(cache=True, nogil=True)
def _trig_row(trig: np.ndarray, g0: float, g1: float) -> int:
    """The row of ``trig`` (g0, sign of g0, g1, sign of g1, cos g0, cos g1, sin g0, sin g1:
    numpy's array cosines and sines) for this pair of angles, -1 if none."""
    s0, s1 = math.copysign(1.0, g0), math.copysign(1.0, g1)
    for k in range(trig.shape[0]):
        if trig[k, 0] == g0 and trig[k, 1] == s0 and trig[k, 2] == g1 and trig[k, 3] == s1:
            return k
    return -1


@njit(cache=True, nogil=True)
def brush_step(
    paint: np.ndarray,
    buffer: np.ndarray,
    trig: np.ndarray,
    directions: np.ndarray,
    chains: np.ndarray,
    tx: float,
    ty: float,
    height: float,
    pitch: float,
    lx: float,
    ly: float,
    dt: float,
    x_max: float,
    y_max: float,
    res: float,
) -> int:
    """One :meth:`.paint.Brush.step` on ``paint`` (the canvas raster, its far-left corner at
    (``x_max``, ``y_max``), ``res`` m per pixel). ``buffer`` is the brush's state
    (:data:`STATE_SIZE`, updated in place unless the step goes back to Python), then the
    contact's output (:data:`OUT_SIZE`), then the constants (:data:`CONSTANTS_SIZE`);
    ``trig`` the known array cosines of angle pairs, ``directions`` the hull's normals (rows
    and columns), ``chains`` its right and left chains. Returns :data:`FINISHED`,
    :data:`HULL` or :data:`PYTHON` (nothing changed)."""
    state = buffer[:STATE_SIZE]
    out = buffer[STATE_SIZE : STATE_SIZE + OUT_SIZE]
    constants = buffer[STATE_SIZE + OUT_SIZE :]
    nr, nc, right, left = directions[0], directions[1], chains[0], chains[1]
    if not (
        math.isfinite(tx)
        and math.isfinite(ty)
        and math.isfinite(lx)
        and math.isfinite(ly)
        and math.isfinite(height)
        and math.isfinite(pitch)
        and math.isfinite(dt)
        and dt > 0.0
    ):
        return PYTHON
    press = -height if -height > 0.0 else 0.0  # max(0.0, -height)
    if state[4] != 0.0:
        vx, vy = (tx - state[5]) / dt, (ty - state[6]) / dt
    else:
        vx = vy = 0.0
    if _tiny(vx, vy) or _tiny(lx, ly):
        return PYTHON
    k_soft, k_stiff, limit = constants[10], constants[11], constants[12]
    ux, uy, two = constants[16], constants[17], constants[15]
    # Brush._advance_drag
    dc, dp, wc, wp = state[0], state[1], state[2], state[3]
    if constants[6] == 0.0:
        dc = dp = wc = wp = 0.0
    else:
        speed = py_hypot(vx, vy)
        fc = fp = 0.0
        if press > 0.0 and speed > 0.0:
            # BrushParams.drag_bend
            grip = 1.0 - math.exp(-math.pow(press / constants[8], two))
            bend = constants[7] * constants[3] * grip * math.tanh(speed / constants[9])
            acc = k_soft * bend / speed
            fc = -acc * (vx * ux + vy * uy)
            fp = -acc * (-vx * uy + vy * ux)
        n = max(1, math.ceil(dt / constants[14] - 1e-9))
        h = dt / n
        damp = constants[13]
        div_soft = 1.0 + h * damp + h * h * k_soft
        div_stiff = 1.0 + h * damp + h * h * k_stiff
        for _ in range(n):
            soft = dc >= 0.0
            kc = k_soft if soft else k_stiff
            wc = (wc + h * (fc - kc * dc)) / (div_soft if soft else div_stiff)
            wp = (wp + h * (fp - k_soft * dp)) / div_soft
            dc += h * wc
            dp += h * wp
            if _tiny(dc, dp):
                if limit < 2.0 * _TINY:
                    return PYTHON
                continue  # the bend is far inside the limit
            mag = py_hypot(dc, dp)
            if mag > limit:  # the bristles cannot bend further than this
                s = limit / mag
                dc, dp, wc, wp = dc * s, dp * s, wc * s, wp * s
    bx, by = dc * ux - dp * uy, dc * uy + dp * ux
    if press <= 0.0:
        out[0], out[1], out[2], out[3], out[4], out[5] = 0.0, tx + bx, ty + by, 0.0, 0.0, 0.0
        out[6], out[7], out[8] = bx, by, 0.0
        state[0], state[1], state[2], state[3] = dc, dp, wc, wp
        state[4], state[5], state[6], state[7] = 1.0, tx, ty, 0.0
        return FINISHED
    # BrushParams.footprint
    splay = 1.0 - math.exp(-press / constants[2])
    width_touch = constants[0]
    b = 0.5 * (width_touch + (constants[1] - width_touch) * splay)
    belly = constants[4] * constants[3] * abs(math.sin(pitch)) * splay
    a, shift = b + 0.5 * belly, constants[5] * 0.5 * belly
    lean = py_hypot(lx, ly)
    if lean > 1e-12 and a > b:
        ex, ey = lx / lean, ly / lean
    else:
        ex, ey, a, shift = 1.0, 0.0, b, 0.0
    angle = math.atan2(ey, ex)
    px, py = tx + bx - shift * ex, ty + by - shift * ey
    r1, c1 = (x_max - px) / res, (y_max - py) / res
    a1, b1 = a / res, b / res
    # The stamp: exactly as Brush.step chooses it.
    status = FINISHED
    if state[7] == 0.0:
        box = _sweep_box(paint.shape, r1, c1, r1, c1, a1, b1, angle)
        if box[0] < 0:
            return PYTHON
        _sweep(paint, box, r1, c1, r1, c1, a1, b1, angle)
    else:
        r0, c0 = (x_max - state[8]) / res, (y_max - state[9]) / res
        a0, b0, g0 = state[10] / res, state[11] / res, state[12]
        ellipse = True
        a_s, b_s = a1, b1
        if not _same(a0, b0, g0, a1, b1, angle):
            # Barely changed (a tracer's fine corrections): the larger of the two.
            ellipse = _nearly(a0, b0, g0, a1, b1, angle)
            a_s, b_s = _py_max(a0, a1), _py_max(b0, b1)
        if ellipse:
            box = _sweep_box(paint.shape, r0, c0, r1, c1, a_s, b_s, angle)
            if box[0] < 0:
                return PYTHON
            _sweep(paint, box, r0, c0, r1, c1, a_s, b_s, angle)
        else:
            row = _trig_row(trig, g0, angle)
            done = -1
            if row >= 0:
                done = hull(
                    paint,
                    r0,
                    c0,
                    r1 - r0,
                    c1 - c0,
                    a0,
                    b0,
                    a1,
                    b1,
                    math.cos(g0),
                    math.sin(g0),
                    math.cos(angle),
                    math.sin(angle),
                    nr,
                    nc,
                    right,
                    left,
                    trig[row, 4:6],
                    trig[row, 6:8],
                    two,
                )
            if done != DONE and done != OUTSIDE:
                # numpy's cosines unknown, or a chain the compiled hull hands back
                status = HULL
                out[9], out[10], out[11], out[12] = r0, c0, r1, c1
                out[13], out[14], out[15], out[16], out[17], out[18] = a0, b0, g0, a1, b1, angle
    out[0], out[1], out[2], out[3], out[4], out[5] = 1.0, px, py, a, b, angle
    out[6], out[7], out[8] = bx, by, press
    state[0], state[1], state[2], state[3] = dc, dp, wc, wp
    state[4], state[5], state[6] = 1.0, tx, ty
    state[7], state[8], state[9], state[10], state[11], state[12] = 1.0, px, py, a, b, angle
    return status


@njit(cache=True, nogil=True)
def brush_step_track(
    paint: np.ndarray,
    buffer: np.ndarray,
    trig: np.ndarray,
    directions: np.ndarray,
    chains: np.ndarray,
    tx: float,
    ty: float,
    height: float,
    pitch: float,
    lx: float,
    ly: float,
    dt: float,
    x_max: float,
    y_max: float,
    res: float,
    table: np.ndarray,
    reached: np.ndarray,
    index: int,
    tolerance: float,
    near: float,
    tolerance_sq: float,
) -> tuple[int, bool, int, int]:
    """:func:`brush_step`, then, either way, :func:`.waypoint_kernels.update` of the waypoint
    tracker (``table`` to ``tolerance_sq``; an empty table: none) for the tip at (tx, ty):
    the step's status, whether the brush touches the paper (False where the step did not
    finish), and the tracker's new index and count. :meth:`.paint.Brush`'s one compiled call
    (the window a person sees is cut where someone reads it: :class:`.env_view.StepView`)."""
    status = brush_step(
        paint,
        buffer,
        trig,
        directions,
        chains,
        tx,
        ty,
        height,
        pitch,
        lx,
        ly,
        dt,
        x_max,
        y_max,
        res,
    )
    index, count = update(table, reached, index, tx, ty, tolerance, near, tolerance_sq)
    return status, status == FINISHED and buffer[STATE_SIZE] != 0.0, index, count
