"""One compiled (numba) call for :class:`.actor.ActorRun`'s forward pass, through the very
kernels torch runs, so the same bits.

A step's action is three ``torch.addmm`` calls, two ReLUs and a tanh on a batch of one, and
torch's own dispatch costs several times the arithmetic there (about 30 us of a 40 us
forward). Here the whole pass is one call: for each layer the bias is copied into the
layer's output buffer and the BLAS ``sgemm_`` that torch's CPU ``addmm`` calls is called
on the same buffers with the arguments torch gives it for a row vector times a transposed
weight (``"T", "N", m=out, n=1, k=in, alpha=1, W, lda=in, h, ldb=in, beta=1, out,
ldc=out``); a ReLU is ``0 if x < 0 else x`` (torch's: NaN and -0.0 kept); a tanh is the
MKL vector function torch's CPU tanh calls (``vmsTanh``, high accuracy, denormals kept,
errors ignored); the affine map to the action bounds is numpy's float32 operations in
numpy's order. Both functions are found in the ``libtorch_cpu`` torch has loaded (an MKL
build: the x86-64 wheels); elsewhere :func:`torch_blas` gives None and torch runs the pass.

:class:`.actor.ActorRun` checks this path against torch's on probe inputs before it uses it,
and ``tests/policies/test_actor_kernels.py`` holds the two equal bit for bit. The code holds
no address (the functions' and the buffers' come in an ``int64`` plan), so numba's cache
keeps it across processes. Importing this module imports numba; :mod:`.actor` does so only
when a run is made, and keeps torch's pass where numba is missing or
``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import torch
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)

if TYPE_CHECKING:
    from acord_bench.policies.actor import ActorRun
    from acord_bench.policies.head import HeadRun

__all__ = [
    "ACT_NONE",
    "ACT_RELU",
    "ACT_TANH",
    "PLAN_COLUMNS",
    "CompiledPass",
    "PlainStep",
    "compiled_pass",
    "forward",
    "forward_into",
    "plain_step",
    "serve_plain",
    "serve_sliders",
    "torch_blas",
]

#: A layer's activation in the plan.
ACT_NONE, ACT_RELU, ACT_TANH = 0, 1, 2
#: A plan row: the weight's, bias's, input's and output's addresses, the output width, the
#: activation, and the address of the layer's ten BLAS arguments (int32 words: the two
#: transpose letters, m, n, k, lda, ldb, ldc, then alpha and beta as float32).
PLAN_COLUMNS = 7
#: torch's mode for MKL's vector maths (``VML_HA | VML_FTZDAZ_OFF | VML_ERRMODE_IGNORE``).
_VML_MODE = 0x00000002 | 0x00140000 | 0x00000100


#: How numba's intrinsics emit their code: (target context, IR builder, signature, args).
Codegen = Callable[[Any, ir.IRBuilder, object, Any], Any]


@cache
def torch_blas() -> tuple[int, int] | None:
    """The addresses of ``sgemm_`` and ``vmsTanh`` in the ``libtorch_cpu`` torch has loaded,
    or None where torch is not an MKL build or its library is not found by that name."""
    if not torch.backends.mkl.is_available():
        return None
    path = os.path.join(os.path.dirname(torch.__file__), "lib", "libtorch_cpu.so")
    if not os.path.exists(path):
        return None
    try:
        library = ctypes.CDLL(path)  # the library already loaded: the same handle
        sgemm, vtanh = library.sgemm_, library.vmsTanh
    except (OSError, AttributeError):
        return None
    address = ctypes.c_void_p
    return int(ctypes.cast(sgemm, address).value or 0), int(ctypes.cast(vtanh, address).value or 0)


def _floats_at_typed(typingctx: object, address: object) -> tuple[object, Codegen]:
    """A float32 pointer at an integer address."""
    sig = types.CPointer(types.float32)(types.int64)

    def codegen(context: Any, builder: ir.IRBuilder, signature: object, args: Any) -> Any:
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.float32)))

    return sig, codegen


def _sgemm_typed(
    typingctx: object, function: object, arguments: object, a: object, b: object, c: object
) -> tuple[object, Codegen]:
    """Call the Fortran ``sgemm_`` at ``function`` with its scalar arguments at
    ``arguments`` (ten int32 words as :data:`PLAN_COLUMNS` says) and matrices ``a``, ``b``,
    ``c`` (addresses)."""
    sig = types.void(types.int64, types.int64, types.int64, types.int64, types.int64)

    def codegen(context: Any, builder: ir.IRBuilder, signature: object, args: Any) -> Any:
        fn_address, base, pa, pb, pc = args
        byte_ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [byte_ptr] * 13)
        fn = builder.inttoptr(fn_address, fnty.as_pointer())

        def word(i: int) -> Any:
            return builder.inttoptr(builder.add(base, ir.Constant(base.type, 4 * i)), byte_ptr)

        def at(x: Any) -> Any:
            return builder.inttoptr(x, byte_ptr)

        # transa, transb, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc
        builder.call(
            fn,
            [word(0), word(1), word(2), word(3), word(4), word(8), at(pa), word(5), at(pb)]
            + [word(6), word(9), at(pc), word(7)],
        )
        return context.get_dummy_value()

    return sig, codegen


def _vtanh_typed(
    typingctx: object, function: object, n: object, x: object
) -> tuple[object, Codegen]:
    """Call MKL's ``vmsTanh(n, x, x, mode)`` at ``function``: tanh of ``n`` floats at ``x``,
    in place."""
    sig = types.void(types.int64, types.int64, types.int64)

    def codegen(context: Any, builder: ir.IRBuilder, signature: object, args: Any) -> Any:
        fn_address, count, px = args
        byte_ptr = ir.IntType(8).as_pointer()
        i32, i64 = ir.IntType(32), ir.IntType(64)
        fnty = ir.FunctionType(ir.VoidType(), [i32, byte_ptr, byte_ptr, i64])
        fn = builder.inttoptr(fn_address, fnty.as_pointer())
        x_ptr = builder.inttoptr(px, byte_ptr)
        builder.call(fn, [builder.trunc(count, i32), x_ptr, x_ptr, ir.Constant(i64, _VML_MODE)])
        return context.get_dummy_value()

    return sig, codegen


# The intrinsics as the jitted code calls them (integer addresses in, what they say out).
_floats_at = cast("Callable[[int], Any]", intrinsic(_floats_at_typed))
_sgemm = cast("Callable[[int, int, int, int, int], None]", intrinsic(_sgemm_typed))
_vtanh = cast("Callable[[int, int, int], None]", intrinsic(_vtanh_typed))


@njit(cache=True, nogil=True)
def _layers(plan: np.ndarray, sgemm: int, vtanh: int) -> None:
    """Every layer of ``plan`` (rows as :data:`PLAN_COLUMNS` says) in order: the bias copied
    into the output, BLAS's product added, the activation in place."""
    for layer in range(plan.shape[0]):
        weight, bias, x, out = plan[layer, 0], plan[layer, 1], plan[layer, 2], plan[layer, 3]
        width, activation, arguments = plan[layer, 4], plan[layer, 5], plan[layer, 6]
        out_ptr, bias_ptr = _floats_at(out), _floats_at(bias)
        for i in range(width):
            out_ptr[i] = bias_ptr[i]
        _sgemm(sgemm, arguments, weight, x, out)
        if activation == ACT_RELU:
            for i in range(width):
                if out_ptr[i] < 0:
                    out_ptr[i] = 0.0
        elif activation == ACT_TANH:
            _vtanh(vtanh, width, out)


