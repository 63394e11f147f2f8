"""A questionnaire file's schema (:class:`QuestionnaireFile`): its instruments, scales,
sections and items, each item's kind and what the kind needs, every problem naming the file and
the dotted field. The format is described in :mod:`acord_bench.human.questionnaire`, which
turns a checked file into the :class:`~acord_bench.human.questionnaire.Questionnaire` a study
uses.
"""

from __future__ import annotations

import math
import re
import unicodedata
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Strict, model_validator

from acord_bench import tomlfile

KINDS = ("likert", "tlx", "text", "choice", "number", "ranking")
WHEN = ("consent", "demographics", "after_condition", "final")
Kind = Literal["likert", "tlx", "text", "choice", "number", "ranking"]
When = Literal["consent", "demographics", "after_condition", "final"]
#: A longest free-text answer unless an item says otherwise.
TEXT_MAX = 2000
TLX_ANCHORS = ("Very low", "Very high")
_ID = re.compile(r"[a-z][a-z0-9_]{0,39}")


def _check_id(value: str) -> str:
    if not _ID.fullmatch(value):
        raise tomlfile.fail(
            f"must be a lowercase identifier (a letter, then letters, digits "
            f"or '_', at most 40; it is a column of the exports), got {value!r}"
        )
    return value


def _check_long_text(value: str) -> str:
    """Several lines of visible text (a consent form, a note), at most 20000 characters."""
    if len(value) > 20000:
        raise tomlfile.fail(f"must be at most 20000 characters, got {len(value)}")
    for ch in value:
        if ch not in "\n\t" and unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn"):
            raise tomlfile.fail(
                f"must be visible text: it holds the character U+{ord(ch):04X} "
                f"({unicodedata.name(ch, 'unnamed')}); remove it"
            )
    return value


Ident = Annotated[str, Strict(), AfterValidator(_check_id)]
LongText = Annotated[str, Strict(), AfterValidator(_check_long_text)]


class InstrumentFile(tomlfile.FileModel):
    """``[instruments.<key>]``: where a set of items comes from."""

    name: tomlfile.Name
    #: the citation (author, year, title, venue)
    source: LongText
    #: how this questionnaire uses it (which constructs or items, what was adapted)
    notes: LongText = ""


class ScaleFile(tomlfile.FileModel):
    """``[scales.<key>]``: a Likert scale's labels, lowest first."""

    labels: list[tomlfile.Name]

    @model_validator(mode="after")
    def _two(self) -> ScaleFile:
        if not 2 <= len(self.labels) <= 11:
            raise tomlfile.fail(f"must list 2 to 11 labels, got {len(self.labels)}", "labels")
        return self


#: the fields each kind of item may give, besides :data:`_COMMON`
_BY_KIND = {
    "likert": {"scale", "labels"},
    "tlx": {"labels", "min", "max", "step"},
    "number": {"min", "max", "integer"},
    "choice": {"options", "agree"},
    "text": {"max_length"},
    "ranking": {"options", "ties"},
}


_COMMON = {"id", "text", "kind", "required", "instrument", "dimension", "reverse"}


