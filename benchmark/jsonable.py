"""The one JSON sanitiser: anything acord-bench writes as JSON goes through :func:`to_jsonable`.

NumPy scalars and arrays become plain numbers and lists, tuples lists, paths strings, and every
non-finite float ``None``, so the output is strict JSON (``allow_nan=False``) that any reader
accepts; a reader turns ``None`` back into NaN where it expects a number.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

import numpy as np


def to_jsonable(value: Any) -> Any:
    """``value`` as plain JSON types (see the module docstring); raises TypeError otherwise."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [to_jsonable(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    if isinstance(value, PurePath):
        return str(value)
    raise TypeError(f"not JSON-able: {type(value).__name__}")
