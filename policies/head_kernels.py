"""Compiled (numba) twins of the policy head's two libm calls: ``np.hypot`` of two float64
numbers and of two float32 numbers, the two lengths :class:`.head_command.PolicyCommand`
takes each control step of a ``waypoint``-frame or speed-capped policy.

Why: numpy's ufunc on two Python floats costs about 1 us, most of it making and reading
0-d arrays; the compiled call of the same C function (``hypot``, ``hypotf``: numba calls the
platform's libm, as numpy's ``npy_hypot`` does) costs a fifth of that.
``tests/policies/test_head_kernels.py`` holds each equal to ``np.hypot`` to the bit,
infinities, NaN and signed zeros included. Importing this module imports numba;
:mod:`.head_command` does so on the first length it takes, and keeps numpy's where numba is
missing or ``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["hypot32", "hypot64"]


@njit(cache=True, nogil=True)
def hypot64(x: float, y: float) -> float:
    """``float(np.hypot(x, y))`` of two float64 numbers."""
    return math.hypot(x, y)


@njit(cache=True, nogil=True)
def hypot32(x: float, y: float) -> float:
    """``float(np.hypot(np.float32(x), np.float32(y)))``: the float32 length (``hypotf``)
    of two float32 values, given and returned as floats."""
    return float(math.hypot(np.float32(x), np.float32(y)))
