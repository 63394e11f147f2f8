"""Numbers as the report pages print them."""

from __future__ import annotations

import math
from typing import Any


def percent(share: Any) -> str:
    """A share in [0, 1] as a percentage without the sign, rounded *down* to 0.1: a page must
    never print 100 where a step missed, or 95 where 94.96 fell short of a 95 % target
    (``0.99608`` -> ``"99.6"``, ``1.0`` -> ``"100"``); ``"n/a"`` for ``None`` or NaN."""
    if share is None or (isinstance(share, float) and math.isnan(share)):
        return "n/a"
    tenths = math.floor(1000.0 * float(share) + 1e-9)  # 0.957 is 956.99... in binary
    return "100" if tenths == 1000 else f"{tenths / 10:.1f}"
