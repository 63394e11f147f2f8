"""``condition-report``'s writer on scenarios given by name, by a path inside the repository
and by a path anywhere else: every table has its scores, each section and showcase is named as
the scenario names itself (and says which file it came from), and every picture lands in the
folder beside the report (never beside the user's scenario file).

The command (``acord-bench condition-report --scenarios ... --users ...``) passes its lists on
as given (``tests/benchmark/evaluation/test_validity.py`` checks that it reaches this writer)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from acord_bench.evaluation.condition import _folder_name, default_showcase, write_condition_report

REPO = Path(__file__).resolve().parents[3]
LINE = Path("tests/benchmark/data/line.toml")  # inside the repository, as a user types it


def test_scenarios_by_name_and_by_path_are_named_and_scored(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(REPO)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    stroke = elsewhere / "stroke.toml"  # the line under another name, outside the repository
    stroke.write_text(
        (REPO / LINE).read_text(encoding="utf-8").replace('name = "line"', 'name = "stroke"'),
        encoding="utf-8",
    )
    out = tmp_path / "report" / "tracer.md"
    write_condition_report(
        "tracer",
        out,
        scenarios=["triangle", str(LINE), str(stroke)],
        users=["steady"],
        seeds=[0],
        showcase=[(str(stroke), "steady"), (str(LINE), "steady")],
        workers=1,
    )
    text = out.read_text(encoding="utf-8")
    sections = re.findall(r"^## (.+)$", text, re.MULTILINE)
    assert sections == ["triangle", "line", "stroke", "Showcase episodes (seed 0)"]
    assert f"From {LINE}." in text and f"From {stroke}." in text
    rows = [line for line in text.splitlines() if line.startswith("| steady |")]
    assert len(rows) == 3
    for row in rows:  # every table scored its episode: the tracer finishes each shape
        assert row.split(" | ")[1] == "1.000" and "n/a" not in row
    assert f"### stroke, user steady (from {stroke})" in text
    assert f"### line, user steady (from {LINE})" in text
    links = re.findall(r"\]\(([^)]+)\)", text)
    assert len(links) == 6
    for link in links:  # relative to the report, inside its pictures folder, written
        assert link.startswith("tracer/") and (out.parent / link).is_file()
    assert sorted(p.name for p in (out.parent / "tracer").iterdir()) == [
        "line_steady",
        "stroke_steady",
    ]
    assert [p.name for p in elsewhere.iterdir()] == ["stroke.toml"]  # nothing written there


@given(
    st.lists(
        st.tuples(st.text(min_size=1, max_size=12), st.text(min_size=1, max_size=12)), max_size=8
    )
)
def test_each_showcase_pair_gets_a_folder_of_its_own(pairs: list[tuple[str, str]]) -> None:
    """Any names (a path, ``..``, ``a_b`` x ``c`` beside ``a`` x ``b_c``): one file-name
    component per pair, the same for the same pair, never another pair's."""
    taken: dict[str, tuple[str, str]] = {}
    folders = {pair: _folder_name(*pair, taken) for pair in pairs}
    assert len(set(folders.values())) == len(folders)
    for pair, folder in folders.items():
        assert _folder_name(*pair, taken) == folder
        assert re.fullmatch(r"[A-Za-z0-9_.-]+", folder) and folder not in (".", "..")
    clash: dict[str, tuple[str, str]] = {}
    assert _folder_name("a_b", "c", clash) == "a_b_c"
    assert _folder_name("a", "b_c", clash) == "a_b_c-2"


def test_the_default_showcase_follows_the_run() -> None:
    """The default run shows the heart with steps and the house with dots; a run of other
    shapes or users shows what it ran, never an episode outside its tables."""
    users = ["steady", "steps", "dots"]
    assert default_showcase(["heart", "house"], users) == [("heart", "steps"), ("house", "dots")]
    assert default_showcase(["house", "star"], users) == [("house", "dots")]
    assert default_showcase(["star", "wave", "zigzag"], ["sweep", "dots"]) == [
        ("star", "dots"),
        ("wave", "dots"),
    ]
    assert default_showcase(["star"], ["my/user.toml"]) == [("star", "my/user.toml")]
    assert default_showcase(["star"], []) == []
