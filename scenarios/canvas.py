"""The paint raster over the paper (:class:`Canvas`), in the frames of
:mod:`acord_bench.scenarios.paint` (importable from there too): row 0 is the far edge
(largest ``x``), column 0 the left edge (largest ``y``), ``row = (x_max - x) / res`` and
``col = (y_max - y) / res`` in continuous pixel coordinates, pixel ``(i, j)`` having its
centre at ``(i + 0.5, j + 0.5)``."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["Canvas"]


class Canvas:
    """A boolean paint raster over an axis-aligned rectangle of the paper.

    ``size_m`` is ``(x extent, y extent)``; the raster has ``H = round(size_x / res)`` rows
    and ``W = round(size_y / res)`` columns and is centred on ``center_xy`` (so its exact
    extent is ``H * res`` by ``W * res``; use :attr:`x_max` and :attr:`y_max`).
    """

    def __init__(
        self,
        center_xy: Sequence[float] = (0.55, 0.0),
        size_m: Sequence[float] = (0.26, 0.26),
        resolution: float = 0.0005,
    ) -> None:
        cx, cy = (float(v) for v in center_xy)
        sx, sy = (float(v) for v in size_m)
        res = float(resolution)
        if not all(map(math.isfinite, (cx, cy, sx, sy, res))):
            raise ValueError("Canvas: center_xy, size_m and resolution must be finite")
        if res <= 0.0:
            raise ValueError(f"Canvas: resolution must be positive, got {res}")
        h, w = round(sx / res), round(sy / res)
        if h < 1 or w < 1:
            raise ValueError(f"Canvas: size_m {tuple(size_m)} is under one pixel of {res} m")
        self.center_xy: tuple[float, float] = (cx, cy)
        self.size_m: tuple[float, float] = (sx, sy)
        self.resolution: float = res
        self.shape: tuple[int, int] = (h, w)
        self.x_max: float = cx + 0.5 * h * res
        self.y_max: float = cy + 0.5 * w * res
        self.x_min: float = self.x_max - h * res
        self.y_min: float = self.y_max - w * res
        self.paint: np.ndarray = np.zeros(self.shape, dtype=bool)

    def world_to_pixel(self, xy: np.ndarray | Sequence[float]) -> np.ndarray:
        """World ``(..., 2)`` x-y in metres to continuous ``(..., 2)`` (row, col)."""
        p = np.asarray(xy, dtype=float)
        return np.stack(
            [
                (self.x_max - p[..., 0]) / self.resolution,
                (self.y_max - p[..., 1]) / self.resolution,
            ],
            axis=-1,
        )

    def pixel_to_world(self, rc: np.ndarray | Sequence[float]) -> np.ndarray:
        """Continuous ``(..., 2)`` (row, col) to world x-y; pixel centres are at ``idx + 0.5``."""
        q = np.asarray(rc, dtype=float)
        return np.stack(
            [self.x_max - q[..., 0] * self.resolution, self.y_max - q[..., 1] * self.resolution],
            axis=-1,
        )

    def pixel_centers_world(self) -> tuple[np.ndarray, np.ndarray]:
        """World x of every row's centre (H,) and world y of every column's centre (W,)."""
        res = self.resolution
        xs = self.x_max - (np.arange(self.shape[0]) + 0.5) * res
        ys = self.y_max - (np.arange(self.shape[1]) + 0.5) * res
        return xs, ys

    def contains(self, xy: np.ndarray | Sequence[float]) -> np.ndarray:
        """Whether world points ``(..., 2)`` lie on the canvas."""
        p = np.asarray(xy, dtype=float)
        return (
            (p[..., 0] >= self.x_min)
            & (p[..., 0] <= self.x_max)
            & (p[..., 1] >= self.y_min)
            & (p[..., 1] <= self.y_max)
        )

    @property
    def painted_area_m2(self) -> float:
        return float(np.count_nonzero(self.paint)) * self.resolution**2

    def clear(self) -> None:
        self.paint[...] = False

    def snapshot(self) -> np.ndarray:
        """A copy of the paint raster (see :meth:`restore`)."""
        return self.paint.copy()

    def restore(self, paint: np.ndarray) -> None:
        """Put back a raster taken with :meth:`snapshot`."""
        if paint.shape != self.shape:
            raise ValueError(f"Canvas.restore: raster shape {paint.shape} != {self.shape}")
        self.paint[...] = paint

    def copy(self) -> Canvas:
        """An independent canvas with the same geometry and a copy of the paint."""
        other = Canvas(self.center_xy, self.size_m, self.resolution)
        other.paint[...] = self.paint
        return other

    def __repr__(self) -> str:
        return (
            f"Canvas(center_xy={self.center_xy}, size_m={self.size_m}, "
            f"resolution={self.resolution}, shape={self.shape})"
        )
