"""One compiled (numba) call for a physics step's joint torques on the dynamic arm
(:meth:`.arm_dynamics.JointImpedanceDrive.follow`), and one for a control step's plan rows,
each through the very BLAS routine numpy calls, so the same bits.

Every physics step the drive turns the seven measured joint states into torques: the gains
``kp q + kd qd``, their product with the mass matrix, the plan's part less that product,
clipped at the efforts. In Python that is a list, a numpy array, numpy's dispatch of a 7x7
product and two more lists, several times the arithmetic (5-7 us a physics step, against
the step's 30 us of PyBullet calls). Here it is one call on the fourteen floats (about
1.3 us, most of it numba's dispatch of the arguments; the drive calls the compiled
function straight, :func:`direct`, past the dispatcher's look at each argument's type, and
its mass matrix and plan rows lie in the one array, :func:`servo_frame`, so the call takes
one array and two integers beside the floats). The gains and the clip are the same
IEEE operations in the same order as the Python code's (numba's default ``fastmath=False``:
no fused multiply-add). The product is numpy's own: ``mass.dot(gains)`` on a C-contiguous
(7, 7) float64 matrix is ``cblas_dgemv(RowMajor, NoTrans, 7, 7, 1.0, mass, 7, gains, 1,
0.0, out, 1)`` in the OpenBLAS numpy ships (the ``libscipy_openblas64_`` of the wheels'
``numpy.libs``, 64-bit integers), and this calls that function, found in the library numpy
has loaded, with those arguments. The code holds no address (the function's comes in as an
integer), so numba's cache keeps it across processes.

Every control step the plan's rows, ``(kp (start + f_i step) + kd step / dt) M^T + g`` for
each physics step i, were four numpy operations on new arrays; :func:`plan_rows` makes them
in the frame in one call: the gains as :func:`.arm_kernels.plan_gains` makes them, the
product by the ``cblas_dgemm`` numpy's ``matmul`` calls for ``terms @ mass.T`` (row-major,
the second transposed), then gravity added. :func:`numpy_dgemm` checks it against numpy's
expression once per process and physics-step count (for a single physics step numpy's
``matmul`` takes ``dgemv`` instead: refused there, and the drive keeps numpy's product).

:func:`numpy_dgemv` gives the function's address only where it finds that library and the
call gives numpy's bits on probe inputs (once per process); elsewhere None, and the drive
runs its Python arithmetic. ``tests/scenarios/test_drive_kernels.py`` holds the two equal
bit for bit. Importing this module imports numba; :mod:`.arm_dynamics` does so only on the
first control step, and keeps the Python arithmetic where numba is missing or
``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import ctypes
import glob
import os
from collections.abc import Callable, Sequence
from functools import cache
from typing import Any, cast

import numpy as np
from llvmlite import ir
from numba import njit, typeof, types
from numba.extending import intrinsic

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)

__all__ = [
    "JOINTS",
    "direct",
    "mass_of",
    "matvec",
    "numpy_dgemm",
    "numpy_dgemv",
    "openblas_dgemm",
    "openblas_dgemv",
    "plan_reference",
    "plan_rows",
    "planned_of",
    "servo_frame",
    "servo_torques",
]

#: The arm's joints: :func:`servo_torques` takes and gives seven.
JOINTS = 7
#: Where :func:`servo_torques`'s scratch starts in its frame, then its mass matrix and its
#: plan's rows (each at a multiple of eight floats, 64 bytes).
_WORK = 2 + 2 * JOINTS
_MASS = 32
_PLANNED = 88
#: The CBLAS enumerations numpy passes: row-major storage, no transpose, transpose.
_ROW_MAJOR, _NO_TRANS, _TRANS = 101, 111, 112
#: The 64-bit-integer CBLAS ``dgemv`` and ``dgemm`` of the OpenBLAS builds numpy's wheels
#: bundle, by the names those builds give them (numpy 2's ``scipy_openblas64_``, numpy 1's
#: ``openblas64_``).
_DGEMV_NAMES = ("scipy_cblas_dgemv64_", "cblas_dgemv64_")
_DGEMM_NAMES = ("scipy_cblas_dgemm64_", "cblas_dgemm64_")

#: How numba's intrinsics emit their code: (target context, IR builder, signature, args).
Codegen = Callable[[Any, ir.IRBuilder, object, Any], Any]


@cache
def openblas_dgemv() -> int | None:
    """The address of the 64-bit-integer ``cblas_dgemv`` in the OpenBLAS that numpy's wheel
    bundles (``numpy.libs`` beside the package), or None where there is none by those names
    (a numpy built against another BLAS)."""
    return _openblas_function(_DGEMV_NAMES)


@cache
def openblas_dgemm() -> int | None:
    """:func:`openblas_dgemv`'s for the 64-bit-integer ``cblas_dgemm``."""
    return _openblas_function(_DGEMM_NAMES)


