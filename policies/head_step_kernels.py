"""One compiled call for a painting policy's step after its tracing rules: the network
input's scaling, the forward pass and the command (the frame, the cap, the filter and the
settle-first hold), :meth:`.head.HeadRun.serve`'s bits on the observation the rules show.

The ``open`` protocol's policies turn their output into the env's command in their
waypoint frame, cap it and low-pass filter it, and hold x-y until the first touch; served
by the head that is a dozen Python calls a step (the product, the pass, the output's list,
the clip, the command's kernel and its nineteen arguments, the array). Here it is one call:
:func:`serve_head` takes the same operations as those calls in their order (the product as
:func:`.actor_kernels.serve_plain` writes it, the pass through the very BLAS kernels,
the affine map to the bounds as :func:`.actor_kernels.forward_into` takes it, the clip as
:meth:`.head_command.PolicyCommand.values` takes it on floats, then
:func:`.head_kernels.command` itself). The tracing rules (their corner memory) stay in
Python: they decide the observation shown and whether x-y is held, and the call is given
both.

:func:`head_step` makes a step only where the pass is compiled and reads the input the head
writes, and the step gives the head's own bits on seeded probe observations (once per kind
of step and process); ``tests/policies/test_head_step.py`` holds the two equal bit for bit.
Importing this module imports numba; :class:`.serving.PolicyStep` imports it only where the
pass is compiled.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)
from acord_bench.policies.actor_kernels import CompiledPass, _floats_at, _layers
from acord_bench.policies.head_command import (
    COMMAND_CAPPED,
    COMMAND_CLIPS_ONLY,
    COMMAND_FILTERING,
    COMMAND_WAYPOINT,
)
from acord_bench.policies.head_kernels import command as _command

if TYPE_CHECKING:
    from acord_bench.policies.actor import ActorRun
    from acord_bench.policies.head import HeadRun

__all__ = ["HeadStep", "head_step", "serve_head", "serve_head_sliders"]

#: A head step's ``head`` plan (int64): the addresses of ``sgemm_`` and ``vtanh``, the
#: command's flags, where the observation holds the first waypoint offset and the previous
#: command, the filter's axes as bits, then the observation entries the network is given.
_SGEMM, _VTANH, _FLAGS, _W, _P, _AXES, _PICKS = 0, 1, 2, 3, 4, 5, 6


@njit(cache=True, nogil=True)
def _clipped(low: np.ndarray, span: np.ndarray, squashed: np.ndarray, i: int) -> float:
    """Action entry ``i``: ``low + 0.5 * (squashed + 1) * span`` in float32, then clipped to
    [-1, 1] as a float (NaN and -0.0 passed)."""
    half, one = np.float32(0.5), np.float32(1.0)
    v = float(low[i] + half * (squashed[i] + one) * span[i])
    return -1.0 if v < -1.0 else 1.0 if v > 1.0 else v


@njit(cache=True, nogil=True)
def serve_head(
    plan: np.ndarray,
    head: np.ndarray,
    factors: np.ndarray,
    low: np.ndarray,
    span: np.ndarray,
    floats: np.ndarray,
    shown: np.ndarray,
    command: np.ndarray,
    hold_xy: bool,
) -> None:
    """The float32 four-axis ``command`` for the float32 observation ``shown`` (the tracing
    rules' view): the picked entries times their float32 ``factors`` into the network
    input's first entries, the pass, the action (two entries: after zero x-y) clipped to
    [-1, 1], then unless the command only clips :func:`.head_kernels.command` with the
    ``floats`` (the cap, its test, the filter's factors, the frame's shortening test), and
    x-y zero where ``hold_xy``."""
    x = _floats_at(plan[0, 2])
    for i in range(factors.shape[0]):
        x[i] = shown[head[_PICKS + i]] * factors[i]
    _layers(plan, head[_SGEMM], head[_VTANH])
    squashed = _floats_at(plan[plan.shape[0] - 1, 3])
    if low.shape[0] == 4:
        a0, a1 = _clipped(low, span, squashed, 0), _clipped(low, span, squashed, 1)
        a2, a3 = _clipped(low, span, squashed, 2), _clipped(low, span, squashed, 3)
    else:
        a0 = a1 = 0.0
        a2, a3 = _clipped(low, span, squashed, 0), _clipped(low, span, squashed, 1)
    flags = head[_FLAGS]
    if not flags & COMMAND_CLIPS_ONLY:
        waypoint, filtering = flags & COMMAND_WAYPOINT != 0, flags & COMMAND_FILTERING != 0
        w, p = head[_W], head[_P]
        r0 = float(shown[w]) if waypoint else 0.0
        r1 = float(shown[w + 1]) if waypoint else 0.0
        p0 = float(shown[p]) if filtering else 0.0
        p1 = float(shown[p + 1]) if filtering else 0.0
        p2 = float(shown[p + 2]) if filtering else 0.0
        p3 = float(shown[p + 3]) if filtering else 0.0
        a0, a1, a2, a3 = _command(
            a0,
            a1,
            a2,
            a3,
            r0,
            r1,
            p0,
            p1,
            p2,
            p3,
            waypoint,
            flags & COMMAND_CAPPED != 0,
            floats[0],
            floats[1],
            filtering,
            floats[2],
            floats[3],
            head[_AXES],
            floats[4],
        )
    if hold_xy:
        a0 = a1 = 0.0
    command[0], command[1], command[2], command[3] = a0, a1, a2, a3


@njit(cache=True, nogil=True)
def serve_head_sliders(
    plan: np.ndarray,
    head: np.ndarray,
    factors: np.ndarray,
    low: np.ndarray,
    span: np.ndarray,
    floats: np.ndarray,
    shown: np.ndarray,
    command: np.ndarray,
    hold_xy: bool,
    sliders: np.ndarray,
    at: int,
) -> None:
    """ACORD's step: the two float64 ``sliders`` rounded to float32 (as ``astype`` rounds)
    written into the network input at ``at`` and ``at + 1``, then :func:`serve_head`."""
    x = _floats_at(plan[0, 2])
    x[at] = np.float32(sliders[0])
    x[at + 1] = np.float32(sliders[1])
    serve_head(plan, head, factors, low, span, floats, shown, command, hold_xy)


@dataclass(frozen=True)
class HeadStep:
    """What :func:`serve_head` takes for one running head and forward pass: the pass's plan
    and bounds, the ``head`` plan (int64, as ``_PICKS`` and the names before it say), the
    float32 ``factors`` of the picked entries, the command's ``floats``, and the raw
    observation's ``shape``."""

    compiled: CompiledPass
    head: np.ndarray
    factors: np.ndarray
    floats: np.ndarray
    shape: tuple[int]
    plan: np.ndarray = field(init=False, repr=False, compare=False)
    low: np.ndarray = field(init=False, repr=False, compare=False)
    span: np.ndarray = field(init=False, repr=False, compare=False)
    serve: Callable[..., None] = field(init=False, repr=False, compare=False)
    sliders: Callable[..., None] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c = self.compiled
        object.__setattr__(self, "plan", c.plan)
        object.__setattr__(self, "low", c.low)
        object.__setattr__(self, "span", c.span)
        object.__setattr__(self, "serve", serve_head)
        object.__setattr__(self, "sliders", serve_head_sliders)

    def __call__(self, shown: np.ndarray, command: np.ndarray, hold_xy: bool) -> None:
        """:func:`serve_head` on ``shown`` (flat float32 of :attr:`shape`) into ``command``."""
        serve_head(
            self.plan,
            self.head,
            self.factors,
            self.low,
            self.span,
            self.floats,
            shown,
            command,
            hold_xy,
        )


#: Head steps (the pass's architecture, the picked entries, their factors, the command's
#: arguments) that gave the head's own bits on the probe observations in this process, and
#: those that did not.
_PROBED: dict[tuple[object, ...], bool] = {}


def head_step(head: HeadRun, run: ActorRun) -> HeadStep | None:
    """The one-call step of ``head`` serving ``run`` after its rules (:func:`serve_head`)
    where the head decides every step (:meth:`.head.HeadRun.step_inputs`), the run's pass
    is compiled and reads the network input the head writes, the action has 2 or 4 entries,
    and the step gives the head's own bits on probe observations (once per kind of step and
    process); else None (the head serves)."""
    compiled = cast("CompiledPass | None", run._compiled)
    inputs = head.step_inputs()
    if compiled is None or inputs is None:
        return None
    picks, factors, size, (flags, w, p, axes, floats) = inputs
    x = run.x
    if (
        x.dtype != np.float32
        or x.ndim != 1
        or not x.flags.c_contiguous
        or x.ctypes.data != int(compiled.plan[0, 2])
        or len(compiled.low) not in (2, 4)
        or len(picks) > len(x)
        or not (0 <= w <= size - 2 and 0 <= p <= size - 4)
        or (len(picks) and not 0 <= min(picks) <= max(picks) < size)
    ):
        return None
    plan = np.array([compiled.sgemm, compiled.vtanh, flags, w, p, axes, *picks], np.int64)
    step = HeadStep(
        compiled,
        plan,
        np.ascontiguousarray(factors, np.float32),
        np.array(floats, np.float64),
        (size,),
    )
    key = (
        tuple(map(tuple, compiled.plan[:, 4:6].tolist())),
        tuple(compiled.arguments.reshape(-1).tolist()),
        tuple(plan[2:].tolist()),
        step.factors.tobytes(),
        step.floats.tobytes(),
    )
    if key not in _PROBED:
        _PROBED[key] = _agrees(step, head, run)
    return step if _PROBED[key] else None


def _agrees(step: HeadStep, head: HeadRun, run: ActorRun) -> bool:
    """Whether ``step`` gives the head's command (its pass and command on the shown
    observation, x-y held or not) on seeded observations at scales from 0.001 to 10 (the
    network input and the rules' touch restored after)."""
    saved, touched = run.x.copy(), head.rules.touched
    rng = np.random.default_rng(20240613)
    try:
        for scale in (0.001, 0.01, 0.1, 1.0, 10.0):
            for i in range(6):
                shown = rng.normal(0.0, scale, step.shape).astype(np.float32)
                head.rules.touched = bool(i % 2)
                hold = head.rules.holds_xy
                output = head._forward(run, shown)
                expected = np.array(head.command_values(output, shown), dtype=np.float32)
                command = np.empty(4, np.float32)
                step(shown, command, hold)
                if command.tobytes() != expected.tobytes():
                    return False
    finally:
        run.x[:] = saved
        head.rules.touched = touched
    return True
