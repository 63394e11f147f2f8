"""The leaderboard's paired comparison takes each user's mean with 3.11's left-to-right sum
on every Python (the built-in ``sum`` compensates from 3.12 on and moves the last bits)."""

from __future__ import annotations

from acord_bench.reports.leaderboard import paired
from acord_bench.store import EpisodeRow


def _row(controller: str, user: str, seed: int, coverage: float) -> EpisodeRow:
    return EpisodeRow(
        f"{controller}|heart|{user}|{seed}|test",
        controller,
        "heart",
        user,
        seed,
        "ok",
        None,
        {"coverage": coverage},
        {},
        {},
        "1",
        None,
    )


def test_a_users_mean_is_added_left_to_right() -> None:
    # ten seeds, each 0.1 apart: 0.1 added ten times left to right is 0.9999999999999999
    # (3.11's sum; a compensated sum gives 1.0), then divided by ten
    rows = [_row("a", "u1", s, 0.1) for s in range(10)] + [
        _row("b", "u1", s, 0.0) for s in range(10)
    ]
    (cmp,) = paired(rows, ["coverage"])
    assert cmp.n == 1
    assert cmp.mean_difference.hex() == (float.fromhex("0x1.fffffffffffffp-1") / 10).hex()
    assert cmp.mean_difference != 0.1


def test_the_users_means_pair_in_user_order() -> None:
    # u1: 1e16 + 1 - 1e16 left to right is 0 (a compensated sum gives 1); u2: 0.1 x 10
    values = {"u1": [1e16, 1.0, -1e16], "u2": [0.1] * 10}
    rows = [
        _row(c, u, s, v if c == "a" else 0.0)
        for u, vs in values.items()
        for s, v in enumerate(vs)
        for c in ("a", "b")
    ]
    (cmp,) = paired(rows, ["coverage"])
    want = [0.0 / 3, float.fromhex("0x1.fffffffffffffp-1") / 10]
    assert cmp.n == 2
    assert cmp.mean_difference == (want[0] + want[1]) / 2
