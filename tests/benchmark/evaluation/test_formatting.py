from __future__ import annotations

import math

import pytest

from acord_bench.evaluation.formatting import percent


@pytest.mark.parametrize(
    ("share", "text"),
    [
        (1.0, "100"),
        (0.99608, "99.6"),  # the paper library's held share: it must not read as 100
        (0.9999, "99.9"),
        (0.957, "95.7"),
        (0.94999, "94.9"),  # below a 95 % target stays below it
        (0.0, "0.0"),
        (None, "n/a"),
        (math.nan, "n/a"),
    ],
)
def test_percent_never_rounds_up(share: float | None, text: str) -> None:
    assert percent(share) == text
