"""A study's questionnaire as a data file: the consent form, the demographics, the surveys
after each condition and the final rankings, each item with its kind and range.

The shipped one, ``paper`` (``benchmark/human/data/questionnaires/paper.toml``), is the ACORD
paper's: NASA-TLX (Hart & Staveland 1988) and UTAUT (Venkatesh et al. 2003) items on 5-point
scales as the paper adjusted them, the paper's own two Likert items and open question, and
the post-study rankings (preference, self-expression, perceived reliability, input
mechanism) with its two open questions. A study passes its own with ``--questionnaire FILE``
(the same schema, :class:`QuestionnaireFile`; every problem names the file and the dotted
field).

A file holds ``[instruments.<key>]`` (where items come from: a citation, said in the file so
the report and the exports can name it), ``[scales.<key>]`` (named label lists a Likert item
refers to), and ``[[sections]]``, each with ``id``, ``title``, ``when`` (``consent``,
``demographics``, ``after_condition`` or ``final``), an optional ``intro`` and its
``[[sections.items]]``. An item has an ``id`` (a lowercase identifier, unique in the file: it
is a column of the exports), ``text``, ``kind`` and what the kind needs:

- ``likert``: ``scale`` (a key of ``[scales]``) or ``labels``; the answer is 1..len(labels);
- ``tlx``: NASA-TLX's own scale, ``min`` 0, ``max`` 100, ``step`` 5 (21 points) unless given,
  ``labels`` the two anchors (default "Very low", "Very high");
- ``number``: ``min`` and ``max`` (``integer = true`` for whole numbers);
- ``choice``: ``options``; ``agree`` names the option without which the study does not go on
  (the consent item);
- ``text``: free text, at most ``max_length`` characters (default 2000);
- ``ranking``: every condition of the study (or ``options``, if given) gets a rank 1..n, best
  first; ``ties = true`` lets two share a rank.

Every item is ``required`` unless it says ``required = false``.
:meth:`Questionnaire.check_answers` checks one section's answers (a web form's or the
terminal's) and raises :class:`AnswerError`, naming the item, for a missing or out-of-range
one.

The file's schema is :mod:`acord_bench.human.questionnaire_file`.
"""

from __future__ import annotations

import hashlib
import unicodedata
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from acord_bench import tomlfile
from acord_bench.errors import AcordBenchError, UnknownNameError
from acord_bench.human.questionnaire_file import (
    KINDS,
    TEXT_MAX,
    TLX_ANCHORS,
    WHEN,
    QuestionnaireFile,
)

#: The questionnaire a study uses unless told otherwise.
DEFAULT = "paper"
_PACKAGE = "acord_bench.human"


class AnswerError(AcordBenchError, ValueError):
    """An answer that is missing, of the wrong type or out of its range; names the item."""

    def __init__(self, section: str, item: str | None, problem: str) -> None:
        self.section, self.item, self.problem = section, item, problem
        where = f"{section}.{item}" if item else section
        super().__init__(f"answer {where}: {problem}")


