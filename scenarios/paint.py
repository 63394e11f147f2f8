"""The paint model: a canvas raster over the paper and a brush that deposits on it.

Frames. World ``x`` points away from the robot, ``y`` to the robot's left, the paper lies
flat. A :class:`Canvas` rasterises a rectangle of the paper as seen from above standing at
the robot: row 0 is the far edge (largest ``x``), column 0 the left edge (largest ``y``),
so ``row = (x_max - x) / res`` and ``col = (y_max - y) / res`` in continuous pixel
coordinates, pixel ``(i, j)`` having its centre at ``(i + 0.5, j + 0.5)``.

The brush (:class:`Brush`, constants in :class:`BrushParams`) turns the tip pose of each
control step into an elliptical contact patch and paints the region that patch swept since
the previous step:

* **height** sets the width: ``press = max(0, -height)``, and the stroke width rises from
  ``width_touch`` at a touch towards ``width_max`` as the tuft splays,
  ``w(p) = w_touch + (w_max - w_touch) (1 - exp(-p / press_width))`` (1.0 mm at a touch,
  about 3.0 / 4.6 / 8.0 / 10.5 mm at 1 / 2 / 5 / 10 mm of press with the defaults);
* **pitch** lays the belly of the tuft down on the paper away from the handle, so the
  footprint grows along the lean axis by ``belly = belly_gain * tuft_length * sin|pitch|
  * (1 - exp(-p / press_width))`` and its centre moves opposite ``lean_xy`` by
  ``belly_shift * belly / 2``; upright it is a disc;
* **bristle drag** (``BrushParams.drag``) moves the patch off the tip through a 2-D
  spring-damper on the tuft tip, see :class:`BrushParams` for why it is anisotropic.

Continuity: each step paints the region swept from the previous step's patch to this one,
the exact swept ellipse when the footprint kept its shape, else the convex hull of both
ellipses (:mod:`acord_bench.scenarios.raster`): no speed leaves gaps. Deterministic; no PyBullet.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from acord_bench.kernel_loader import load_kernels
from acord_bench.scenarios import raster as _raster
from acord_bench.scenarios.brush_params import BrushParams
from acord_bench.scenarios.canvas import Canvas
from acord_bench.scenarios.contact import Contact
from acord_bench.scenarios.raster import (
    _array_trig,
    _hull_directions,
    same_ellipse,
    sweep_ellipse,
    sweep_hull,
)
from acord_bench.stable_float import hypot

if TYPE_CHECKING:
    from acord_bench.scenarios.waypoints import WaypointTracker

__all__ = ["Brush", "BrushParams", "Canvas", "Contact"]


def _nearly_same(
    e0: tuple[float, float, float], e1: tuple[float, float, float], tol_px: float = 0.1
) -> bool:
    """Whether two footprints (a_px, b_px, angle) differ by less than ``tol_px`` anywhere."""
    if abs(e0[0] - e1[0]) > tol_px or abs(e0[1] - e1[1]) > tol_px:
        return False
    d = (e0[2] - e1[2]) % math.pi
    return min(d, math.pi - d) * max(e0[0], e1[0]) <= tol_px


#: :data:`.paint_kernels.FINISHED` (the compiled step did it all), without importing numba.
_FINISHED = 0

#: The compiled step's tracker arguments when it has no tracker to update: an empty table.
_NO_TRACKER = (np.zeros((4, 0)), np.zeros(0, dtype=bool), 0, 0.0, 0.0, 0.0)

#: The brush a Brush() has.
_DEFAULT_PARAMS = BrushParams()


class Brush:
    """Paints on a :class:`Canvas` from the brush-tip pose of each control step.

    State: the tuft's bend and bend rate, the last tip position (for the tip velocity) and
    the last patch laid (None after a lift, so a new touch starts a new stroke). Call
    :meth:`reset` at the start of an episode.

    Where numba is (:func:`.raster._kernels`), a step is one compiled call
    (:func:`.paint_kernels.brush_step_track`, with the waypoint tracker's update where the
    env hands it one), the state in one array; else, and for what the compiled step hands
    back, the Python step below. The two give the same bits.
    """

    def __init__(self, params: BrushParams = _DEFAULT_PARAMS) -> None:
        self.params: BrushParams = params
        cx, cy = self.params.curl_xy
        n = hypot(cx, cy)
        self._curl = (cx / n, cy / n)
        # The drag's constants, made once (the same expressions the step used to evaluate).
        self._k_soft = params.omega**2
        self._k_stiff = self._k_soft * params.stiffness_ratio
        self._damp = 2.0 * params.damping_ratio * params.omega
        self._limit = params.drag_max_frac * params.tuft_length
        # dt -> (substeps, substep, the implicit step's divisor on the soft and stiff side)
        self._substeps: dict[float, tuple[int, float, float, float]] = {}
        # One buffer for the compiled step: the state (13: bend and bend rate in the curl
        # frame, along curl_xy then across it; whether there is a last tip and where;
        # whether there is a last patch and its x, y, a, b, angle), the step's output (19)
        # and the constants (18), in paint_kernels' layout.
        constants = [
            params.width_touch,
            params.width_max,
            params.press_width,
            params.tuft_length,
            params.belly_gain,
            params.belly_shift,
            1.0 if params.drag else 0.0,
            params.drag_max_frac,
            params.press_drag,
            params.speed_drag,
            self._k_soft,
            self._k_stiff,
            self._limit,
            self._damp,
            params.max_substep,
            2.0,
            *self._curl,
        ]
        self._buffer = np.array([0.0] * (13 + 19) + constants)
        self._state = self._buffer[:13]
        self._out = self._buffer[13:32]
        self._contact: Contact | None = None  # the Python step's, else in _out
        self.reset()

    def reset(self) -> None:
        """Lift the brush: no previous patch, tuft straight and at rest."""
        self._state[:] = 0.0

    @property
    def drag_offset(self) -> np.ndarray:
        """Current bend of the tuft tip from the brush tip, world x-y (m)."""
        (ux, uy), (dc, dp) = self._curl, self._state[:2].tolist()
        return np.array((dc * ux - dp * uy, dc * uy + dp * ux))

    def _advance_drag(
        self, bend: list[float], vx: float, vy: float, press: float, dt: float
    ) -> list[float]:
        """The bend and bend rate ``bend`` (dc, dp, wc, wp) after a step at tip velocity
        (vx, vy) and ``press``."""
        prm = self.params
        if not prm.drag:
            return [0.0, 0.0, 0.0, 0.0]
        ux, uy = self._curl
        speed = hypot(vx, vy)
        k_soft, k_stiff, limit = self._k_soft, self._k_stiff, self._limit
        # Friction as an acceleration, scaled so the easy-side equilibrium is drag_bend.
        fc = fp = 0.0
        if press > 0.0 and speed > 0.0:
            acc = k_soft * prm.drag_bend(press, speed) / speed
            fc = -acc * (vx * ux + vy * uy)
            fp = -acc * (-vx * uy + vy * ux)
        steps = self._substeps.get(dt)
        if steps is None:
            n = max(1, math.ceil(dt / prm.max_substep - 1e-9))
            h = dt / n
            damp = self._damp
            steps = (n, h, 1.0 + h * damp + h * h * k_soft, 1.0 + h * damp + h * h * k_stiff)
            self._substeps[dt] = steps
        n, h, div_soft, div_stiff = steps
        dc, dp, wc, wp = bend
        for _ in range(n):
            soft = dc >= 0.0
            kc = k_soft if soft else k_stiff
            # Implicit in the spring and damper: stable for any stiffness and substep.
            wc = (wc + h * (fc - kc * dc)) / (div_soft if soft else div_stiff)
            wp = (wp + h * (fp - k_soft * dp)) / div_soft
            dc += h * wc
            dp += h * wp
            mag = hypot(dc, dp)
            if mag > limit:  # the bristles cannot bend further than this
                s = limit / mag
                dc, dp, wc, wp = dc * s, dp * s, wc * s, wp * s
        return [dc, dp, wc, wp]

    def step(
        self,
        tip_xy: np.ndarray | Sequence[float],
        height: float,
        pitch: float,
        lean_xy: np.ndarray | Sequence[float],
        dt: float,
        canvas: Canvas,
    ) -> Contact:
        """Advance one control step and paint what the patch swept since the last one.

        ``tip_xy`` the brush tip (m), ``height`` of the tip above the paper top (m; negative
        = pressed in), ``pitch`` (rad), ``lean_xy`` the horizontal direction the handle
        leans toward from the tip (any length; ignored when upright; a zero vector gives
        a round footprint), ``dt`` (s). The sign of ``pitch`` does not matter here:
        ``lean_xy`` says which way the handle leans.
        """
        return self.step_values(
            float(tip_xy[0]),
            float(tip_xy[1]),
            float(height),
            float(pitch),
            float(lean_xy[0]),
            float(lean_xy[1]),
            float(dt),
            canvas,
        )

    def step_values(
        self,
        tx: float,
        ty: float,
        height: float,
        pitch: float,
        lx: float,
        ly: float,
        dt: float,
        canvas: Canvas,
    ) -> Contact:
        """:meth:`step` for a caller whose numbers are Python floats already."""
        self.touch_and_look(tx, ty, height, pitch, lx, ly, dt, canvas)
        return self.last_contact()

    def touch_and_look(
        self,
        tx: float,
        ty: float,
        height: float,
        pitch: float,
        lx: float,
        ly: float,
        dt: float,
        canvas: Canvas,
        tracker: WaypointTracker | None = None,
    ) -> bool:
        """:meth:`step_values`, returning only whether the brush touches the paper
        (:meth:`last_contact` makes the step's :class:`Contact` when asked), and with
        ``tracker`` its
        :meth:`~.waypoints.WaypointTracker.update` for the tip at (tx, ty) too, in the same
        compiled call (:func:`.paint_kernels.brush_step_track`, the one compiled step; the
        env's step: the window a person sees is cut where it is read,
        :class:`.env_view.StepView`)."""
        kernels = _brush_kernels()
        if kernels is None:
            self._contact = self._step_python(tx, ty, height, pitch, lx, ly, dt, canvas)
            if tracker is not None:
                tracker.update(tx, ty)
            return self._contact.in_contact
        track = None if tracker is None else tracker.compiled_args()
        table, reached, at, tolerance, near, tolerance_sq = _NO_TRACKER if track is None else track
        directions, chains = _hull_arrays()
        status, touching, index, count = kernels.brush_step_track(
            canvas.paint,
            self._buffer,
            _trig(),
            directions,
            chains,
            tx,
            ty,
            height,
            pitch,
            lx,
            ly,
            dt,
            canvas.x_max,
            canvas.y_max,
            canvas.resolution,
            table,
            reached,
            at,
            tolerance,
            near,
            tolerance_sq,
        )
        if tracker is not None:
            if track is not None:
                tracker.updated(index, count)
            else:  # the tracker in Python
                tracker.update(tx, ty)
        if status == _FINISHED:  # the contact is in the output buffer
            self._contact = None
            return touching
        return self._finish(status, kernels, tx, ty, height, pitch, lx, ly, dt, canvas)

    def _finish(
        self,
        status: int,
        kernels: ModuleType,
        tx: float,
        ty: float,
        height: float,
        pitch: float,
        lx: float,
        ly: float,
        dt: float,
        canvas: Canvas,
    ) -> bool:
        """What the compiled step left, done: the Python step (``PYTHON``: nothing done
        yet), or the hull's stamp (``HULL``: the state is the step's); whether the brush
        touches."""
        global _TRIG
        if status == kernels.PYTHON:
            self._contact = self._step_python(tx, ty, height, pitch, lx, ly, dt, canvas)
            return self._contact.in_contact
        self._contact = None  # it is in the output buffer
        if status == kernels.HULL:
            o = self._out.tolist()
            e0, e1 = (o[13], o[14], o[15]), (o[16], o[17], o[18])
            sweep_hull(canvas.paint, o[9], o[10], o[11], o[12], e0, e1)
            _TRIG = _learn_trig(_TRIG, e0[2], e1[2])
        return self._out[0] != 0.0

    def last_contact(self) -> Contact:
        """The :class:`Contact` of the last step (call it after one, before the next)."""
        if self._contact is not None:
            return self._contact
        o = self._out.tolist()
        return Contact.of_floats(o[0] != 0.0, (o[1], o[2]), (o[3], o[4]), o[5], (o[6], o[7]), o[8])

    def _step_python(
        self,
        tx: float,
        ty: float,
        hgt: float,
        pit: float,
        lx: float,
        ly: float,
        dt: float,
        canvas: Canvas,
    ) -> Contact:
        if not all(map(math.isfinite, (tx, ty, lx, ly, hgt, pit, dt))):
            raise ValueError("Brush.step: tip_xy, height, pitch, lean_xy and dt must be finite")
        if dt <= 0.0:
            raise ValueError(f"Brush.step: dt must be positive, got {dt}")
        state = self._state.tolist()
        press = max(0.0, -hgt)
        if not state[4]:  # no last tip
            vx = vy = 0.0
        else:
            vx, vy = (tx - state[5]) / dt, (ty - state[6]) / dt
        state[4:7] = 1.0, tx, ty
        state[0:4] = self._advance_drag(state[0:4], vx, vy, press, dt)
        (ux, uy), (dc, dp) = self._curl, state[0:2]
        bx, by = dc * ux - dp * uy, dc * uy + dp * ux
        if press <= 0.0:
            state[7] = 0.0  # no last patch: a new touch starts a new stroke
            self._state[:] = state
            return Contact(False, (tx + bx, ty + by), (0.0, 0.0), 0.0, (bx, by), 0.0)

        a, b, shift = self.params.footprint(press, pit)
        lean = hypot(lx, ly)
        if lean > 1e-12 and a > b:
            ex, ey = lx / lean, ly / lean
        else:
            ex, ey, a, shift = 1.0, 0.0, b, 0.0
        angle = math.atan2(ey, ex)
        px, py = tx + bx - shift * ex, ty + by - shift * ey

        res = canvas.resolution
        r1, c1 = (canvas.x_max - px) / res, (canvas.y_max - py) / res
        # The world-to-pixel map is a half-turn (row = -x, col = -y), which leaves an
        # ellipse's axis angle unchanged modulo pi, so the world angle serves in pixels.
        cur = (a / res, b / res, angle)
        # The numbers are this method's own, finite and positive (a press makes b >= half
        # the touch width): the stamps' unchecked entry points.
        if not state[7]:  # no last patch
            sweep_ellipse(canvas.paint, r1, c1, r1, c1, *cur)
        else:
            prev = state[8:13]
            r0, c0 = (canvas.x_max - prev[0]) / res, (canvas.y_max - prev[1]) / res
            old = (prev[2] / res, prev[3] / res, prev[4])
            if same_ellipse(old, cur):
                sweep_ellipse(canvas.paint, r0, c0, r1, c1, *cur)
            elif _nearly_same(old, cur):
                # The footprint barely changed (a tracer's fine style corrections): sweep
                # the larger of the two, which differs from the exact hull by < 0.1 px and
                # costs a third as much.
                sweep_ellipse(
                    canvas.paint, r0, c0, r1, c1, max(old[0], cur[0]), max(old[1], cur[1]), cur[2]
                )
            else:
                sweep_hull(canvas.paint, r0, c0, r1, c1, old, cur)
        state[7:13] = 1.0, px, py, a, b, angle
        self._state[:] = state
        return Contact(True, (px, py), (a, b), angle, (bx, by), press)


#: numpy's array cosines and sines of the angle pairs the compiled hull has met (rows of
#: g0, its sign, g1, its sign, cos g0, cos g1, sin g0, sin g1), made on the first step with
#: the pairs of the env's angles (0 and pi: the handle leans along x).
_TRIG = np.zeros((0, 8))
_TRIG_ROWS = 16


def _trig() -> np.ndarray:
    """The table, with the env's angle pairs in it from the first step on."""
    global _TRIG
    if not len(_TRIG):
        for g0 in (0.0, math.pi):
            for g1 in (0.0, math.pi):
                _TRIG = _learn_trig(_TRIG, g0, g1)
    return _TRIG