@njit(cache=True, nogil=True)
def forward_into(
    plan: np.ndarray, sgemm: int, vtanh: int, low: np.ndarray, span: np.ndarray, action: np.ndarray
) -> None:
    """The action of the input the plan's first layer reads, into the float32 ``action``:
    every layer of ``plan`` (rows as :data:`PLAN_COLUMNS` says) in order, then ``low + 0.5 *
    (squashed + 1) * span`` on the last layer's output. (Nothing is returned: a returned
    array costs numba a boxing, and an unpickling of the array's type, each call.)"""
    _layers(plan, sgemm, vtanh)
    squashed = _floats_at(plan[plan.shape[0] - 1, 3])
    half, one = np.float32(0.5), np.float32(1.0)
    for i in range(low.shape[0]):
        action[i] = low[i] + half * (squashed[i] + one) * span[i]


@njit(cache=True, nogil=True)
def forward(
    plan: np.ndarray, sgemm: int, vtanh: int, low: np.ndarray, span: np.ndarray
) -> np.ndarray:
    """:func:`forward_into` a new float32 array."""
    action = np.empty(low.shape[0], np.float32)
    forward_into(plan, sgemm, vtanh, low, span, action)
    return action


#: A plain step's ``head`` plan: the addresses of ``sgemm_`` and ``vtanh``, where the
#: observation holds the tip height, then the observation entries the network is given.
_SGEMM, _VTANH, _TIP_Z, _PICKS = 0, 1, 2, 3


