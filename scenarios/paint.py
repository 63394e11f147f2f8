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
the exact swept ellipse when the footprint kept its shape and the convex hull of the two
ellipses when it changed (:mod:`acord_bench.scenarios.raster`), so no speed leaves gaps.
Everything is deterministic; nothing here touches PyBullet.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from types import ModuleType

import numpy as np

from acord_bench.scenarios import raster as _raster
from acord_bench.scenarios.canvas import Canvas
from acord_bench.scenarios.contact import Contact
from acord_bench.scenarios.raster import (
    _array_trig,
    _hull_directions,
    same_ellipse,
    sweep_ellipse,
    sweep_hull,
)

__all__ = ["Brush", "BrushParams", "Canvas", "Contact"]


def _nearly_same(
    e0: tuple[float, float, float], e1: tuple[float, float, float], tol_px: float = 0.1
) -> bool:
    """Whether two footprints (a_px, b_px, angle) differ by less than ``tol_px`` anywhere."""
    if abs(e0[0] - e1[0]) > tol_px or abs(e0[1] - e1[1]) > tol_px:
        return False
    d = (e0[2] - e1[2]) % math.pi
    return min(d, math.pi - d) * max(e0[0], e1[0]) <= tol_px


@dataclass(frozen=True)
class BrushParams:
    """Constants of the brush model (SI units: metres, seconds, radians).

    Footprint (see the module docstring for the curves): ``width_touch``, ``width_max``,
    ``press_width`` shape the press-to-width curve; ``tuft_length``, ``belly_gain`` and
    ``belly_shift`` the pitch elongation and the shift of the patch away from the handle.

    Bristle drag. While in contact, friction from the paper acts on the tuft tip against the
    tip's motion; the tuft tip is a 2-D spring-damper in the paper plane (natural angular
    frequency ``omega`` on the easy side, damping ratio ``damping_ratio``), integrated
    semi-implicitly in substeps of at most ``max_substep``. The friction is scaled so that
    its equilibrium bend on the easy side is
    ``drag_max_frac * tuft_length * (1 - exp(-(p / press_drag)^2)) * tanh(|v| / speed_drag)``:
    it saturates at a fraction of the tuft length, grows with speed like smoothed Coulomb
    friction, and grows with press quadratically at first (at a touch only the bristle ends
    brush the paper and slide over it without loading the tuft; pressed in, the belly grips).

    Why anisotropic: a tuft that bends straight back along its path only moves the patch
    along the curve it follows, so it paints the same curve again (around a circle, the
    same circle turned in itself, and the bend averages to zero around a closed shape).
    A real tuft has a curl, a set from use and drying: its bristles bend easily towards one
    side and resist bending the other way. Here the component of the bend along ``curl_xy``
    meets the easy stiffness ``omega^2`` when positive and ``stiffness_ratio`` times it when
    negative (a bilinear spring, continuous in force); the component across ``curl_xy`` is
    always easy. The brush never yaws, so ``curl_xy`` is fixed in the world. Where the
    motion drags the tuft against its curl the bend is cut short along the curl but not
    across it, so it turns off the path, sideways; around a closed shape those sideways
    parts add up to a displacement of the whole painting towards ``curl_xy``: for a circle
    ``(1 - 1/stiffness_ratio) * 2 / (3 pi)`` of the easy-side bend, about 2.5 mm with the
    defaults at 8 mm of press and 4 cm/s. A rigid shift removes it, as with the persistent
    offset the paper observed. At a light touch, or with ``drag=False``, it is near zero.
    """

    width_touch: float = 1.0e-3
    width_max: float = 12.0e-3
    press_width: float = 5.0e-3
    tuft_length: float = 0.022
    belly_gain: float = 1.0
    belly_shift: float = 0.8
    drag: bool = True
    drag_max_frac: float = 0.7
    press_drag: float = 4.0e-3
    speed_drag: float = 0.01
    omega: float = 40.0
    damping_ratio: float = 1.0
    curl_xy: tuple[float, float] = (0.0, -1.0)
    stiffness_ratio: float = 4.0
    max_substep: float = 0.01

    def __post_init__(self) -> None:
        positive = (
            "width_touch",
            "width_max",
            "press_width",
            "tuft_length",
            "press_drag",
            "speed_drag",
            "omega",
            "max_substep",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"BrushParams.{name} must be positive, got {value}")
        for name in ("belly_gain", "belly_shift", "drag_max_frac", "damping_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"BrushParams.{name} must be non-negative, got {value}")
        if self.width_max < self.width_touch:
            raise ValueError("BrushParams.width_max must be at least width_touch")
        if not (math.isfinite(self.stiffness_ratio) and self.stiffness_ratio >= 1.0):
            raise ValueError(
                f"BrushParams.stiffness_ratio must be >= 1, got {self.stiffness_ratio}"
            )
        if len(self.curl_xy) != 2 or not math.hypot(*self.curl_xy) > 1e-12:
            raise ValueError(f"BrushParams.curl_xy must be a non-zero 2-vector, got {self.curl_xy}")

    def width(self, press: float) -> float:
        """Stroke width across the lean axis (m) at ``press`` (m); 0 when not pressed."""
        if press <= 0.0:
            return 0.0
        splay = 1.0 - math.exp(-press / self.press_width)
        return self.width_touch + (self.width_max - self.width_touch) * splay

    def press_from_width(self, width: float) -> float:
        """The press (m) whose stroke is ``width`` (m) wide: the inverse of :meth:`width`,
        what a person infers from the stroke they see. Widths outside the brush's range give
        the nearest end (0 at or below a touch, a 20-``press_width`` press near the widest)."""
        if width <= self.width_touch:
            return 0.0
        splay = (width - self.width_touch) / (self.width_max - self.width_touch)
        if splay >= 1.0 - math.exp(-20.0):
            return 20.0 * self.press_width
        return -self.press_width * math.log(1.0 - splay)

    def footprint(self, press: float, pitch: float) -> tuple[float, float, float]:
        """``(a, b, centre shift)`` in metres: semi-axis along the lean axis, semi-axis
        across it, and how far the centre moves opposite the lean direction."""
        if press <= 0.0:
            return 0.0, 0.0, 0.0
        splay = 1.0 - math.exp(-press / self.press_width)
        b = 0.5 * (self.width_touch + (self.width_max - self.width_touch) * splay)
        belly = self.belly_gain * self.tuft_length * abs(math.sin(pitch)) * splay
        return b + 0.5 * belly, b, self.belly_shift * 0.5 * belly

    def drag_bend(self, press: float, speed: float) -> float:
        """Equilibrium easy-side bend (m) of the tuft tip at ``press`` and tip ``speed``."""
        if press <= 0.0 or not self.drag:
            return 0.0
        grip = 1.0 - math.exp(-((press / self.press_drag) ** 2))
        return self.drag_max_frac * self.tuft_length * grip * math.tanh(speed / self.speed_drag)


class Brush:
    """Paints on a :class:`Canvas` from the brush-tip pose of each control step.

    State: the tuft's bend and bend rate, the last tip position (for the tip velocity) and
    the last patch laid (None after a lift, so a new touch starts a new stroke). Call
    :meth:`reset` at the start of an episode.

    Where numba is (:func:`.raster._kernels`), a step is one compiled call
    (:func:`.paint_kernels.brush_step`), the state in one array; else, and for what the
    compiled step hands back, the Python step below. The two give the same bits.
    """

    def __init__(self, params: BrushParams = BrushParams()) -> None:
        self.params: BrushParams = params
        cx, cy = self.params.curl_xy
        n = math.hypot(cx, cy)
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
        speed = math.hypot(vx, vy)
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
            mag = math.hypot(dc, dp)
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
        self.touch_values(tx, ty, height, pitch, lx, ly, dt, canvas)
        return self.last_contact()

    def touch_values(
        self,
        tx: float,
        ty: float,
        height: float,
        pitch: float,
        lx: float,
        ly: float,
        dt: float,
        canvas: Canvas,
    ) -> bool:
        """:meth:`step_values`, returning only whether the brush touches the paper (the env's
        step); :meth:`last_contact` makes the step's :class:`Contact` when asked."""
        kernels = _brush_kernels()
        if kernels is not None:
            global _TRIG
            if not len(_TRIG):
                _TRIG = _seeded_trig()
            directions, chains = _hull_arrays()
            status = kernels.brush_step(
                canvas.paint,
                self._buffer,
                _TRIG,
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
            )
            if status != kernels.PYTHON:
                self._contact = None  # it is in the output buffer
                if status == kernels.HULL:
                    o = self._out.tolist()
                    e0, e1 = (o[13], o[14], o[15]), (o[16], o[17], o[18])
                    sweep_hull(canvas.paint, o[9], o[10], o[11], o[12], e0, e1)
                    _TRIG = _learn_trig(_TRIG, e0[2], e1[2])
                return self._out[0] != 0.0
        self._contact = self._step_python(tx, ty, height, pitch, lx, ly, dt, canvas)
        return self._contact.in_contact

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
        lean = math.hypot(lx, ly)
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


def _seeded_trig() -> np.ndarray:
    table = np.zeros((0, 8))
    for g0 in (0.0, math.pi):
        for g1 in (0.0, math.pi):
            table = _learn_trig(table, g0, g1)
    return table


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
    return None if _raster._kernels() is None else _paint_kernels()


@cache
def _paint_kernels() -> ModuleType | None:
    try:
        from acord_bench.scenarios import paint_kernels
    except ImportError:
        return None
    return paint_kernels
