"""``acord-bench export``: every episode of a store as one table, with every score and its
provenance, that R, JASP and pandas read as it was stored."""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import pytest

from acord_bench.cli import main
from acord_bench.errors import BadArgumentError
from acord_bench.metrics import METRICS
from acord_bench.reports.export import PROVENANCE, episode_table, write_episodes
from acord_bench.store import EpisodeRow, ResultsStore


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from acord_bench.sweep.leaderboard_run import run_leaderboard

    out = tmp_path_factory.mktemp("run")
    run_leaderboard(
        out=out,
        controllers=["tracer", "shared_autonomy"],
        scenarios=["heart"],
        users=["steady"],
        seeds=[0, 1],
        workers=1,
        report=False,
        progress=False,
        quiet=True,
    )
    return out


def _stored(folder: Path) -> dict[str, EpisodeRow]:
    with ResultsStore(folder / "results.sqlite") as st:
        return {r.key: r for r in st.rows()}


def test_csv_has_one_row_per_episode_with_every_score_and_its_provenance(
    store: Path, tmp_path: Path, capsys
):
    out = tmp_path / "episodes.csv"
    assert main(["export", str(store), "--format", "csv", "--out", str(out)]) == 0
    assert "wrote 4 episode(s)" in capsys.readouterr().out
    # a table for others' analysis: an ordinary file (0o666 less the umask), not 0o600
    (tmp_path / "plain").write_text("x", encoding="utf-8")
    assert out.stat().st_mode & 0o777 == (tmp_path / "plain").stat().st_mode & 0o777
    with out.open(newline="", encoding="utf-8") as fh:
        table = list(csv.DictReader(fh))
    stored = _stored(store)
    assert len(table) == len(stored) == 4
    columns = list(table[0])
    assert columns[: len(PROVENANCE)] == list(PROVENANCE)
    assert {m.name for m in METRICS} <= set(columns)
    assert {"version_acord-bench", "version_git_commit", "steps"} <= set(columns)
    for line in table:
        row = stored[line["key"]]
        assert (
            line["protocol"],
            line["controller"],
            line["scenario"],
            line["user"],
            int(line["seed"]),
        ) == (row.protocol, row.controller, row.scenario, row.user, row.seed)
        assert line["input_kind"] == ("none" if row.controller == "tracer" else "joystick")
        for m in METRICS:
            value = row.scores[m.name]
            if isinstance(value, bool):
                assert float(line[m.name]) == float(value)
            elif value is None or (isinstance(value, float) and math.isnan(value)):
                assert line[m.name] == ""
            else:  # written as repr: read back to the bit
                assert float(line[m.name]) == value
        assert line["version_acord-bench"] == row.versions["acord-bench"]


def test_parquet_holds_the_same_table_with_types(store: Path, tmp_path: Path):
    pq = pytest.importorskip(
        "pyarrow.parquet", reason="parquet export needs pyarrow: pip install 'acord-bench[parquet]'"
    )
    main(
        [
            "export",
            str(store / "results.sqlite"),
            "--format",
            "parquet",
            "--out",
            str(tmp_path / "e.parquet"),
        ]
    )
    main(["export", str(store), "--out", str(tmp_path / "e.csv")])
    table = pq.read_table(tmp_path / "e.parquet")
    assert str(table.schema.field("seed").type) == "int64"
    assert str(table.schema.field("consistency").type) == "double"
    with (tmp_path / "e.csv").open(newline="", encoding="utf-8") as fh:
        lines = list(csv.DictReader(fh))
    records = table.to_pylist()
    assert [r["key"] for r in records] == [r["key"] for r in lines]
    for a, b in zip(records, lines):
        assert a["consistency"] == float(b["consistency"])
        assert a["centreline_error_mm"] == float(b["centreline_error_mm"])
    # written again, the export replaces its own file
    assert (
        main(["export", str(store), "--format", "parquet", "--out", str(tmp_path / "e.parquet")])
        == 0
    )


def test_parquet_without_pyarrow_is_a_clear_error_and_writes_nothing(
    store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # as if not installed
    out = tmp_path / "e.parquet"
    code = main(["export", str(store), "--format", "parquet", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "pip install pyarrow" in err and len(err.strip().splitlines()) == 1
    assert not out.exists() and not list(tmp_path.iterdir())


def test_an_episode_that_did_not_run_has_empty_scores_and_names_are_formula_safe(tmp_path: Path):
    rows = [
        EpisodeRow(
            "k1",
            "=HYPERLINK(x)",
            "heart",
            "steady",
            3,
            "error",
            "RuntimeError: boom",
            {},
            {},
            {},
            None,
            None,
        ),
        EpisodeRow(
            "k2",
            "tracer",
            "heart",
            "steady",
            4,
            "ok",
            None,
            {
                "coverage": 0.9,
                "consistency": math.nan,
                "success": True,
                "alignment_shift_mm": [0.5, -1.0],
            },
            {"input_kind": "none", "protocol": "paper"},
            {"numpy": "2"},
            "1",
            None,
        ),
    ]
    scores, versions, records = episode_table(rows)
    assert {"alignment_shift_row_mm", "alignment_shift_col_mm"} <= set(scores)
    assert versions == ["version_numpy"]
    out = tmp_path / "e.csv"
    assert write_episodes(rows, out) == 2
    with out.open(newline="", encoding="utf-8") as fh:
        lines = {r["key"]: r for r in csv.DictReader(fh)}
    assert lines["k1"]["controller"] == "'=HYPERLINK(x)"
    assert lines["k1"]["coverage"] == "" and lines["k1"]["status"] == "error"
    assert lines["k2"]["consistency"] == ""  # NaN: NA in R, NaN in pandas
    assert lines["k2"]["success"] == "1.0" and lines["k2"]["alignment_shift_col_mm"] == "-1.0"
    with pytest.raises(BadArgumentError, match="csv or parquet"):
        write_episodes(rows, tmp_path / "e.xlsx", "xlsx")


@pytest.mark.parametrize(
    "args, words",
    [
        (["{tmp}/none", "--out", "{tmp}/e.csv"], "does not exist"),
        (["{tmp}", "--out", "{tmp}/e.csv"], "holds no results.sqlite"),
        (["{store}", "--out", "{tmp}/e.parquet"], "--format is csv"),
        (["{store}", "--out", "{tmp}/mine.csv"], "not written by acord-bench export"),
        (["{store}", "--out", "{tmp}"], "is a folder"),
    ],
)
def test_bad_arguments_are_one_line_exit_2_and_leave_files_alone(
    store: Path, tmp_path: Path, args: list[str], words: str, capsys
):
    (tmp_path / "mine.csv").write_text("my data\n", encoding="utf-8")
    argv = [a.format(tmp=tmp_path, store=store) for a in args]
    code = main(["export", *argv])
    err = capsys.readouterr().err
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "mine.csv").read_text(encoding="utf-8") == "my data\n"
    assert not (tmp_path / "e.csv").exists()