@njit(cache=True, nogil=True)
def serve_plain(
    plan: np.ndarray,
    head: np.ndarray,
    factors: np.ndarray,
    low: np.ndarray,
    span: np.ndarray,
    raw: np.ndarray,
    command: np.ndarray,
) -> bool:
    """A plain head's step (:meth:`.head.HeadRun.serve` of a head with no tracing rule, no
    held decision and a command that only clips) on the float32 observation ``raw``, in one
    call: the picked entries times their float32 ``factors`` (a float32 product each, as
    numpy's multiply) into the network input's first entries, :func:`forward`'s pass, and
    the action clipped to [-1, 1] (NaN and -0.0 passed) into the float32 ``command`` (a
    two-entry action after zero x-y). Whether the tip touches (its height <= 0)."""
    x = _floats_at(plan[0, 2])
    for i in range(factors.shape[0]):
        x[i] = raw[head[_PICKS + i]] * factors[i]
    _layers(plan, head[_SGEMM], head[_VTANH])
    squashed = _floats_at(plan[plan.shape[0] - 1, 3])
    n = low.shape[0]
    first = 4 - n
    for i in range(first):
        command[i] = 0.0
    half, one = np.float32(0.5), np.float32(1.0)
    for i in range(n):
        v = low[i] + half * (squashed[i] + one) * span[i]
        command[first + i] = -1.0 if v < -1.0 else 1.0 if v > 1.0 else v
    return bool(raw[head[_TIP_Z]] <= 0.0)


@njit(cache=True, nogil=True)
def serve_sliders(
    plan: np.ndarray,
    head: np.ndarray,
    factors: np.ndarray,
    low: np.ndarray,
    span: np.ndarray,
    raw: np.ndarray,
    command: np.ndarray,
    sliders: np.ndarray,
    at: int,
) -> int:
    """ACORD's step: the two float64 ``sliders`` rounded to float32 (as ``astype`` rounds)
    written into the network input at ``at`` and ``at + 1``, then :func:`serve_plain`; 1
    where the tip touches, else 0. Where either rounded value is not in [0, 1] (NaN too)
    nothing is written nor served: -1 (the caller's checks, clip and warning take it)."""
    k0, k1 = np.float32(sliders[0]), np.float32(sliders[1])
    if not (k0 >= 0.0 and k0 <= 1.0 and k1 >= 0.0 and k1 <= 1.0):
        return -1
    x = _floats_at(plan[0, 2])
    x[at] = k0
    x[at + 1] = k1
    return 1 if serve_plain(plan, head, factors, low, span, raw, command) else 0


@dataclass(frozen=True)
class CompiledPass:
    """What :func:`forward_into` takes for one :class:`.actor.ActorRun`: its plan (the
    buffers' addresses: the run keeps the tensors alive), the BLAS arguments the plan points
    into, the two functions' addresses, the bounds and the action's buffer; :meth:`__call__`
    runs it and gives a copy of the action (a new float32 array)."""

    plan: np.ndarray
    arguments: np.ndarray
    sgemm: int
    vtanh: int
    low: np.ndarray
    span: np.ndarray
    action: np.ndarray

    def __call__(self) -> np.ndarray:
        action = self.action
        forward_into(self.plan, self.sgemm, self.vtanh, self.low, self.span, action)
        return action.copy()


