"""Intents: the style a simulated user wants, in physical (press m, pitch rad), along the path
or over time.

A request is tied to the **path** by default: an intent is a function of ``progress``, the
fraction of the shape's length painted so far (0..1), so every controller meets the same
request at the same place on the shape, however fast it paints. Time-based intents (``at_s``,
``period_s``) stay possible in files; then the request is a function of ``t`` (seconds since
the episode began). :meth:`Intent.at` takes both and reads the one its ``basis`` names.

The kinds, and what each wants (their file fields, lengths in mm and angles in deg, are
:mod:`acord_bench.scenarios.intent_file`'s):

- ``steady``: ``style``.
- ``between``: ``press_mm``, ``pitch_deg`` (a style between the presets).
- ``steps``: ``steps = [{ at = 0.0, style = "..." }, { at = 0.4, press_mm = 3.5,
  pitch_deg = 15 }, ...]``: the style jumps at each entry and holds until the next. ``at`` is a
  fraction of the path (0..1); ``at_s`` instead is seconds. The first entry is at 0, they
  increase strictly, and one list uses one of the two (not both).
- ``sweep``: ``keys``, entries as in ``steps``; the style moves linearly from one key to the
  next (a continuous sweep) and holds the last key's after it.
- ``wide-narrow``: ``narrow``, ``wide`` (two presets of the same pitch), ``period`` (fraction
  of the path) or ``period_s``, ``waveform`` (``"sine"``, the default, or ``"square"``); starts
  narrow.
- ``dots``: ``style``, ``period`` or ``period_s``, ``lift_fraction`` (share of each period
  lifted, default 0.5), ``lift_mm`` (how far above the paper, default 3, at most 10: the
  press axis's span, which its intent error weighs as 1); each period starts pressed.
- ``compensating``: a base style (``style``, or ``press_mm`` with ``pitch_deg``) that the user
  leaves to keep the red line covered: where they see the red line just behind the brush
  left uncovered (more than ``uncovered_share`` of it, default 0.25) they press harder, at
  ``widen_mm_per_s`` (default 4) up to ``extra_press_mm`` more (default 3), and, when the
  bare line lies along the handle's lean axis, tilt the brush so its belly lays paint over it,
  at ``tilt_deg_per_s`` (default 10) up to ``extra_pitch_deg`` either way (default 0: never);
  where the line is covered they return towards the base style with the time constant
  ``return_s`` (default 1.5). The request itself is the base style (:meth:`Intent.at`); the
  watching and the leaving it are :class:`~acord_bench.scenarios.simulated_user.SimulatedUser`'s.
  This is the paper's "compensate for execution-time limitations" (the brush's drag offset).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from acord_bench.scenarios.styles import StyleSpace

#: What an intent is a function of: the fraction of the path painted, or seconds.
PATH, TIME = "path", "time"

#: A wanted (press m, pitch rad) as two floats.
Pair = tuple[float, float]


@dataclass(frozen=True)
class Intent(ABC):
    """The style a user wants, in physical (press, pitch), along the path or over time.

    A kind implements :meth:`value`; the built-in ones implement :meth:`pair` as well, the
    same numbers as two floats (a simulated user asks twice a step, and an array per ask
    costs more than the arithmetic).
    """

    name: str
    description: str

    kind: str = ""
    basis: str = PATH  #: ``"path"`` (a function of progress) or ``"time"`` (of seconds)

    def __post_init__(self) -> None:
        # An intent made in code is checked as its file is (a NaN press ran with an intent
        # error of NaN; a period of 0 divided by zero; styles without points an IndexError):
        # its numbers finite, then its kind's own structure (:meth:`_problem`).
        if self.basis not in (PATH, TIME):
            raise ValueError(
                f"intent {self.name!r}: basis must be 'path' or 'time', got {self.basis!r}"
            )
        for f in fields(self):
            value = getattr(self, f.name)
            numbers = value if isinstance(value, tuple) else (value,)
            flat = [v for n in numbers for v in (n if isinstance(n, tuple) else (n,))]
            if any(isinstance(v, float) and not math.isfinite(v) for v in flat):
                raise ValueError(f"intent {self.name!r}: {f.name} must be finite, got {value!r}")
        problem = self._problem()
        if problem:
            raise ValueError(f"intent {self.name!r}: {problem}")

    def _problem(self) -> str:
        """What is wrong with this kind's fields together ("" if nothing)."""
        return ""

    def at(self, t: float, progress: float = 0.0) -> np.ndarray:
        """The wanted (press, pitch) at ``t`` seconds, where ``progress`` of the path is painted."""
        return self.value(progress if self.basis == PATH else t)

    def pair_at(self, t: float, progress: float = 0.0) -> Pair:
        """:meth:`at` as two floats."""
        return self.pair(progress if self.basis == PATH else t)

    @abstractmethod
    def value(self, x: float) -> np.ndarray:
        """The wanted (press, pitch) at ``x``: progress (0..1) or seconds, as ``basis`` says."""

    def pair(self, x: float) -> Pair:
        """:meth:`value` as two floats."""
        v = self.value(x)
        return float(v[0]), float(v[1])

    def change_points(self) -> tuple[float, ...]:
        """Where (in ``basis`` units) the wanted style jumps (empty for smooth or constant)."""
        return ()


