"""Intent files: the ``[intent]`` table, validated, and the intent it describes.

An intent file (built-ins in ``data/intents/``) has one ``[intent]`` table with ``name``,
``description``, ``kind`` and the kind's fields (lengths in mm, angles in deg); a user file may
give the same table inline. A *style* is either a preset name from ``styles.toml``
(``style = "medium-upright"``) or, where a kind allows it, any point of the axes
(``press_mm = 3.5, pitch_deg = 15``).

Each kind's fields and what it wants are in :mod:`acord_bench.scenarios.intents`; this
module holds the schema (:class:`IntentTable`, :class:`StepTable`, :data:`INTENT_FIELDS`)
and :func:`intent_from`, which makes the intent a validated table describes.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal

from pydantic import AfterValidator, ValidationInfo, field_validator, model_validator

from acord_bench import tomlfile
from acord_bench.errors import UnknownNameError
from acord_bench.scenarios.intents import (
    PATH,
    TIME,
    CompensatingIntent,
    DotsIntent,
    Intent,
    SteadyIntent,
    StepsIntent,
    SweepIntent,
    WideNarrowIntent,
)
from acord_bench.scenarios.styles import StyleSpace

#: Each intent kind's own fields (besides ``name``, ``description`` and ``kind``).
INTENT_FIELDS: dict[str, frozenset[str]] = {
    "steady": frozenset({"style"}),
    "between": frozenset({"press_mm", "pitch_deg"}),
    "steps": frozenset({"steps"}),
    "sweep": frozenset({"keys"}),
    "wide-narrow": frozenset({"narrow", "wide", "period", "period_s", "waveform"}),
    "dots": frozenset({"style", "period", "period_s", "lift_fraction", "lift_mm"}),
    "compensating": frozenset(
        {
            "style",
            "press_mm",
            "pitch_deg",
            "extra_press_mm",
            "extra_pitch_deg",
            "widen_mm_per_s",
            "tilt_deg_per_s",
            "return_s",
            "uncovered_share",
        }
    ),
}
#: Fields a kind must give (the others have defaults); ``period`` means period or period_s.
_REQUIRED: dict[str, tuple[str, ...]] = {
    "steady": ("style",),
    "between": ("press_mm", "pitch_deg"),
    "steps": ("steps",),
    "sweep": ("keys",),
    "wide-narrow": ("narrow", "wide", "period"),
    "dots": ("style", "period"),
    "compensating": (),  # style, or press_mm and pitch_deg: checked in IntentTable
}
_COMMON = ("name", "description", "kind")

Period = tomlfile.between(0.1, 1e4)
PathPeriod = tomlfile.between(0.01, 1.0)
AtSeconds = tomlfile.between(0.0, 1e6)
AtPath = tomlfile.between(0.0, 1.0)
LiftFraction = tomlfile.between(0.01, 0.99)
#: A dots intent's lift: its intent error compares the lift asked with the lift made on the
#: press axis (its 0-10 mm span weighs 1), so a lift of more than that span weighed more than
#: the whole axis, a request no controller meets (a brush 3 mm or 50 mm up paints the same).
MAX_LIFT_MM = 10.0
LiftMm = tomlfile.between(0.1, MAX_LIFT_MM)
#: The ranges of a compensating intent's rule (file key -> lowest, highest): one table for
#: :class:`IntentTable` and for a population's ``rule`` draws, which are checked against it when
#: the population file is read (not first when a participant happens to draw out of it).
RULE_RANGES: dict[str, tuple[float, float]] = {
    "extra_press_mm": (0.0, 10.0),
    "extra_pitch_deg": (0.0, 40.0),
    "widen_mm_per_s": (0.01, 100.0),
    "tilt_deg_per_s": (0.01, 1000.0),
    "return_s": (0.01, 600.0),
    "uncovered_share": (0.0, 0.99),
}
ExtraPressMm = tomlfile.between(*RULE_RANGES["extra_press_mm"])
ExtraPitchDeg = tomlfile.between(*RULE_RANGES["extra_pitch_deg"])
RateMmPerS = tomlfile.between(*RULE_RANGES["widen_mm_per_s"])
RateDegPerS = tomlfile.between(*RULE_RANGES["tilt_deg_per_s"])
ReturnS = tomlfile.between(*RULE_RANGES["return_s"])
Share = tomlfile.between(*RULE_RANGES["uncovered_share"])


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


def _in_range(value: float | None, lo: float, hi: float) -> float | None:
    if value is not None:
        problem = tomlfile.range_problem(value, lo, hi)
        if problem:
            raise tomlfile.fail(problem)
    return value


class _AxesMixin(tomlfile.FileModel):
    """``press_mm`` and ``pitch_deg``, each checked against the axes of ``styles.toml``."""

    press_mm: tomlfile.Number | None = None
    pitch_deg: tomlfile.Number | None = None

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


class StepTable(_AxesMixin):
    """One entry of ``steps`` or ``keys``: where (``at``: fraction of the path, or ``at_s``:
    seconds) and which style (``style``: a preset, or ``press_mm`` with ``pitch_deg``)."""

    at: AtPath | None = None  # type: ignore[valid-type]
    at_s: AtSeconds | None = None  # type: ignore[valid-type]
    style: Preset | None = None

    @model_validator(mode="after")
    def _one_place_one_style(self) -> StepTable:
        if (self.at is None) == (self.at_s is None):
            what = "both" if self.at is not None else "neither"
            raise tomlfile.fail(
                f"give at (fraction of the path) or at_s (seconds), not {what}",
                "at" if self.at is not None or self.at_s is None else "at_s",
            )
        axes = (self.press_mm is not None, self.pitch_deg is not None)
        if self.style is not None and any(axes):
            raise tomlfile.fail("give style or press_mm/pitch_deg, not both", "style")
        if self.style is None and not all(axes):
            missing = "pitch_deg" if axes[0] else "press_mm"
            raise tomlfile.fail(
                "missing (give style, or press_mm and pitch_deg)", missing if any(axes) else "style"
            )
        return self

    @property
    def where(self) -> float:
        return float(self.at if self.at is not None else self.at_s)  # type: ignore[arg-type]

    def physical(self, styles: StyleSpace) -> tuple[float, float]:
        if self.style is not None:
            s = styles.get(self.style)
            return (s.press, s.pitch)
        return (self.press_mm / 1000.0, math.radians(self.pitch_deg))  # type: ignore[operator,arg-type]


class IntentTable(_AxesMixin):
    """An ``[intent]`` table; which fields it may hold depends on its ``kind``."""

    renamed: ClassVar[dict[str, str]] = {"height_mm": "press_mm"}

    name: tomlfile.Name | None = None
    description: str = ""
    kind: Literal["steady", "between", "steps", "sweep", "wide-narrow", "dots", "compensating"]
    style: Preset | None = None
    steps: list[StepTable] | None = None
    keys: list[StepTable] | None = None
    narrow: Preset | None = None
    wide: Preset | None = None
    period: PathPeriod | None = None  # type: ignore[valid-type]
    period_s: Period | None = None  # type: ignore[valid-type]
    waveform: Literal["sine", "square"] = "sine"
    lift_fraction: LiftFraction = 0.5  # type: ignore[valid-type]
    lift_mm: LiftMm = 3.0  # type: ignore[valid-type]
    extra_press_mm: ExtraPressMm = 3.0  # type: ignore[valid-type]
    extra_pitch_deg: ExtraPitchDeg = 0.0  # type: ignore[valid-type]
    widen_mm_per_s: RateMmPerS = 4.0  # type: ignore[valid-type]
    tilt_deg_per_s: RateDegPerS = 10.0  # type: ignore[valid-type]
    return_s: ReturnS = 1.5  # type: ignore[valid-type]
    uncovered_share: Share = 0.25  # type: ignore[valid-type]

    @classmethod
    def allowed_entries(cls, data: dict[str, Any]) -> list[str]:
        kind = data.get("kind")
        if kind is None:
            raise tomlfile.fail("missing (it is required)", "kind")
        if not isinstance(kind, str) or kind not in INTENT_FIELDS:
            raise tomlfile.fail(
                f"unknown intent kind {kind!r}; expected one of {sorted(INTENT_FIELDS)}", "kind"
            )
        return [*_COMMON, *sorted(INTENT_FIELDS[kind])]

    @model_validator(mode="after")
    def _complete(self, info: ValidationInfo) -> IntentTable:
        for key in _REQUIRED[self.kind]:
            if key == "period":
                if self.period is None and self.period_s is None:
                    raise tomlfile.fail(
                        "missing (give period, a fraction of the path, or period_s, seconds)",
                        "period",
                    )
                if self.period is not None and self.period_s is not None:
                    raise tomlfile.fail("give period or period_s, not both", "period_s")
            elif getattr(self, key) is None:
                raise tomlfile.fail("missing (it is required)", key)
        if self.kind in ("steps", "sweep"):
            self._check_points("steps" if self.kind == "steps" else "keys")
        if self.kind == "compensating":
            axes = (self.press_mm is not None, self.pitch_deg is not None)
            if self.style is not None and any(axes):
                raise tomlfile.fail("give style or press_mm/pitch_deg, not both", "style")
            if self.style is None and not all(axes):
                missing = "pitch_deg" if axes[0] else "press_mm"
                raise tomlfile.fail(
                    "missing (give the base style: style, or press_mm and pitch_deg)",
                    missing if any(axes) else "style",
                )
        if self.kind == "wide-narrow":
            styles = _styles(info)
            assert self.narrow is not None and self.wide is not None
            narrow, wide = styles.get(self.narrow), styles.get(self.wide)
            if not math.isclose(narrow.pitch, wide.pitch):
                raise tomlfile.fail(
                    f"wide-narrow holds pitch: {narrow.name!r} and {wide.name!r} "
                    "differ in pitch (use a steps intent)",
                    "wide",
                )
            if not wide.press > narrow.press:  # swapped, or one style: no wide and narrow
                raise tomlfile.fail(
                    f"must press more than narrow ({narrow.name!r}, {1000 * narrow.press:g} mm): "
                    f"{wide.name!r} presses {1000 * wide.press:g} mm",
                    "wide",
                )
        return self

    def _check_points(self, key: str) -> None:
        entries: list[StepTable] = getattr(self, key)
        if not entries:
            raise tomlfile.fail('must be a list like [{ at = 0.0, style = "..." }, ...]', key)
        by_path = entries[0].at is not None
        last = -math.inf
        for i, entry in enumerate(entries):
            field = "at" if by_path else "at_s"
            if (entry.at is not None) != by_path:
                raise tomlfile.fail(
                    f"one list uses at (path) or at_s (seconds), not both; entry 0 uses {field}",
                    key,
                    i,
                    "at_s" if by_path else "at",
                )
            if (i == 0 and entry.where != 0.0) or entry.where <= last:
                unit = "0 (the start of the path)" if by_path else "0 s"
                raise tomlfile.fail(
                    f"{key} must start at {unit} and increase strictly", key, i, field
                )
            last = entry.where

    @property
    def basis(self) -> str:
        if self.kind in ("steps", "sweep"):
            entries = self.steps if self.kind == "steps" else self.keys
            return PATH if entries and entries[0].at is not None else TIME
        if self.kind in ("wide-narrow", "dots"):
            return PATH if self.period is not None else TIME
        return PATH


def intent_from(table: IntentTable, styles: StyleSpace, name: str) -> Intent:
    """The intent a validated table describes; its name is the table's ``name`` or ``name``."""
    name, desc, basis = table.name or name, table.description, table.basis
    if table.kind == "steady":
        s = styles.get(table.style)  # type: ignore[arg-type]
        return SteadyIntent(name, desc, press=s.press, pitch=s.pitch, preset=s.name)
    if table.kind == "between":
        press = table.press_mm / 1000.0  # type: ignore[operator]
        pitch = math.radians(table.pitch_deg)  # type: ignore[arg-type]
        return SteadyIntent(name, desc, press=press, pitch=pitch, kind="between")
    if table.kind in ("steps", "sweep"):
        entries = (table.steps if table.kind == "steps" else table.keys) or []
        points = tuple(e.where for e in entries)
        chosen = tuple(e.physical(styles) for e in entries)
        if table.kind == "sweep":
            return SweepIntent(name, desc, basis=basis, points=points, styles=chosen)
        return StepsIntent(
            name,
            desc,
            basis=basis,
            points=points,
            styles=chosen,
            presets=tuple(e.style for e in entries),
        )
    if table.kind == "compensating":
        if table.style is not None:
            s = styles.get(table.style)
            press, pitch, preset = s.press, s.pitch, s.name
        else:
            press = table.press_mm / 1000.0  # type: ignore[operator]
            pitch = math.radians(table.pitch_deg)  # type: ignore[arg-type]
            preset = None
        return CompensatingIntent(
            name,
            desc,
            press=press,
            pitch=pitch,
            preset=preset,
            extra_press=table.extra_press_mm / 1000.0,
            extra_pitch=math.radians(table.extra_pitch_deg),
            widen_rate=table.widen_mm_per_s / 1000.0,
            tilt_rate=math.radians(table.tilt_deg_per_s),
            return_s=float(table.return_s),
            uncovered_share=float(table.uncovered_share),
        )
    period = float(table.period if table.period is not None else table.period_s)  # type: ignore[arg-type]
    if table.kind == "wide-narrow":
        narrow, wide = styles.get(table.narrow), styles.get(table.wide)  # type: ignore[arg-type]
        return WideNarrowIntent(
            name,
            desc,
            basis=basis,
            narrow_press=narrow.press,
            wide_press=wide.press,
            pitch=narrow.pitch,
            period=period,
            waveform=table.waveform,
        )
    s = styles.get(table.style)  # type: ignore[arg-type]
    return DotsIntent(
        name,
        desc,
        basis=basis,
        press=s.press,
        pitch=s.pitch,
        period=period,
        lift_fraction=table.lift_fraction,
        lift=table.lift_mm / 1000.0,
    )


__all__ = ["INTENT_FIELDS", "RULE_RANGES", "IntentTable", "StepTable", "intent_from"]
