"""The labels a plan's protocols, scenarios and users show in every row and table: the
resolved name, with a short content hash where the name alone would mix two contents (two
files of one name, a file named like a built-in) or read as something else (a scenario named
like the tables' overall row)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from acord_bench.sweep.job import content_digest


def labels(
    entries: list[dict[str, Any]],
    builtin_digest: Callable[[str], str | None],
    reserved: frozenset[str] = frozenset(),
) -> None:
    """Give each entry its label: the resolved name, plus ``#<8 hex>`` of its content where
    another entry of the plan, or the built-in of that name, has different content, or where
    the name is one the tables keep for themselves (``reserved``: a scenario named ``all``
    would be read as the overall row)."""
    by_name: dict[str, set[str]] = {}
    for e in entries:
        by_name.setdefault(e["name"], set()).add(e["digest"])
    for e in entries:
        builtin = builtin_digest(e["name"])
        # the built-in keeps its name; other contents of that name get a hash
        clash = builtin != e["digest"] if builtin is not None else len(by_name[e["name"]]) > 1
        clash = clash or e["name"] in reserved
        e["label"] = f"{e['name']}#{e['digest'][:8]}" if clash else e["name"]


def label_protocols(
    resolved: list[tuple[str, dict[str, Any]]], builtins: Sequence[str], load: Callable[[str], Any]
) -> list[tuple[str, dict[str, Any], str]]:
    """``(spec, definition, label)`` of each protocol: its name, with ``#<8 hex>`` of its
    content where a built-in or another protocol of the plan has that name and other content
    (a file named ``paper`` that paints faster), as scenarios and users are labelled, so
    that its rows are never averaged with the built-in's."""
    entries = [
        {"spec": p, "name": str(d.get("name", p)), "digest": protocol_digest(d)}
        for p, d in resolved
    ]

    def builtin(name: str) -> str | None:
        return protocol_digest(load(name).as_dict()) if name in builtins else None

    labels(entries, builtin)
    return [(p, d, e["label"]) for (p, d), e in zip(resolved, entries, strict=True)]


def protocol_digest(definition: dict[str, Any]) -> str:
    """sha256 of what a protocol does: its definition less its name and description (as a
    scenario's digest leaves them out)."""
    return content_digest(
        {k: v for k, v in definition.items() if k not in ("name", "description", "source")}
    )
