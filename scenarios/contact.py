"""What the brush did in one control step (:class:`Contact`), as
:meth:`acord_bench.scenarios.paint.Brush.step` returns it; importable from
:mod:`acord_bench.scenarios.paint` too."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["Contact"]


class Contact:
    """What the brush did in one step (world metres and radians); read-only.

    ``patch_xy`` is the centre of the elliptical footprint, ``semi_axes`` its ``(a, b)``
    with ``a`` along ``angle`` (world angle of the major axis from +x towards +y),
    ``drag_offset`` the bend of the tuft tip from the brush tip. Out of contact the axes
    are zero and ``patch_xy`` is where the tuft tip hangs. ``patch_xy`` and ``drag_offset``
    are made as arrays when read (a new one each time); the brush makes one contact a step
    and the env reads only ``in_contact``.
    """

    __slots__ = ("_angle", "_drag", "_in_contact", "_patch", "_press", "_semi_axes")

    def __init__(
        self,
        in_contact: bool,
        patch_xy: Sequence[float] | np.ndarray,
        semi_axes: tuple[float, float],
        angle: float,
        drag_offset: Sequence[float] | np.ndarray,
        press: float = 0.0,
    ) -> None:
        self._in_contact = in_contact
        self._patch = (float(patch_xy[0]), float(patch_xy[1]))
        self._semi_axes = semi_axes
        self._angle = angle
        self._drag = (float(drag_offset[0]), float(drag_offset[1]))
        self._press = press

    @classmethod
    def of_floats(
        cls,
        in_contact: bool,
        patch_xy: tuple[float, float],
        semi_axes: tuple[float, float],
        angle: float,
        drag_offset: tuple[float, float],
        press: float,
    ) -> Contact:
        """A contact of numbers that are Python floats already (the brush's own, each step):
        the same object as the constructor makes, without its conversions."""
        contact = cls.__new__(cls)
        contact._in_contact, contact._patch, contact._semi_axes = in_contact, patch_xy, semi_axes
        contact._angle, contact._drag, contact._press = angle, drag_offset, press
        return contact

    @property
    def in_contact(self) -> bool:
        return self._in_contact

    @property
    def patch_xy(self) -> np.ndarray:
        return np.array(self._patch)

    @property
    def semi_axes(self) -> tuple[float, float]:
        return self._semi_axes

    @property
    def angle(self) -> float:
        return self._angle

    @property
    def drag_offset(self) -> np.ndarray:
        return np.array(self._drag)

    @property
    def press(self) -> float:
        return self._press

    def __repr__(self) -> str:
        return (
            f"Contact(in_contact={self._in_contact}, patch_xy={self._patch}, "
            f"semi_axes={self._semi_axes}, angle={self._angle}, drag_offset={self._drag}, "
            f"press={self._press})"
        )