def _openblas_function(names: tuple[str, ...]) -> int | None:
    folder = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    for path in sorted(glob.glob(os.path.join(folder, "lib*openblas*.so*"))):
        try:
            library = ctypes.CDLL(path)  # loaded already by numpy: the same handle
        except OSError:
            continue
        for name in names:
            function = getattr(library, name, None)
            if function is not None:
                return int(ctypes.cast(function, ctypes.c_void_p).value or 0) or None
    return None


#: The LLVM types of a CBLAS call's arguments: its enumerations, integers, scalars, arrays.
_I32, _I64, _F64 = ir.IntType(32), ir.IntType(64), ir.DoubleType()
_BYTES = ir.IntType(8).as_pointer()


def _enums(*values: int) -> list[ir.Constant]:
    """CBLAS enumerations (C ints) as LLVM constants."""
    return [ir.Constant(_I32, v) for v in values]


def _product(builder: ir.IRBuilder, a: Any, b: Any, c: Any) -> list[Any]:
    """A CBLAS product's trailing arguments for ``c = 1.0 a b + 0.0 c``: each of ``a``,
    ``b`` and ``c`` an (address, leading dimension or increment) pair."""
    (pa, lda), (pb, ldb), (pc, ldc) = a, b, c
    one, zero = ir.Constant(_F64, 1.0), ir.Constant(_F64, 0.0)
    a_at, b_at, c_at = (builder.inttoptr(x, _BYTES) for x in (pa, pb, pc))
    return [one, a_at, lda, b_at, ldb, zero, c_at, ldc]


def _cblas(builder: ir.IRBuilder, function: Any, values: list[Any]) -> None:
    """Call the C function returning nothing at the address ``function`` holds on
    ``values`` (its parameters typed as they are)."""
    fnty = ir.FunctionType(ir.VoidType(), [v.type for v in values])
    builder.call(builder.inttoptr(function, fnty.as_pointer()), values)


def _dgemv_typed(
    typingctx: object, function: object, n: object, a: object, x: object, y: object
) -> tuple[object, Codegen]:
    """``y = a x`` for the C-contiguous ``n`` x ``n`` float64 matrix at ``a`` and the
    vectors at ``x`` and ``y`` (addresses), by the CBLAS ``dgemv`` at ``function`` called as
    numpy calls it."""
    sig = types.void(types.int64, types.int64, types.intp, types.intp, types.intp)

    def codegen(context: Any, builder: ir.IRBuilder, signature: object, args: Any) -> Any:
        fn_address, size, pa, px, py = args
        one = ir.Constant(_I64, 1)
        _cblas(
            builder,
            fn_address,
            [
                *_enums(_ROW_MAJOR, _NO_TRANS),
                size,
                size,
                *_product(builder, (pa, size), (px, one), (py, one)),
            ],
        )
        return context.get_dummy_value()

    return sig, codegen