class ItemFile(tomlfile.FileModel):
    """``[[sections.items]]``: one question."""

    id: Ident
    text: LongText
    kind: Kind
    required: bool = True
    instrument: Ident | None = None
    #: the instrument's subscale or construct (``Mental demand``, ``Effort expectancy``)
    dimension: tomlfile.Name | None = None
    #: true where a high answer means less of the dimension (UTAUT's anxiety items)
    reverse: bool = False
    scale: Ident | None = None
    labels: list[tomlfile.Name] | None = None
    options: list[tomlfile.Name] | None = None
    agree: tomlfile.Name | None = None
    min: tomlfile.Number | None = None
    max: tomlfile.Number | None = None
    step: tomlfile.Positive | None = None
    integer: bool = False
    ties: bool = False
    max_length: tomlfile.PositiveInt | None = None

    @classmethod
    def allowed_entries(cls, data: dict[str, Any]) -> list[str]:
        kind = data.get("kind")
        if isinstance(kind, str) and kind in _BY_KIND:
            return sorted(_COMMON | _BY_KIND[kind])
        return list(cls.model_fields)

    @model_validator(mode="after")
    def _by_kind(self) -> ItemFile:
        if not self.text.strip():
            raise tomlfile.fail("must be the question's text, got ''", "text")
        if self.kind == "likert" and (self.scale is None) == (self.labels is None):
            raise tomlfile.fail(
                "a likert item gives either 'scale' (a key of [scales]) or "
                "'labels' (lowest first), not both or neither",
                "scale",
            )
        if self.kind == "likert" and self.labels is not None and not 2 <= len(self.labels) <= 11:
            raise tomlfile.fail(f"must list 2 to 11 labels, got {len(self.labels)}", "labels")
        if self.kind == "tlx":
            lo, hi, step = self.min or 0.0, 100.0 if self.max is None else self.max, self.step
            step = 5.0 if step is None else step
            if not (
                lo < hi and _whole(lo) and _whole(hi) and _whole(step) and _whole((hi - lo) / step)
            ):
                raise tomlfile.fail(
                    f"a tlx scale runs over whole numbers min < max in whole "
                    f"steps (0 to 100 by 5 is NASA-TLX's 21 points), got "
                    f"min {lo:g}, max {hi:g}, step {step:g}",
                    "step",
                )
            if self.labels is not None and len(self.labels) != 2:
                raise tomlfile.fail(
                    f"a tlx item's labels are its two anchors (low, high), got {len(self.labels)}",
                    "labels",
                )
        if self.kind == "number":
            if self.min is None or self.max is None:
                raise tomlfile.fail(
                    "a number item gives its range: 'min' and 'max'",
                    "min" if self.min is None else "max",
                )
            if not self.min < self.max:
                raise tomlfile.fail(f"must be above min ({self.min:g}), got {self.max:g}", "max")
            if self.integer and not (_whole(self.min) and _whole(self.max)):
                raise tomlfile.fail("an integer item's min and max are whole numbers", "min")
        if self.kind == "choice":
            if not self.options or len(self.options) < 1:
                raise tomlfile.fail("a choice item lists its 'options'", "options")
            if self.agree is not None and self.agree not in self.options:
                raise tomlfile.fail(
                    f"must be one of the options {self.options}, got {self.agree!r}", "agree"
                )
        for name in ("options", "labels"):
            values = getattr(self, name)
            if values is not None and len(set(values)) != len(values):
                twice = next(v for v in values if values.count(v) > 1)
                raise tomlfile.fail(f"lists {twice!r} twice", name)
        if self.kind == "ranking" and self.options is not None and len(self.options) < 2:
            raise tomlfile.fail(
                "a ranking ranks at least 2 options (leave 'options' out to "
                "rank the study's conditions)",
                "options",
            )
        return self


class SectionFile(tomlfile.FileModel):
    """``[[sections]]``: one page of the questionnaire, given at one point of the study."""

    id: Ident
    title: tomlfile.Name
    when: When
    intro: LongText = ""
    items: list[ItemFile]

    @model_validator(mode="after")
    def _some(self) -> SectionFile:
        if not self.items:
            raise tomlfile.fail("a section holds at least one item", "items")
        return self


class QuestionnaireFile(tomlfile.FileModel):
    """A questionnaire file (see the module's docstring)."""

    entry = "table"

    name: tomlfile.Name
    description: LongText = ""
    instruments: dict[Ident, InstrumentFile] = {}
    scales: dict[Ident, ScaleFile] = {}
    sections: list[SectionFile]

    @model_validator(mode="after")
    def _refs(self) -> QuestionnaireFile:
        if not self.sections:
            raise tomlfile.fail("a questionnaire holds at least one section", "sections")
        sections: set[str] = set()
        items: dict[str, str] = {}
        for i, section in enumerate(self.sections):
            if section.id in sections:
                raise tomlfile.fail(
                    f"section id {section.id!r} is given twice", "sections", i, "id"
                )
            sections.add(section.id)
            if (
                section.when in ("consent", "demographics")
                and [s.when for s in self.sections].count(section.when) > 1
            ):
                raise tomlfile.fail(
                    f"a questionnaire has at most one {section.when} section", "sections", i, "when"
                )
            for j, item in enumerate(section.items):
                at = ("sections", i, "items", j)
                if item.id in items:
                    raise tomlfile.fail(
                        f"item id {item.id!r} is given twice (also in section "
                        f"{items[item.id]!r}); item ids are unique in the file",
                        *at,
                        "id",
                    )
                items[item.id] = section.id
                if item.scale is not None and item.scale not in self.scales:
                    raise tomlfile.fail(
                        tomlfile.unknown_problem("scale", item.scale, list(self.scales)),
                        *at,
                        "scale",
                    )
                if item.instrument is not None and item.instrument not in self.instruments:
                    raise tomlfile.fail(
                        tomlfile.unknown_problem(
                            "instrument", item.instrument, list(self.instruments)
                        ),
                        *at,
                        "instrument",
                    )
                if item.kind == "ranking" and section.when != "final":
                    raise tomlfile.fail(
                        "a ranking compares the conditions, so it belongs in a "
                        "section with when = 'final'",
                        *at,
                        "kind",
                    )
        consent = [s for s in self.sections if s.when == "consent"]
        if consent and not any(it.agree for it in consent[0].items):
            i = self.sections.index(consent[0])
            raise tomlfile.fail(
                "the consent section needs a choice item with 'agree' (the "
                "option that gives consent)",
                "sections",
                i,
                "items",
            )
        return self


def _whole(x: float) -> bool:
    return math.isfinite(x) and float(x).is_integer()
