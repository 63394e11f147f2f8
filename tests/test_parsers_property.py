"""Property-based tests: any input to a file or number parser either loads or raises the
project's one error type (naming the file and, where there is one, the field), never another
exception.

The documents are generated schema-agnostically: random tables, keys and values, mixed with
the field names the parsers' pydantic models declare *at test time* (so a schema that changes
under these tests is still exercised by its own names), given values of any type.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from acord_bench.errors import AcordBenchError

SETTINGS = settings(
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


def _model_names(model: Any, seen: set | None = None) -> set[str]:
    """Every field name in a pydantic model, its sub-models included."""
    seen = set() if seen is None else seen
    names: set[str] = set()
    for name, info in getattr(model, "model_fields", {}).items():
        names.add(name)
        for arg in _types(info.annotation):
            if hasattr(arg, "model_fields") and arg not in seen:
                seen.add(arg)
                names |= _model_names(arg, seen)
    return names


def _types(annotation: Any) -> list[Any]:
    out = [annotation]
    for arg in getattr(annotation, "__args__", ()) or ():
        out.extend(_types(arg))
    return out


def _names() -> list[str]:
    from acord_bench.protocol import ProtocolFile
    from acord_bench.scenarios.shapes import ScenarioFile
    from acord_bench.scenarios.users import UserFile

    names: set[str] = set()
    for model in (ScenarioFile, UserFile, ProtocolFile):
        names |= _model_names(model)
    return sorted(names)


NAMES = _names()
KEYS = st.one_of(
    st.sampled_from(NAMES), st.from_regex(r"[A-Za-z_][A-Za-z0-9_-]{0,8}", fullmatch=True)
)
SCALARS = st.one_of(
    st.integers(-(10**6), 10**6),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=12),
    st.sampled_from(NAMES),
    st.sampled_from(["heart", "steady", "steps", "paper", "open", "ref", "none", "light"]),
)
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=5), max_leaves=12)
TABLE = st.dictionaries(KEYS, VALUES, max_size=6)
DOC = st.dictionaries(KEYS, st.one_of(TABLE, VALUES), max_size=5)


def _toml_key(key: str) -> str:
    return key if key.replace("_", "a").replace("-", "a").isalnum() else _toml_str(key)


def _toml_str(text: str) -> str:
    out = "".join(
        c
        if c.isprintable() and c not in '"\\'
        else f"\\u{ord(c):04x}"
        if ord(c) < 0x10000
        else f"\\U{ord(c):08x}"
        for c in text
    )
    return f'"{out}"'


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_str(value)
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def to_toml(doc: dict[str, Any]) -> str:
    lines, tables = [], []
    for key, value in doc.items():
        if isinstance(value, dict):
            tables.append((key, value))
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, table in tables:
        lines.append(f"[{_toml_key(key)}]")
        lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in table.items())
    return "\n".join(lines) + "\n"


#: a document shaped like a real file (its tables), with random and real keys and values
def _shaped(tables: list[str]) -> st.SearchStrategy[dict[str, Any]]:
    return st.fixed_dictionaries({}, optional={t: TABLE for t in tables}).flatmap(
        lambda d: DOC.map(lambda extra: {**d, **extra}) if d else DOC
    )


TEXT = st.one_of(DOC.map(to_toml), st.text(max_size=200))


def _check_error(exc: AcordBenchError, source: str) -> None:
    assert str(exc).strip(), "an empty message"
    assert "\n" not in str(exc).strip() or source in str(exc)


@SETTINGS
@given(st.one_of(TEXT, _shaped(["scenario", "shape", "placement", "task"]).map(to_toml)))
def test_scenario_parser_loads_or_raises_the_one_error(text: str) -> None:
    from acord_bench.scenarios.shapes import parse_scenario

    try:
        parse_scenario(text, source="probe.toml")
    except AcordBenchError as exc:
        assert "probe.toml" in str(exc)


@SETTINGS
@given(st.one_of(TEXT, _shaped(["user", "persona", "intent"]).map(to_toml)))
def test_user_parser_loads_or_raises_the_one_error(text: str) -> None:
    from acord_bench.scenarios.users import parse_user

    try:
        parse_user(text, source="probe-user.toml")
    except AcordBenchError as exc:
        _check_error(exc, "probe-user.toml")


@SETTINGS
@given(st.one_of(TEXT, _shaped(["user", "persona", "intent"]).map(to_toml)))
# Found by Hypothesis: an intent kind that is not a string raised TypeError (unhashable).
@example('[user]\nname = "x"\n[intent]\nkind = []\n')
def test_user_file_loader_loads_or_raises_the_one_error(text: str) -> None:
    from acord_bench.scenarios.users import load_user

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "probe-user.toml"
        path.write_text(text, encoding="utf-8")
        try:
            load_user(str(path))
        except AcordBenchError as exc:
            assert "probe-user.toml" in str(exc)


@SETTINGS
@given(st.one_of(TEXT, _shaped(["protocol"]).map(to_toml)))
def test_protocol_loader_loads_or_raises_the_one_error(text: str) -> None:
    from acord_bench.protocol import load_protocol

    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False, encoding="utf-8") as fh:
        fh.write(text)
    try:
        load_protocol(fh.name)
    except AcordBenchError as exc:
        assert Path(fh.name).name in str(exc)
    finally:
        Path(fh.name).unlink()


@SETTINGS
@given(st.binary(max_size=300))
def test_scenario_file_of_any_bytes_loads_or_raises_the_one_error(data: bytes) -> None:
    from acord_bench.scenarios.shapes import load_scenario

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "probe.toml"
        path.write_bytes(data)
        try:
            load_scenario(str(path))
        except AcordBenchError as exc:
            assert "probe.toml" in str(exc)


NUMBER_TEXT = st.one_of(
    st.text(max_size=20),
    st.integers().map(str),
    st.floats().map(repr),
    st.sampled_from(
        [
            "nan",
            "inf",
            "-inf",
            "1e400",
            "-0",
            "0",
            "1_000",
            " 3 ",
            "5-2",
            "2-5",
            "0,1,1",
            "-1",
            ",",
            "",
            "1,-2",
            "0x10",
            "99999999999",
        ]
    ),
    st.lists(st.integers(-5, 20), max_size=5).map(lambda xs: ",".join(map(str, xs))),
    st.tuples(st.integers(-5, 50), st.integers(-5, 50)).map(lambda t: f"{t[0]}-{t[1]}"),
)


@SETTINGS
@given(NUMBER_TEXT)
def test_cli_number_parsing_gives_a_value_or_a_usage_error(text: str) -> None:
    from acord_bench.cli import common

    parsers = [
        common.seeds,
        common.seed,
        common.workers_arg,
        common.int_at_least(1, "--steps"),
        common.number_in(-10, 12, "--press"),
        common.number_in(0, 500, "--speed", above=True),
    ]
    for parse in parsers:
        try:
            value = parse(text)
        except argparse.ArgumentTypeError as exc:
            assert str(exc)
            continue
        if parse is common.seeds:
            assert value and all(s >= 0 for s in value) and len(set(value)) == len(value)
        elif isinstance(value, float):
            assert math.isfinite(value)
