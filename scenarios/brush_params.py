"""The brush model's constants (:class:`BrushParams`), the curves of
:mod:`acord_bench.scenarios.paint`'s module notes; importable from there too."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["BrushParams"]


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
