"""The brush positions a simulated user has watched, and their glance behind the brush.

:class:`BrushTrail` keeps the last positions (oldest first, as
:func:`.stroke_measure.sections_behind` reads them) and measures the stroke behind the brush
on a window of the canvas (:meth:`BrushTrail.measure`): :func:`~.stroke_measure.sections_behind`
then :func:`~.stroke_measure.measure_stroke`, to the bit. The positions are kept in a ring
with each segment's length, taken with CPython 3.11's ``math.hypot`` as each position comes
(:func:`.stable_float.hypot`, on every Python: the lengths the walk would take;
:attr:`BrushTrail.tips` reads the positions back), and where numba is a glance runs compiled
(:func:`.stroke_kernels.trail_grid`; the headings' norms with that ``hypot``, as the
walk takes them; :func:`.stroke_kernels.read_trail`): three calls where the Python walk made a
few hundred operations. Where the compiled twin of that ``hypot``
(:func:`.stroke_kernels.py_hypot`, CPython 3.10's and 3.11's algorithm) gives its bits
(:func:`hypot_twin_holds`), the glance is one call
(:func:`.stroke_kernels.glance_ring`): the positions put into the ring, their lengths and the
headings' norms by the twin, the walk and the reading.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Callable
from functools import cache
from typing import Any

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
    _mean_offset,
    _measure,
    _measured,
    measure_stroke,
    sections_behind,
)
from acord_bench.stable_float import hypot as stable_hypot

#: How far back (m) the walk of :func:`sections_behind` reaches with the default sections.
_REACH = max(SECTION_SKIP - SECTION_SPACING, SECTION_SKIP + SECTION_SPACING * SECTIONS, STILL_PATH)
#: A boolean raster's dtype (numpy's one instance: an ``is`` test where ``==`` costs more).
_BOOL = np.dtype(np.bool_)
#: Where the two known algorithms of ``math.hypot`` differ (CPython 3.11's and 3.12's).
_HYPOT_TELLS = ((-0.1284, -0.0535), (0.1284, 0.0535))


@cache
def hypot_twin_holds() -> bool:
    """Whether :func:`.stroke_kernels.py_hypot` gives :func:`.stable_float.hypot`'s bits
    (CPython 3.11's ``math.hypot``, on every Python), on
    pairs where the known algorithms differ and 4,000 seeded pairs of every scale (checked
    once a process, on the first trail made where numba is)."""
    k = _kernels()
    if k is None:
        return False
    rng = np.random.default_rng(3_11)
    x = rng.standard_normal(4000) * np.exp2(rng.integers(-1070, 1000, 4000))
    y = rng.standard_normal(4000) * np.exp2(rng.integers(-1070, 1000, 4000))
    y[:1000] = x[:1000] * (1.0 + 1e-3 * rng.standard_normal(1000))  # near-equal legs
    tells = np.array(_HYPOT_TELLS)
    x, y = np.concatenate([tells[:, 0], x]), np.concatenate([tells[:, 1], y])
    want = np.array(list(map(stable_hypot, x.tolist(), y.tolist())))
    return bool(np.array_equal(k.py_hypots(x, y).view(np.uint64), want.view(np.uint64)))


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
        # positions not yet in the ring (x, y each, in a C array a numpy view shares): they
        # go in, in order, when the trail is read (a glance's loop over a few costs a
        # fraction of each step's own), or when there are as many as the ring holds
        self._pending = array("d", bytes(16 * memory))
        self._pending_rows = np.frombuffer(self._pending, dtype=np.float64).reshape(memory, 2)
        self._n_pending = 0
        self.fused = self._kernels is not None and hypot_twin_holds()  # one call a glance
        self._res = math.nan  # the last glance's resolution, and its half span and margin
        self._half, self._margin = 1, 0.0
        # what a glance read into (:meth:`read_into`): the sections' normals, the rows laid
        # in full and their bare samples' offsets (its width made at each resolution)
        self._normals = np.zeros((SECTIONS, 2))
        self._rows = np.zeros(NEAREST, dtype=np.int64)
        self._offsets = np.zeros((NEAREST, 3))

    def clear(self) -> None:
        """Forget every position, in place: the trail as :class:`BrushTrail` makes it (its
        arrays zeroed, no glance's resolution kept), for a new episode."""
        self._ring_rows.fill(0.0)
        self._pending_rows.fill(0.0)
        self._head, self._count, self._n_pending = -3, 0, 0
        self._res, self._half, self._margin = math.nan, 1, 0.0
        self._normals.fill(0.0)
        self._rows.fill(0)
        if self._offsets.shape == (NEAREST, 3):
            self._offsets.fill(0.0)
        else:  # (a glance's resolution made it anew: remade at the next one's)
            self._offsets = np.zeros((NEAREST, 3))

    def __len__(self) -> int:
        return min(self._count + self._n_pending, self.memory)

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
        n = self._n_pending
        if n == self.memory:
            self.flush()
            n = 0
        pending = self._pending
        pending[2 * n], pending[2 * n + 1] = tip
        self._n_pending = n + 1

    def flush(self) -> None:
        """Put the pending positions into the ring, in order, each with the length of its
        segment from the one before (3.11's ``math.hypot``, as the walk measures it)."""
        n = self._n_pending
        if not n:
            return
        ring, last, count, end = self._ring, self._head, self._count, 3 * self.memory
        hypot, pending = stable_hypot, self._pending
        for i in range(0, 2 * n, 2):
            x, y = pending[i], pending[i + 1]
            h = last + 3
            if h == end:
                h = 0
            if count:
                ring[h + 2] = hypot(ring[last] - x, ring[last + 1] - y)
            ring[h], ring[h + 1] = x, y
            last = h
            count += 1
        self._head, self._count = last, count
        self._n_pending = 0

    def _compiles(self, paint: np.ndarray, template: np.ndarray | None, res: float) -> bool:
        """Whether the compiled reader reads these rasters (boolean, the red line's on the
        paint's grid) at this resolution."""
        return not (
            not res > 0.0
            or paint.ndim != 2
            or (paint.dtype is not _BOOL and paint.dtype != np.bool_)
            or (
                template is not None
                and (
                    (template.dtype is not _BOOL and template.dtype != np.bool_)
                    or template.shape != paint.shape
                )
            )
        )

    def _spans(self, res: float) -> tuple[int, float]:
        """A section's half span (pixels) and the red line's margin (pixels) at ``res``, as
        :func:`measure_stroke` makes them (kept from the last glance's resolution)."""
        if res != self._res:
            self._res, self._half, self._margin = (
                res,
                max(1, int(round(HALF_SPAN / res))),
                3.0e-3 / res,
            )
            self._offsets = np.zeros((NEAREST, 2 * self._half + 1))
        return self._half, self._margin

    def _read(
        self,
        reader: Callable[..., tuple[Any, ...]],
        paint: np.ndarray,
        template: np.ndarray | None,
        x_max: float,
        y_max: float,
        res: float,
        extra: tuple[Any, ...],
        into: bool,
    ) -> list[Any] | None:
        """The one compiled call of :meth:`read_with` and :meth:`read_into` (``into``: the
        trail's arrays after ``extra``): what ``reader`` returns after the ring's head and
        count, which it takes; None off the one-call path."""
        if not self.fused or not len(self) or not self._compiles(paint, template, res):
            return None
        if paint.size == 0:
            return None
        half, margin = self._spans(res)  # (a new resolution: the offsets' rows made anew)
        if into:
            extra = (*extra, self._normals, self._rows, self._offsets)
        head, self._count, *read = reader(
            self._ring_rows,
            self._head // 3,
            self._count,
            self._pending_rows,
            self._n_pending,
            SECTIONS,
            SECTION_SPACING,
            SECTION_SKIP,
            _REACH,
            STILL_PATH,
            _COS_TURN,
            paint,
            paint if template is None else template,
            template is not None,
            float(x_max),
            float(y_max),
            res,
            half,
            NEAREST,
            margin,
            *extra,
        )
        self._head, self._n_pending = 3 * head, 0
        return read

    def read_with(
        self,
        reader: Callable[..., tuple[Any, ...]],
        paint: np.ndarray,
        template: np.ndarray | None,
        x_max: float,
        y_max: float,
        resolution: float,
        *extra: Any,
    ) -> tuple[StrokeMeasure, tuple[Any, ...]] | None:
        """The glance in one compiled call, :func:`.stroke_kernels.glance_ring` or a reader
        that runs it first and takes ``extra`` after its arguments: the measure and what
        else ``reader`` returns; None off the one-call path (no compiled hypot twin, nothing
        kept, rasters the compiled reader does not read, an empty window)."""
        res = float(resolution)
        read = self._read(reader, paint, template, x_max, y_max, res, extra, False)
        if read is None:
            return None
        normals, *rest = read
        return _measured(normals, res, template is not None, *rest[:7]), tuple(rest[7:])

    def read_into(
        self,
        reader: Callable[..., tuple[Any, ...]],
        paint: np.ndarray,
        template: np.ndarray | None,
        x_max: float,
        y_max: float,
        resolution: float,
        *extra: Any,
    ) -> tuple[StrokeMeasure, tuple[Any, ...]] | None:
        """:meth:`read_with` of a reader that writes the glance's arrays into the trail's
        own (:func:`.eye_kernels.glance_read`, ``extra`` then the arrays after
        :func:`.stroke_kernels.glance_ring`'s arguments) and returns scalars only: the same
        measure, and what else ``reader`` returns; None off the one-call path."""
        res = float(resolution)
        out = self._read(reader, paint, template, x_max, y_max, res, extra, True)
        if out is None:
            return None
        return self._read_out(out, res, template is not None)

    def read_around(
        self,
        reader: Callable[..., tuple[Any, ...]],
        paint: np.ndarray,
        template: np.ndarray,
        x_max: float,
        y_max: float,
        resolution: float,
        tip: tuple[float, float],
        radius: float,
        *extra: Any,
    ) -> tuple[StrokeMeasure, tuple[Any, ...]] | None:
        """:meth:`read_into` of the window of radius ``radius`` round ``tip`` that
        :class:`.env_view.StepView` cuts of the canvas's rasters ``paint`` and ``template``
        (its far-left corner at (``x_max``, ``y_max``)), read in place by a reader that cuts
        no copies (:func:`.eye_kernels.glance_read_around`): the same measure, and what else
        ``reader`` returns; None off the one-call path or where the window is empty (the
        trail then as it was)."""
        res = float(resolution)
        if not self.fused or not len(self) or not self._compiles(paint, template, res):
            return None
        if paint.size == 0:
            return None
        half, margin = self._spans(res)  # (a new resolution: the offsets' rows made anew)
        head, count, *out = reader(
            self._ring_rows,
            self._head // 3,
            self._count,
            self._pending_rows,
            self._n_pending,
            SECTIONS,
            SECTION_SPACING,
            SECTION_SKIP,
            _REACH,
            STILL_PATH,
            _COS_TURN,
            paint,
            template,
            float(x_max),
            float(y_max),
            res,
            float(tip[0]),
            float(tip[1]),
            radius,
            half,
            NEAREST,
            margin,
            *extra,
            self._normals,
            self._rows,
            self._offsets,
        )
        if out[0] < 0:  # an empty window: nothing read, nothing changed
            return None
        self._head, self._count, self._n_pending = 3 * head, count, 0
        return self._read_out(out, res, True)

    def _read_out(
        self, out: list[Any], res: float, with_template: bool
    ) -> tuple[StrokeMeasure, tuple[Any, ...]]:
        """The measure of what a reader into the trail's arrays returned after the ring's
        head and count (:meth:`read_into`), and the rest it returned."""
        found, n_laid, laid_sum, total, n_bare, line_seen, h0, h1, *read = out
        normals, rows, offsets = self._normals, self._rows, self._offsets
        if found == 0:
            return NOTHING_SEEN, tuple(read)
        # stroke_measure._measured, on what the reader wrote
        width, heading = laid_sum / n_laid * res, (h0, h1)
        if not with_template or total == 0:
            return _measure(width, found, 0, 0.0, (0.0, 0.0), heading), tuple(read)
        gap = (0.0, 0.0)
        if n_bare:
            gap = _mean_offset(offsets[:n_laid], rows[:n_laid], normals, res, n_bare)
        return _measure(width, found, line_seen, n_bare / total, gap, heading), tuple(read)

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
        if k is None or not len(self) or not self._compiles(paint, template, res):
            return measure_stroke(paint, template, x_max, y_max, res, *sections_behind(self.tips))
        if paint.size == 0:
            return NOTHING_SEEN
        if self.fused:  # the whole glance in one call (the ring's lengths by the twin)
            read = self.read_with(k.glance_ring, paint, template, x_max, y_max, res)
            assert read is not None  # on the compiled path, as checked
            return read[0]
        half, margin = self._spans(res)
        red = paint if template is None else template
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
        norms = np.array(list(map(stable_hypot, hx, hy)))  # 3.11's hypot, as the walk's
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


__all__ = ["BrushTrail", "hypot_twin_holds"]
