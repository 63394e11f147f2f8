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
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench import tomlfile
from acord_bench.errors import BadArgumentError, ConfigFileError, UnknownNameError
from acord_bench.scenarios.intent_file import IntentTable, intent_from
from acord_bench.scenarios.personas import PersonaTable, persona_from
from acord_bench.scenarios.population_file import PLAN_FIELDS, PopulationFile
from acord_bench.scenarios.population_plans import draw_plan
from acord_bench.scenarios.styles import StyleSpace, load_styles

#: What a user name starts with when it names a participant of a population.
PARTICIPANT_PREFIX = "population:"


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
        plan, intent_table = draw_plan(self.definition.plan, plan_rng, styles)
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