@dataclass(frozen=True)
class SteadyIntent(Intent):
    """One style throughout (``steady``: a preset; ``between``: a style between presets)."""

    press: float = 0.0
    pitch: float = 0.0
    preset: str | None = None
    kind: str = "steady"

    def value(self, x: float) -> np.ndarray:
        return np.array(self.pair(x))

    def pair(self, x: float) -> Pair:
        return float(self.press), float(self.pitch)


def _keys_problem(points: tuple[float, ...], styles: tuple[tuple[float, float], ...]) -> str:
    if not points or len(points) != len(styles):
        return (
            f"points and styles must be as many, and at least one ({len(points)} and {len(styles)})"
        )
    if any(b <= a for a, b in zip(points, points[1:], strict=False)):
        return f"points must increase, got {points}"
    if any(len(style) != 2 for style in styles):
        return f"each style must be a (press, pitch) pair, got {styles}"
    return ""


@dataclass(frozen=True)
class StepsIntent(Intent):
    """Jumps from style to style at given points (the first at 0), holding each until the next."""

    points: tuple[float, ...] = (0.0,)
    styles: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    presets: tuple[str | None, ...] = ()  #: each style's preset name, None for another style
    kind: str = "steps"

    def value(self, x: float) -> np.ndarray:
        return np.array(self.pair(x))

    @cached_property
    def _pairs(self) -> tuple[Pair, ...]:
        """Each style as two floats (made once: a simulated user asks twice a step)."""
        return tuple((float(press), float(pitch)) for press, pitch in self.styles)

    def _problem(self) -> str:
        return _keys_problem(self.points, self.styles)

    def pair(self, x: float) -> Pair:
        return self._pairs[max(0, bisect_right(self.points, x) - 1)]

    def change_points(self) -> tuple[float, ...]:
        return self.points[1:]


def interp(x: float, xp: Sequence[float], fp: Sequence[float]) -> float:
    """``np.interp(x, xp, fp)`` for one ``x`` (``xp`` increasing), to the bit: numpy's
    search and its arithmetic, ``slope * (x - xp[j]) + fp[j]``, in its order (numpy's C
    loop, built without fused multiply-add where the checks run:
    ``tests/scenarios/test_intents.py`` holds the two equal)."""
    n = len(xp)
    if n == 1:
        return float(fp[0])
    if x != x:  # nan
        return x
    if x > xp[-1]:
        return float(fp[-1])
    if x < xp[0]:
        return float(fp[0])
    j = bisect_right(xp, x) - 1  # xp[j] <= x < xp[j + 1]
    if j == n - 1 or xp[j] == x:
        return float(fp[j])
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    out = slope * (x - xp[j]) + fp[j]
    if math.isnan(out):  # numpy tries the other end, then the flat value
        out = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(out) and fp[j] == fp[j + 1]:
            out = fp[j]
    return float(out)


@dataclass(frozen=True)
class SweepIntent(Intent):
    """Moves linearly from key to key (a continuous sweep); the last key's style after it."""

    points: tuple[float, ...] = (0.0,)
    styles: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    kind: str = "sweep"

    @cached_property
    def _keys(self) -> tuple[list[float], list[float], list[float]]:
        """The points and each axis's keys, as floats (as numpy reads them)."""
        return (
            [float(p) for p in self.points],
            [float(s[0]) for s in self.styles],
            [float(s[1]) for s in self.styles],
        )

    def value(self, x: float) -> np.ndarray:
        return np.array(self.pair(x))

    def _problem(self) -> str:
        return _keys_problem(self.points, self.styles)

    def pair(self, x: float) -> Pair:
        xp, press, pitch = self._keys
        x = float(x)
        return interp(x, xp, press), interp(x, xp, pitch)


