"""Populations of simulated participants, declared as distributions in a data file.

A population file (built-ins in ``data/populations/<name>.toml``) says how to draw one
participant, never lists them:

- ``[population]``: ``name``, ``description``.
- ``[persona]``: every persona field (file keys of
  :data:`~acord_bench.scenarios.personas.PERSONA_FIELDS`) as ``{ low = .., high = .., source =
  ".." }`` (drawn uniformly per participant) or ``{ value = .., source = ".." }`` (the same for
  everyone). A field not given keeps the persona default.
- ``[[trait]]``: a share of participants who also get these fields (an attention-lapse trait,
  a noisy or laggy hand): ``name``, ``share`` (0..1, drawn per participant and trait),
  ``source`` and the fields, as in ``[persona]``.
- ``[[plan]]``: the kinds of painting plan a participant may have, with a ``weight`` each
  (its probability is weight / sum of weights) and the ranges its draw uses:

  - ``preset``: one of the six presets the whole way (each equally likely);
  - ``between``: one style that is no preset, ``press_mm`` and ``pitch_deg`` ranges (a draw
    that lands nearer a preset than ``min_preset_distance`` normalised units is redrawn);
  - ``steps``: ``changes`` (an integer range) changes of style along the path at random
    places, each style a preset with probability ``preset_share`` or else a free style;
  - ``return``: a style, another from ``at`` (a range, fraction of the path), and back to the
    first after ``away`` (a range);
  - ``sweep``: ``keys`` (an integer range) free styles swept through linearly;
  - ``wide-narrow``: a stroke swelling between two presses of one pitch, ``period`` (range);
  - ``dots``: a preset with the brush lifted for ``lift_fraction`` of each ``period``, by
    ``lift_mm`` (ranges);
  - ``compensating``: a base style (a preset or free, as ``preset_share`` says) and a person
    who watches the stroke against the red line and changes press or pitch to keep it covered
    (:mod:`acord_bench.scenarios.intents`, kind ``compensating``); its rule's fields are
    given as in ``[persona]``, by the intent kind's file keys.

A participant is one draw: :meth:`Population.participant` with a replication and an index
gives the same person every time (a :class:`numpy.random.SeedSequence` of the population's
name, the replication and the index). The harness names one as a user
``population:<name or file>:<replication>:<index>`` (:func:`parse_participant_ref`), so a
sweep stores and resumes participants as it does any user; the same participant paints every
scenario under every controller, as in the paper's within-subject design.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import create_model, model_validator

from acord_bench import tomlfile
from acord_bench.errors import BadArgumentError, ConfigFileError, UnknownNameError
from acord_bench.scenarios.intent_file import INTENT_FIELDS, IntentTable, intent_from
from acord_bench.scenarios.personas import PERSONA_FIELDS, PersonaTable, persona_from
from acord_bench.scenarios.styles import StyleSpace, load_styles

#: What a user name starts with when it names a participant of a population.
PARTICIPANT_PREFIX = "population:"

_PERSONA_KEYS = {key: (lo, hi) for key, _, lo, hi in PERSONA_FIELDS}


# ---- the file's schema ------------------------------------------------------------------------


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
            ("lift_mm", (0.5, 20.0)),
        ):
            for bound in getattr(self, key).bounds:
                problem = tomlfile.range_problem(bound, lo, hi)
                if problem:
                    raise tomlfile.fail(problem, key)
        if self.keys.low < 2:
            raise tomlfile.fail("a sweep needs at least 2 keys", "keys", "low")
        rule_keys = sorted(INTENT_FIELDS["compensating"] - {"style", "press_mm", "pitch_deg"})
        for key in self.rule:
            if key not in rule_keys:
                raise tomlfile.fail(tomlfile.unknown_problem("field", key, rule_keys), "rule", key)
        return self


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
        perception = self.persona.draws.get("perception_delay_s")
        effective = self.persona.draws.get("effective_delay_s")
        if (
            perception is not None
            and effective is not None
            and perception.bounds[1] > effective.bounds[0]
        ):
            raise tomlfile.fail(
                "the effective delay includes the perception delay, so effective_delay_s's "
                f"low ({effective.bounds[0]}) must be at least perception_delay_s's high "
                f"({perception.bounds[1]})",
                "persona",
                "effective_delay_s",
            )
        return self


# ---- participants -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Participant:
    """One drawn participant: who they are (a user spec) and how they were drawn."""

    population: str
    replication: int
    index: int
    plan: str  #: the plan kind drawn
    traits: tuple[str, ...]
    spec: Any  #: a :class:`~acord_bench.scenarios.user_spec.UserSpec`

    @property
    def ref(self) -> str:
        return participant_ref(self.population, self.replication, self.index)


@dataclass(frozen=True)
class Population:
    """A validated population file: draws participants."""

    name: str
    description: str
    definition: PopulationFile
    source: str
    ref_name: str  #: how a participant reference names it (a built-in name or the file's path)

    def participant(
        self, replication: int, index: int, styles: StyleSpace | None = None
    ) -> Participant:
        """Participant ``index`` of study ``replication``: the same draw every time."""
        from acord_bench.scenarios.user_spec import UserSpec

        if replication < 0 or index < 0:
            raise BadArgumentError(
                f"a participant's replication and index are 0 or more, got "
                f"{replication} and {index}"
            )
        styles = styles or load_styles()
        name_entropy = int.from_bytes(hashlib.sha256(self.name.encode()).digest()[:8], "big")
        seq = np.random.SeedSequence([name_entropy, int(replication), int(index)])
        persona_rng, trait_rng, plan_rng = (np.random.default_rng(s) for s in seq.spawn(3))
        pid = f"{self.name}-r{replication}-p{index}"
        values = {key: d.draw(persona_rng) for key, d in self.definition.persona.draws.items()}
        traits = []
        for t in self.definition.trait:
            u = trait_rng.random()
            fields = {key: d.draw(trait_rng) for key, d in t.draws.items()}
            if u < t.share:
                traits.append(t.name)
                values.update(fields)
        table = tomlfile.validate(PersonaTable, values, self.source, at=("persona",))
        try:
            persona = persona_from(table, pid)
        except ValueError as exc:  # fields that clash only in combination (the two delays)
            raise ConfigFileError(
                self.source,
                "trait",
                f"a drawn participant is not a valid persona ({exc}); check the traits' ranges",
            ) from None
        plan, intent_table = _draw_plan(self.definition.plan, plan_rng, styles)
        intent_table = {"name": f"{pid}-{plan.kind}", **intent_table}
        try:
            checked = tomlfile.validate(
                IntentTable,
                intent_table,
                self.source,
                at=("plan", self.definition.plan.index(plan)),
                context={"styles": styles},
            )
        except ConfigFileError as exc:
            raise ConfigFileError(
                self.source,
                exc.field,
                f"a drawn plan is not a valid intent ({exc.problem}); check the plan's ranges",
            ) from None
        intent = intent_from(checked, styles, pid)
        description = (
            f"participant {index} of study {replication} of population "
            f"{self.name!r}: a {plan.kind} plan"
            + (f", traits {', '.join(traits)}" if traits else "")
        )
        spec = UserSpec(
            participant_ref(self.ref_name, replication, index),
            description,
            persona,
            intent,
            self.source,
        )
        return Participant(self.ref_name, replication, index, plan.kind, tuple(traits), spec)


def _free_style(plan: PlanTable, rng: np.random.Generator) -> dict[str, float]:
    return {
        "press_mm": round(plan.press_mm.draw(rng), 3),
        "pitch_deg": round(plan.pitch_deg.draw(rng), 3),
    }


def _style(plan: PlanTable, rng: np.random.Generator, styles: StyleSpace) -> dict[str, Any]:
    """A preset (with probability ``preset_share``) or a free style; two draws always."""
    u, pick = rng.random(), rng.random()
    free = _free_style(plan, rng)
    if u < plan.preset_share:
        return {
            "style": styles.names()[min(len(styles.names()) - 1, int(pick * len(styles.names())))]
        }
    return free


def _physical(entry: dict[str, Any], styles: StyleSpace) -> np.ndarray:
    if "style" in entry:
        return styles.normalise(styles.get(entry["style"]).as_array())
    return styles.normalise(
        np.array([entry["press_mm"] / 1000.0, math.radians(entry["pitch_deg"])])
    )


def _draw_plan(
    plans: list[PlanTable], rng: np.random.Generator, styles: StyleSpace
) -> tuple[PlanTable, dict[str, Any]]:
    """The plan kind drawn by weight, and the intent table it makes."""
    weights = np.array([p.weight for p in plans], dtype=float)
    plan = plans[
        int(
            np.searchsorted(np.cumsum(weights) / weights.sum(), rng.random(), side="right").clip(
                0, len(plans) - 1
            )
        )
    ]
    names = styles.names()
    preset = names[min(len(names) - 1, int(rng.random() * len(names)))]
    kind = plan.kind
    if kind == "preset":
        return plan, {
            "kind": "steady",
            "style": preset,
            "description": f"the {preset} preset the whole way",
        }
    if kind == "between":
        presets = np.array([styles.normalise(styles.get(n).as_array()) for n in names])
        for _ in range(100):
            free = _free_style(plan, rng)
            if (
                np.linalg.norm(presets - _physical(free, styles), axis=1).min()
                >= plan.min_preset_distance
            ):
                break
        return plan, {"kind": "between", **free, "description": "a style none of the presets has"}
    if kind in ("steps", "sweep"):
        n = (plan.changes.draw(rng) + 1) if kind == "steps" else plan.keys.draw(rng)
        places = np.sort(rng.random(max(0, n - 1)))
        ats = [0.0, *[round(float(0.05 + 0.9 * x), 4) for x in places]]
        entries = []
        for at in ats:
            style = _style(plan, rng, styles) if kind == "steps" else _free_style(plan, rng)
            entries.append({"at": at, **style})
        if kind == "sweep":
            ats = [round(float(x), 4) for x in np.linspace(0.0, 1.0, n)]
            entries = [{**e, "at": a} for e, a in zip(entries, ats)]
        entries = _strictly_increasing(entries)
        key = "steps" if kind == "steps" else "keys"
        return plan, {
            "kind": kind,
            key: entries,
            "description": f"{len(entries) - 1} changes along the path"
            if kind == "steps"
            else f"a sweep through {len(entries)} styles",
        }
    if kind == "return":
        first, other = _style(plan, rng, styles), _style(plan, rng, styles)
        at = round(plan.at.draw(rng), 4)
        back = round(min(0.95, at + plan.away.draw(rng)), 4)
        return plan, {
            "kind": "steps",
            "steps": [{"at": 0.0, **first}, {"at": at, **other}, {"at": back, **first}],
            "description": "a style, another, and back to the first",
        }
    if kind == "wide-narrow":
        pitches: dict[float, list[str]] = {}
        for n_ in names:
            pitches.setdefault(round(styles.get(n_).pitch, 9), []).append(n_)
        groups = [
            sorted(g, key=lambda s: styles.get(s).press) for g in pitches.values() if len(g) >= 2
        ]
        group = groups[min(len(groups) - 1, int(rng.random() * len(groups)))]
        period = round(plan.period.draw(rng), 4)
        return plan, {
            "kind": "wide-narrow",
            "narrow": group[0],
            "wide": group[-1],
            "period": period,
            "description": "a stroke swelling and thinning",
        }
    if kind == "dots":
        return plan, {
            "kind": "dots",
            "style": preset,
            "period": round(plan.period.draw(rng), 4),
            "lift_fraction": round(plan.lift_fraction.draw(rng), 4),
            "lift_mm": round(plan.lift_mm.draw(rng), 3),
            "description": f"a dotted line at {preset}",
        }
    # compensating
    base = _style(plan, rng, styles)
    rule = {key: round(d.draw(rng), 4) for key, d in sorted(plan.rule.items())}
    return plan, {
        "kind": "compensating",
        **base,
        **rule,
        "description": "watches the stroke against the red line and keeps it covered",
    }


def _strictly_increasing(entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = [entries[0]]
    for e in entries[1:]:
        if e["at"] > out[-1]["at"]:
            out.append(e)
    return out


# ---- loading ----------------------------------------------------------------------------------


def builtin_populations() -> list[str]:
    root = resources.files("acord_bench.scenarios") / "data" / "populations"
    if not root.is_dir():
        return []
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


@lru_cache(maxsize=16)
def _load(text: str) -> Population:
    path = Path(text)
    if text.endswith(".toml") or "/" in text or "\\" in text or path.is_file():
        f = tomlfile.read_file(PopulationFile, path)
        return Population(f.population.name, f.population.description, f, str(path), str(path))
    known = builtin_populations()
    if text not in known:
        raise UnknownNameError("population", text, known)
    node = resources.files("acord_bench.scenarios") / "data" / "populations" / f"{text}.toml"
    source = f"data/populations/{text}.toml (built-in)"
    f = tomlfile.read_file(PopulationFile, node, source=source)
    return Population(f.population.name, f.population.description, f, source, text)


def load_population(name_or_path: str | Path) -> Population:
    """A built-in population by name (``paper``) or a population file by path."""
    return _load(str(name_or_path))


def participant_ref(population: str, replication: int, index: int) -> str:
    """The user name of a participant: ``population:<name or file>:<replication>:<index>``."""
    return f"{PARTICIPANT_PREFIX}{population}:{int(replication)}:{int(index)}"


def is_participant_ref(name: str | Path) -> bool:
    return isinstance(name, str) and name.startswith(PARTICIPANT_PREFIX)


def parse_participant_ref(ref: str) -> tuple[str, int, int]:
    """(population, replication, index) of ``population:<name or file>:<r>:<i>``."""
    body = ref[len(PARTICIPANT_PREFIX) :]
    parts = body.rsplit(":", 2)
    hint = (
        "a participant is named population:<population name or file>:<replication>:"
        "<index>, e.g. population:paper:0:3"
    )
    if len(parts) != 3 or not parts[0]:
        raise BadArgumentError(f"user {ref!r}: {hint}")
    try:
        replication, index = int(parts[1]), int(parts[2])
    except ValueError:
        raise BadArgumentError(f"user {ref!r}: {hint}") from None
    if replication < 0 or index < 0:
        raise BadArgumentError(f"user {ref!r}: replication and index are 0 or more; {hint}")
    return parts[0], replication, index


def load_participant(ref: str, styles: StyleSpace | None = None) -> Participant:
    """The participant a ``population:...`` user name names."""
    population, replication, index = parse_participant_ref(ref)
    return load_population(population).participant(replication, index, styles)


__all__ = [
    "PARTICIPANT_PREFIX",
    "PLAN_FIELDS",
    "Participant",
    "Population",
    "PopulationFile",
    "builtin_populations",
    "is_participant_ref",
    "load_participant",
    "load_population",
    "parse_participant_ref",
    "participant_ref",
]
