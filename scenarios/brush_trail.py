"""The brush positions a simulated user has watched, and their glance behind the brush.

:class:`BrushTrail` keeps the last positions (oldest first, as
:func:`.stroke_measure.sections_behind` reads them) and measures the stroke behind the brush
on a window of the canvas (:meth:`BrushTrail.measure`): :func:`~.stroke_measure.sections_behind`
then :func:`~.stroke_measure.measure_stroke`, to the bit. The positions are kept in a ring
with each segment's length, taken with Python's ``math.hypot`` as each position comes (the
lengths the walk would take; :attr:`BrushTrail.tips` reads the positions back), and where
numba is a glance runs compiled
(:func:`.stroke_kernels.trail_grid`; the headings' norms with Python's ``math.hypot``, as the
walk takes them; :func:`.stroke_kernels.read_trail`): three calls where the Python walk made a
few hundred operations.
"""

from __future__ import annotations

import math
from array import array

import numpy as np

from acord_bench.scenarios.stroke_measure import (
    _COS_TURN,
    HALF_SPAN,
    NEAREST,
    NOTHING_SEEN,
    SECTION_SKIP,
    SECTION_SPACING,
    SECTIONS,
    STILL_PATH,
    StrokeMeasure,
    _kernels,
    _measured,
    measure_stroke,
    sections_behind,
)

#: How far back (m) the walk of :func:`sections_behind` reaches with the default sections.
_REACH = max(SECTION_SKIP - SECTION_SPACING, SECTION_SKIP + SECTION_SPACING * SECTIONS, STILL_PATH)
#: A boolean raster's dtype (numpy's one instance: an ``is`` test where ``==`` costs more).
_BOOL = np.dtype(np.bool_)


class BrushTrail:
    """The brush positions a person has watched (the last ``memory``, oldest first in
    :attr:`tips`), and their glance at a window of the canvas behind the brush."""

    def __init__(self, memory: int) -> None:
        if memory < 2:
            raise ValueError(f"BrushTrail needs room for two positions at least, got {memory}")
        self.memory = memory
        self._kernels = _kernels()
        # the ring: per position x, y and the length of the segment to the one before it,
        # flat in a C array of doubles (an item costs what a list's does) that a numpy view
        # shares, so a glance hands the ring over as it is
        self._ring = array("d", bytes(24 * memory))
        self._ring_rows = np.frombuffer(self._ring, dtype=np.float64).reshape(memory, 3)
        self._head, self._count = -3, 0
        # positions not yet in the ring: they go in, in order, when the trail is read (a
        # glance's loop over a few costs a fraction of each step's own), or when there are
        # as many as the ring holds
        self.pending: list[tuple[float, float]] = []
        self._res = math.nan  # the last glance's resolution, and its half span and margin
        self._half, self._margin = 1, 0.0

    def __len__(self) -> int:
        return min(self._count + len(self.pending), self.memory)

    @property
    def tips(self) -> list[tuple[float, float]]:
        """The positions kept (the last :attr:`memory`), oldest first."""
        self.flush()
        ring, memory, n = self._ring, self.memory, len(self)
        newest = self._head // 3
        rows = [(newest - n + 1 + i) % memory for i in range(n)]
        return [(ring[3 * r], ring[3 * r + 1]) for r in rows]

    def append(self, tip: tuple[float, float]) -> None:
        """The brush is at ``tip`` (world x-y, m)."""
        pending = self.pending
        pending.append(tip)
        if len(pending) >= self.memory:
            self.flush()

    def flush(self) -> None:
        """Put the pending positions into the ring, in order, each with the length of its
        segment from the one before (Python's ``math.hypot``, as the walk measures it)."""
        pending = self.pending
        if not pending:
            return
        ring, last, count, end = self._ring, self._head, self._count, 3 * self.memory
        hypot = math.hypot
        for x, y in pending:
            h = last + 3
            if h == end:
                h = 0
            if count:
                ring[h + 2] = hypot(ring[last] - x, ring[last + 1] - y)
            ring[h], ring[h + 1] = x, y
            last = h
            count += 1
        self._head, self._count = last, count
        pending.clear()

    def measure(
        self,
        paint: np.ndarray,
        template: np.ndarray | None,
        x_max: float,
        y_max: float,
        resolution: float,
    ) -> StrokeMeasure:
        """:func:`measure_stroke` of the sections :func:`sections_behind` finds along
        :attr:`tips` (the default sections), on a canvas window's rasters."""
        k, res = self._kernels, float(resolution)
        if (
            k is None
            or not len(self)
            or not res > 0.0
            or paint.ndim != 2
            or (paint.dtype is not _BOOL and paint.dtype != np.bool_)
            or (
                template is not None
                and (
                    (template.dtype is not _BOOL and template.dtype != np.bool_)
                    or template.shape != paint.shape
                )
            )
        ):
            return measure_stroke(paint, template, x_max, y_max, res, *sections_behind(self.tips))
        if paint.size == 0:
            return NOTHING_SEEN
        self.flush()
        still, _, grid, heads = k.trail_grid(
            self._ring_rows,
            self._head // 3,
            self._count,
            SECTIONS,
            SECTION_SPACING,
            SECTION_SKIP,
            _REACH,
            STILL_PATH,
        )
        if res != self._res:  # as measure_stroke makes them
            self._res, self._half, self._margin = (
                res,
                max(1, int(round(HALF_SPAN / res))),
                3.0e-3 / res,
            )
        half, margin = self._half, self._margin
        red = paint if template is None else template
        if still:
            centres, normals = grid, heads
            return _measured(
                normals,
                res,
                template is not None,
                *k.read_sections(
                    paint,
                    red,
                    template is not None,
                    float(x_max),
                    float(y_max),
                    res,
                    centres,
                    normals,
                    half,
                    NEAREST,
                    margin,
                ),
            )
        hx, hy = heads.T.tolist()
        norms = np.array(list(map(math.hypot, hx, hy)))  # Python's hypot, as the walk's
        normals, *read = k.read_trail(
            grid,
            heads,
            norms,
            _COS_TURN,
            paint,
            red,
            template is not None,
            float(x_max),
            float(y_max),
            res,
            half,
            NEAREST,
            margin,
        )
        return _measured(normals, res, template is not None, *read)


__all__ = ["BrushTrail"]
