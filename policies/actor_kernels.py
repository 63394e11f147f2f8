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
from collections.abc import Callable
from functools import cache
from typing import Any, cast

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["ACT_NONE", "ACT_RELU", "ACT_TANH", "PLAN_COLUMNS", "forward", "torch_blas"]

#: A layer's activation in the plan.
ACT_NONE, ACT_RELU, ACT_TANH = 0, 1, 2
#: A plan row: the weight's, bias's, input's and output's addresses, the output width, the
#: activation, and the address of the layer's ten BLAS arguments (int32 words: the two
#: transpose letters, m, n, k, lda, ldb, ldc, then alpha and beta as float32).
PLAN_COLUMNS = 7
#: torch's mode for MKL's vector maths (``VML_HA | VML_FTZDAZ_OFF | VML_ERRMODE_IGNORE``).
_VML_MODE = 0x00000002 | 0x00140000 | 0x00000100


@cache
def torch_blas() -> tuple[int, int] | None:
    """The addresses of ``sgemm_`` and ``vmsTanh`` in the ``libtorch_cpu`` torch has loaded,
    or None where torch is not an MKL build or its library is not found by that name."""
    import torch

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


def _floats_at_typed(typingctx, address):  # type: ignore[no-untyped-def]  # numba's signature
    """A float32 pointer at an integer address."""
    sig = types.CPointer(types.float32)(types.int64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.float32)))

    return sig, codegen


def _sgemm_typed(typingctx, function, arguments, a, b, c):  # type: ignore[no-untyped-def]
    """Call the Fortran ``sgemm_`` at ``function`` with its scalar arguments at
    ``arguments`` (ten int32 words as :data:`PLAN_COLUMNS` says) and matrices ``a``, ``b``,
    ``c`` (addresses)."""
    sig = types.void(types.int64, types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        fn_address, base, pa, pb, pc = args
        byte_ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [byte_ptr] * 13)
        fn = builder.inttoptr(fn_address, fnty.as_pointer())

        def word(i: int) -> ir.Value:
            return builder.inttoptr(builder.add(base, ir.Constant(base.type, 4 * i)), byte_ptr)

        def at(x: ir.Value) -> ir.Value:
            return builder.inttoptr(x, byte_ptr)

        # transa, transb, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc
        builder.call(
            fn,
            [word(0), word(1), word(2), word(3), word(4), word(8), at(pa), word(5), at(pb)]
            + [word(6), word(9), at(pc), word(7)],
        )
        return context.get_dummy_value()

    return sig, codegen


def _vtanh_typed(typingctx, function, n, x):  # type: ignore[no-untyped-def]
    """Call MKL's ``vmsTanh(n, x, x, mode)`` at ``function``: tanh of ``n`` floats at ``x``,
    in place."""
    sig = types.void(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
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
def forward(
    plan: np.ndarray, sgemm: int, vtanh: int, low: np.ndarray, span: np.ndarray
) -> np.ndarray:
    """The action of the input the plan's first layer reads (a new float32 array): every
    layer of ``plan`` (rows as :data:`PLAN_COLUMNS` says) in order, then ``low + 0.5 *
    (squashed + 1) * span`` on the last layer's output."""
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
    last = plan.shape[0] - 1
    squashed = _floats_at(plan[last, 3])
    n = low.shape[0]
    action = np.empty(n, np.float32)
    half, one = np.float32(0.5), np.float32(1.0)
    for i in range(n):
        action[i] = low[i] + half * (squashed[i] + one) * span[i]
    return action
