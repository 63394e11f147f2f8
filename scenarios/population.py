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
    that lands nearer a preset than ``min_preset_distance`` normalised units is redrawn; a
    distance no style of the ranges reaches is refused when the file is read);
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
import os
from collections import OrderedDict
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench import tomlfile
from acord_bench.errors import BadArgumentError, ConfigFileError, UnknownNameError
from acord_bench.scenarios.file_checks import FileRead, read_checked, unchanged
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
        except ValueError as exc:  # fields that clash only in combination (the two delays;
            # PopulationFile refuses ranges that allow it, so this is a last guard)
            raise ConfigFileError(
                self.source,
                "persona",
                f"a drawn participant is not a valid persona ({exc}); check the ranges of "
                "[persona] and the [[trait]] tables",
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


#: How many populations, and drawn participants, a process keeps (a study's worker runs a
#: participant's episodes one after another: each is drawn once).
POPULATION_CACHE_SIZE, PARTICIPANT_CACHE_SIZE = 16, 256
#: Populations loaded, by name or path (and whether it is read as a path): the file read,
#: kept while it holds the same text (:mod:`.file_checks`), and the population.
_POPULATIONS: OrderedDict[tuple[str, bool], tuple[FileRead, Population]] = OrderedDict()
#: Participants drawn, by reference and the styles' id: the population they were drawn from,
#: the styles and the participant (kept while loading the population gives the same one).
_PARTICIPANTS: OrderedDict[tuple[str, int], tuple[Population, StyleSpace, Participant]] = (
    OrderedDict()
)


def _load(text: str) -> Population:
    as_path = text.endswith(".toml") or "/" in text or "\\" in text or os.path.isfile(text)
    key = (text, as_path)
    kept = _POPULATIONS.get(key)
    if kept is not None and unchanged((kept[0],)):
        _POPULATIONS.move_to_end(key)
        return kept[1]
    read, population = _read_population(text, as_path)
    _keep(_POPULATIONS, key, (read, population), POPULATION_CACHE_SIZE)
    return population


def _read_population(text: str, as_path: bool) -> tuple[FileRead, Population]:
    """The population file ``text`` names (a path, or a built-in name), read and validated."""
    if as_path:
        path = Path(text)
        read = read_checked(path)
        f = tomlfile.read_text(PopulationFile, read.text, str(path))
        return read, Population(
            f.population.name, f.population.description, f, str(path), str(path)
        )
    known = builtin_populations()
    if text not in known:
        raise UnknownNameError("population", text, known)
    node = resources.files("acord_bench.scenarios") / "data" / "populations" / f"{text}.toml"
    source = f"data/populations/{text}.toml (built-in)"
    read = read_checked(node, source)
    f = tomlfile.read_text(PopulationFile, read.text, source)
    return read, Population(f.population.name, f.population.description, f, source, text)


def _keep(cache: OrderedDict[Any, Any], key: Any, value: Any, size: int) -> None:
    """``cache[key] = value``, the least recently used entries dropped past ``size``."""
    cache[key] = value
    cache.move_to_end(key)
    while len(cache) > size:
        cache.popitem(last=False)


def load_population(name_or_path: str | Path) -> Population:
    """A built-in population by name (``paper``) or a population file by path (kept while
    its file holds the same text)."""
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
    name, replication, index = parse_participant_ref(ref)
    population, styles = load_population(name), styles or load_styles()
    key = (ref, id(styles))
    kept = _PARTICIPANTS.get(key)
    if kept is not None and kept[0] is population and kept[1] is styles:
        _PARTICIPANTS.move_to_end(key)
        return kept[2]  # the same draw, frozen
    participant = population.participant(replication, index, styles)
    _keep(_PARTICIPANTS, key, (population, styles, participant), PARTICIPANT_CACHE_SIZE)
    return participant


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
