"""Population files: the schema of ``[population]``, ``[persona]``, ``[[trait]]`` and
``[[plan]]`` (what each table holds: :mod:`acord_bench.scenarios.population`), read through
:mod:`acord_bench.tomlfile` so errors name the file and the field.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import create_model, model_validator

from acord_bench import tomlfile
from acord_bench.scenarios.intent_file import MAX_LIFT_MM, RULE_RANGES
from acord_bench.scenarios.personas import PERSONA_FIELDS, Persona

_PERSONA_KEYS = {key: (lo, hi) for key, _, lo, hi in PERSONA_FIELDS}


class Draw(tomlfile.FileModel):
    """A number drawn per participant from ``[low, high]``, or one ``value`` for everyone."""

    low: tomlfile.Number | None = None
    high: tomlfile.Number | None = None
    value: tomlfile.Number | None = None
    source: str = ""

    @model_validator(mode="after")
    def _one_form(self) -> Draw:
        if self.value is not None:
            if self.low is not None or self.high is not None:
                raise tomlfile.fail("give value, or low and high, not both", "value")
        elif self.low is None or self.high is None:
            raise tomlfile.fail(
                "give value, or both low and high", "low" if self.low is None else "high"
            )
        elif self.low > self.high:
            raise tomlfile.fail(f"low ({self.low}) is above high ({self.high})", "low")
        return self

    @property
    def bounds(self) -> tuple[float, float]:
        if self.value is not None:
            return float(self.value), float(self.value)
        return float(self.low), float(self.high)  # type: ignore[arg-type]

    def draw(self, rng: np.random.Generator) -> float:
        lo, hi = self.bounds
        u = rng.random()  # drawn even for a fixed value, so other draws never shift
        return lo + (hi - lo) * u


class IntDraw(tomlfile.FileModel):
    """A whole number drawn uniformly from ``low..high`` (both included)."""

    low: int
    high: int
    source: str = ""

    @model_validator(mode="after")
    def _ordered(self) -> IntDraw:
        if self.low < 0:
            raise tomlfile.fail("must be 0 or more", "low")
        if self.low > self.high:
            raise tomlfile.fail(f"low ({self.low}) is above high ({self.high})", "low")
        return self

    def draw(self, rng: np.random.Generator) -> int:
        return int(
            self.low + min(self.high - self.low, int(rng.random() * (self.high - self.low + 1)))
        )


#: Every persona field (file key) as an optional draw.
_DRAW_FIELDS: dict[str, Any] = {key: (Draw | None, None) for key in _PERSONA_KEYS}


class _Draws(tomlfile.FileModel):
    @property
    def draws(self) -> dict[str, Draw]:
        """The persona fields this table draws, by file key (in the fields' order)."""
        return {key: getattr(self, key) for key in _PERSONA_KEYS if getattr(self, key) is not None}

    @model_validator(mode="after")
    def _in_range(self) -> _Draws:
        for key, d in self.draws.items():
            lo, hi = _PERSONA_KEYS[key]
            for bound in d.bounds:
                problem = tomlfile.range_problem(bound, lo, hi)
                if problem:
                    raise tomlfile.fail(problem, key)
        return self


#: ``[persona]``: each persona field drawn per participant (or fixed), with its source.
PersonaDraws: type[_Draws] = create_model(  # type: ignore[call-overload]
    "PersonaDraws", __base__=_Draws, __doc__="The persona fields' draws.", **_DRAW_FIELDS
)


class PopulationTable(tomlfile.FileModel):
    name: tomlfile.Name
    description: str = ""


class _TraitBase(_Draws):
    name: tomlfile.Name
    share: tomlfile.between(0.0, 1.0)  # type: ignore[valid-type]
    source: str = ""


#: ``[[trait]]``: a share of participants who get these persona fields as well.
Trait: type[_TraitBase] = create_model(  # type: ignore[call-overload]
    "Trait",
    __base__=_TraitBase,
    __doc__="A trait: a share and persona fields' draws.",
    **_DRAW_FIELDS,
)


#: The most changes of style (``changes``) or sweep keys (``keys``) a plan may draw: a shape is
#: painted in a few hundred control steps, and the places are drawn to 1e-4 of the path.
MAX_CHANGES = 1000

#: Each plan kind's own fields (besides ``kind`` and ``weight``).
PLAN_FIELDS: dict[str, tuple[str, ...]] = {
    "preset": (),
    "between": ("press_mm", "pitch_deg", "min_preset_distance"),
    "steps": ("changes", "preset_share", "press_mm", "pitch_deg"),
    "return": ("at", "away", "preset_share", "press_mm", "pitch_deg"),
    "sweep": ("keys", "press_mm", "pitch_deg"),
    "wide-narrow": ("period",),
    "dots": ("period", "lift_fraction", "lift_mm"),
    "compensating": ("preset_share", "press_mm", "pitch_deg", "rule"),
}


#: How finely :func:`free_style_grid` covers a plan's press and pitch ranges, per axis.
STYLE_GRID = 201


def free_style_grid(plan: PlanTable) -> tuple[np.ndarray, np.ndarray]:
    """Every style of ``plan``'s press_mm and pitch_deg ranges on a grid, as (press_mm,
    pitch_deg) and as (press m, pitch rad): the styles a free draw can land near."""
    press = np.linspace(*plan.press_mm.bounds, STYLE_GRID)
    pitch = np.linspace(*plan.pitch_deg.bounds, STYLE_GRID)
    mm_deg = np.stack(np.meshgrid(press, pitch, indexing="ij"), axis=-1).reshape(-1, 2)
    physical = np.stack([mm_deg[:, 0] / 1000.0, np.radians(mm_deg[:, 1])], axis=1)
    return mm_deg, physical


def preset_distances(physical: np.ndarray, styles: Any) -> np.ndarray:
    """Each (press m, pitch rad) style's distance to its nearest preset, normalised units."""
    presets = styles.normalise(styles.preset_array())
    points = styles.normalise(np.asarray(physical, dtype=float).reshape(-1, 2))
    return np.linalg.norm(points[:, None, :] - presets[None, :, :], axis=2).min(axis=1)


def farthest_from_presets(plan: PlanTable, styles: Any) -> float:
    """The largest distance from every preset that a style of ``plan``'s ranges reaches
    (what its ``min_preset_distance`` can be at most)."""
    return float(preset_distances(free_style_grid(plan)[1], styles).max())


def _span(bounds: tuple[float, float]) -> str:
    lo, hi = bounds
    return f"{lo:g}" if lo == hi else f"{lo:g}-{hi:g}"


class PlanTable(tomlfile.FileModel):
    """One ``[[plan]]`` entry: a kind of painting plan, its weight and its ranges."""

    kind: Literal[
        "preset", "between", "steps", "return", "sweep", "wide-narrow", "dots", "compensating"
    ]
    weight: tomlfile.Positive
    description: str = ""
    source: str = ""
    press_mm: Draw = Draw(low=1.0, high=9.0)
    pitch_deg: Draw = Draw(low=0.0, high=35.0)
    min_preset_distance: tomlfile.between(0.0, 1.0) = 0.1  # type: ignore[valid-type]
    preset_share: tomlfile.between(0.0, 1.0) = 0.5  # type: ignore[valid-type]
    changes: IntDraw = IntDraw(low=1, high=3)
    keys: IntDraw = IntDraw(low=2, high=4)
    at: Draw = Draw(low=0.25, high=0.5)
    away: Draw = Draw(low=0.2, high=0.4)
    period: Draw = Draw(low=0.15, high=0.4)
    lift_fraction: Draw = Draw(low=0.3, high=0.6)
    lift_mm: Draw = Draw(low=2.0, high=4.0)
    #: the compensating intent's own fields (file keys of that kind), drawn like the persona's
    rule: dict[str, Draw] = {}

    @classmethod
    def allowed_entries(cls, data: dict[str, Any]) -> list[str]:
        kind = data.get("kind")
        if kind is None:
            raise tomlfile.fail("missing (it is required)", "kind")
        if not isinstance(kind, str) or kind not in PLAN_FIELDS:
            raise tomlfile.fail(
                f"unknown plan kind {kind!r}; expected one of {sorted(PLAN_FIELDS)}", "kind"
            )
        return ["kind", "weight", "description", "source", *PLAN_FIELDS[kind]]

    @model_validator(mode="after")
    def _ranges(self) -> PlanTable:
        for key, (lo, hi) in (
            ("press_mm", (0.5, 10.0)),
            ("pitch_deg", (0.0, 40.0)),
            ("at", (0.01, 0.9)),
            ("away", (0.01, 0.9)),
            ("period", (0.02, 1.0)),
            ("lift_fraction", (0.05, 0.95)),
            ("lift_mm", (0.5, MAX_LIFT_MM)),  # the intent file's bound
        ):
            for bound in getattr(self, key).bounds:
                problem = tomlfile.range_problem(bound, lo, hi)
                if problem:
                    raise tomlfile.fail(problem, key)
        if self.kind == "between":
            from acord_bench.scenarios.styles import load_styles

            farthest = farthest_from_presets(self, load_styles())
            if farthest < self.min_preset_distance:
                raise tomlfile.fail(
                    f"{self.min_preset_distance:g} cannot be met: no style of press_mm "
                    f"{_span(self.press_mm.bounds)} and pitch_deg {_span(self.pitch_deg.bounds)} "
                    f"is that far from every preset (the farthest is {farthest:.3f}, in "
                    "normalised units); lower it to at most that, or widen the ranges",
                    "min_preset_distance",
                )
        if self.keys.low < 2:
            raise tomlfile.fail("a sweep needs at least 2 keys", "keys", "low")
        for key in ("changes", "keys"):  # each is a list of that many entries per participant
            if getattr(self, key).high > MAX_CHANGES:
                raise tomlfile.fail(
                    f"must be at most {MAX_CHANGES} (a shape is painted in a few hundred control "
                    f"steps), got {getattr(self, key).high}",
                    key,
                    "high",
                )
        rule_keys = sorted(RULE_RANGES)
        for key, d in self.rule.items():
            if key not in RULE_RANGES:
                raise tomlfile.fail(tomlfile.unknown_problem("field", key, rule_keys), "rule", key)
            for bound in d.bounds:  # every draw must be a valid intent, not only most
                problem = tomlfile.range_problem(bound, *RULE_RANGES[key])
                if problem:
                    raise tomlfile.fail(problem, "rule", key)
        return self


_DEFAULT = "the persona default"


def _rank(at: tuple[str | int, ...], source: str) -> int:
    """How directly a file gives a field: 2 in a trait, 1 in ``[persona]``, 0 a default."""
    return 2 if at[0] == "trait" else 0 if source == _DEFAULT else 1


class PopulationFile(tomlfile.FileModel):
    entry: ClassVar[str] = "table"

    population: PopulationTable
    persona: PersonaDraws = PersonaDraws()  # type: ignore[valid-type]
    trait: list[Trait] = []  # type: ignore[valid-type]
    plan: list[PlanTable]

    @model_validator(mode="after")
    def _consistent(self) -> PopulationFile:
        if not self.plan:
            raise tomlfile.fail("needs at least one [[plan]] entry", "plan")
        if not math.isfinite(sum(p.weight for p in self.plan)):  # each is; the draw needs all
            raise tomlfile.fail(
                "the plans' weights must add up to a finite number (they are relative: "
                "scale them down)",
                "plan",
                max(range(len(self.plan)), key=lambda i: self.plan[i].weight),
                "weight",
            )
        seen: dict[str, int] = {}
        for i, t in enumerate(self.trait):
            if t.name in seen:  # both were drawn and reported under one name
                raise tomlfile.fail(
                    f"{t.name!r} is the name of trait[{seen[t.name]}] too: give each trait a "
                    "name of its own (the study's participant table and plots tell them apart "
                    "by it)",
                    "trait",
                    i,
                    "name",
                )
            seen[t.name] = i
        clash = self._delay_clash()
        if clash is not None:
            (p_at, p_high, p_from), (e_at, e_low, e_from) = clash
            # name a field the file gives (a trait's before the persona's before a default)
            at = e_at if _rank(e_at, e_from) >= _rank(p_at, p_from) else p_at
            raise tomlfile.fail(
                "the effective delay includes the perception delay, so effective_delay_s "
                f"({e_from}: as low as {e_low:g}) must be at least perception_delay_s "
                f"({p_from}: up to {p_high:g}) for every participant",
                *at,
            )
        return self

    def _delay_clash(self) -> tuple[tuple[tuple[str | int, ...], float, str], ...] | None:
        """A combination of traits under which a participant could draw a perception delay
        above their effective delay: ((where, perception's high, from what), (where,
        effective's low, from what)); None where every participant is a valid persona.

        A field comes from the last trait a participant has that gives it, else from
        ``[persona]``, else the persona default; a trait of share 1 every participant has and
        one of share 0 none. So for each pair of sources (one for each delay) it is enough
        to try the participant with those two traits and the share-1 ones."""
        defaults = Persona()
        keys = ("perception_delay_s", "effective_delay_s")
        base: dict[str, tuple[tuple[str | int, ...], float, float, str]] = {}
        for key, attr in zip(keys, ("perception_delay", "effective_delay"), strict=True):
            d = self.persona.draws.get(key)
            if d is not None:
                base[key] = (("persona", key), *d.bounds, "[persona]")
            else:
                value = float(getattr(defaults, attr))
                base[key] = (("persona", key), value, value, _DEFAULT)
        forced = {i for i, t in enumerate(self.trait) if t.share >= 1.0}
        possible = [None, *(i for i, t in enumerate(self.trait) if t.share > 0.0)]

        def source(key: str, traits: set[int]) -> tuple[tuple[str | int, ...], float, float, str]:
            given = [i for i in sorted(traits) if key in self.trait[i].draws]
            if not given:
                return base[key]
            i = given[-1]
            lo, hi = self.trait[i].draws[key].bounds
            return ("trait", i, key), lo, hi, f"trait {self.trait[i].name!r}"

        for i in possible:
            for j in possible:
                traits = forced | {k for k in (i, j) if k is not None}
                p_at, _, p_high, p_from = source(keys[0], traits)
                e_at, e_low, _, e_from = source(keys[1], traits)
                if p_high > e_low:
                    return (p_at, p_high, p_from), (e_at, e_low, e_from)
        return None


__all__ = [
    "MAX_CHANGES",
    "PLAN_FIELDS",
    "Draw",
    "IntDraw",
    "PersonaDraws",
    "PlanTable",
    "PopulationFile",
    "PopulationTable",
    "Trait",
]
