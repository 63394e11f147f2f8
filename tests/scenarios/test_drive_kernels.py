"""The dynamic arm's compiled physics step (:mod:`acord_bench.scenarios.drive_kernels`): its
mass-matrix product is numpy's ``dot`` to the bit, and its torques are the drive's Python
ones to the bit."""

from __future__ import annotations

from collections.abc import Iterator
from types import ModuleType

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.scenarios.arm_dynamics import ArmDynamics, JointImpedanceDrive


@pytest.fixture(scope="module")
def kernels() -> ModuleType:
    from acord_bench.scenarios import arm_dynamics

    module = arm_dynamics._drive_kernels()
    if module is None:
        pytest.skip("numba is not installed: only the Python torques run here")
    return module


@pytest.fixture(scope="module")
def dgemv(kernels: ModuleType) -> int:
    function = kernels.openblas_dgemv()
    if function is None:
        pytest.skip("numpy bundles no OpenBLAS here: the drive keeps numpy's product")
    return function


@pytest.fixture(scope="module")
def drive() -> Iterator[JointImpedanceDrive]:
    from acord_bench.scenarios.world import PAPER_TOP, PaintingWorld

    with PaintingWorld() as world:
        brush = world.brush
    made = JointImpedanceDrive(brush, PAPER_TOP, ArmDynamics())
    yield made
    made.close()


