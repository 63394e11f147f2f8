"""The one TOML reader: every kind of bad file is a ConfigFileError naming the file and field."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, ClassVar

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import create_model

from acord_bench import tomlfile
from acord_bench.errors import ConfigFileError


class Inner(tomlfile.FileModel):
    renamed: ClassVar[dict[str, str]] = {"old_rate": "rate"}

    rate: Annotated[float, tomlfile.Between(0.0, 1.0)]
    size: tomlfile.Positive = 1.0
    label: tomlfile.Name = "x"


class Doc(tomlfile.FileModel):
    entry: ClassVar[str] = "table"

    top: Inner
    flag: bool = False
    count: tomlfile.PositiveInt = 3
    pair: tomlfile.Pair = [0.0, 0.0]
    items: list[Inner] = []


GOOD = "flag = true\n[top]\nrate = 0.5\n"


def test_reads_text_and_files_with_defaults(tmp_path: Path):
    doc = tomlfile.read_text(Doc, GOOD, "doc.toml")
    assert doc.flag is True and doc.top.rate == 0.5
    assert (doc.top.size, doc.count, doc.pair, doc.items) == (1.0, 3, [0.0, 0.0], [])
    f = tmp_path / "doc.toml"
    f.write_text("[top]\nrate = 1\n", encoding="utf-8")
    doc = tomlfile.read_file(Doc, f)
    assert doc.top.rate == 1.0 and isinstance(doc.top.rate, float)  # an integer is a number


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        ("[top\n", None, "not valid TOML"),
        ("flag = true\n", "top", "missing"),
        ("[top]\n", "top.rate", "missing"),
        ('[top]\nrate = "0.5"\n', "top.rate", "must be a number"),
        ("[top]\nrate = true\n", "top.rate", "must be a number"),
        ("[top]\nrate = nan\n", "top.rate", "finite"),
        ("[top]\nrate = 2\n", "top.rate", "between 0 and 1"),
        ("[top]\nrate = 0.5\nsize = 0\n", "top.size", "positive"),
        ('[top]\nrate = 0.5\nlabel = ""\n', "top.label", "non-empty"),
        ("count = 2.5\n[top]\nrate = 0.5\n", "count", "whole number"),
        ("count = -1\n[top]\nrate = 0.5\n", "count", "positive"),
        ("flag = 1\n[top]\nrate = 0.5\n", "flag", "true or false"),
        ("pair = [1]\n[top]\nrate = 0.5\n", "pair", "2 numbers"),
        ('pair = [1, "a"]\n[top]\nrate = 0.5\n', "pair[1]", "number"),
        ("top = 3\n", "top", "must be a table"),
        ("[top]\nrate = 0.5\nrat = 1\n", "top.rat", "unknown field 'rat'"),
        ("[top]\nold_rate = 0.5\n", "top.old_rate", "did you mean 'rate'? (renamed"),
        ("[top]\nrate = 0.5\n[topp]\n", "topp", "unknown table 'topp'; did you mean 'top'?"),
        # TOML keys are case-sensitive: a table in capitals is told so, with its name
        ("[top]\nrate = 0.5\n[TOP]\n", "TOP", "did you mean 'top'? (keys are case-sensitive)"),
        (
            "[top]\nrate = 0.5\n[[items]]\nrate = 0.1\n[[items]]\nrate = 9\n",
            "items[1].rate",
            "between",
        ),
    ],
)
def test_every_kind_of_bad_file_names_file_and_field(
    tmp_path: Path, text: str, field: str | None, words: str
):
    f = tmp_path / "bad.toml"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigFileError) as info:
        tomlfile.read_file(Doc, f)
    assert info.value.path == str(f) and info.value.field == field
    assert words in info.value.problem
    assert str(f) in str(info.value) and (field is None or f"'{field}'" in str(info.value))


def test_missing_file_and_source_label(tmp_path: Path):
    with pytest.raises(ConfigFileError, match="no such doc file"):
        tomlfile.read_file(Doc, tmp_path / "absent.toml", what="doc")
    with pytest.raises(ConfigFileError) as info:
        tomlfile.read_text(Doc, "[top]\n", "doc.toml (built-in)")
    assert info.value.path == "doc.toml (built-in)"


def test_a_table_validated_on_its_own_keeps_its_place_in_the_file():
    with pytest.raises(ConfigFileError) as info:
        tomlfile.validate(Inner, {"rate": 3}, "doc.toml", at=("people", "ann"))
    assert info.value.field == "people.ann.rate"


def test_validators_can_fail_at_a_sub_field():
    with pytest.raises(ConfigFileError) as info:
        tomlfile.validate(Doc, {"top": {"rate": 0.5}, "items": [{"rate": 1.5}]}, "d.toml")
    assert info.value.field == "items[0].rate"
    assert tomlfile.dotted(("a", "b", 2, "c", 0)) == "a.b[2].c[0]"


def test_range_problem():
    assert tomlfile.range_problem(0.5, 0.0, 1.0) == ""
    assert "finite" in tomlfile.range_problem(True, 0.0, 1.0)
    assert "between" in tomlfile.range_problem(1.5, 0.0, 1.0)


class Ranged(tomlfile.FileModel):
    value: Annotated[float, tomlfile.Between(-2.5, 4.0)]


#: The same field, built at run time (as the baseline's per-metric models are).
Built: Any = create_model(
    "Built", __base__=tomlfile.FileModel, value=(tomlfile.between(-2.5, 4.0), ...)
)


def _outcome(model: Any, value: object) -> tuple[str, object]:
    try:
        return ("ok", tomlfile.validate(model, {"value": value}, "r.toml").value)
    except ConfigFileError as error:
        assert error.path == "r.toml" and error.field == "value"
        return ("refused", error.problem)


@given(
    st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-10, 10),
        st.booleans(),
        st.text(max_size=3),
        st.none(),
    )
)
def test_a_range_takes_exactly_the_finite_numbers_in_it(value: object) -> None:
    outcome = _outcome(Ranged, value)
    assert outcome == _outcome(Built, value)  # the class field and the run-time type agree
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if outcome[0] == "ok":
        assert number and tomlfile.range_problem(value, -2.5, 4.0) == ""
        assert isinstance(outcome[1], float) and outcome[1] == value
    else:
        assert not number or tomlfile.range_problem(value, -2.5, 4.0) != ""


def test_a_byte_order_mark_is_not_part_of_the_text(tmp_path: Path):
    # an editor's BOM (Windows Notepad's "UTF-8") would be a stray character on line 1 for TOML
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + b'name = "x"\n')
    assert tomlfile.read_toml_text(path) == 'name = "x"\n'
    assert tomlfile.parse(tomlfile.read_toml_text(path), path) == {"name": "x"}


def test_a_folder_given_for_a_file_is_named_a_folder(tmp_path: Path):
    with pytest.raises(ConfigFileError, match="is a folder, not a scenario file"):
        tomlfile.read_toml_text(tmp_path, what="scenario")
    with pytest.raises(ConfigFileError, match="no such scenario file"):
        tomlfile.read_toml_text(tmp_path / "nothing.toml", what="scenario")
