"""What a painting policy's output becomes: the env's command, read in its action frame,
capped, low-pass filtered, and held for its action repeat.

Part of the policy head (:mod:`acord_bench.policies.head`). The functions
(:func:`waypoint_frame_to_world`, :func:`cap_speed`, :func:`low_pass`) say each step on
arrays; :class:`PolicyCommand`, which the head runs every control step, takes the same IEEE
operations in the same order on the four entries as plain floats (a numpy call on a
four-vector costs more than its arithmetic), each float32 result rounded as numpy rounds it,
so its commands are the functions' to the bit (``tests/policies/test_head.py`` checks
it). No torch and no training library here.
"""

from __future__ import annotations

from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from acord_bench.kernel_loader import load_kernels
from acord_bench.policies.head_manifest import ACTION_FRAMES
from acord_bench.policies.head_observation import layout, waypoint_direction

__all__ = [
    "COMMAND_CAPPED",
    "COMMAND_CLIPS_ONLY",
    "COMMAND_FILTERING",
    "COMMAND_WAYPOINT",
    "HeldDecision",
    "PolicyCommand",
    "cap_speed",
    "low_pass",
    "waypoint_frame_to_world",
]

_F32 = np.dtype(np.float32)


#: An x-y pair whose ``x * x + y * y`` is below this share of a length's square is surely no
#: longer than that length as ``np.hypot`` computes it (within an ulp of the true length;
#: the sum of squares is within two float64 ulps of its square: the margin is far wider),
#: so the hypot, which only decides whether to shorten it, need not be taken.
_SURELY_SHORTER = 1.0 - 1e-6


Hypot = Callable[[float, float], float]

#: :meth:`PolicyCommand.compiled_arguments`' flags: the waypoint frame, the cap, the filter,
#: and a command that only clips.
COMMAND_WAYPOINT, COMMAND_CAPPED, COMMAND_FILTERING, COMMAND_CLIPS_ONLY = 1, 2, 4, 8


def _np_hypot64(x: float, y: float) -> float:
    return float(np.hypot(x, y))


def _np_hypot32(x: float, y: float) -> float:
    return float(np.hypot(np.float32(x), np.float32(y)))


def _kernels() -> ModuleType | None:
    """The compiled command and lengths (:mod:`.head_kernels`, imported on the first command
    made), or None where numba is missing or ``ACORD_BENCH_NUMPY_KERNELS=1``. The same
    bits."""
    return load_kernels("acord_bench.policies.head_kernels")


def _hypots() -> tuple[Hypot, Hypot]:
    """``np.hypot`` of two float64 numbers and of two float32 values (as floats, in and
    out): the compiled twins where :func:`_kernels` has them, else numpy's."""
    kernels = _kernels()
    if kernels is None:
        return _np_hypot64, _np_hypot32
    return kernels.hypot64, kernels.hypot32


def _frame_xy(
    a0: float, a1: float, direction: tuple[float, float] | None, hypot: Hypot = _np_hypot64
) -> tuple[float, float]:
    """The x-y of a ``waypoint``-frame action (along, across) in world x-y, in float64,
    shortened to length 1 at most (:func:`waypoint_frame_to_world`); ``hypot``: the length
    (``np.hypot``'s, or its twin's)."""
    al0, al1 = (1.0, 0.0) if direction is None else direction
    # float(a0) * along + float(a1) * across, across = (-along[1], along[0])
    x = a0 * al0 + a1 * -al1
    y = a0 * al1 + a1 * al0
    if not x * x + y * y < _SURELY_SHORTER:  # NaN too
        speed = hypot(x, y)
        if speed > 1.0:
            x, y = x / speed, y / speed
    return x, y


def low_pass(
    action: np.ndarray, previous: np.ndarray, beta: float, axes: Sequence[int] | None = None
) -> np.ndarray:
    """The policies' action filter: ``beta * previous + (1 - beta) * clip(action, -1, 1)``
    on ``axes`` (``None``: all 4; the other entries pass clipped but unfiltered).
    ``previous`` is the command the env applied last."""
    action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
    if not beta:
        return action
    on = slice(None) if axes is None else list(axes)
    action[on] = beta * np.asarray(previous, dtype=np.float32)[on] + (1.0 - beta) * action[on]
    return action


def cap_speed(action: np.ndarray, cap: float | None) -> np.ndarray:
    """The policies' x-y speed cap: an x-y command longer than ``cap`` (a share of full
    speed) is scaled down to that length, its direction kept; ``None``: no cap."""
    action = np.asarray(action, dtype=np.float32)
    if cap is None:
        return action
    speed = float(np.hypot(action[0], action[1]))
    if speed <= cap:
        return action
    out = action.copy()
    out[:2] *= cap / speed
    return out


