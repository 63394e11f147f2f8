"""What the consistency search (:func:`acord_bench.scoring.best_alignment`) keeps of a
template raster between paintings.

A sweep worker scores many paintings of the same few templates, and an episode aligns two
rasters onto its template (the painting for consistency, the stroke's centre line for the
centre-line error). Everything the search needs of the template alone is made once and kept
here: its pixels (``np.argwhere``'s order), their centroid and radius, and, for the compiled
search, the runs of its rotation at each angle searched
(:func:`acord_bench.scoring_kernels.mixed_runs`). What is kept is the same array the search
would compute afresh, so a kept template changes no bit of a score.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from types import ModuleType

import numpy as np
import numpy.typing as npt

__all__ = ["Runs", "Template", "template_of"]

BoolRaster = npt.NDArray[np.bool_]

IntArray = npt.NDArray[np.int64]
#: Row runs (row, lo, hi) and column runs (col, lo, hi) of :func:`acord_bench.scoring_kernels.
#: mixed_runs`.
Runs = tuple[IntArray, IntArray, IntArray, IntArray, IntArray, IntArray]
#: The runs of several angles end to end, with where each angle's row and column runs start.
Packed = tuple[tuple[IntArray, ...], tuple[IntArray, ...]]


class Template:
    """What the search needs of a template raster alone, kept for its next painting: its
    pixels, centroid and radius, and (compiled search) the runs of its rotation at every
    angle searched so far (:func:`acord_bench.scoring_kernels.mixed_runs`)."""

    def __init__(self, t: BoolRaster) -> None:
        # np.argwhere(t), in the same row-major order, at a fifteenth of its cost.
        #: the template pixels' flat indices (``row * W + col``), ascending
        self.flat = np.flatnonzero(t)
        rows, cols = np.divmod(self.flat, t.shape[1])
        self.points = np.stack((rows, cols), axis=1).astype(np.float64)
        self.center = self.points.mean(axis=0)
        self.radius = float(np.sqrt(((self.points - self.center) ** 2).sum(axis=1)).max())
        #: the pixels' bounding box, (top, left) and (bottom, right), inclusive
        self.low = (int(rows.min()), int(cols.min()))
        self.high = (int(rows.max()), int(cols.max()))
        d = self.points - self.center
        self._d = (np.ascontiguousarray(d[:, 0]), np.ascontiguousarray(d[:, 1]))
        for kept in (self.flat, self.points, self.center, *self._d):  # shared: kept
            kept.flags.writeable = False
        self._runs: dict[float, Runs] = {}
        self._packs: dict[tuple[float, ...], Packed] = {}

    def painted(self, p: BoolRaster) -> int:
        """How many template pixels the raster ``p`` (of the template's shape) has set:
        ``count_nonzero(p & t)``, read at the template's pixels alone."""
        return int(np.count_nonzero(p.reshape(-1)[self.flat]))

    def rotations(self, kernels: ModuleType) -> Callable[[float], Runs]:
        """``runs(angle)``: the template's runs rotated by ``angle`` degrees, made once."""
        d_row, d_col = self._d
        center_row, center_col = float(self.center[0]), float(self.center[1])
        kept = self._runs

        def runs(angle: float) -> Runs:
            found = kept.get(angle)
            if found is None:
                if len(kept) >= _ANGLES_KEPT:
                    kept.clear()
                a = math.radians(angle)
                found = kernels.mixed_runs(
                    d_row, d_col, center_row, center_col, math.cos(a), math.sin(a)
                )
                kept[angle] = found
            return found

        return runs

    def packed(self, kernels: ModuleType, angles: tuple[float, ...]) -> Packed:
        """The runs of every angle of ``angles`` end to end, as
        :func:`acord_bench.scoring_kernels.blocks_best` takes them: the six run arrays and
        where each angle's row runs and column runs start (one more entry, the end), made
        once per list of angles."""
        found = self._packs.get(angles)
        if found is None:
            if len(self._packs) >= _PACKS_KEPT:
                self._packs.clear()
            rotations = self.rotations(kernels)
            each = [rotations(angle) for angle in angles]
            runs = tuple(np.concatenate([r[k] for r in each]) for k in range(6))
            starts = tuple(
                np.cumsum([0] + [len(r[k]) for r in each], dtype=np.int64) for k in (0, 3)
            )
            for kept in (*runs, *starts):
                kept.flags.writeable = False
            found = self._packs[angles] = (runs, starts)
        return found


#: Templates by their raster (shape and set pixels): a worker scores the same few scenarios.
_TEMPLATES: dict[tuple[tuple[int, ...], bytes], Template] = {}
_TEMPLATES_KEPT = 8
#: Rotations kept per template: the default search's 13 grid and 120 fine angles, and more.
_ANGLES_KEPT = 512
#: Lists of angles packed per template: the grid's, and the fine angles round each grid angle.
_PACKS_KEPT = 64


def template_of(t: BoolRaster) -> Template:
    """The search's view of the template raster ``t``, made once per template (the last
    :data:`_TEMPLATES_KEPT` are kept)."""
    key = (t.shape, np.packbits(t).tobytes())
    found = _TEMPLATES.get(key)
    if found is None:
        while len(_TEMPLATES) >= _TEMPLATES_KEPT:
            del _TEMPLATES[next(iter(_TEMPLATES))]
        found = _TEMPLATES[key] = Template(t)
    return found