_dgemv = cast("Callable[[int, int, int, int, int], None]", intrinsic(_dgemv_typed))


def _dgemm_typed(
    typingctx: object, function: object, m: object, n: object, a: object, b: object, c: object
) -> tuple[object, Codegen]:
    """``c = a b^T`` for the C-contiguous float64 ``m`` x ``n`` ``a`` and ``n`` x ``n``
    ``b`` at those addresses, by the CBLAS ``dgemm`` at ``function`` called as numpy's
    ``matmul`` calls it for ``a @ b.T`` (row-major, ``a`` as it is, ``b`` transposed)."""
    sig = types.void(types.int64, types.int64, types.int64, types.intp, types.intp, types.intp)

    def codegen(context: Any, builder: ir.IRBuilder, signature: object, args: Any) -> Any:
        fn_address, rows, size, pa, pb, pc = args
        _cblas(
            builder,
            fn_address,
            [
                *_enums(_ROW_MAJOR, _NO_TRANS, _TRANS),
                rows,
                size,
                size,
                *_product(builder, (pa, size), (pb, size), (pc, size)),
            ],
        )
        return context.get_dummy_value()

    return sig, codegen


_dgemm = cast("Callable[[int, int, int, int, int, int], None]", intrinsic(_dgemm_typed))


@njit(cache=True, nogil=True)
def matvec(dgemv: int, a: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
    """``y[:] = a.dot(x)`` by the ``dgemv`` at ``dgemv``, for a C-contiguous square float64
    ``a`` and contiguous float64 ``x`` and ``y`` of its size (not checked)."""
    _dgemv(dgemv, a.shape[0], a.ctypes.data, x.ctypes.data, y.ctypes.data)


@njit(cache=True, nogil=True, inline="always")
def _clip(tau: float, low: float, high: float) -> float:
    """``np.minimum(np.maximum(tau, low), high)`` of one float (a NaN stays NaN)."""
    return low if tau < low else high if tau > high else tau


@njit(cache=True, nogil=True)
def servo_torques(
    q0: float,
    v0: float,
    q1: float,
    v1: float,
    q2: float,
    v2: float,
    q3: float,
    v3: float,
    q4: float,
    v4: float,
    q5: float,
    v5: float,
    q6: float,
    v6: float,
    frame: np.ndarray,
    i: int,
    dgemv: int,
) -> tuple[float, float, float, float, float, float, float]:
    """Physics step ``i``'s joint torques from the joint angles ``q*`` and rates ``v*``:
    ``planned[i] - mass.dot(kp q + kd v)`` clipped to the efforts, each as the drive's
    Python computes it. ``frame`` is the drive's one array (:func:`servo_frame`: the gains,
    the clip, scratch for the gains and their product, the (7, 7) mass matrix and the plan's
    rows, :func:`mass_of` and :func:`planned_of`), ``dgemv`` :func:`numpy_dgemv`'s address."""
    kp, kd = frame[0], frame[1]
    work = frame[_WORK:]
    work[0] = kp * q0 + kd * v0
    work[1] = kp * q1 + kd * v1
    work[2] = kp * q2 + kd * v2
    work[3] = kp * q3 + kd * v3
    work[4] = kp * q4 + kd * v4
    work[5] = kp * q5 + kd * v5
    work[6] = kp * q6 + kd * v6
    _dgemv(dgemv, 7, frame[_MASS:].ctypes.data, work.ctypes.data, work[7:].ctypes.data)
    row = frame[_PLANNED + JOINTS * i :]
    return (
        _clip(row[0] - work[7], frame[2], frame[9]),
        _clip(row[1] - work[8], frame[3], frame[10]),
        _clip(row[2] - work[9], frame[4], frame[11]),
        _clip(row[3] - work[10], frame[5], frame[12]),
        _clip(row[4] - work[11], frame[6], frame[13]),
        _clip(row[5] - work[12], frame[7], frame[14]),
        _clip(row[6] - work[13], frame[8], frame[15]),
    )


def servo_frame(
    kp: float, kd: float, lows: Sequence[float], highs: Sequence[float], steps: int
) -> np.ndarray:
    """The one array :func:`servo_torques` and :func:`plan_rows` read (one argument of the
    call, not five): ``kp``, ``kd``, the seven lows and the seven highs of the clip, room
    for the gains and their product, then for the mass matrix (:func:`mass_of`), for
    ``steps`` rows of the plan (:func:`planned_of`), for their gains, and the plan's fraction
    of the control step at each physics step (``np.arange(1, steps + 1) / steps``); each
    part at a multiple of 64 bytes from the array's start."""
    if not len(lows) == len(highs) == JOINTS:
        raise ValueError(
            f"the clip needs {JOINTS} lows and highs, got {len(lows)} and {len(highs)}"
        )
    if steps < 1:
        raise ValueError(f"the plan needs at least one physics step, got {steps}")
    span = _span(steps)
    frame = np.zeros(_PLANNED + 2 * span + steps)
    frame[0], frame[1] = kp, kd
    frame[2 : 2 + JOINTS], frame[2 + JOINTS : _WORK] = lows, highs
    frame[_PLANNED + 2 * span :] = np.arange(1, steps + 1, dtype=float) / steps
    return frame


def mass_of(frame: np.ndarray) -> np.ndarray:
    """The (7, 7) C-contiguous mass matrix in a :func:`servo_frame` (a view: write it)."""
    return frame[_MASS : _MASS + JOINTS * JOINTS].reshape(JOINTS, JOINTS)


def planned_of(frame: np.ndarray, steps: int) -> np.ndarray:
    """The plan's ``steps`` rows in a :func:`servo_frame` made for ``steps``, one a physics
    step (a view: write it, or let :func:`plan_rows` write it)."""
    return frame[_PLANNED : _PLANNED + JOINTS * steps].reshape(steps, JOINTS)


@njit(cache=True, nogil=True)
def _span(steps: int) -> int:
    """The floats a frame keeps for ``steps`` rows of seven: a multiple of eight."""
    return (JOINTS * steps + 7) // 8 * 8


@njit(cache=True, nogil=True)
def plan_rows(
    s0: float,
    s1: float,
    s2: float,
    s3: float,
    s4: float,
    s5: float,
    s6: float,
    e0: float,
    e1: float,
    e2: float,
    e3: float,
    e4: float,
    e5: float,
    e6: float,
    g0: float,
    g1: float,
    g2: float,
    g3: float,
    g4: float,
    g5: float,
    g6: float,
    dt: float,
    frame: np.ndarray,
    steps: int,
    dgemm: int,
) -> None:
    """The plan's rows of a control step of ``dt`` from joint angles ``s*`` to ``e*`` under
    gravity's torques ``g*``, into ``frame``'s (:func:`planned_of`; its mass matrix written
    first): ``(kp * (start + fractions[:, None] * step) + kd * (step / dt)) @ mass.T +
    gravity``, each operation numpy's (the gains as :func:`.arm_kernels.plan_gains` makes
    them, the product by the ``dgemm`` at ``dgemm`` called as numpy's ``matmul`` calls it,
    :func:`numpy_dgemm`'s address, then the sum)."""
    kp, kd = frame[0], frame[1]
    span = _span(steps)
    planned = frame[_PLANNED:]
    terms = frame[_PLANNED + span :]
    fractions = frame[_PLANNED + 2 * span :]
    start = (s0, s1, s2, s3, s4, s5, s6)
    end = (e0, e1, e2, e3, e4, e5, e6)
    gravity = (g0, g1, g2, g3, g4, g5, g6)
    for j in range(JOINTS):
        step = end[j] - start[j]
        rate = kd * (step / dt)
        for i in range(steps):
            terms[JOINTS * i + j] = kp * (start[j] + fractions[i] * step) + rate
    mass = frame[_MASS:]
    _dgemm(dgemm, steps, JOINTS, terms.ctypes.data, mass.ctypes.data, planned.ctypes.data)
    for i in range(steps):
        for j in range(JOINTS):
            planned[JOINTS * i + j] = planned[JOINTS * i + j] + gravity[j]


def plan_reference(
    start: np.ndarray,
    end: np.ndarray,
    gravity: np.ndarray,
    mass: np.ndarray,
    kp: float,
    kd: float,
    dt: float,
    steps: int,
) -> np.ndarray:
    """numpy's plan rows, as the drive makes them without :func:`plan_rows`."""
    fractions = (np.arange(1, steps + 1, dtype=float) / steps)[:, None]
    step = end - start
    return (kp * (start + fractions * step) + kd * (step / dt)) @ mass.T + gravity


@cache
def numpy_dgemm(steps: int) -> int | None:
    """:func:`openblas_dgemm`'s address where :func:`plan_rows` gives
    :func:`plan_reference`'s bits for ``steps`` physics steps a control step, on seeded
    inputs at scales from 1e-3 to 1e3 (checked once per process and ``steps``); else None."""
    function = openblas_dgemm()
    if function is None or steps < 1:
        return None
    rows = cast("Callable[..., None]", plan_rows)  # its arguments spread from arrays below
    rng = np.random.default_rng(20261225)
    for scale in (1e-3, 1.0, 1e3):
        for _ in range(8):
            kp, kd = 10.0 ** rng.uniform(0.0, 4.0), 10.0 ** rng.uniform(0.0, 2.0)
            frame = servo_frame(kp, kd, [-1.0] * JOINTS, [1.0] * JOINTS, steps)
            mass = mass_of(frame)
            mass[:] = rng.normal(0.0, scale, (JOINTS, JOINTS))
            start, end = rng.normal(0.0, 1.0, (2, JOINTS))
            gravity = rng.normal(0.0, scale, JOINTS)
            dt = 10.0 ** rng.uniform(-3.0, -1.0)
            args = (*start.tolist(), *end.tolist(), *gravity.tolist(), dt)
            rows(*args, frame, steps, function)
            want = plan_reference(start, end, gravity, mass, kp, kd, dt, steps)
            if planned_of(frame, steps).tobytes() != want.tobytes():
                return None
    return function


def direct(dispatcher: Any, *args: Any) -> Callable[..., Any]:
    """``dispatcher``'s compiled function for the types of ``args``, to be called without
    the dispatcher's look at every argument's type: the entry point numba keeps for those
    types once ``dispatcher(*args)`` compiled or loaded it. Only for calls whose arguments
    always have those types (no check is made: an array of another dtype or layout would be
    read wrongly). The dispatcher itself where numba keeps no such entry point."""
    dispatcher(*args)
    overloads = getattr(dispatcher, "overloads", {})
    made = overloads.get(tuple(typeof(a) for a in args))
    entry = getattr(made, "entry_point", None)
    return entry if callable(entry) else dispatcher


@cache
def numpy_dgemv() -> int | None:
    """:func:`openblas_dgemv`'s address where calling it as :func:`matvec` does gives
    numpy's ``dot`` bits on seeded (7, 7) inputs at scales from 1e-3 to 1e3 (checked once per
    process); else None."""
    function = openblas_dgemv()
    if function is None:
        return None
    rng = np.random.default_rng(20261224)
    out = np.empty(JOINTS)
    for scale in (1e-3, 1.0, 1e3):
        for _ in range(16):
            a = rng.normal(0.0, scale, (JOINTS, JOINTS))
            x = rng.normal(0.0, scale, JOINTS)
            matvec(function, a, x, out)
            if out.tobytes() != a.dot(x).tobytes():
                return None
    return function
