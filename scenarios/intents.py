"""Intents: the style a simulated user wants over time, in physical (press m, pitch rad).

An intent file (built-ins in ``data/intents/``) has one ``[intent]`` table with ``name``,
``description``, ``kind`` and the kind's fields (styles are preset names from ``styles.toml``;
lengths in mm, angles in deg); a user file may give the same table inline:

- ``steady``: ``style``.
- ``between``: ``press_mm``, ``pitch_deg`` (a style between the presets).
- ``steps``: ``steps = [{ at_s = 0.0, style = "..." }, ...]``, the first at 0 s.
- ``wide-narrow``: ``narrow``, ``wide`` (two presets of the same pitch), ``period_s``,
  ``waveform`` (``"sine"``, the default, or ``"square"``); starts narrow.
- ``dots``: ``style``, ``period_s``, ``lift_fraction`` (share of each period lifted, default
  0.5), ``lift_mm`` (how far above the paper, default 3); each period starts pressed.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import AfterValidator, ValidationInfo, field_validator, model_validator

from acord_bench import tomlfile
from acord_bench.errors import UnknownNameError
from acord_bench.scenarios.styles import StyleSpace


@dataclass(frozen=True)
class Intent(ABC):
    """The style a user wants over time, in physical (press m, pitch rad)."""

    name: str
    description: str

    kind: str = ""

    @abstractmethod
    def at(self, t: float) -> np.ndarray:
        """The wanted (press, pitch) at ``t`` seconds into the episode."""

    def change_times(self) -> tuple[float, ...]:
        """Times at which the wanted style jumps (empty for smooth or constant intents)."""
        return ()


@dataclass(frozen=True)
class SteadyIntent(Intent):
    """One style throughout (``steady``: a preset; ``between``: a style between presets)."""

    press: float = 0.0
    pitch: float = 0.0
    preset: str | None = None
    kind: str = "steady"

    def at(self, t: float) -> np.ndarray:
        return np.array([self.press, self.pitch])


@dataclass(frozen=True)
class StepsIntent(Intent):
    """Jumps from preset to preset at given times (the first at 0 s)."""

    times: tuple[float, ...] = (0.0,)
    styles: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    presets: tuple[str, ...] = ()
    kind: str = "steps"

    def at(self, t: float) -> np.ndarray:
        i = max(0, int(np.searchsorted(self.times, t, side="right")) - 1)
        return np.array(self.styles[i])

    def change_times(self) -> tuple[float, ...]:
        return self.times[1:]


@dataclass(frozen=True)
class WideNarrowIntent(Intent):
    """Press oscillates between a narrow and a wide depth, pitch held; starts narrow."""

    narrow_press: float = 0.0
    wide_press: float = 0.0
    pitch: float = 0.0
    period: float = 4.0
    waveform: str = "sine"
    kind: str = "wide-narrow"

    def at(self, t: float) -> np.ndarray:
        phase = (t / self.period) % 1.0
        if self.waveform == "square":
            w = 0.0 if phase < 0.5 else 1.0
        else:
            w = 0.5 - 0.5 * math.cos(2.0 * math.pi * phase)
        return np.array([self.narrow_press + w * (self.wide_press - self.narrow_press), self.pitch])

    def change_times(self) -> tuple[float, ...]:
        return () if self.waveform != "square" else (self.period / 2.0,)


@dataclass(frozen=True)
class DotsIntent(Intent):
    """Presses for part of each period, then lifts the brush off the paper, then presses again."""

    press: float = 0.0
    pitch: float = 0.0
    period: float = 2.0
    lift_fraction: float = 0.5
    lift: float = 0.003  # m above the paper while lifted
    kind: str = "dots"

    def at(self, t: float) -> np.ndarray:
        phase = (t / self.period) % 1.0
        pressed = phase < 1.0 - self.lift_fraction
        return np.array([self.press if pressed else -self.lift, self.pitch])

    def change_times(self) -> tuple[float, ...]:
        return ((1.0 - self.lift_fraction) * self.period, self.period)



# ---- the file's schema ------------------------------------------------------------------------

#: Each intent kind's own fields (besides ``name``, ``description`` and ``kind``).
INTENT_FIELDS: dict[str, frozenset[str]] = {
    "steady": frozenset({"style"}),
    "between": frozenset({"press_mm", "pitch_deg"}),
    "steps": frozenset({"steps"}),
    "wide-narrow": frozenset({"narrow", "wide", "period_s", "waveform"}),
    "dots": frozenset({"style", "period_s", "lift_fraction", "lift_mm"}),
}
#: Fields a kind must give (the others have defaults).
_REQUIRED: dict[str, tuple[str, ...]] = {
    "steady": ("style",),
    "between": ("press_mm", "pitch_deg"),
    "steps": ("steps",),
    "wide-narrow": ("narrow", "wide", "period_s"),
    "dots": ("style", "period_s"),
}
_COMMON = ("name", "description", "kind")

Period = tomlfile.between(0.1, 1e4)
AtSeconds = tomlfile.between(0.0, 1e6)
LiftFraction = tomlfile.between(0.01, 0.99)
LiftMm = tomlfile.between(0.1, 100.0)


def _styles(info: ValidationInfo) -> StyleSpace:
    styles = (info.context or {}).get("styles")
    if styles is None:  # pragma: no cover - the loaders always pass it
        raise RuntimeError("intent tables are validated with context={'styles': StyleSpace}")
    return styles


def _check_preset(value: str, info: ValidationInfo) -> str:
    try:
        _styles(info).get(value)
    except UnknownNameError as exc:
        raise tomlfile.fail(str(exc)) from None
    return value


#: The name of a preset in ``styles.toml``.
Preset = Annotated[tomlfile.Name, AfterValidator(_check_preset)]


class StepTable(tomlfile.FileModel):
    """One entry of ``steps``: ``{ at_s = <s>, style = <preset> }``."""

    at_s: AtSeconds
    style: Preset


class IntentTable(tomlfile.FileModel):
    """An ``[intent]`` table; which fields it may hold depends on its ``kind``."""

    renamed: ClassVar[dict[str, str]] = {"height_mm": "press_mm"}

    name: tomlfile.Name | None = None
    description: str = ""
    kind: Literal["steady", "between", "steps", "wide-narrow", "dots"]
    style: Preset | None = None
    press_mm: tomlfile.Number | None = None
    pitch_deg: tomlfile.Number | None = None
    steps: list[StepTable] | None = None
    narrow: Preset | None = None
    wide: Preset | None = None
    period_s: Period | None = None  # type: ignore[valid-type]
    waveform: Literal["sine", "square"] = "sine"
    lift_fraction: LiftFraction = 0.5  # type: ignore[valid-type]
    lift_mm: LiftMm = 3.0  # type: ignore[valid-type]

    @classmethod
    def allowed_entries(cls, data: dict[str, Any]) -> list[str]:
        kind = data.get("kind")
        if kind is None:
            raise tomlfile.fail("missing (it is required)", "kind")
        if kind not in INTENT_FIELDS:
            raise tomlfile.fail(
                f"unknown intent kind {kind!r}; expected one of {sorted(INTENT_FIELDS)}", "kind")
        return [*_COMMON, *sorted(INTENT_FIELDS[kind])]

    @field_validator("press_mm")
    @classmethod
    def _press_in_range(cls, value: float | None, info: ValidationInfo) -> float | None:
        lo, hi = _styles(info).press_range
        return _in_range(value, lo * 1000, hi * 1000)

    @field_validator("pitch_deg")
    @classmethod
    def _pitch_in_range(cls, value: float | None, info: ValidationInfo) -> float | None:
        lo, hi = _styles(info).pitch_range
        return _in_range(value, math.degrees(lo), math.degrees(hi))

    @model_validator(mode="after")
    def _complete(self, info: ValidationInfo) -> IntentTable:
        for key in _REQUIRED[self.kind]:
            if getattr(self, key) is None:
                raise tomlfile.fail("missing (it is required)", key)
        if self.kind == "steps":
            assert self.steps is not None
            if not self.steps:
                raise tomlfile.fail('must be a list like [{ at_s = 0.0, style = "..." }, ...]',
                                    "steps")
            last = -math.inf
            for i, step in enumerate(self.steps):
                if (i == 0 and step.at_s != 0.0) or step.at_s <= last:
                    raise tomlfile.fail("steps must start at 0 s and increase strictly",
                                        "steps", i, "at_s")
                last = step.at_s
        if self.kind == "wide-narrow":
            styles = _styles(info)
            assert self.narrow is not None and self.wide is not None
            narrow, wide = styles.get(self.narrow), styles.get(self.wide)
            if not math.isclose(narrow.pitch, wide.pitch):
                raise tomlfile.fail(
                    f"wide-narrow holds pitch: {narrow.name!r} and {wide.name!r} "
                    "differ in pitch (use a steps intent)", "wide")
        return self


def _in_range(value: float | None, lo: float, hi: float) -> float | None:
    if value is not None:
        problem = tomlfile.range_problem(value, lo, hi)
        if problem:
            raise tomlfile.fail(problem)
    return value


def intent_from(table: IntentTable, styles: StyleSpace, name: str) -> Intent:
    """The intent a validated table describes; its name is the table's ``name`` or ``name``."""
    name, desc = table.name or name, table.description
    if table.kind == "steady":
        s = styles.get(table.style)  # type: ignore[arg-type]
        return SteadyIntent(name, desc, press=s.press, pitch=s.pitch, preset=s.name)
    if table.kind == "between":
        press = table.press_mm / 1000.0  # type: ignore[operator]
        pitch = math.radians(table.pitch_deg)  # type: ignore[arg-type]
        return SteadyIntent(name, desc, press=press, pitch=pitch, kind="between")
    if table.kind == "steps":
        chosen = [styles.get(step.style) for step in table.steps or ()]
        return StepsIntent(
            name,
            desc,
            times=tuple(step.at_s for step in table.steps or ()),
            styles=tuple((s.press, s.pitch) for s in chosen),
            presets=tuple(s.name for s in chosen),
        )
    if table.kind == "wide-narrow":
        narrow, wide = styles.get(table.narrow), styles.get(table.wide)  # type: ignore[arg-type]
        return WideNarrowIntent(
            name,
            desc,
            narrow_press=narrow.press,
            wide_press=wide.press,
            pitch=narrow.pitch,
            period=table.period_s,  # type: ignore[arg-type]
            waveform=table.waveform,
        )
    s = styles.get(table.style)  # type: ignore[arg-type]
    return DotsIntent(
        name,
        desc,
        press=s.press,
        pitch=s.pitch,
        period=table.period_s,  # type: ignore[arg-type]
        lift_fraction=table.lift_fraction,
        lift=table.lift_mm / 1000.0,
    )


__all__ = [
    "INTENT_FIELDS",
    "DotsIntent",
    "Intent",
    "IntentTable",
    "SteadyIntent",
    "StepTable",
    "StepsIntent",
    "WideNarrowIntent",
    "intent_from",
]