@dataclass(frozen=True)
class WideNarrowIntent(Intent):
    """Press oscillates between a narrow and a wide depth, pitch held; starts narrow."""

    narrow_press: float = 0.0
    wide_press: float = 0.0
    pitch: float = 0.0
    period: float = 0.5
    waveform: str = "sine"
    kind: str = "wide-narrow"

    def value(self, x: float) -> np.ndarray:
        return np.array(self.pair(x))

    def _problem(self) -> str:
        if not self.period > 0.0:
            return f"period must be positive, got {self.period!r}"
        if self.waveform not in ("sine", "square"):
            return f"waveform must be 'sine' or 'square', got {self.waveform!r}"
        return ""

    def pair(self, x: float) -> Pair:
        phase = (x / self.period) % 1.0
        if self.waveform == "square":
            w = 0.0 if phase < 0.5 else 1.0
        else:
            w = 0.5 - 0.5 * math.cos(2.0 * math.pi * phase)
        press = self.narrow_press + w * (self.wide_press - self.narrow_press)
        return float(press), float(self.pitch)

    def change_points(self) -> tuple[float, ...]:
        return () if self.waveform != "square" else (self.period / 2.0,)


@dataclass(frozen=True)
class DotsIntent(Intent):
    """Presses for part of each period, then lifts the brush off the paper, then presses again."""

    press: float = 0.0
    pitch: float = 0.0
    period: float = 0.25
    lift_fraction: float = 0.5
    lift: float = 0.003  # m above the paper while lifted
    kind: str = "dots"

    def value(self, x: float) -> np.ndarray:
        return np.array(self.pair(x))

    def _problem(self) -> str:
        if not self.period > 0.0:
            return f"period must be positive, got {self.period!r}"
        if not 0.0 <= self.lift_fraction < 1.0:
            return f"lift_fraction must be from 0 to under 1, got {self.lift_fraction!r}"
        return ""

    def pair(self, x: float) -> Pair:
        phase = (x / self.period) % 1.0
        pressed = phase < 1.0 - self.lift_fraction
        return float(self.press if pressed else -self.lift), float(self.pitch)

    def change_points(self) -> tuple[float, ...]:
        return ((1.0 - self.lift_fraction) * self.period, self.period)


@dataclass(frozen=True)
class CompensatingIntent(Intent):
    """A base style, left by up to ``extra_press`` (m) and ``extra_pitch`` (rad) to keep the
    red line covered (the rule is applied by the simulated user, who sees the canvas)."""

    press: float = 0.0
    pitch: float = 0.0
    preset: str | None = None
    extra_press: float = 0.003  #: the most press (m) added to the base to cover the line
    extra_pitch: float = 0.0  #: the most tilt (rad) either way from the base
    widen_rate: float = 0.004  #: m of press added per second while the line shows
    tilt_rate: float = math.radians(10.0)  #: rad of tilt per second while the line shows
    return_s: float = 1.5  #: time constant (s) of the return to the base once covered
    uncovered_share: float = 0.25  #: share of the red line left bare that the user acts on
    kind: str = "compensating"

    def value(self, x: float) -> np.ndarray:
        return np.array(self.pair(x))

    def pair(self, x: float) -> Pair:
        return float(self.press), float(self.pitch)


def is_preset(intent: Intent, styles: StyleSpace, x: float, atol: float = 1e-9) -> bool:
    """Whether the style ``intent`` wants at ``x`` (its basis's units) is one of the presets."""
    want = intent.value(x)
    return bool(np.any(np.all(np.abs(styles.preset_array() - want) <= atol, axis=1)))


def preset_share(intent: Intent, styles: StyleSpace, samples: int = 201) -> float:
    """The share of the path (or of the first 20 s, for a time-based intent) over which the
    intent wants exactly a preset (a lifted brush counts as no preset)."""
    end = 1.0 if intent.basis == PATH else 20.0
    xs = np.linspace(0.0, end, samples)
    return float(np.mean([is_preset(intent, styles, float(x)) for x in xs]))


__all__ = [
    "PATH",
    "TIME",
    "CompensatingIntent",
    "DotsIntent",
    "Intent",
    "Pair",
    "SteadyIntent",
    "StepsIntent",
    "SweepIntent",
    "WideNarrowIntent",
    "interp",
    "is_preset",
    "preset_share",
]