def _learn_trig(table: np.ndarray, g0: float, g1: float) -> np.ndarray:
    """``table`` with the row of angles (g0, g1) added (as :func:`.raster.sweep_hull` takes
    them), unless it is there or the table is full."""
    s0, s1 = math.copysign(1.0, g0), math.copysign(1.0, g1)
    for row in table.tolist():
        if row[:4] == [g0, s0, g1, s1]:
            return table
    if len(table) >= _TRIG_ROWS:
        return table
    gcos, gsin = _array_trig(g0, g1)
    row = [g0, s0, g1, s1, float(gcos[0]), float(gcos[1]), float(gsin[0]), float(gsin[1])]
    return np.vstack([table, np.array([row])])


@cache
def _hull_arrays() -> tuple[np.ndarray, np.ndarray]:
    """:func:`.raster._hull_directions` as the compiled step takes it: the normals' rows and
    columns in one array, the right and left chains in another."""
    nr, nc, right, left = _hull_directions()
    return np.stack([nr, nc]), np.stack([right, left])


def _brush_kernels() -> ModuleType | None:
    """The compiled brush step (:mod:`.paint_kernels`) where the compiled stamps are in use
    (:func:`.raster._kernels`), else None."""
    if _raster._kernels() is None:
        return None
    return load_kernels("acord_bench.scenarios.paint_kernels")
