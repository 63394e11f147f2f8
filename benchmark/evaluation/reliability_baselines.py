"""Reliability probes of baselines that could let ``check`` pass without checking: fields
missing, misspelt or out of range, matrices that do not add up, plug-ins named where only
registered controllers belong, JSON that is not what it says, and substitutes that misbehave.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from acord_bench.evaluation.reliability import Probe, Sandbox
from acord_bench.evaluation.reliability_checks import one_line_error, stdout_says
from acord_bench.evaluation.reliability_kit import CHECK, Setup, argv, chain, err, ok, plugins


def _baseline() -> dict[str, Any]:
    """A baseline as ``acord-bench baseline`` writes it (2 x 2 x 1 user x 2 seeds)."""
    cell = {"coverage": 0.9, "consistency": 0.95, "episodes": 2, "failures": []}
    return {
        "kind": "acord-bench/consistency-baseline",
        "matrix": {
            "protocol": "paper",
            "controllers": ["tracer", "acord"],
            "scenarios": ["heart", "house"],
            "users": ["steps"],
            "seeds": [0, 1],
        },
        "tolerance": {"coverage": 0.02, "consistency": 0.01},
        "scores": {c: {sc: dict(cell) for sc in ("heart", "house")} for c in ("tracer", "acord")},
        "provenance": {
            "machine": "a probe",
            "versions": {"python": "3"},
            "command": "acord-bench baseline --out b.json",
        },
    }


def _small_baseline() -> dict[str, Any]:
    """A valid baseline of one cell (the tracer on the house, steady, seed 0) whose scores
    the tracer beats."""
    data = _baseline()
    data["matrix"].update(controllers=["tracer"], scenarios=["house"], users=["steady"], seeds=[0])
    data["scores"] = {
        "tracer": {"house": {"coverage": 0.9, "consistency": 0.9, "episodes": 1, "failures": []}}
    }
    return data


def baseline(
    edit: Callable[[dict[str, Any]], Any] | None = None,
    *,
    base: Callable[[], dict[str, Any]] = _baseline,
    text: str | None = None,
) -> Setup:
    def setup(sb: Sandbox) -> None:
        if text is not None:
            sb.write("b.json", text)
            return
        data = base()
        if edit is not None:
            edit(data)
        sb.write("b.json", json.dumps(data, allow_nan=True))

    return setup


def check_probes() -> list[Probe]:
    s = CHECK
    check = argv("check --baseline $S/b.json --workers 1")

    def bad(name: str, edit: Callable[[dict[str, Any]], Any], says: str) -> Probe:
        return err(
            s, f"baseline: {name}", check, says, setup=baseline(edit), mine=("b.json",), writes=()
        )

    def bad_text(name: str, text: str, says: str) -> Probe:
        return err(
            s,
            f"baseline: {name}",
            check,
            says,
            setup=baseline(text=text),
            mine=("b.json",),
            writes=(),
        )

    def drop(*where: str) -> Callable[[dict[str, Any]], None]:
        def edit(d: dict[str, Any]) -> None:
            node = d
            for key in where[:-1]:
                node = node[key]
            del node[where[-1]]

        return edit

    def huge(d: dict[str, Any]) -> None:
        d["matrix"]["seeds"] = list(range(25_001))
        for per in d["scores"].values():
            for cell in per.values():
                cell["episodes"] = 25_001

    def cell(**change: Any) -> Callable[[dict[str, Any]], None]:
        return lambda d: d["scores"]["acord"]["heart"].update(change)

    marker = ("b.json",)
    return [
        bad(
            "controller's scores missing", drop("scores", "acord"), "field 'scores.acord': missing"
        ),
        bad(
            "a scenario cell missing",
            drop("scores", "tracer", "house"),
            "field 'scores.tracer.house': missing",
        ),
        bad("protocol missing", drop("matrix", "protocol"), "field 'matrix.protocol'"),
        bad("protocol typo", lambda d: d["matrix"].update(protocol="opne"), "did you mean 'open'"),
        bad(
            "huge tolerance",
            lambda d: d["tolerance"].update(consistency=1e9),
            "field 'tolerance.consistency'",
        ),
        bad(
            "tolerance of 1",
            lambda d: d["tolerance"].update(coverage=1),
            "field 'tolerance.coverage'",
        ),
        bad(
            "negative tolerance",
            lambda d: d["tolerance"].update(coverage=-0.01),
            "field 'tolerance.coverage'",
        ),
        bad(
            "tolerance key typo",
            lambda d: d["tolerance"].update(consistncy=0.01),
            "did you mean 'consistency'",
        ),
        bad("tolerance missing", drop("tolerance", "coverage"), "field 'tolerance.coverage'"),
        bad("a score no run could fall below", cell(consistency=0), "no score could fall below it"),
        bad("coverage above 1", cell(coverage=1.5), "between 0 and 1"),
        bad("score as a string", cell(coverage="0.9"), "must be a number"),
        bad("episodes not the matrix's", cell(episodes=3), "1 user(s) x 2 seed(s) = 2"),
        bad(
            "a scenario not in the matrix",
            lambda d: d["scores"]["acord"].update(zigzag=d["scores"]["acord"]["heart"]),
            "not in matrix.scenarios",
        ),
        bad(
            "a controller not in the matrix",
            lambda d: d["scores"].update(library=d["scores"]["acord"]),
            "not in matrix.controllers",
        ),
        bad(
            "controller typo",
            lambda d: d["matrix"]["controllers"].append("acrod"),
            "did you mean 'acord'",
        ),
        bad("seed twice", lambda d: d["matrix"].update(seeds=[0, 0]), "twice"),
        bad("boolean seed", lambda d: d["matrix"].update(seeds=[True, 1]), "whole number"),
        bad("no users", lambda d: d["matrix"].update(users=[]), "at least one"),
        bad("unknown field", lambda d: d.update(notes="x"), "unknown field"),
        bad("empty scores", lambda d: d.update(scores={}), "is empty"),
        bad("huge matrix", huge, "field 'matrix': runs 100,004 episodes"),
        err(
            s,
            "module:Class in the matrix is never imported",
            check,
            "registered controllers only",
            setup=chain(
                plugins, baseline(lambda d: d["matrix"]["controllers"].append("acord_marker:Class"))
            ),
            mine=marker,
            writes=(),
        ),
        err(
            s,
            "module:Class as the protocol is never imported",
            check,
            "matrix.protocol",
            setup=chain(
                plugins, baseline(lambda d: d["matrix"].update(protocol="acord_marker:Class"))
            ),
            mine=marker,
            writes=(),
        ),
        ok(
            s,
            "terminal escapes in a field name",
            check,
            "exit 2, one line, the escapes shown escaped",
            one_line_error("matrix", absent=("\x1b", "\u202e")),
            code=2,
            setup=baseline(lambda d: d["matrix"].update({"\x1b[2J\u202e": 1})),
            mine=marker,
            writes=(),
        ),
        bad_text(
            "NaN tolerance",
            '{"kind": "acord-bench/consistency-baseline", "tolerance": {"coverage": NaN}}',
            "NaN",
        ),
        bad_text(
            "infinite tolerance",
            '{"kind": "acord-bench/consistency-baseline", "tolerance": {"coverage": 1e999}}',
            "not a finite number",
        ),
        bad_text(
            "key given twice",
            '{"kind": "acord-bench/consistency-baseline", "kind": "x"}',
            "appears twice",
        ),
        bad_text("nested too deeply", "[" * 100_000 + "]" * 100_000, "nested too deeply"),
        bad_text("not JSON", "{not json", "not valid JSON"),
        bad_text("JSON of another kind", "[]", "not an acord-bench consistency baseline"),
        err(
            s,
            "baseline missing",
            argv("check --baseline $S/none.json"),
            "does not exist",
            writes=(),
        ),
        err(
            s,
            "substitute for an absent controller",
            (*check, "--substitute", "nosuch=tracer"),
            "has no controller 'nosuch'",
            setup=baseline(),
            mine=marker,
            writes=(),
        ),
        err(
            s,
            "substitute given twice",
            (*check, "--substitute", "acord=tracer", "--substitute", "acord=library"),
            "given twice",
            setup=baseline(),
            mine=marker,
            writes=(),
        ),
        err(
            s,
            "substitute without =",
            (*check, "--substitute", "acord"),
            "NAME=SPEC",
            setup=baseline(),
            mine=marker,
            writes=(),
        ),
        ok(
            s,
            "check of a valid baseline",
            check,
            "exit 0; check passed",
            stdout_says("check passed"),
            setup=baseline(base=_small_baseline),
            mine=marker,
            writes=(),
        ),
        ok(
            s,
            "a substitute that raises in act",
            (*check, "--substitute", "tracer=relplug:Raises"),
            "exit 1; the table marks it WORSE",
            stdout_says("WORSE", "plug-in bug"),
            code=1,
            setup=chain(plugins, baseline(base=_small_baseline)),
            mine=marker,
            writes=(),
        ),
        ok(
            s,
            "a substitute that cannot be built",
            (*check, "--substitute", "tracer=relplug:BadInit"),
            "exit 1; no comparable rows",
            stdout_says("produced no comparable rows"),
            code=1,
            setup=chain(plugins, baseline(base=_small_baseline)),
            mine=marker,
            writes=(),
        ),
        err(
            s,
            "baseline of a plug-in",
            argv("baseline --controllers acord_marker:Class --out $S/out/b.json"),
            "registered controllers only",
            setup=plugins,
            writes=(),
        ),
    ]
