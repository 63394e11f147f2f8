"""A simulated user's draws made a block of steps ahead (user_draws.StepDraws) are the numbers
of drawing them a step at a time: each step's four normals, then its five uniforms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.scenarios import user_state
from acord_bench.scenarios.intents import StepsIntent
from acord_bench.scenarios.perception import Seen
from acord_bench.scenarios.simulated_user import SimulatedUser
from acord_bench.scenarios.styles import load_styles
from acord_bench.scenarios.user_draws import BLOCK, PER_STEP, StepDraws
from acord_bench.scenarios.users import load_persona


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**63 - 1), steps=st.integers(1, 3 * BLOCK + 5))
def test_a_block_ahead_gives_each_step_the_numbers_of_drawing_it_then(
    seed: int, steps: int
) -> None:
    ahead, afresh = np.random.default_rng(seed), np.random.default_rng(seed)
    draws = StepDraws(ahead)
    for _ in range(steps):
        row = draws.rows[draws.take()]
        want = np.concatenate([afresh.standard_normal(4), afresh.random(5)])
        assert row.tobytes() == want.tobytes()


@pytest.mark.skipif(user_state.compiled_step() is None, reason="numba is not installed")
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**63 - 1), blocks=st.integers(1, 40))
def test_the_compiled_fill_draws_numpys_numbers_and_leaves_its_generator_as_numpy_does(
    seed: int, blocks: int
) -> None:
    from acord_bench.scenarios.user_kernels import fill_draws

    plain_rng, compiled_rng = np.random.default_rng(seed), np.random.default_rng(seed)
    plain = StepDraws(plain_rng)
    compiled = StepDraws(compiled_rng, compiled=fill_draws)
    for _ in range(blocks):
        plain.fill()
        compiled.fill()
        assert compiled.rows.tobytes() == plain.rows.tobytes()
    assert compiled_rng.bit_generator.state == plain_rng.bit_generator.state
    assert compiled_rng.random() == plain_rng.random()  # and numpy's next number follows on


@pytest.mark.skipif(user_state.compiled_step() is None, reason="numba is not installed")
def test_the_compiled_fill_matches_numpy_far_into_the_normals_tails() -> None:
    # 200,000 blocks' worth of rows: the ziggurat's rare wedge and tail draws come up
    from acord_bench.scenarios.user_kernels import fill_draws

    plain_rng, compiled_rng = np.random.default_rng(20261224), np.random.default_rng(20261224)
    rows = np.zeros((200_000, PER_STEP))
    fill_draws(compiled_rng, rows)
    want = np.zeros_like(rows)
    for row in want:
        plain_rng.standard_normal(out=row[:4])
        plain_rng.random(out=row[4:])
    assert np.abs(want[:, :4]).max() > 4.0  # the tails were drawn
    assert rows.tobytes() == want.tobytes()


def test_a_user_acts_on_the_draws_of_its_own_generator_in_turn() -> None:
    # the user's stream: the same seed's generator, drawn a step at a time, gives its rows
    user = SimulatedUser(load_persona("careful"), StepsIntent("s", ""), load_styles())
    for kind in ("sliders", "none"):
        user.reset(11, kind, 0.05)
        _, act_seq = np.random.SeedSequence(11).spawn(2)
        afresh = np.random.default_rng(act_seq)
        for i in range(BLOCK + 3):
            user.act(Seen(0.05 * i, 0.0, 0.004, 0.0, 0.0))
            row = user._draws.rows[user._draws.next - 1]
            want = np.concatenate([afresh.standard_normal(4), afresh.random(5)])
            assert row.tobytes() == want.tobytes(), (kind, i)


def test_rows_of_another_shape_or_layout_are_refused() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="float64 rows"):
        StepDraws(rng, np.zeros((BLOCK, PER_STEP - 1)))
    with pytest.raises(ValueError, match="C-contiguous"):
        StepDraws(rng, np.zeros((PER_STEP, BLOCK)).T)


def test_a_generators_maker_is_called_on_the_first_draw_only() -> None:
    made: list[int] = []

    def maker() -> np.random.Generator:
        made.append(1)
        return np.random.default_rng(7)

    draws = StepDraws(maker)
    assert made == []  # nothing drawn: no generator seeded
    rows = [draws.rows[draws.take()].copy() for _ in range(BLOCK + 2)]
    assert made == [1]
    want = np.random.default_rng(7)
    for row in rows:
        assert row.tobytes() == np.concatenate([want.standard_normal(4), want.random(5)]).tobytes()
