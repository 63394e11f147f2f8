"""Float arithmetic that gives the same bits on every Python the package allows: CPython
3.11's, the one the digests in ``tests/data/`` were made on.

Two of Python's own float functions changed their last bits after 3.11:

- the built-in ``sum()`` of floats adds with compensation (Neumaier) from 3.12 on, where
  3.10 and 3.11 add left to right: :func:`left_sum` adds left to right on every Python
  (it *is* ``sum`` on 3.10 and 3.11);
- ``math.hypot`` (and ``math.dist``, the same norm) takes its products with fused
  multiply-adds from 3.12 on, where 3.10 and 3.11 split each value in halves (Veltkamp) and
  add the exact products with compensation: :func:`hypot` and :func:`dist` are 3.11's on
  every Python (they *are* ``math.hypot`` and ``math.dist`` on 3.10 and 3.11; elsewhere
  :func:`hypot_311`, 3.11's algorithm in plain Python, about 2 us a call).

(3.10's ``math.hypot`` sets the sign bit of a NaN it returns, 3.11's does not: nothing a
result shows.) ``math.fsum`` (correctly rounded), ``round``, ``float.__repr__`` and the
``math`` module's libm functions are the same on every version and need nothing here.
``tests/benchmark/test_stable_float.py`` holds :func:`left_sum` to 3.11's ``sum`` and
:func:`hypot_311` to 3.11's ``math.hypot`` and ``math.dist``, bit for bit, on generated
lists (signed zeros, infinities, NaNs, subnormals, huge and tiny values side by side).
"""

from __future__ import annotations

import math
import operator
import sys
from collections.abc import Callable, Iterable
from functools import reduce

#: Veltkamp's splitting constant for doubles, 2**27 + 1.
_SPLIT = 134217729.0

#: Whether this Python's ``sum`` and ``math.hypot`` are already 3.11's (3.10 and 3.11).
NATIVE = sys.version_info < (3, 12)


def _as_float(x: object, name: str) -> float:
    """``x`` as ``math.hypot`` reads an argument (a float, an int, or anything with
    ``__float__`` or ``__index__``); a ``TypeError`` naming the function otherwise."""
    if type(x) is float:
        return x
    if isinstance(x, (str, bytes, bytearray)):
        raise TypeError(f"{name}: must be real number, not {type(x).__name__}")
    return float(x)  # pyright: ignore[reportArgumentType]  (its TypeError is the message)


def _vector_norm(vec: list[float], largest: float, found_nan: bool) -> float:
    """CPython 3.10's and 3.11's ``vector_norm``: the Euclidean norm of ``vec`` (absolute
    values, ``largest`` the largest of them), to the bit."""
    if math.isinf(largest):
        return largest
    if found_nan:
        return math.nan
    if largest == 0.0 or len(vec) <= 1:
        return largest
    e = math.frexp(largest)[1]
    csum = 1.0
    if e < -1023:  # scaling by 2**-e would overflow: divide by the largest instead
        frac = 0.0
        for x in vec:
            x = x / largest
            x = x * x
            old = csum
            csum += x
            frac += (old - csum) + x
        return largest * math.sqrt(csum - 1.0 + frac)
    scale = math.ldexp(1.0, -e)
    frac1 = frac2 = frac3 = 0.0
    for x in vec:
        x *= scale  # exact: a power of two
        t = x * _SPLIT
        hi = t - (t - x)
        lo = x - hi
        x = hi * hi
        old = csum
        csum += x
        frac1 += (old - csum) + x
        x = 2.0 * hi * lo
        old = csum
        csum += x
        frac2 += (old - csum) + x
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    # one differential correction of the square root
    t = h * _SPLIT
    hi = t - (t - h)
    lo = h - hi
    x = -hi * hi
    old = csum
    csum += x
    frac1 += (old - csum) + x
    x = -2.0 * hi * lo
    old = csum
    csum += x
    frac2 += (old - csum) + x
    x = -lo * lo
    old = csum
    csum += x
    frac3 += (old - csum) + x
    x = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + x / (2.0 * h)) / scale


def hypot_311(*coordinates: float) -> float:
    """``math.hypot(*coordinates)`` as CPython 3.10 and 3.11 compute it, to the bit, on any
    Python (plain Python: the reference of the compiled twin
    :func:`.scenarios.stroke_kernels.py_hypot` and :func:`hypot` off 3.10 and 3.11)."""
    vec = []
    largest, found_nan = 0.0, False
    for c in coordinates:
        x = abs(_as_float(c, "hypot"))
        vec.append(x)
        found_nan = found_nan or x != x
        if x > largest:
            largest = x
    return _vector_norm(vec, largest, found_nan)


def dist_311(p: Iterable[float], q: Iterable[float]) -> float:
    """``math.dist(p, q)`` as CPython 3.10 and 3.11 compute it, to the bit, on any Python."""
    ps = [_as_float(v, "dist") for v in p]
    qs = [_as_float(v, "dist") for v in q]
    if len(ps) != len(qs):
        raise ValueError("both points must have the same number of dimensions")
    vec = []
    largest, found_nan = 0.0, False
    for a, b in zip(ps, qs, strict=True):
        x = abs(a - b)
        vec.append(x)
        found_nan = found_nan or x != x
        if x > largest:
            largest = x
    return _vector_norm(vec, largest, found_nan)


def left_sum_311(values: Iterable[float]) -> float:
    """``sum(values)`` as CPython 3.10 and 3.11 add, on any Python: 0 plus each value in
    turn, left to right, one rounding an addition (``0 + -0.0`` is ``0.0``, as there)."""
    return reduce(operator.add, values, 0)


#: ``sum(values)`` as CPython 3.10 and 3.11 add: left to right, one rounding an
#: addition (the built-in itself there; from 3.12 on the built-in compensates floats).
left_sum: Callable[[Iterable[float]], float] = sum if NATIVE else left_sum_311
#: ``math.hypot`` as CPython 3.10 and 3.11 compute it (the built-in itself there).
hypot: Callable[..., float] = math.hypot if NATIVE else hypot_311
#: ``math.dist`` as CPython 3.10 and 3.11 compute it (the built-in itself there).
dist: Callable[[Iterable[float], Iterable[float]], float] = math.dist if NATIVE else dist_311

__all__ = ["NATIVE", "dist", "dist_311", "hypot", "hypot_311", "left_sum", "left_sum_311"]