def test_the_compiled_product_is_numpys_dot_on_100k_random_inputs(
    kernels: ModuleType, dgemv: int
) -> None:
    """Matrices and vectors of every scale from 1e-6 to 1e6, signs mixed, some entries
    zero; the vector and the product also at the offsets of the drive's scratch (seven
    floats apart in one buffer) and one float off."""
    rng = np.random.default_rng(38)
    buffer = np.empty(16)
    differ = 0
    for k in range(100_000):
        scale_a, scale_x = 10.0 ** rng.uniform(-6, 6, 2)
        a = rng.normal(0.0, scale_a, (7, 7))
        a[rng.random((7, 7)) < 0.05] = 0.0
        if k % 1000 == 0:  # now and then an infinity or a NaN, which numpy's BLAS carries
            a[rng.integers(7), rng.integers(7)] = (np.inf, -np.inf, np.nan)[k // 1000 % 3]
        offset = k % 2
        x, out = buffer[offset : offset + 7], buffer[offset + 7 : offset + 14]
        x[:] = rng.normal(0.0, scale_x, 7)
        kernels.matvec(dgemv, a, x, out)
        differ += out.tobytes() != a.dot(x).tobytes()
    assert differ == 0


def test_the_probe_keeps_numpys_routine_here(kernels: ModuleType, dgemv: int) -> None:
    assert kernels.numpy_dgemv() == dgemv


def test_a_product_off_numpys_bits_is_refused(
    kernels: ModuleType, dgemv: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where the call would not give numpy's bits (here: the product one ulp off), the probe
    gives None and the drive keeps its Python arithmetic."""

    def off_by_an_ulp(function: int, a: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
        y[:] = np.nextafter(a.dot(x), np.inf)

    monkeypatch.setattr(kernels, "matvec", off_by_an_ulp)
    kernels.numpy_dgemv.cache_clear()
    try:
        assert kernels.numpy_dgemv() is None
    finally:
        monkeypatch.undo()
        kernels.numpy_dgemv.cache_clear()
    assert kernels.numpy_dgemv() == dgemv


_float = st.floats(allow_nan=False, allow_infinity=False, width=64)
_angle = st.floats(-4.0, 4.0)
_rate = st.floats(-20.0, 20.0)


@settings(max_examples=300, deadline=None)
@given(
    angles=st.lists(_angle, min_size=7, max_size=7),
    rates=st.lists(_rate, min_size=7, max_size=7),
    mass=st.lists(st.floats(-5.0, 5.0), min_size=49, max_size=49),
    planned=st.lists(st.floats(-1e5, 1e5), min_size=14, max_size=14),
    row=st.integers(0, 1),
    wild=st.lists(_float, min_size=2, max_size=2),
)
def test_the_compiled_torques_are_the_pythons(
    kernels: ModuleType,
    dgemv: int,
    drive: JointImpedanceDrive,
    angles: list[float],
    rates: list[float],
    mass: list[float],
    planned: list[float],
    row: int,
    wild: list[float],
) -> None:
    """Any joint state, mass matrix and plan: the same torques (clipped or not; a wild
    angle and rate of any finite size in joint 3, which may overflow to inf or NaN)."""
    angles[3], rates[3] = wild
    states = tuple((a, b, (0.0,) * 6, 0.0) for a, b in zip(angles, rates))
    m = np.array(mass).reshape(7, 7)
    plan = np.array(planned).reshape(2, 7)
    with np.errstate(over="ignore", invalid="ignore"):  # a wild joint may overflow
        want = drive._torques_numpy(states, plan.tolist()[row], m.dot)
    flat = [v for pair in zip(angles, rates) for v in pair]
    frame = kernels.servo_frame(drive._kp, drive._kd, drive._lows, drive._highs, 2)
    kernels.mass_of(frame)[:] = m
    kernels.planned_of(frame, 2)[:] = plan
    got = kernels.servo_torques(*flat, frame, row, dgemv)
    assert len(got) == 7
    assert np.array(got).tobytes() == np.array(want).tobytes()
    # and called straight, as the drive calls it
    straight = kernels.direct(kernels.servo_torques, *flat, frame, row, dgemv)
    assert straight is not kernels.servo_torques
    assert np.array(straight(*flat, frame, row, dgemv)).tobytes() == np.array(want).tobytes()


def test_the_frame_holds_the_mass_matrix_and_the_plan_where_the_torques_read_them(
    kernels: ModuleType,
) -> None:
    frame = kernels.servo_frame(4.0, 2.0, [-1.0] * 7, [1.0] * 7, 3)
    mass, planned = kernels.mass_of(frame), kernels.planned_of(frame, 3)
    assert mass.shape == (7, 7) and planned.shape == (3, 7)
    assert mass.flags.c_contiguous and planned.flags.c_contiguous
    assert np.shares_memory(mass, frame) and np.shares_memory(planned, frame)
    assert not np.shares_memory(mass, planned)
    # each at a multiple of 64 bytes from the frame's start, past the constants and scratch
    for view in (mass, planned):
        offset = view.__array_interface__["data"][0] - frame.__array_interface__["data"][0]
        assert offset % 64 == 0 and offset >= 30 * 8
    # a zero state: the torque is the plan's row, clipped at the efforts
    mass[:] = np.eye(7)
    planned[:] = [[0.5, -2.0, 0.0, 0.25, 3.0, -0.75, 1.0]] * 3
    dgemv = kernels.numpy_dgemv()
    if dgemv is None:
        pytest.skip("numpy bundles no OpenBLAS here")
    got = kernels.servo_torques(*[0.0] * 14, frame, 2, dgemv)
    assert got == (0.5, -1.0, 0.0, 0.25, 1.0, -0.75, 1.0)


def test_a_bad_frame_is_refused_by_what_is_wrong(kernels: ModuleType) -> None:
    with pytest.raises(ValueError, match="7 lows and highs, got 6 and 7"):
        kernels.servo_frame(1.0, 1.0, [-1.0] * 6, [1.0] * 7, 12)
    with pytest.raises(ValueError, match="at least one physics step, got 0"):
        kernels.servo_frame(1.0, 1.0, [-1.0] * 7, [1.0] * 7, 0)


def test_a_direct_call_is_the_dispatchers_for_those_types_else_the_dispatcher(
    kernels: ModuleType,
) -> None:
    """The straight call gives what the dispatcher gives; where numba keeps no entry
    point (an object that only looks like a dispatcher), the dispatcher itself."""
    frame = kernels.servo_frame(4.0, 2.0, [-9.0] * 7, [9.0] * 7, 1)
    kernels.mass_of(frame)[:] = np.arange(49.0).reshape(7, 7) / 49.0
    kernels.planned_of(frame, 1)[:] = np.linspace(-1.0, 1.0, 7)
    dgemv = kernels.numpy_dgemv() or 0
    if not dgemv:
        pytest.skip("numpy bundles no OpenBLAS here")
    args = (*np.linspace(-0.5, 0.5, 14).tolist(), frame, 0, dgemv)
    straight = kernels.direct(kernels.servo_torques, *args)
    assert straight(*args) == kernels.servo_torques(*args)

    calls: list[tuple[float, ...]] = []

    class Plain:
        def __call__(self, *given: float) -> float:
            calls.append(given)
            return sum(given)

    plain = Plain()
    assert kernels.direct(plain, 1.0, 2.0) is plain
    assert calls == [(1.0, 2.0)]  # called once, as a dispatcher would compile on its call


@pytest.fixture(scope="module")
def dgemm(kernels: ModuleType) -> int:
    function = kernels.numpy_dgemm(12)
    if function is None:
        pytest.skip("numpy bundles no OpenBLAS dgemm giving its matmul's bits here")
    return function


@settings(max_examples=300, deadline=None)
@given(
    start=st.lists(st.floats(-4.0, 4.0), min_size=7, max_size=7),
    end=st.lists(st.floats(-4.0, 4.0), min_size=7, max_size=7),
    gravity=st.lists(st.floats(-50.0, 50.0), min_size=7, max_size=7),
    mass=st.lists(st.floats(-5.0, 5.0), min_size=49, max_size=49),
    steps=st.integers(2, 40),
    kp=st.floats(1.0, 1e5),
    kd=st.floats(0.0, 1e3),
    dt=st.floats(1e-3, 0.2),
)
def test_the_compiled_plan_rows_are_numpys(
    kernels: ModuleType,
    dgemm: int,
    start: list[float],
    end: list[float],
    gravity: list[float],
    mass: list[float],
    steps: int,
    kp: float,
    kd: float,
    dt: float,
) -> None:
    """Any plan, gravity and mass matrix, two to forty physics steps a control step: the
    rows :func:`plan_rows` writes are numpy's, bit for bit, and nothing else in the frame
    but its scratch changes."""
    if kernels.numpy_dgemm(steps) != dgemm:
        pytest.skip(f"numpy's matmul is not this dgemm for {steps} steps")
    frame = kernels.servo_frame(kp, kd, [-1.0] * 7, [1.0] * 7, steps)
    m = kernels.mass_of(frame)
    m[:] = np.array(mass).reshape(7, 7)
    before = frame.copy()
    kernels.plan_rows(*start, *end, *gravity, dt, frame, steps, dgemm)
    want = kernels.plan_reference(
        np.array(start), np.array(end), np.array(gravity), m, kp, kd, dt, steps
    )
    assert kernels.planned_of(frame, steps).tobytes() == want.tobytes()
    assert frame[:16].tobytes() == before[:16].tobytes()  # the gains and the clip
    assert frame[32:81].tobytes() == before[32:81].tobytes()  # the mass matrix
    assert frame[-steps:].tobytes() == before[-steps:].tobytes()  # the fractions
    assert (frame[-steps:] == np.arange(1, steps + 1) / steps).all()


def test_the_dgemm_probe_refuses_one_physics_step_and_a_product_off_numpys_bits(
    kernels: ModuleType, dgemm: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """numpy's matmul takes another BLAS routine for a single row: the probe finds the
    compiled rows differ there and gives None (the drive keeps numpy's product); and where
    the rows would differ from numpy's (here: a mock that leaves them unwritten), None."""
    assert kernels.numpy_dgemm(1) is None
    assert kernels.numpy_dgemm(12) == dgemm

    def off_by_an_ulp(*args: object) -> None:
        frame, steps = args[22], args[23]
        assert isinstance(frame, np.ndarray) and isinstance(steps, int)
        assert not kernels.planned_of(frame, steps).any()  # a new frame, left as it is

    monkeypatch.setattr(kernels, "plan_rows", off_by_an_ulp)
    kernels.numpy_dgemm.cache_clear()
    try:
        assert kernels.numpy_dgemm(12) is None
    finally:
        monkeypatch.undo()
        kernels.numpy_dgemm.cache_clear()
    assert kernels.numpy_dgemm(12) == dgemm