#: A forward pass's layers as :class:`.actor.ActorRun` holds them: (bias, input, transposed
#: weight, output) and the activation applied to the output in place.
Layers = Sequence[tuple[tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], object]]

#: Architectures (each layer's width in and out, and activation) whose compiled pass gave
#: torch's bits on the probe inputs in this process, and those whose pass did not.
_PROBED: dict[tuple[tuple[int, int, int], ...], bool] = {}


def compiled_pass(
    layers: Layers,
    low: np.ndarray,
    span: np.ndarray,
    x: np.ndarray,
    torch_pass: Callable[[], np.ndarray],
) -> CompiledPass | None:
    """The compiled pass of ``layers`` (reading ``x``, the first layer's input) where
    torch's MKL is here, every buffer is a contiguous float32 tensor of the shapes torch's
    ``addmm`` hands BLAS as the kernel does, every activation is an in-place ReLU or tanh,
    and the pass gives ``torch_pass``'s bits on probe inputs (once per architecture and
    process); else None, and torch runs the pass."""
    functions = torch_blas()
    if functions is None:
        return None
    codes: dict[object, int] = {torch.Tensor.relu_: ACT_RELU, torch.Tensor.tanh_: ACT_TANH}
    plan = np.zeros((len(layers), PLAN_COLUMNS), np.int64)
    arguments = np.zeros((len(layers), 10), np.int32)
    shape: list[tuple[int, int, int]] = []
    for i, ((bias, h, weight_t, out), activation) in enumerate(layers):
        weight = weight_t.t()
        code = codes.get(activation)  # other activations: torch's pass
        width, inputs = weight.shape
        if (
            code is None
            or any(
                t.dtype != torch.float32 or t.device.type != "cpu" or not t.is_contiguous()
                for t in (bias, h, weight, out)
            )
            or width < 2
            or inputs < 2
            or h.shape != (1, inputs)
            or out.shape != (1, width)
        ):
            return None
        words = arguments[i]
        words[:8] = (ord("T"), ord("N"), width, 1, inputs, inputs, inputs, width)
        words[8:] = np.array([1.0, 1.0], np.float32).view(np.int32)
        addresses = (weight.data_ptr(), bias.data_ptr(), h.data_ptr(), out.data_ptr())
        plan[i] = (*addresses, width, code, words.ctypes.data)
        shape.append((inputs, width, code))
    low, span = np.ascontiguousarray(low), np.ascontiguousarray(span)
    if any(b.dtype != np.float32 or b.shape != (plan[-1, 4],) for b in (low, span)):
        return None
    action = np.empty(len(low), np.float32)
    compiled = CompiledPass(plan, arguments, *functions, low, span, action)
    key = tuple(shape)
    if key not in _PROBED:
        _PROBED[key] = _agrees(compiled, x, torch_pass)
    return compiled if _PROBED[key] else None


def _agrees(compiled: CompiledPass, x: np.ndarray, torch_pass: Callable[[], np.ndarray]) -> bool:
    """Whether ``compiled`` gives ``torch_pass``'s bits on seeded inputs written into
    ``x`` at scales from 0.01 to 10 (``x`` restored after)."""
    saved = x.copy()
    rng = np.random.default_rng(20240611)
    try:
        for scale in (0.01, 0.1, 1.0, 10.0):
            for _ in range(4):
                x[:] = rng.normal(0.0, scale, x.shape)
                expected = torch_pass().view(np.uint32)
                if not np.array_equal(expected, compiled().view(np.uint32)):
                    return False
    finally:
        x[:] = saved
    return True


