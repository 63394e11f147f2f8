"""The one loader of acord-bench's compiled (numba) kernels.

Each hot loop of the benchmark has a plain numpy or Python reference and a compiled twin in
a ``*_kernels`` module that gives the same bits (the paint step, the stamps, the waypoint
tracker, the scoring search, the centre line, ...). A module that has such a twin asks
:func:`load_kernels` for it on first use and runs the reference where it gets None::

    kernels = load_kernels("acord_bench.scenarios.raster_kernels")
    if kernels is None:
        ...  # the numpy code
    else:
        kernels.stamp(...)

:func:`load_kernels` gives None where numba is not installed (or cannot be imported, e.g. it
does not support the installed numpy) or where :data:`NUMPY_KERNELS_ENV` is set to anything
but ``""`` or ``"0"``; else the imported kernel module. The answer is kept per module name
for the life of the process (:func:`load_kernels.cache_clear` forgets it, for tests that
change :data:`NUMPY_KERNELS_ENV`). An error raised while importing the kernel module itself
(numba importable) is not hidden: it is a bug in the kernel module.

Importing this module imports nothing heavy (numba is imported on the first call), and it
imports no other part of acord-bench.
"""

from __future__ import annotations

import importlib
import os
from functools import cache
from types import ModuleType

#: Set to anything but ``""`` or ``"0"`` to run the numpy/Python references even where
#: numba is installed (the compiled twins give the same bits; this is the way to check it,
#: or to run without compiling).
NUMPY_KERNELS_ENV = "ACORD_BENCH_NUMPY_KERNELS"


def numpy_kernels_asked() -> bool:
    """Whether :data:`NUMPY_KERNELS_ENV` asks for the numpy/Python references (read now)."""
    return os.environ.get(NUMPY_KERNELS_ENV, "") not in ("", "0")


@cache
def load_kernels(module: str) -> ModuleType | None:
    """The compiled kernel module named ``module`` (a full name, e.g.
    ``"acord_bench.scenarios.raster_kernels"``), imported on the first call; or None where
    :data:`NUMPY_KERNELS_ENV` asks for the references or numba cannot be imported. Kept per
    name."""
    if numpy_kernels_asked():
        return None
    try:
        import numba  # noqa: F401  (only whether it imports)
    except ImportError:
        return None
    return importlib.import_module(module)
