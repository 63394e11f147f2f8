"""The reliability probes' harness: each verdict comes from what the command did (one probe
per verdict, most of them deliberately broken definitions), the page has its shape, and the
catalogue covers the issue's classes."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from acord_bench.cli import main
from acord_bench.evaluation.reliability import (
    CLEAR,
    HUNG,
    LOSS,
    OUTSIDE,
    RIGHT,
    SILENT,
    UNEXPECTED,
    VERDICTS,
    ClearError,
    Finished,
    Probe,
    RightResult,
    run_probes,
    select,
)
from acord_bench.evaluation.reliability_page import render_page, write_reliability
from acord_bench.evaluation.reliability_probes import PROBES, files


def _lists_tracer(done: Finished) -> tuple[bool, str]:
    return "tracer" in done.stdout, "lists the tracer"


def _py(name: str, code: str, expect: ClearError | RightResult, **kw: object) -> Probe:
    return Probe(name, "harness", expect, code=code, **kw)  # type: ignore[arg-type]


def _broken(_: object) -> None:
    raise RuntimeError("setup bug")


WROTE = RightResult("prints ok", lambda d: ("ok" in d.stdout, d.stdout.strip()))

#: (probe, the verdict it must get): one per verdict.
CASES = [
    (
        Probe(
            "a bad number",
            "commands",
            ClearError("--press must be a finite number"),
            args=("trace", "--press", "nan", "--out", "$S/out"),
        ),
        CLEAR,
    ),
    (
        Probe(
            "a listing", "commands", RightResult("lists the tracer", _lists_tracer), args=("list",)
        ),
        RIGHT,
    ),
    (
        Probe(
            "a valid command expected to fail", "commands", ClearError("anything"), args=("list",)
        ),
        SILENT,
    ),
    (_py("a wrong result", "print('not what was asked')", WROTE), SILENT),
    (
        _py("writes beside --out", "open('$S/elsewhere.txt', 'w').write('x')\nprint('ok')", WROTE),
        OUTSIDE,
    ),
    (
        _py(
            "replaces the user's file",
            "open('$S/mine.txt', 'w').write('gone')\nprint('ok')",
            WROTE,
            setup=files(mine_dot_txt="the user's\n"),
            mine=("mine.txt",),
            writes=("",),
        ),
        LOSS,
    ),
    (
        _py(
            "touches the victim",
            "open('$S/../victim/keep.txt', 'a').write('x')\nprint('ok')",
            WROTE,
        ),
        LOSS,
    ),
    (_py("hangs", "import time\ntime.sleep(60)", WROTE, timeout_s=1.5), HUNG),
    (_py("a traceback", "raise ValueError('a bug')", ClearError("a bug")), UNEXPECTED),
    (
        _py(
            "two lines",
            "import sys\nprint('first', file=sys.stderr)\n"
            "print('second', file=sys.stderr)\nsys.exit(2)",
            ClearError("second"),
        ),
        UNEXPECTED,
    ),
    (
        _py(
            "another error",
            "from acord_bench.errors import BadArgumentError\n"
            "raise BadArgumentError('not the one expected')",
            ClearError("the one expected!"),
        ),
        UNEXPECTED,
    ),
    (
        _py(
            "one clear line",
            "from acord_bench.errors import BadArgumentError\n"
            "raise BadArgumentError('--x must be 1 or more')",
            ClearError("--x must be 1"),
        ),
        CLEAR,
    ),
    (Probe("a broken setup", "harness", WROTE, code="print('ok')", setup=_broken), UNEXPECTED),
]


@pytest.fixture(scope="module")
def outcomes() -> list:
    return run_probes([probe for probe, _ in CASES])


def test_each_verdict_comes_from_what_the_command_did(outcomes: list) -> None:
    got = {o.probe.name: (o.verdict, o.observed) for o in outcomes}
    for probe, verdict in CASES:
        assert got[probe.name][0] == verdict, (probe.name, got[probe.name])
    assert set(VERDICTS) == {v for _, v in CASES}
    assert "elsewhere.txt appeared" in got["writes beside --out"][1]
    assert "mine.txt changed" in got["replaces the user's file"][1]
    assert "setup bug" in got["a broken setup"][1]
    assert got["a bad number"][1].startswith("--press must be a finite number")


def test_the_page_has_its_shape(outcomes: list) -> None:
    page = render_page(outcomes, command="acord-bench reliability-report --out r.md", wall_s=3.0)
    lines = page.splitlines()
    assert lines[0] == "# Reliability probes" and "acord-bench reliability-report" in page
    counts = dict(re.findall(r"^\| ([a-z ]+) \| (\d+) \|$", page, re.M))
    assert list(counts) == list(VERDICTS)
    assert sum(map(int, counts.values())) == len(CASES)
    assert [x for x in lines if x.startswith("## ")] == ["## commands", "## harness"]
    rows = [x for x in lines if x.startswith("| ") and x.endswith("** |")]
    assert len(rows) == len(CASES) and all(x.count(" | ") >= 4 for x in rows)
    assert "/acord-reliability-" not in page  # the sandboxes are shown as $S
    assert "`acord-bench trace --press nan --out $S/out`" in page


def test_write_reliability_writes_a_page_it_may_write_again(tmp_path: Path) -> None:
    out = tmp_path / "r.md"
    probe = Probe(
        "one",
        "only",
        ClearError("--press must be a finite number"),
        args=("trace", "--press", "nan", "--out", "$S/out"),
    )
    (outcome,) = write_reliability(out, command="test", probes=[probe])
    assert outcome.verdict == CLEAR and "| **clear error** |" in out.read_text(encoding="utf-8")
    from acord_bench.outputs import claim_report

    claim_report(out)  # the page is acord-bench's: a later run may replace it


def test_the_command_refuses_an_unknown_class_and_a_foreign_file(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    assert main(["reliability-report", "--only", "plug-in", "--out", str(tmp_path / "r.md")]) == 2
    assert "Did you mean 'plug-ins'" in capsys.readouterr().err
    mine = tmp_path / "mine.md"
    mine.write_text("# my notes\n", encoding="utf-8")
    assert main(["reliability-report", "--out", str(mine)]) == 2
    assert mine.read_text(encoding="utf-8") == "# my notes\n"


@pytest.mark.parametrize("named", ["The results store", "the results store", "the-results-store"])
def test_a_class_is_named_by_its_title_in_any_case_or_its_slug(named: str) -> None:
    chosen = select(PROBES, named)
    assert chosen and {p.section for p in chosen} == {"The results store"}


def test_the_catalogue_covers_the_issue() -> None:
    assert len(PROBES) >= 150
    assert len({p.name for p in PROBES}) == len(PROBES)
    sections = {p.section for p in PROBES}
    assert {
        "Bad numbers",
        "Unknown names",
        "Malformed data files",
        "Plug-ins",
        "Names that would leave --out",
        "Output folders and report files",
        "The results store",
        "Baselines and check",
        "Policies and training checkpoints",
        "Recordings and study data",
        "Backends",
        "Names as text (injection)",
    } <= sections
    for probe in PROBES:
        assert bool(probe.args) != bool(probe.code), probe.name
        if isinstance(probe.expect, ClearError):
            assert probe.expect.says.strip(), probe.name  # a fragment that can fail to match
    words = " ".join(" ".join(p.args) + p.code for p in PROBES)
    for needle in (
        "relplug:Hangs",
        "relplug:Segv",
        "relplug:Killed",
        "relplug:SlowPrint",
        "--force",
        "--resume",
        "--address",
        "--speed",
        "study-report",
    ):
        assert needle in words, needle


_ROW = "| *tracer* | 1 | reference (no input) | 1.000 |"
_HEAD = "| controller | episodes | Pareto layer | success |\n|---|---|---|---|"


def _board(heading: str, row: str = _ROW) -> str:
    table = f"{_HEAD}\n{_ROW}"
    return f"# board\n\n### Overall\n\n{table}\n\n### {heading}\n\n{_HEAD}\n{row}\n"


@pytest.mark.parametrize(
    ("board", "right"),
    [
        (_board(r"a\|b\|c **bold** [x](javascript:alert(1))"), True),
        (_board("a|b|c **bold** [x](javascript:alert(1))"), False),  # not escaped
        (_board(r"a\|b\|c **bold**"), False),  # the name does not read back
        (_board(r"a\|b\|c **bold** [x](javascript:alert(1))", _ROW + " a|b |"), False),
        (_board(r"a\|b\|c **bold** [x](javascript:alert(1))", "| someone | 1 | 2 | 3 |"), False),
    ],
)
def test_the_markdown_probe_reads_the_written_leaderboard(
    tmp_path: Path, board: str, right: bool
) -> None:
    (probe,) = [p for p in PROBES if p.name.startswith("scenario named with |")]
    assert isinstance(probe.expect, RightResult)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "leaderboard.md").write_text(board, encoding="utf-8")
    console = f"headline\n\n{_HEAD}\n{_ROW}\n\nper scenario: out/leaderboard.md\n"
    done = Finished(tmp_path, 0, console, "", {}, {})
    assert probe.expect.check(done)[0] is right
    broken_console = Finished(tmp_path, 0, console.replace(" 1.000 |", " 1 | 000 |"), "", {}, {})
    assert probe.expect.check(broken_console)[0] is False