def waypoint_frame_to_world(action: np.ndarray, observation: np.ndarray) -> np.ndarray:
    """A ``waypoint``-frame action as the env's: its x-y entries, (along, across) the line
    from the brush to the next waypoint (across: 90 deg counter-clockwise from along), turned
    into world x-y, then shortened to at most full speed (length 1) so no per-axis clip bends
    its direction. The other entries pass clipped to [-1, 1]. ``observation`` is the painting
    observation acted on, raw or scaled (only the direction of its first waypoint offset is
    read). On the waypoint itself the frame is the world's.

    Why a frame: in world x-y, tracing a shape asks the network for an output that turns with
    every segment; along the line it is one constant (the speed, 0 across), the motion of the
    scripted tracer. The policy can still command any x-y motion: this is a rotation."""
    action = np.clip(np.asarray(action, dtype=np.float32).reshape(-1), -1.0, 1.0)
    direction = waypoint_direction(observation)
    xy = _frame_xy(
        float(action[0]),
        float(action[1]),
        None if direction is None else (float(direction[0]), float(direction[1])),
    )
    out = action.copy()
    out[:2] = xy
    return out


@dataclass(frozen=True)
class PolicyCommand:
    """The policy's (four-axis) output as the env's command: turned into world x-y
    (``waypoint`` frame), capped, then low-pass filtered (on ``filter_axes``; all when
    ``None``) against the command the env applied last. The cap comes before the filter, so
    the filtered command stays within it."""

    action_filter: float = 0.0
    speed_cap: float | None = None
    filter_axes: tuple[int, ...] | None = None
    action_frame: str = "world"
    # The filter's factors as numpy rounds them in low_pass (float32), and its axes.
    _beta: np.float32 = field(init=False, repr=False, compare=False)
    _rest: np.float32 = field(init=False, repr=False, compare=False)
    _axes: tuple[int, ...] = field(init=False, repr=False, compare=False)
    # values' own: the frame's, the cap's and the filter's constants, made once
    _waypoint: bool = field(init=False, repr=False, compare=False)
    _plain: bool = field(init=False, repr=False, compare=False)
    _cap_sq: float = field(init=False, repr=False, compare=False)
    _w: int = field(init=False, repr=False, compare=False)
    _p: int = field(init=False, repr=False, compare=False)
    _axis_bits: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.action_frame not in ACTION_FRAMES:
            raise ValueError(
                f"action_frame must be one of {list(ACTION_FRAMES)}, got {self.action_frame!r}"
            )
        # Each axis once: low_pass's fancy index filters a repeated one once.
        axes = (
            tuple(range(4)) if self.filter_axes is None else tuple(dict.fromkeys(self.filter_axes))
        )
        if any(not 0 <= a < 4 for a in axes):
            raise ValueError(f"filter_axes must be entries of a 4-axis command, got {axes}")
        object.__setattr__(self, "_beta", np.float32(self.action_filter))
        object.__setattr__(self, "_rest", np.float32(1.0 - self.action_filter))
        object.__setattr__(self, "_axes", axes)
        waypoint, cap = self.action_frame == "waypoint", self.speed_cap
        object.__setattr__(self, "_waypoint", waypoint)
        object.__setattr__(self, "_plain", not (waypoint or cap is not None or self.action_filter))
        object.__setattr__(self, "_cap_sq", 0.0 if cap is None else cap * cap * _SURELY_SHORTER)
        named = layout()
        object.__setattr__(self, "_w", named["waypoints"].start)
        object.__setattr__(self, "_p", named["previous_action"].start)
        object.__setattr__(self, "_axis_bits", sum(1 << a for a in axes))

    @property
    def clips_only(self) -> bool:
        """Whether the command is the action clipped to [-1, 1] and nothing more (the world
        frame, no cap, no filter)."""
        return self._plain

    def compiled_arguments(self) -> tuple[int, int, int, int, tuple[float, ...]]:
        """What :meth:`_compiled` gives :func:`.head_kernels.command` beside the action and
        the observation's entries, for a compiled step of its own: the flags
        (:data:`COMMAND_WAYPOINT`, :data:`COMMAND_CAPPED`, :data:`COMMAND_FILTERING`,
        :data:`COMMAND_CLIPS_ONLY`), where the observation holds the first waypoint offset
        and the previous command, the filter's axes as bits, and the cap, its test, the
        filter's float32 factors and the frame's shortening test as floats."""
        cap = self.speed_cap
        flags = (
            COMMAND_WAYPOINT * self._waypoint
            | COMMAND_CAPPED * (cap is not None)
            | COMMAND_FILTERING * bool(self.action_filter)
            | COMMAND_CLIPS_ONLY * self._plain
        )
        floats = (
            0.0 if cap is None else cap,
            self._cap_sq,
            float(self._beta),
            float(self._rest),
            _SURELY_SHORTER,
        )
        return flags, self._w, self._p, self._axis_bits, floats

    def __call__(self, action: np.ndarray, observation: np.ndarray) -> np.ndarray:
        """The command sent for the raw painting ``observation`` acted on."""
        values = np.asarray(action, dtype=np.float32).reshape(-1).tolist()
        if len(values) != 4:
            raise ValueError(f"a painting command has 4 entries, got {len(values)}")
        return np.array(self.values(values, observation), dtype=np.float32)

    def values(self, action: list[float], observation: np.ndarray) -> list[float]:
        """:meth:`__call__` on the four entries of a float32 action as floats (each a float32
        value), returning the command's four entries the same way."""
        # np.clip(a, -1, 1), NaN and -0.0 passed as numpy passes them
        a = [-1.0 if v < -1.0 else 1.0 if v > 1.0 else v for v in action]
        if self._plain:
            return a
        flat = (
            observation
            if type(observation) is np.ndarray and observation.ndim == 1
            else np.asarray(observation).reshape(-1)
        )
        kernels = _kernels()
        if kernels is not None and flat.dtype is _F32:  # a painting observation's floats
            return self._compiled(kernels, a, flat)
        hypot64, hypot32 = _hypots()
        if self._waypoint:
            # unit_xy and the frame, each length the twin's of np.hypot
            w = self._w
            r0, r1 = flat.item(w), flat.item(w + 1)
            dist = hypot64(r0, r1)
            direction = None if dist < 1e-12 else (r0 / dist, r1 / dist)
            a[0], a[1] = array(
                "f", _frame_xy(a[0], a[1], direction, hypot64)
            )  # rounded as np.float32
        cap = self.speed_cap
        if cap is not None and not a[0] * a[0] + a[1] * a[1] < self._cap_sq:
            speed = hypot32(a[0], a[1])  # float32, as cap_speed's
            if not speed <= cap:  # NaN too, as cap_speed
                (factor,) = array("f", (cap / speed,))  # np.float32(cap / speed)
                # a float32 product, exact in float64, rounded once
                a[0], a[1] = array("f", (a[0] * factor, a[1] * factor))
        if self.action_filter:
            p, axes = self._p, self._axes
            # the previous command's entries as float32 (astype's rounding: none for a
            # float32 observation)
            previous = array("f", [flat.item(p + i) for i in axes])
            # beta * previous + rest * a in float32: each product of two float32 values is
            # exact in float64 and each sum of two rounds innocuously there (53 >= 2 * 24 + 2
            # bits), so one rounding to float32 (array "f": a C cast, to nearest) of each is
            # numpy's float32 arithmetic to the bit.
            beta, rest = float(self._beta), float(self._rest)
            terms = array("f", [beta * v for v in previous] + [rest * a[i] for i in axes])
            n = len(axes)
            filtered = array("f", [terms[j] + terms[n + j] for j in range(n)])
            for i, value in zip(axes, filtered, strict=True):
                a[i] = value
        return a

    def _compiled(self, kernels: ModuleType, a: list[float], flat: np.ndarray) -> list[float]:
        """:meth:`values` after the clip, by the compiled twin (:func:`.head_kernels.command`)."""
        waypoint, filtering, cap = self._waypoint, bool(self.action_filter), self.speed_cap
        w, p = self._w, self._p
        r0, r1 = (flat.item(w), flat.item(w + 1)) if waypoint else (0.0, 0.0)
        p0, p1, p2, p3 = flat[p : p + 4].tolist() if filtering else (0.0, 0.0, 0.0, 0.0)
        return list(
            kernels.command(
                a[0],
                a[1],
                a[2],
                a[3],
                r0,
                r1,
                p0,
                p1,
                p2,
                p3,
                waypoint,
                cap is not None,
                0.0 if cap is None else cap,
                self._cap_sq,
                filtering,
                float(self._beta),
                float(self._rest),
                self._axis_bits,
                _SURELY_SHORTER,
            )
        )


class HeldDecision:
    """A policy's decisions held for its action repeat: the policy is asked on the first step
    after :meth:`reset` and every ``repeat``-th step after; in between, its last answer stands
    (an ACORD slider moved in between is taken at the next decision)."""

    def __init__(self, repeat: int = 1) -> None:
        self.repeat = int(repeat)
        self._held: np.ndarray | None = None
        self._left = 0

    def reset(self) -> None:
        self._held = None
        self._left = 0

    def __call__(self, decide: Callable[[], np.ndarray]) -> np.ndarray:
        if self._held is None or self._left == 0:
            self._held = np.asarray(decide(), dtype=np.float32).copy()
            self._left = self.repeat
        self._left -= 1
        return self._held.copy()
