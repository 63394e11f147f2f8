"""Nothing outside --out is touched, nothing a user made is overwritten, names are text."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from acord_bench.cli import main
from acord_bench.errors import BadArgumentError, ConfigFileError
from acord_bench.outputs import (
    MARKER,
    claim_folder,
    csv_text,
    inside,
    md_code,
    md_text,
    plot_text,
    safe_stem,
)

SAFE = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-")
Q = [
    "--controllers",
    "tracer",
    "--scenarios",
    "house",
    "--users",
    "steady",
    "--seeds",
    "1",
    "--workers",
    "1",
    "--no-report",
]


@given(st.text(max_size=300))
def test_any_name_becomes_a_file_name_inside_its_folder(name: str) -> None:
    stem = safe_stem(name)
    assert set(stem) <= SAFE and not stem.startswith(".") and 1 <= len(stem) <= 91
    root = Path("/tmp/acord-bench-root")
    target = inside(root, stem)
    assert target.parent == root.resolve()
    assert safe_stem(name) == stem  # the same name, the same file


@given(st.text(max_size=40), st.text(max_size=40))
def test_two_names_never_share_a_file(a: str, b: str) -> None:
    if a != b:
        assert safe_stem(a) != safe_stem(b)


@given(st.text(max_size=40), st.text(max_size=40))
def test_two_names_never_share_a_file_where_case_is_ignored(a: str, b: str) -> None:
    """macOS's and Windows' file systems ignore case by default: "X_Y" and "x_y" must be two
    files there too."""
    if a != b:
        assert safe_stem(a).lower() != safe_stem(b).lower()


@pytest.mark.parametrize("name", ["con", "NUL", "aux.csv", "Com1", "lpt9.png"])
def test_a_windows_device_name_is_not_a_file_name(name: str) -> None:
    assert safe_stem(name).split(".")[0].upper() not in {"CON", "NUL", "AUX", "COM1", "LPT9"}


@pytest.mark.parametrize("relative", ["../x", "/etc/passwd", "a/../../b"])
def test_inside_refuses_a_way_out(tmp_path: Path, relative: str) -> None:
    with pytest.raises(BadArgumentError, match="outside"):
        inside(tmp_path, relative)


@given(st.text(max_size=60))
def test_names_as_markdown_csv_and_labels_are_inert(name: str) -> None:
    text = md_text(name)
    assert "<" not in text and ">" not in text and "\n" not in text
    assert "|" not in text.replace("\\|", "")
    assert "`" not in md_code(name) and "\n" not in md_code(name)
    assert csv_text(name)[:1] not in ("=", "+", "-", "@", "\t", "\r")
    assert "$" not in plot_text(name).replace(r"\$", "")


_NAME_CHARS = st.sampled_from(list("ab _*[]()!~`<>&|\\#:/.-=+") + ["http://e.com", "**", "__"])


@given(st.lists(_NAME_CHARS, min_size=1, max_size=24).map("".join).filter(str.strip))
def test_a_name_on_a_markdown_page_renders_as_its_own_text(name: str) -> None:
    """A scenario named ``*y* [l](http://e.com)`` made italics and a live link of its
    heading in leaderboard.md: rendered (CommonMark with tables and strike-through, as GitHub
    reads a page), a name makes no element, in a heading, a table cell or a code span, and
    a heading reads as the name."""
    import html

    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark").enable(["table", "strikethrough"])
    heading = md.render(f"### {md_text(name)}")
    inner = re.fullmatch(r"<h3>([^<]*)</h3>\n", heading)
    assert inner is not None, heading
    shown = html.unescape(inner.group(1)).split()
    assert shown == name.replace("`", "'").split(), heading
    cell = md.render(f"| a | b |\n|---|---|\n| {md_text(name)} | x |\n")
    assert "<a" not in cell and "<em" not in cell and "<strong" not in cell, cell
    assert "<s>" not in cell and "<img" not in cell and cell.count("<td>") == 2, cell
    span = md.render(f"protocol `{md_code(name)}`")
    assert re.fullmatch(r"<p>protocol <code>[^<]*</code></p>\n", span), span


def test_an_output_folder_of_someone_elses_files_is_refused_unless_forced(tmp_path: Path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("my thesis", encoding="utf-8")
    with pytest.raises(BadArgumentError, match="did not make.*--force"):
        claim_folder(mine)
    assert not (mine / MARKER).exists()
    claim_folder(mine, force=True)
    assert (mine / MARKER).is_file() and (mine / "notes.txt").read_text(
        encoding="utf-8"
    ) == "my thesis"
    claim_folder(mine)  # marked now: ours
    new = claim_folder(tmp_path / "a" / "b")
    assert (new / MARKER).is_file()
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / "results.sqlite").write_bytes(b"x")
    claim_folder(legacy, ours_if=("results.sqlite",))
    (tmp_path / "file").write_text("x", encoding="utf-8")
    with pytest.raises(BadArgumentError, match="existing file"):
        claim_folder(tmp_path / "file")


def test_run_refuses_a_folder_of_the_users_files_and_changes_none(tmp_path: Path, capsys):
    out = tmp_path / "theirs"
    out.mkdir()
    for name, text in (("config.json", "{}"), ("results.csv", "mine"), ("leaderboard.md", "mine")):
        (out / name).write_text(text, encoding="utf-8")
    (out / "report").mkdir()
    (out / "report" / "pic.png").write_bytes(b"png")
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert main(["run", *Q, "--out", str(out)]) == 2
    assert "did not make" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert main(["episode", "--controller", "tracer", "--out", str(out)]) == 2


def test_a_run_that_changes_nothing_leaves_its_config_as_it_was(tmp_path: Path):
    out = tmp_path / "lb"
    assert main(["run", *Q, "--out", str(out)]) == 0
    config = out / "config.json"
    first = config.read_text(encoding="utf-8")
    stamp = config.stat().st_mtime_ns
    assert main(["run", *Q, "--workers", "2", "--out", str(out)]) == 0
    assert config.read_text(encoding="utf-8") == first and config.stat().st_mtime_ns == stamp


@pytest.mark.parametrize(
    "bad", ["a\x00b", "evil\u202egnp.exe", "zero\u200bwidth", "two\nlines", "   "]
)
def test_a_name_with_invisible_or_control_characters_is_refused(tmp_path: Path, bad: str):
    from acord_bench.protocol import load_protocol

    path = tmp_path / "p.toml"
    path.write_text(f'[protocol]\nname = {json.dumps(bad)}\nxy = "reference"\n', encoding="utf-8")
    with pytest.raises(ConfigFileError, match="protocol.name"):
        load_protocol(path)


def _tree(root: Path, skip: Path) -> dict[str, bytes]:
    return {
        str(p): p.read_bytes() for p in root.rglob("*") if p.is_file() and skip not in p.parents
    }


def test_hostile_names_write_nothing_outside_out_and_land_as_text(tmp_path: Path, capsys):
    """A protocol, a scenario and a user whose names are paths, HTML, a formula and mathtext:
    the sweep, the leaderboard, the CSVs and the HTML report stay inside --out, and the names
    come out as inert text."""
    from importlib import resources

    work = tmp_path / "work"
    out = work / "a" / "out"
    work.mkdir()
    (tmp_path / "victim").mkdir()
    (tmp_path / "victim" / "keep.png").write_bytes(b"keep")
    protocol = work / "p.toml"
    protocol.write_text(
        '[protocol]\nname = "../../../victim"\nxy = "reference"\n', encoding="utf-8"
    )
    heart = resources.files("acord_bench.scenarios") / "data" / "scenarios" / "heart.toml"
    scenario = work / "s.toml"
    scenario.write_text(
        heart.read_text(encoding="utf-8").replace(
            'name = "heart"', 'name = "=HYPERLINK(1) $\\\\frac$ <script>alert(1)</script>"'
        ),
        encoding="utf-8",
    )
    user = work / "u.toml"
    user.write_text(
        '[user]\nname = "<script>alert(2)</script>"\npersona = "careful"\nintent = "steady"\n',
        encoding="utf-8",
    )
    before = _tree(tmp_path, out)
    code = main(
        [
            "run",
            "--controllers",
            "tracer",
            "--scenarios",
            str(scenario),
            "--users",
            str(user),
            "--seeds",
            "1",
            "--workers",
            "1",
            "--protocol",
            f"paper,{protocol}",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert _tree(tmp_path, out) == before  # nothing outside --out changed or appeared
    board = (out / "leaderboard.md").read_text(encoding="utf-8")
    assert "<script>" not in board and "&lt;script&gt;" in board
    cells = (out / "results.csv").read_text(encoding="utf-8")
    assert ",=HYPERLINK" not in cells and "'=HYPERLINK" in cells
    pages = list((out / "report").rglob("index.html"))
    assert len(pages) == 2 and all(
        "<script>alert" not in p.read_text(encoding="utf-8") for p in pages
    )
    assert list((out / "report" / "img").glob("paint_*.png"))  # the figures were drawn
    assert os.path.commonpath([str(p) for p in pages] + [str(out)]) == str(out)


def test_a_folder_made_by_one_command_is_refused_by_another(tmp_path: Path) -> None:
    """A study written into a leaderboard's folder replaced its config.json and mixed their
    rows in one store: a marked folder names the command that made it."""
    from acord_bench.outputs import claim_folder

    out = tmp_path / "lb"
    claim_folder(out, kind="run")
    (out / "results.csv").write_text("x\n", encoding="utf-8")
    assert claim_folder(out, kind="run") == out  # its own command again
    with pytest.raises(BadArgumentError, match="output folder of `acord-bench run`"):
        claim_folder(out, kind="simulate-study")
    assert claim_folder(out, kind="simulate-study", force=True) == out
    old = tmp_path / "old"  # a marker from before markers named their command
    old.mkdir()
    (old / ".acord-bench").write_text('{"made_by": "acord-bench"}\n', encoding="utf-8")
    assert claim_folder(old, kind="simulate-study") == old