@dataclass(frozen=True)
class Item:
    """One question, its range resolved (``labels`` of a Likert item from its scale; ``min``
    and ``max`` of every numeric kind)."""

    id: str
    text: str
    kind: str
    required: bool = True
    instrument: str | None = None
    dimension: str | None = None
    reverse: bool = False
    #: likert: every point's label, lowest first; tlx: the two anchors
    labels: tuple[str, ...] = ()
    #: choice: the options; ranking: what is ranked (empty: the study's conditions)
    options: tuple[str, ...] = ()
    #: choice: the option without which the study does not go on (consent)
    agree: str | None = None
    min: float | None = None
    max: float | None = None
    step: float | None = None
    integer: bool = False
    ties: bool = False
    max_length: int | None = None

    def as_dict(self) -> dict[str, Any]:
        """The item as plain data (JSON-ready), for a form or an export."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class Section:
    """One page of the questionnaire: ``when`` it is given, its ``items`` in order."""

    id: str
    title: str
    when: str
    intro: str
    items: tuple[Item, ...]

    def item(self, item_id: str) -> Item:
        """The item ``item_id`` of this section (an :class:`UnknownNameError` if none)."""
        for it in self.items:
            if it.id == item_id:
                return it
        raise UnknownNameError("item", item_id, [it.id for it in self.items])


@dataclass(frozen=True)
class Instrument:
    key: str
    name: str
    source: str
    notes: str


@dataclass(frozen=True)
class Questionnaire:
    """A loaded questionnaire: its sections in the order they are given."""

    name: str
    description: str
    sections: tuple[Section, ...]
    instruments: Mapping[str, Instrument]
    #: where it was read from (a file path, or ``paper`` for a shipped one)
    source: str
    #: sha256 of the file's text (a study keeps it, so a resume uses the same questionnaire)
    digest: str
    #: the file's text (a study keeps a copy beside its data)
    text: str

    def section(self, section_id: str) -> Section:
        """The section ``section_id`` (an :class:`UnknownNameError` naming the known ones)."""
        for s in self.sections:
            if s.id == section_id:
                return s
        raise UnknownNameError("questionnaire section", section_id, [s.id for s in self.sections])

    def sections_when(self, when: str) -> tuple[Section, ...]:
        """The sections given at ``when`` (``consent``, ``demographics``,
        ``after_condition``, ``final``), in order; none is an empty tuple."""
        if when not in WHEN:
            raise UnknownNameError("questionnaire point", when, WHEN)
        return tuple(s for s in self.sections if s.when == when)

    def item(self, item_id: str) -> tuple[Section, Item]:
        """The section and item of ``item_id``."""
        for s in self.sections:
            for it in s.items:
                if it.id == item_id:
                    return s, it
        raise UnknownNameError("item", item_id, [it.id for s in self.sections for it in s.items])

    def consent_given(self, answers: Mapping[str, Any]) -> bool:
        """Whether checked consent answers agree (every ``agree`` item answered with it)."""
        for s in self.sections_when("consent"):
            for it in s.items:
                if it.agree is not None and answers.get(it.id) != it.agree:
                    return False
        return True

    def check_answers(
        self,
        section_id: str,
        answers: Mapping[str, Any],
        conditions: Sequence[str] | None = None,
        *,
        partial: bool = False,
    ) -> dict[str, Any]:
        """One section's answers, checked: every item of the section once (a skipped optional
        item as None), nothing else. Returns them normalised: a Likert, tlx or integer number
        answer as an int (a form's text ``"3"`` is taken as 3), a number as a float, text
        stripped, a ranking as ``{option: rank}``. A ranking without ``options`` ranks
        ``conditions`` (the study's, which must then be given). Raises :class:`AnswerError`
        naming the item for a missing, unknown, mistyped or out-of-range answer.

        ``partial=True`` checks only the items given (a blank one left out): the answers so
        far of a section being filled in, item by item."""
        section = self.section(section_id)
        if not isinstance(answers, Mapping):
            raise AnswerError(
                section_id, None, f"must be a table of item -> answer, got {type(answers).__name__}"
            )
        known = [it.id for it in section.items]
        for key in answers:
            if key not in known:
                raise AnswerError(
                    section_id, str(key), tomlfile.unknown_problem("item", str(key), known)
                )
        if partial:
            return {
                it.id: check_answer(section_id, it, answers[it.id], conditions)
                for it in section.items
                if it.id in answers and not _blank(answers[it.id])
            }
        return {
            it.id: check_answer(section_id, it, answers.get(it.id), conditions)
            for it in section.items
        }


def _blank(value: Any) -> bool:
    return value is None or (isinstance(value, str) and not value.strip())


def _shown(value: Any) -> str:
    """An answer as an error quotes it: a 400-digit number by its first digits."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"


def _as_number(section: str, item: Item, value: Any, *, whole: bool) -> float:
    what = "a whole number" if whole else "a number"
    if isinstance(value, bool):
        raise AnswerError(section, item.id, f"must be {what}, got {value!r}")
    if isinstance(value, str):
        text = value.strip()
        try:
            value = int(text) if whole else float(text)
        except ValueError:
            raise AnswerError(section, item.id, f"must be {what}, got {value!r}") from None
    if not tomlfile.finite_number(value):
        raise AnswerError(section, item.id, f"must be {what}, got {_shown(value)}")
    if whole and not float(value).is_integer():
        raise AnswerError(section, item.id, f"must be {what}, got {value!r}")
    return value


def check_answer(
    section: str, item: Item, value: Any, conditions: Sequence[str] | None = None
) -> Any:
    """One item's answer, checked and normalised (see :meth:`Questionnaire.check_answers`)."""
    if _blank(value) and not (item.kind == "ranking" and isinstance(value, Mapping)):
        if item.required:
            raise AnswerError(section, item.id, f"is required ({_expected(item, conditions)})")
        return None
    if item.kind in ("likert", "tlx", "number"):
        whole = item.kind != "number" or bool(item.integer)
        given = _as_number(section, item, value, whole=whole)
        number = int(given) if whole else float(given)
        assert item.min is not None and item.max is not None
        if not item.min <= number <= item.max:
            raise AnswerError(
                section, item.id, f"{number!r} is out of range: {_expected(item, conditions)}"
            )
        if item.step and not float((number - item.min) / item.step).is_integer():
            raise AnswerError(
                section, item.id, f"{number!r} is not on the scale: {_expected(item, conditions)}"
            )
        return number
    if item.kind == "text":
        if not isinstance(value, str):
            raise AnswerError(section, item.id, f"must be text, got {value!r}")
        text = value.strip()
        limit = item.max_length or TEXT_MAX
        if len(text) > limit:
            raise AnswerError(section, item.id, f"is {len(text)} characters long, at most {limit}")
        bad = next(
            (
                ch
                for ch in text
                if ch not in "\n\t" and unicodedata.category(ch) in ("Cc", "Cs", "Co", "Cn")
            ),
            None,
        )
        if bad is not None:
            raise AnswerError(
                section, item.id, f"holds the control character U+{ord(bad):04X}; remove it"
            )
        return text
    if item.kind == "choice":
        if not isinstance(value, str) or value not in item.options:
            raise AnswerError(
                section, item.id, f"{value!r} is not an option: {_expected(item, conditions)}"
            )
        return value
    return _check_ranking(section, item, value, conditions)


def _ranked(item: Item, conditions: Sequence[str] | None) -> list[str] | None:
    return (
        list(item.options)
        if item.options
        else (list(conditions) if conditions is not None else None)
    )


def _check_ranking(
    section: str, item: Item, value: Any, conditions: Sequence[str] | None
) -> dict[str, int]:
    ranked = _ranked(item, conditions)
    if ranked is None:
        raise AnswerError(
            section, item.id, "ranks the study's conditions: give them (conditions=...) to check it"
        )
    if not isinstance(value, Mapping):
        raise AnswerError(
            section, item.id, f"must be a table of {_expected(item, conditions)}, got {value!r}"
        )
    # The messages name no condition: a participant reads them, and a condition's name (the
    # controller's) would tell them which one is the method under test.
    missing = [c for c in ranked if c not in value]
    extra = [str(k) for k in value if k not in ranked]
    if missing or extra:
        raise AnswerError(
            section,
            item.id,
            (
                f"misses a rank for {len(missing)} of them"
                if missing
                else f"ranks {len(extra)} that are not ranked here"
            )
            + f": {_expected(item, conditions)}",
        )
    n = len(ranked)
    ranks = {c: int(_as_number(section, item, value[c], whole=True)) for c in ranked}
    for r in ranks.values():
        if not 1 <= r <= n:
            raise AnswerError(
                section, item.id, f"rank {r} is out of range: {_expected(item, conditions)}"
            )
    if not item.ties and sorted(ranks.values()) != list(range(1, n + 1)):
        raise AnswerError(
            section,
            item.id,
            f"ranks {sorted(ranks.values())} share a place: {_expected(item, conditions)}",
        )
    return ranks


def _expected(item: Item, conditions: Sequence[str] | None) -> str:
    if item.kind == "likert":
        return f"a whole number from 1 ({item.labels[0]}) to {len(item.labels)} ({item.labels[-1]})"
    if item.kind == "tlx":
        return (
            f"a whole number from {item.min:g} ({item.labels[0]}) to {item.max:g} "
            f"({item.labels[1]}) in steps of {item.step:g}"
        )
    if item.kind == "number":
        return f"{'a whole' if item.integer else 'a'} number from {item.min:g} to {item.max:g}"
    if item.kind == "choice":
        return "one of " + ", ".join(repr(o) for o in item.options)
    if item.kind == "text":
        return f"text of at most {item.max_length or TEXT_MAX} characters"
    ranked = _ranked(item, conditions)
    n = len(ranked) if ranked else "n"
    return f"a rank from 1 (best) to {n} for each of the {n} ways shown" + (
        " (two may share a rank)" if item.ties else " (each rank once)"
    )


def questionnaires_dir() -> Any:
    """The shipped questionnaires' folder: the package resource, or, where the package's data
    files are not installed beside its modules (a strict editable install made before
    ``data/questionnaires/*.toml`` was in the package data), the source tree's folder."""
    packaged = resources.files(_PACKAGE) / "data" / "questionnaires"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent / "data" / "questionnaires"


def available() -> list[str]:
    """The names of the shipped questionnaires."""
    folder = questionnaires_dir()
    if not folder.is_dir():
        return []
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_questionnaire(name_or_path: str | Path = DEFAULT) -> Questionnaire:
    """A shipped questionnaire by name (``paper``) or a TOML file by path (a name with a
    ``/`` or ending in ``.toml`` is a path); every problem of the file names it and the field."""
    text_name = str(name_or_path)
    if (
        isinstance(name_or_path, Path)
        or "/" in text_name
        or text_name.endswith(".toml")
        or "\\" in text_name
    ):
        source = text_name
        text = tomlfile.read_toml_text(Path(name_or_path), what="questionnaire")
    else:
        shipped = available()
        if text_name not in shipped:
            raise UnknownNameError("questionnaire", text_name, shipped)
        source = text_name
        text = (questionnaires_dir() / f"{text_name}.toml").read_text(encoding="utf-8")
    return questionnaire_from_text(text, source)


def questionnaire_from_text(text: str, source: str) -> Questionnaire:
    """A questionnaire from its TOML text (``source`` names it in errors)."""
    data = tomlfile.read_text(QuestionnaireFile, text, source)
    sections = []
    for s in data.sections:
        items = []
        for it in s.items:
            labels: tuple[str, ...] = ()
            lo = hi = step = None
            if it.kind == "likert":
                labels = tuple(
                    it.labels if it.labels is not None else data.scales[it.scale or ""].labels
                )
                lo, hi, step = 1.0, float(len(labels)), 1.0
            elif it.kind == "tlx":
                labels = tuple(it.labels or TLX_ANCHORS)
                lo = 0.0 if it.min is None else it.min
                hi = 100.0 if it.max is None else it.max
                step = 5.0 if it.step is None else it.step
            elif it.kind == "number":
                lo, hi, step = it.min, it.max, None
            items.append(
                Item(
                    id=it.id,
                    text=it.text,
                    kind=it.kind,
                    required=it.required,
                    instrument=it.instrument,
                    dimension=it.dimension,
                    reverse=it.reverse,
                    labels=labels,
                    options=tuple(it.options or ()),
                    agree=it.agree,
                    min=lo,
                    max=hi,
                    step=step,
                    integer=it.integer or it.kind in ("likert", "tlx"),
                    ties=it.ties,
                    max_length=it.max_length,
                )
            )
        sections.append(Section(s.id, s.title, s.when, s.intro, tuple(items)))
    instruments = {k: Instrument(k, v.name, v.source, v.notes) for k, v in data.instruments.items()}
    return Questionnaire(
        name=data.name,
        description=data.description,
        sections=tuple(sections),
        instruments=instruments,
        source=source,
        digest=hashlib.sha256(text.encode("utf-8")).hexdigest(),
        text=text,
    )


__all__ = [
    "DEFAULT",
    "KINDS",
    "WHEN",
    "AnswerError",
    "Instrument",
    "Item",
    "Questionnaire",
    "QuestionnaireFile",
    "Section",
    "available",
    "check_answer",
    "load_questionnaire",
    "questionnaire_from_text",
]