@dataclass(frozen=True)
class PlainStep:
    """What :func:`serve_plain` takes for one running head and forward pass: the pass, the
    ``head`` plan (int64: the two functions' addresses, where the tip height is, the picked
    entries), their float32 ``factors``, and the raw observation's ``shape``."""

    compiled: CompiledPass
    head: np.ndarray
    factors: np.ndarray
    shape: tuple[int]
    # the pass's plan and bounds, and the two kernels, as a controller's step calls them
    # (each one attribute away: a step is a few microseconds, a lookup tens of nanoseconds)
    plan: np.ndarray = field(init=False, repr=False, compare=False)
    low: np.ndarray = field(init=False, repr=False, compare=False)
    span: np.ndarray = field(init=False, repr=False, compare=False)
    serve: Callable[..., bool] = field(init=False, repr=False, compare=False)
    sliders: Callable[..., int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c = self.compiled
        object.__setattr__(self, "plan", c.plan)
        object.__setattr__(self, "low", c.low)
        object.__setattr__(self, "span", c.span)
        object.__setattr__(self, "serve", serve_plain)
        object.__setattr__(self, "sliders", serve_sliders)

    def __call__(self, raw: np.ndarray, command: np.ndarray) -> bool:
        """:func:`serve_plain` on ``raw`` (flat float32 of :attr:`shape`) into ``command``."""
        return serve_plain(self.plan, self.head, self.factors, self.low, self.span, raw, command)


#: Plain steps (the pass's architecture, the picked entries and their factors) that gave
#: the head's own serve's bits on the probe inputs in this process, and those that did not.
_PLAIN_PROBED: dict[tuple[object, ...], bool] = {}


def plain_step(head: HeadRun, run: ActorRun) -> PlainStep | None:
    """The one-call step of ``head`` serving ``run`` (:func:`serve_plain`) where the head is
    plain (:meth:`.head.HeadRun.plain_inputs`), the run's pass is compiled and reads the
    network input the head writes, the action has 2 or 4 entries, and the step gives the
    head's own :meth:`~.head.HeadRun.serve` bits on probe inputs (once per kind of step and
    process); else None (the head serves)."""
    # (the run's pass is this module's CompiledPass; the cast names it as this module does)
    compiled = cast("CompiledPass | None", run._compiled)
    inputs = head.plain_inputs()
    if compiled is None or inputs is None:
        return None
    picks, factors, tip_z, size = inputs
    x = run.x
    if (
        x.dtype != np.float32
        or x.ndim != 1
        or not x.flags.c_contiguous
        or x.ctypes.data != int(compiled.plan[0, 2])
        or len(compiled.low) not in (2, 4)
        or len(picks) > len(x)
        or not 0 <= tip_z < size
        or (len(picks) and not 0 <= min(picks) <= max(picks) < size)
    ):
        return None
    plan = np.array([compiled.sgemm, compiled.vtanh, tip_z, *picks], np.int64)
    step = PlainStep(compiled, plan, np.ascontiguousarray(factors, np.float32), (size,))
    key = (
        tuple(map(tuple, compiled.plan[:, 4:6].tolist())),
        tuple(compiled.arguments.reshape(-1).tolist()),
        tuple(picks),
        step.factors.tobytes(),
    )
    if key not in _PLAIN_PROBED:
        _PLAIN_PROBED[key] = _plain_agrees(step, head, run)
    return step if _PLAIN_PROBED[key] else None


def _plain_agrees(step: PlainStep, head: HeadRun, run: ActorRun) -> bool:
    """Whether ``step`` gives ``head.serve``'s command and touch on seeded observations at
    scales from 0.001 to 10 (the network input and the head's touch restored after)."""
    saved, touched = run.x.copy(), head.rules.touched
    rng = np.random.default_rng(20240612)
    try:
        for scale in (0.001, 0.01, 0.1, 1.0, 10.0):
            for _ in range(4):
                raw = rng.normal(0.0, scale, step.shape).astype(np.float32)
                head.rules.touched = False
                expected = np.array(head.serve(raw, run), dtype=np.float32)
                expected_touch = head.rules.touched
                command = np.empty(4, np.float32)
                if step(raw, command) != expected_touch:
                    return False
                if command.tobytes() != expected.tobytes():
                    return False
    finally:
        run.x[:] = saved
        head.rules.touched = touched
    return True
