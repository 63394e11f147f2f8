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


def test_a_plug_in_drawing_from_the_global_generators_paints_the_same_every_time(
    tmp_path, monkeypatch
) -> None:
    """A controller that draws from ``np.random`` / ``random`` (not its seeded generator)
    gave other scores at every run: run_episode seeds the globals from the episode's seed. A
    controller that changes the working folder has it changed back when its episode ends
    (the command then wrote its --out under the folder the plug-in chose)."""
    import os
    import random

    from acord_bench.controllers.tracer import TracerController
    from acord_bench.rollout import run_episode

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(tmp_path)

    class Jittery(TracerController):
        name = "jittery"

        def reset(self, task: Any, seed: int, choice: int | None = None) -> None:
            super().reset(task, seed, choice)
            os.chdir(elsewhere)

        def act(self, obs: np.ndarray, user_input: Any) -> np.ndarray:
            action = super().act(obs, user_input)
            action[2] += 0.5 * np.random.uniform(-1, 1) + 0.1 * random.uniform(-1, 1)
            return action

    calls = iter(range(100))

    def scores(seed: int) -> dict[str, Any]:
        before = next(calls)  # whatever the globals held before, other at every call
        np.random.seed(before)
        random.seed(before)
        got = run_episode(Jittery(), "house", "steady", seed).scores
        assert os.getcwd() == str(tmp_path)
        return {k: v for k, v in got.items() if k != "wall_time_s"}

    assert scores(0) == scores(0)
    assert scores(1) != scores(0)


def test_torch_is_seeded_as_torch_manual_seed_seeds_it() -> None:
    """An episode seeds a loaded torch's generator (without torch.manual_seed's queued
    device seeding where there is no accelerator): a plug-in drawing from it draws what it
    would after ``torch.manual_seed`` of the same value, at every episode of that seed."""
    import torch

    from acord_bench.seeding import seed_globals

    value = stream_seed(7, Stream.GLOBALS)
    torch.manual_seed(value)
    expected = torch.rand(5)
    torch.manual_seed(123)
    seed_globals(7)
    assert torch.equal(torch.rand(5), expected)
    seed_globals(8)
    assert not torch.equal(torch.rand(5), expected)
