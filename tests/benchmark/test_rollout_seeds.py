"""An episode's seeds (``EpisodeSeeds.derive``): the three streams of its seed, whether made
afresh or kept from an earlier episode of the same seed in the process."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.rollout import EpisodeSeeds
from acord_bench.seeding import Stream, stream_seed


def _fresh(seed: Any) -> tuple[int, int, int]:
    return (
        stream_seed(seed, Stream.ENV),
        stream_seed(seed, Stream.USER),
        stream_seed(seed, Stream.CONTROLLER),
    )


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**64))
def test_the_seeds_are_the_streams_of_the_seed_every_time(seed: int) -> None:
    for made in (EpisodeSeeds.derive(seed), EpisodeSeeds.derive(seed)):
        assert (made.env, made.user, made.controller) == _fresh(seed)
    # not an int (numpy's integer, a bool, a float): made afresh, as ever
    others: list[Any] = [np.int64(seed % 2**63), seed % 2 == 1, float(seed % 1000) + 0.5]
    for other in others:
        again = EpisodeSeeds.derive(other)
        assert (again.env, again.user, again.controller) == _fresh(other)


def test_a_seed_that_is_no_seed_is_refused_every_time() -> None:
    for _ in range(2):
        with pytest.raises(ValueError, match="non-negative"):
            EpisodeSeeds.derive(-1)


def test_a_subclass_derives_its_own_kind() -> None:
    class Mine(EpisodeSeeds):
        pass

    made = Mine.derive(4)
    assert type(made) is Mine and (made.env, made.user, made.controller) == _fresh(4)
