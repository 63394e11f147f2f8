"""A questionnaire's sections asked on the terminal, item by item, each answer checked as it
is typed (asked again if wrong) and handed on the moment it is given: the terminal study's
questions (:mod:`acord_bench.human.study`) and ``play``'s (:mod:`acord_bench.human.survey`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TextIO

from acord_bench.errors import BadArgumentError
from acord_bench.human.questionnaire import AnswerError, Item, Section, check_answer

#: What a person knows each kind of input by.
MECHANISMS = {
    "sliders": "the two sliders",
    "joystick": "the joystick",
    "menu": "the style menu",
    "none": "no input",
}


def _prompt(item: Item, labels: Mapping[str, str], conditions: Sequence[str]) -> str:
    if item.kind == "likert":
        scale = ", ".join(f"{i + 1} {label}" for i, label in enumerate(item.labels))
        return f"{item.text}\n    ({scale})"
    if item.kind == "tlx":
        return (
            f"{item.text}\n    ({item.min:g} {item.labels[0]} .. {item.max:g} "
            f"{item.labels[1]}, in steps of {item.step:g})"
        )
    if item.kind == "number":
        return f"{item.text} ({item.min:g} to {item.max:g})"
    if item.kind == "choice":
        opts = ", ".join(f"{i + 1} {o}" for i, o in enumerate(item.options))
        return f"{item.text}\n    ({opts}; type the number)"
    if item.kind == "text":
        return f"{item.text}{'' if item.required else ' (optional: Enter skips)'}"
    ranked = list(item.options) or list(conditions)
    return (
        f"{item.text}\n    rank each, 1 for the best"
        f"{' (two may share a rank)' if item.ties else ''}: "
        + "; ".join(f"{labels.get(c, c)}" for c in ranked)
    )


class InputEnded(BadArgumentError):
    """The terminal's input ended (Ctrl-D, or a script's end) before an item was answered."""

    def __init__(self, what: str) -> None:
        self.what = what
        super().__init__(
            f"the input ended before {what} was answered; every answer given so "
            "far is kept: go on with --resume"
        )


def _read(fin: TextIO, fout: TextIO, prompt: str, what: str) -> str:
    print(f"  {prompt}: ", end="", file=fout, flush=True)
    line = fin.readline()
    if not line:
        raise InputEnded(what)
    return line.rstrip("\n")


def ask_section(
    section: Section,
    conditions: Sequence[str],
    labels: Mapping[str, str],
    *,
    given: Mapping[str, Any],
    save: Callable[[dict[str, Any]], None],
    stdin: TextIO | None = None,
    stdout: TextIO | None = None,
    about: str = "",
) -> dict[str, Any]:
    """One section on the terminal, item by item; every answer is checked (asked again if
    wrong) and passed to ``save`` as it is given (so a killed session keeps it). Items in
    ``given`` (a resumed draft) are not asked again. Returns the section's answers."""
    fin, fout = stdin or sys.stdin, stdout or sys.stdout
    title = f"{section.title}: {about}" if about else section.title
    print(f"\n{title}", file=fout)
    if section.intro:
        print(section.intro, file=fout)
    answers = dict(given)
    for item in section.items:
        if item.id in answers:
            continue
        while True:
            try:
                if item.kind == "ranking":
                    print(f"  {_prompt(item, labels, conditions)}", file=fout)
                    ranked = list(item.options) or list(conditions)
                    raw: Any = {
                        c: _read(
                            fin, fout, f"  rank of {labels.get(c, c)}", f"{section.id}.{item.id}"
                        ).strip()
                        for c in ranked
                    }
                else:
                    print(f"  {_prompt(item, labels, conditions)}", file=fout)
                    raw = _read(fin, fout, ">", f"{section.id}.{item.id}")
                    if (
                        item.kind == "choice"
                        and raw.strip().isdigit()
                        and 1 <= int(raw.strip()) <= len(item.options)
                    ):
                        raw = item.options[int(raw.strip()) - 1]
                value = check_answer(section.id, item, raw, conditions)
            except AnswerError as exc:
                print(f"  {exc.problem}; please answer again", file=fout)
                continue
            break
        answers[item.id] = value
        if value is not None:
            save({item.id: value})
    return answers


__all__ = ["MECHANISMS", "InputEnded", "ask_section"]
