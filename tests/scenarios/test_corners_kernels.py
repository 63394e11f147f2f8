"""The corner rule's compiled step (:func:`.corners_kernels.aim`, issue 38) is its Python
reference (:func:`.corners.aim_on`) to the bit: the same answer, the same point aimed at and
the same state after every step, on any path, setting and number (NaN and infinities too);
the rule checks it before use, and keeps the reference where it disagrees or the kernels are
switched off."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.kernel_loader import NUMPY_KERNELS_ENV, load_kernels, numpy_kernels_asked
from acord_bench.scenarios import corners
from acord_bench.scenarios.corners import STATE_SIZE, CornerMemory, aim_on

kernels = pytest.importorskip("acord_bench.scenarios.corners_kernels")

_near = st.floats(-0.02, 0.02)
_any = st.floats(allow_nan=True, allow_infinity=True)
_point = st.tuples(_near, _near) | st.tuples(_any, _any) | st.tuples(_near, _any)


@settings(max_examples=400, deadline=None)
@given(
    corner_deg=st.floats(0.5, 179.5),
    precision=st.floats(1e-5, 0.01),
    release_on_pass=st.booleans(),
    path_turns=st.booleans(),
    steps=st.lists(st.tuples(_point, st.integers(0, 3), _point), min_size=1, max_size=60),
)
def test_the_compiled_step_is_the_reference_to_the_bit(
    corner_deg: float,
    precision: float,
    release_on_pass: bool,
    path_turns: bool,
    steps: list[tuple[tuple[float, float], int, tuple[float, float]]],
) -> None:
    mine, theirs = np.zeros(STATE_SIZE), np.zeros(STATE_SIZE)
    mine[:4] = theirs[:4] = (
        math.cos(math.radians(corner_deg)),
        precision,
        float(release_on_pass),
        float(path_turns),
    )
    tx, ty, gx, gy = 0.0, 0.0, 0.01, 0.0
    for (dx, dy), jump, (mx, my) in steps:
        tx, ty = tx + dx, ty + dy
        if jump == 0:  # the env moves on: a new waypoint shown
            gx, gy = gx + mx, gy + my
        want = aim_on(mine, tx, ty, gx, gy)
        got = kernels.aim(theirs, tx, ty, gx, gy)
        assert bool(got) is want
        assert theirs.tobytes() == mine.tobytes()


def test_a_memory_takes_the_compiled_step_where_it_agrees_and_the_reference_else(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    if numpy_kernels_asked():
        pytest.skip(f"{NUMPY_KERNELS_ENV} asks for the reference")
    monkeypatch.setattr(corners, "_CHECKED", None)
    assert corners._stepper() is kernels.aim
    monkeypatch.setattr(corners, "_CHECKED", None)
    monkeypatch.setattr(corners, "_agrees", lambda compiled: False)
    assert corners._stepper() is aim_on


def test_the_kernels_switch_keeps_the_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(NUMPY_KERNELS_ENV, "1")
    load_kernels.cache_clear()
    try:
        memory = CornerMemory()
        memory.aim((0.0, 0.0), (0.01, 0.0))
        assert memory._steer is aim_on
    finally:
        load_kernels.cache_clear()


def test_the_probe_tells_another_step() -> None:
    def off(state: np.ndarray, tx: float, ty: float, gx: float, gy: float) -> bool:
        held = aim_on(state, tx, ty, gx, gy)
        state[corners.AIM_AT] = np.nextafter(state[corners.AIM_AT], np.inf)  # one ulp off
        return held

    assert corners._agrees(kernels.aim)
    assert not corners._agrees(off)
