"""The window of the canvas a person sees, cut where it is read
(:class:`.env_view.StepView`, :func:`cut_around`): the same rows and columns as
:func:`.perception.canvas_window` cuts, the painted raster's and the template's pixels in
one new array, copied row by row with the C library's ``memcpy`` (numba's own copy of a 2-D
slice goes pixel by pixel, at two thirds of the speed, and two arrays cost two allocations
and two conversions back to Python where one array costs one).

Importing this module imports numba; :mod:`.env_view` does so only on the first view read
(:func:`~acord_bench.kernel_loader.load_kernels`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)


def _byte_raster(ty: Any) -> bool:
    """Whether numba type ``ty`` is a C-contiguous array of one-byte booleans (a flat offset
    in it is a byte offset)."""
    return isinstance(ty, types.Array) and ty.layout == "C" and ty.dtype == types.boolean


def _copy_bytes_typing(
    typingctx: Any, dst: Any, dst_start: Any, src: Any, src_start: Any, count: Any
) -> Any:
    """:func:`_copy_bytes`'s signature and code for numba (no match for other arrays)."""
    if not (_byte_raster(dst) and _byte_raster(src)):
        return None
    sig = types.void(dst, types.intp, src, types.intp, types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        d, d_start, s, s_start, n = args
        d_array = context.make_array(signature.args[0])(context, builder, d)
        s_array = context.make_array(signature.args[2])(context, builder, s)
        cgutils.raw_memcpy(
            builder,
            builder.gep(d_array.data, [d_start]),
            builder.gep(s_array.data, [s_start]),
            n,
            1,
        )
        return context.get_dummy_value()

    return sig, codegen


#: ``_copy_bytes(dst, dst_start, src, src_start, count)``: ``count`` bytes of C-contiguous
#: boolean array ``src`` from flat index ``src_start`` to ``dst`` from ``dst_start`` (LLVM's
#: memcpy; the caller keeps both ranges in bounds and apart). Compiled code only.
_copy_bytes = cast(
    "Callable[[np.ndarray, int, np.ndarray, int, int], None]", intrinsic(_copy_bytes_typing)
)


@njit(cache=True, nogil=True)
def _bound(x: float, size: int) -> float:
    """``x`` pulled into [-2, size + 2]: made an integer and clipped to [0, size] after, the
    same index as Python's unbounded ``int()`` gives, without an int64 overflow."""
    return -2.0 if x < -2.0 else size + 2.0 if x > size + 2.0 else x


@njit(cache=True, nogil=True)
def window_box(
    shape: tuple[int, int],
    x_max: float,
    y_max: float,
    res: float,
    x: float,
    y: float,
    radius: float,
) -> tuple[int, int, int, int]:
    """:func:`.perception.canvas_window`'s rows r0 to r1 and columns c0 to c1 of a raster of
    ``shape`` whose far-left corner is at (``x_max``, ``y_max``), ``res`` m a pixel, within
    ``radius`` of (``x``, ``y``) (finite), clipped to the raster."""
    h, w = shape
    r = (x_max - x) / res
    c = (y_max - y) / res
    span = radius / res
    r0 = min(max(int(_bound(r - span, h)), 0), h)
    r1 = min(max(int(_bound(r + span, h)) + 1, 0), h)
    c0 = min(max(int(_bound(c - span, w)), 0), w)
    c1 = min(max(int(_bound(c + span, w)) + 1, 0), w)
    return r0, r1, c0, c1


@njit(cache=True, nogil=True)
def cut_window(
    paint: np.ndarray, template: np.ndarray, r0: int, r1: int, c0: int, c1: int
) -> np.ndarray:
    """Copies of ``paint[r0:r1, c0:c1]`` and ``template[r0:r1, c0:c1]`` (two C-contiguous
    boolean rasters of one shape; the box inside it) as one new (2, r1 - r0, c1 - c0)
    array."""
    if template.shape != paint.shape:
        raise ValueError("the template must be a raster on the canvas's grid")
    h, w = r1 - r0, c1 - c0
    width = paint.shape[1]
    out = np.empty((2, h, w), dtype=np.bool_)
    for i in range(h):
        start = (r0 + i) * width + c0
        _copy_bytes(out, i * w, paint, start, w)
        _copy_bytes(out, (h + i) * w, template, start, w)
    return out


@njit(cache=True, nogil=True)
def cut_around(
    paint: np.ndarray,
    template: np.ndarray,
    x_max: float,
    y_max: float,
    res: float,
    x: float,
    y: float,
    radius: float,
) -> tuple[np.ndarray, int, int]:
    """:func:`window_box` and :func:`cut_window` in one call: the (2, rows, columns) copies
    of ``paint`` and ``template`` within ``radius`` of (``x``, ``y``), and the first row and
    column (:func:`.perception.window_of` makes the window of them)."""
    r0, r1, c0, c1 = window_box(paint.shape, x_max, y_max, res, x, y, radius)
    return cut_window(paint, template, r0, r1, c0, c1), r0, c0
