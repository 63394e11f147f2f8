"""The consistency baseline's reader and the check built on it: a baseline that could let
``acord-bench check`` pass without checking is refused (exit 2, one line naming the file and
the field), reading one never imports anything it names, and a check whose fresh run has
nothing to compare fails instead of passing."""

from __future__ import annotations

import copy
import json
import math
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from acord_bench.cli import main
from acord_bench.errors import BadArgumentError, ConfigFileError
from acord_bench.metrics import REGRESSION_TOLERANCE
from acord_bench.sweep.regression import (
    BASELINE_KIND,
    CellRun,
    compare,
    load_baseline,
    make_baseline,
    spread_tolerance,
    tolerance_of,
)

ROOT = Path(__file__).resolve().parents[2]


def valid_baseline() -> dict[str, Any]:
    """A baseline as ``acord-bench baseline`` writes it: 2 controllers x 2 scenarios x
    1 user x 2 seeds."""
    cell = {"coverage": 0.9, "consistency": 0.95, "episodes": 2, "failures": []}
    return {
        "kind": BASELINE_KIND,
        "matrix": {
            "protocol": "paper",
            "controllers": ["tracer", "acord"],
            "scenarios": ["heart", "house"],
            "users": ["steps"],
            "seeds": [0, 1],
        },
        "tolerance": {"coverage": 0.02, "consistency": 0.01},
        "scores": {c: {s: dict(cell) for s in ("heart", "house")} for c in ("tracer", "acord")},
        "provenance": {
            "machine": "a test",
            "versions": {"python": "3"},
            "command": "acord-bench baseline --out b.json",
        },
    }


def spread_baseline() -> dict[str, Any]:
    """A baseline as ``acord-bench baseline`` writes it now: each cell with its per-seed
    means and the tolerance they give (3 standard errors: 0.03 here, above the floors)."""
    data = valid_baseline()
    data["standard_errors"] = 3.0
    data["tolerance"] = {"coverage": 0.002, "consistency": 0.002}
    for per in data["scores"].values():
        for cell in per.values():
            cell["seed_means"] = {"coverage": [0.89, 0.91], "consistency": [0.94, 0.96]}
            cell["tolerance"] = {
                m: spread_tolerance(cell["seed_means"][m], 0.002)
                for m in ("coverage", "consistency")
            }
    return data


def write(tmp_path: Path, data: Any, name: str = "b.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data, allow_nan=True), encoding="utf-8")
    return path


def test_the_committed_baseline_and_a_valid_one_load():
    committed = load_baseline(ROOT / "results" / "baseline.json")
    assert committed.matrix.protocol == "paper"
    assert set(committed.scores) == set(committed.matrix.controllers)
    assert set(committed.tolerance.model_dump()) == set(REGRESSION_TOLERANCE)


def test_a_valid_baseline_loads(tmp_path: Path):
    baseline = load_baseline(write(tmp_path, valid_baseline()))
    assert baseline.matrix.controllers == ["tracer", "acord"]
    assert baseline.scores["acord"]["house"].episodes == 2


def test_a_baseline_with_per_seed_spread_loads_and_each_cell_has_its_tolerance(tmp_path: Path):
    baseline = load_baseline(write(tmp_path, spread_baseline()))
    cell = baseline.scores["acord"]["house"]
    assert tolerance_of(baseline, "consistency", cell) == pytest.approx(0.03)
    assert tolerance_of(baseline, "consistency") == 0.002  # the floor
    # a cell whose spread is under the floor gets the floor
    assert spread_tolerance([0.95, 0.95], 0.002) == 0.002
    assert spread_tolerance([0.95], 0.002) == 0.002  # one seed: no spread measured


def _cell(d: dict) -> dict:
    return d["scores"]["acord"]["heart"]


SPREAD_CLASSES = [
    (
        lambda d: _cell(d)["tolerance"].update(consistency=0.05),
        "scores.acord.heart.tolerance.consistency",
        "per-seed means give",
    ),
    (
        lambda d: _cell(d)["seed_means"]["coverage"].append(0.9),
        "scores.acord.heart.seed_means.coverage",
        "one mean per seed",
    ),
    (
        lambda d: _cell(d)["seed_means"].update(coverage=[0.8, 0.9]),
        "scores.acord.heart.seed_means.coverage",
        "averages",
    ),
    (lambda d: _cell(d).pop("tolerance"), "scores.acord.heart.tolerance", "missing"),
    (lambda d: _cell(d).pop("seed_means"), "scores.acord.heart.seed_means", "missing"),
    (lambda d: d.pop("standard_errors"), "standard_errors", "missing"),
    (
        lambda d: d.update(standard_errors=2.0),
        "scores.tracer.heart.tolerance.coverage",
        "per-seed means give",
    ),
    (lambda d: d.update(standard_errors=0.0), "standard_errors", "above 0"),
    (
        lambda d: _cell(d)["seed_means"].update(consistency=[1.5, 0.4]),
        "scores.acord.heart.seed_means.consistency[0]",
        "between 0 and 1",
    ),
    (
        lambda d: _cell(d)["tolerance"].update(coverage=1.0),
        "scores.acord.heart.tolerance.coverage",
        "range",
    ),
]


@pytest.mark.parametrize("mutate, field, words", SPREAD_CLASSES)
def test_a_spread_that_does_not_give_its_tolerance_is_refused(
    tmp_path: Path, mutate, field: str, words: str
):
    data = spread_baseline()
    mutate(data)
    with pytest.raises(ConfigFileError) as exc:
        load_baseline(write(tmp_path, data))
    assert exc.value.field == field
    assert words in exc.value.problem


# ---- each class of fault the hostile tester found, by name -----------------------------------


def _drop_scores_of_a_controller(d: dict) -> None:
    del d["scores"]["acord"]


def _drop_a_scenario_cell(d: dict) -> None:
    del d["scores"]["tracer"]["house"]


def _drop_protocol(d: dict) -> None:
    del d["matrix"]["protocol"]


CLASSES = [
    (_drop_scores_of_a_controller, "scores.acord", "missing"),
    (_drop_a_scenario_cell, "scores.tracer.house", "missing"),
    (_drop_protocol, "matrix.protocol", "missing"),
    (lambda d: d["matrix"].update(protocol="opne"), "matrix.protocol", "did you mean 'open'"),
    (lambda d: d["tolerance"].update(consistency=1e9), "tolerance.consistency", "range"),
    (lambda d: d["tolerance"].update(coverage=1), "tolerance.coverage", "range"),
    (lambda d: d["tolerance"].update(coverage=-0.01), "tolerance.coverage", "0 or more"),
    (
        lambda d: d["tolerance"].update(consistncy=0.01),
        "tolerance.consistncy",
        "did you mean 'consistency'",
    ),
    (lambda d: d["tolerance"].pop("coverage"), "tolerance.coverage", "missing"),
    (
        lambda d: d["scores"]["acord"]["heart"].update(consistency=0),
        "scores.acord.heart.consistency",
        "no score could fall below it",
    ),
    (
        lambda d: d["scores"]["acord"]["heart"].update(coverage=0.015),
        "scores.acord.heart.coverage",
        "no score could fall below it",
    ),
    (
        lambda d: d["scores"]["acord"]["heart"].update(coverage=1.5),
        "scores.acord.heart.coverage",
        "between 0 and 1",
    ),
    (
        lambda d: d["scores"]["acord"]["heart"].update(coverage=-0.5),
        "scores.acord.heart.coverage",
        "between 0 and 1",
    ),
    (
        lambda d: d["scores"]["acord"]["heart"].update(coverage="0.9"),
        "scores.acord.heart.coverage",
        "must be a number",
    ),
    (
        lambda d: d["scores"]["acord"]["heart"].update(episodes=3),
        "scores.acord.heart.episodes",
        "1 user(s) x 2 seed(s) = 2",
    ),
    (
        lambda d: d["scores"]["acord"].update(zigzag=d["scores"]["acord"]["heart"]),
        "scores.acord.zigzag",
        "not in matrix.scenarios",
    ),
    (
        lambda d: d["scores"].update(library=d["scores"]["acord"]),
        "scores.library",
        "not in matrix.controllers",
    ),
    (
        lambda d: d["matrix"]["controllers"].append("somemodule:Class"),
        "matrix.controllers[2]",
        "registered controllers only",
    ),
    (
        lambda d: d["matrix"]["controllers"].append("acrod"),
        "matrix.controllers[2]",
        "did you mean 'acord'",
    ),
    (lambda d: d["matrix"].update(seeds=[0, 0]), "matrix.seeds[1]", "twice"),
    (lambda d: d["matrix"].update(seeds=[True, 1]), "matrix.seeds[0]", "whole number"),
    (lambda d: d["matrix"].update(seeds=[2**64, 1]), "matrix.seeds[0]", "from 0 to"),
    (lambda d: d["matrix"].update(users=[]), "matrix.users", "at least one"),
    (lambda d: d.update(notes="x"), "notes", "unknown field"),
    (lambda d: d["matrix"].update(protocl="paper"), "matrix.protocl", "unknown field"),
    (lambda d: d.update(scores={}), "scores", "is empty"),
]


@pytest.mark.parametrize("mutate, field, words", CLASSES)
def test_a_baseline_that_could_pass_without_checking_is_refused(
    tmp_path: Path, mutate, field: str, words: str
):
    data = valid_baseline()
    mutate(data)
    with pytest.raises(ConfigFileError) as exc:
        load_baseline(write(tmp_path, data))
    assert exc.value.field == field
    assert words in exc.value.problem


@pytest.mark.parametrize(
    "text, words",
    [
        ('{"kind": "acord-bench/consistency-baseline", "tolerance": {"coverage": NaN}}', "NaN"),
        (
            '{"kind": "acord-bench/consistency-baseline", "tolerance": {"coverage": 1e999}}',
            "1e999 is not a finite number",
        ),
        ('{"kind": "acord-bench/consistency-baseline", "kind": "x"}', "appears twice"),
        ('{"kind": 1' + "0" * 5000 + "}", "not valid JSON"),
        ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
        ("{not json", "not valid JSON"),
        ("[]", "not an acord-bench consistency baseline"),
        ('{"kind": "something else"}', "not an acord-bench consistency baseline"),
    ],
)
def test_json_python_would_take_but_a_baseline_must_not(tmp_path: Path, text: str, words: str):
    path = tmp_path / "b.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigFileError, match=words):
        load_baseline(path)


def test_a_missing_file_a_folder_and_bad_bytes_are_config_errors(tmp_path: Path):
    with pytest.raises(ConfigFileError, match="does not exist"):
        load_baseline(tmp_path / "none.json")
    with pytest.raises(ConfigFileError, match="not a file"):
        load_baseline(tmp_path)
    (tmp_path / "bytes.json").write_bytes(b"\xff\xfe{")
    with pytest.raises(ConfigFileError, match="cannot be read"):
        load_baseline(tmp_path / "bytes.json")


def test_a_malformed_baseline_is_one_line_exit_2_and_runs_nothing(tmp_path: Path, capsys):
    data = valid_baseline()
    data["tolerance"]["consistency"] = 1e9
    code = main(["check", "--baseline", str(write(tmp_path, data))])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == ""
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and "field 'tolerance.consistency'" in err
    assert "unexpected" not in err


def test_a_field_holding_terminal_escapes_is_written_out_escaped(tmp_path: Path):
    data = valid_baseline()
    data["matrix"]["\x1b[2J\u202e"] = 1
    with pytest.raises(ConfigFileError) as exc:
        load_baseline(write(tmp_path, data))
    assert "\x1b" not in str(exc.value) and "\u202e" not in str(exc.value)


# ---- a data file never makes the tool import anything --------------------------------------


MARKER_MODULE = textwrap.dedent("""
    import pathlib
    pathlib.Path(__file__).with_name("imported.marker").write_text("imported")
    from acord_bench.controllers.tracer import TracerController as Class
""")


@pytest.fixture()
def marker_module(tmp_path: Path, monkeypatch) -> str:
    """A module on sys.path that leaves a marker file when it is imported."""
    folder = tmp_path / "mods"
    folder.mkdir()
    (folder / "acord_marker_somemodule.py").write_text(MARKER_MODULE, encoding="utf-8")
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.delitem(sys.modules, "acord_marker_somemodule", raising=False)
    return "acord_marker_somemodule"


@pytest.mark.parametrize("where", ["controllers", "tolerance", "scores", "protocol"])
def test_a_baseline_naming_module_class_never_imports_it(
    tmp_path: Path, marker_module: str, where: str, capsys
):
    spec = f"{marker_module}:Class"
    data = valid_baseline()
    if where == "controllers":
        data["matrix"]["controllers"].append(spec)
    elif where == "tolerance":
        data["tolerance"][spec] = 0.01
    elif where == "scores":
        data["scores"][spec] = data["scores"]["acord"]
    else:
        data["matrix"]["protocol"] = spec
    path = write(tmp_path, data)
    with pytest.raises(ConfigFileError):
        load_baseline(path)
    assert main(["check", "--baseline", str(path)]) == 2
    assert "unexpected" not in capsys.readouterr().err
    assert marker_module not in sys.modules
    assert not (tmp_path / "mods" / "imported.marker").exists()


def test_baseline_refuses_a_module_class_controller_before_running(
    tmp_path: Path, marker_module: str
):
    out = tmp_path / "b.json"
    with pytest.raises(BadArgumentError, match="registered controllers only"):
        make_baseline(
            out,
            controllers=[f"{marker_module}:Class"],
            scenarios=["heart"],
            users=["steady"],
            seeds=[0],
            workers=1,
        )
    assert not out.exists() and marker_module not in sys.modules


# ---- Hypothesis: every malformed baseline is a ConfigFileError, never anything else --------

JSON_LEAVES = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False), st.text(max_size=8)
)
JSON = st.recursive(
    JSON_LEAVES,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=8,
)
#: Numbers no numeric field of a baseline takes (seeds, episodes, scores, tolerances).
BAD_NUMBERS = [math.nan, math.inf, -math.inf, -1, -0.5, 2.5, 1e9, 10**30]


def _category(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return repr(value) if value is None else "bool"
    if isinstance(value, (int, float)):
        return "number"
    return type(value).__name__


def _places(doc: Any, at: tuple = ()) -> list[tuple]:
    """Every path into ``doc`` (the root included)."""
    out = [at]
    if isinstance(doc, dict):
        for key, value in doc.items():
            out += _places(value, (*at, key))
    elif isinstance(doc, list):
        for i, value in enumerate(doc):
            out += _places(value, (*at, i))
    return out


def _get(doc: Any, at: tuple) -> Any:
    for part in at:
        doc = doc[part]
    return doc


def _free_form(at: tuple) -> bool:
    """Inside provenance.versions any string key and value is valid."""
    return at[:2] == ("provenance", "versions")


@st.composite
def malformed(draw) -> Any:
    doc = draw(st.sampled_from([valid_baseline, spread_baseline]))()
    places = _places(doc)
    how = draw(st.sampled_from(["wrong type", "delete", "unknown key", "bad number"]))
    if how == "wrong type":
        at = draw(st.sampled_from(places))
        old = _get(doc, at)
        # provenance may be null; everything else takes one kind of value
        new = draw(
            JSON.filter(
                lambda v: (
                    _category(v) != _category(old) and not (at == ("provenance",) and v is None)
                )
            )
        )
    elif how == "delete":
        at = draw(
            st.sampled_from([p for p in places if p and p != ("provenance",) and not _free_form(p)])
        )
        parent = _get(doc, at[:-1])
        del parent[at[-1]]
        return doc
    elif how == "unknown key":
        at = draw(
            st.sampled_from(
                [p for p in places if isinstance(_get(doc, p), dict) and not _free_form(p)]
            )
        )
        parent = _get(doc, at)
        key = draw(st.text(max_size=12).filter(lambda k: k not in parent))
        parent[key] = draw(JSON)
        return doc
    else:
        numeric = [p for p in places if _category(_get(doc, p)) == "number"]
        at = draw(st.sampled_from(numeric))
        new = draw(st.sampled_from(BAD_NUMBERS))
    if not at:
        return new
    _get(doc, at[:-1])[at[-1]] = new
    return doc


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=malformed())
def test_every_malformed_baseline_is_a_config_error(tmp_path_factory, data: Any):
    path = write(tmp_path_factory.mktemp("b"), data)
    with pytest.raises(ConfigFileError):
        load_baseline(path)


@settings(max_examples=150, deadline=None)
@given(data=JSON)
def test_any_other_json_is_a_config_error(tmp_path_factory, data: Any):
    path = write(tmp_path_factory.mktemp("b"), data)
    with pytest.raises(ConfigFileError):
        load_baseline(path)


@settings(max_examples=150, deadline=None)
@given(text=st.text(max_size=60), cut=st.integers(min_value=0, max_value=2000))
def test_any_text_or_a_cut_short_baseline_is_a_config_error(tmp_path_factory, text: str, cut: int):
    folder = tmp_path_factory.mktemp("b")
    (folder / "t.json").write_text(text, encoding="utf-8")
    whole = json.dumps(valid_baseline())
    (folder / "cut.json").write_text(whole[: min(cut, len(whole) - 1)], encoding="utf-8")
    for name in ("t.json", "cut.json"):
        with pytest.raises(ConfigFileError):
            load_baseline(folder / name)


# ---- the comparison: what cannot be compared fails -----------------------------------------


def _run(coverage: float, consistency: float, *, rows: int = 2, finished: int = 2) -> CellRun:
    return CellRun(
        sums={"coverage": coverage * rows, "consistency": consistency * rows},
        rows=rows,
        finished=finished,
    )


def _fresh(**runs: CellRun) -> dict[tuple[str, str], CellRun]:
    default = _run(0.9, 0.95)
    return {
        (c, s): runs.get(f"{c}_{s}", copy.deepcopy(default))
        for c in ("tracer", "acord")
        for s in ("heart", "house")
    }


def test_compare_passes_within_tolerance_and_fails_beyond_it(tmp_path: Path):
    baseline = load_baseline(write(tmp_path, valid_baseline()))
    passed, table = compare(baseline, _fresh(acord_house=_run(0.885, 0.945)))
    assert passed and "WORSE" not in table and "check passed" in table
    passed, table = compare(baseline, _fresh(acord_house=_run(0.9, 0.935)))
    assert not passed
    (row,) = [line for line in table.splitlines() if line.startswith("|") and "WORSE" in line]
    assert "| acord | house | consistency |" in row


@pytest.mark.parametrize(
    "run, shown",
    [
        (_run(math.nan, math.nan), "nan"),
        (_run(0.9, 0.95, rows=1, finished=1), "ran 1 of 2 episodes"),
        (_run(0.9, 0.95, finished=0), "no episode finished"),
    ],
)
def test_a_cell_that_cannot_be_compared_is_worse(tmp_path: Path, run: CellRun, shown: str):
    baseline = load_baseline(write(tmp_path, valid_baseline()))
    passed, table = compare(baseline, _fresh(tracer_heart=run))
    assert not passed and shown in table


def test_no_comparable_rows_fails_and_says_so(tmp_path: Path):
    baseline = load_baseline(write(tmp_path, valid_baseline()))
    nothing = {
        key: CellRun(rows=2, finished=0, errors=["steps/seed 0: RuntimeError: x"])
        for key in _fresh()
    }
    passed, table = compare(baseline, nothing)
    assert not passed and "produced no comparable rows" in table
    assert "RuntimeError: x" in table


# ---- the real commands, end to end ----------------------------------------------------------

PLUGIN = textwrap.dedent("""
    from acord_bench.controllers.base import Controller

    class Raises(Controller):  # every episode runs and scores nothing: a regression
        name = "raises"
        def act(self, obs, user_input):
            raise RuntimeError("plug-in bug")

    class Hangs(Controller):  # each episode stopped at --episode-timeout
        name = "hangs"
        def act(self, obs, user_input):
            import time
            time.sleep(3600)

    class BadInit(Controller):  # no episode runs at all: nothing to compare
        name = "bad_init"
        def __init__(self, **kwargs):
            raise RuntimeError("no such device")
        def act(self, obs, user_input):
            raise AssertionError("never built")
""")


def test_baseline_writes_what_check_reads_and_a_broken_substitute_fails(
    tmp_path: Path, monkeypatch, capsys
):
    import os

    (tmp_path / "regr_plugin.py").write_text(PLUGIN, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))  # spawned workers import it too
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    out = tmp_path / "b.json"
    make_baseline(
        out, controllers=["tracer"], scenarios=["heart"], users=["steady"], seeds=[0], workers=1
    )
    baseline = load_baseline(out)  # what the command writes, the reader takes
    # a baseline is committed and read by CI: an ordinary file, not its owner's only
    (tmp_path / "plain").write_text("x", encoding="utf-8")
    assert out.stat().st_mode & 0o777 == (tmp_path / "plain").stat().st_mode & 0o777
    assert baseline.matrix.protocol == "paper" and baseline.scores["tracer"]["heart"].episodes == 1
    cell = baseline.scores["tracer"]["heart"]
    assert cell.seed_means is not None and len(cell.seed_means.consistency) == 1
    # one seed measures no spread: the floor
    assert tolerance_of(baseline, "consistency", cell) == REGRESSION_TOLERANCE["consistency"]
    check = ["check", "--baseline", str(out), "--workers", "1", "--substitute"]
    capsys.readouterr()
    assert main([*check, "tracer=regr_plugin:Raises"]) == 1
    printed = capsys.readouterr().out
    assert "| tracer | heart | consistency |" in printed and "plug-in bug" in printed
    assert "rows marked WORSE" in printed and "check passed" not in printed
    # a substitute that cannot be constructed is refused before any episode (it was an
    # error row of every episode, run again at every check)
    assert main([*check, "tracer=regr_plugin:BadInit"]) == 2
    captured = capsys.readouterr()
    assert "constructor raised RuntimeError: no such device" in captured.err
    assert "check passed" not in captured.out


def test_check_stops_a_hanging_substitute_at_its_episode_timeout(
    tmp_path: Path, monkeypatch, capsys
):
    """check had no --episode-timeout: a substitute that hangs held it 600 s an episode."""
    import os

    (tmp_path / "regr_plugin.py").write_text(PLUGIN, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    out = tmp_path / "b.json"
    make_baseline(
        out, controllers=["tracer"], scenarios=["heart"], users=["steady"], seeds=[0], workers=1
    )
    capsys.readouterr()
    argv = ["check", "--baseline", str(out), "--workers", "1", "--episode-timeout", "3"]
    assert main([*argv, "--substitute", "tracer=regr_plugin:Hangs"]) == 1
    assert "timeout" in capsys.readouterr().out  # the episode stopped at the limit given


def test_baseline_never_overwrites_what_is_not_a_baseline(tmp_path: Path):
    notes = tmp_path / "notes.md"
    notes.write_text("my notes", encoding="utf-8")
    with pytest.raises(BadArgumentError, match="not a consistency baseline"):
        make_baseline(
            notes,
            controllers=["tracer"],
            scenarios=["heart"],
            users=["steady"],
            seeds=[0],
            workers=1,
        )
    assert notes.read_text(encoding="utf-8") == "my notes"
    with pytest.raises(BadArgumentError, match="not a folder"):
        make_baseline(notes / "b.json", controllers=["tracer"], workers=1)
    with pytest.raises(BadArgumentError, match="--controllers"):
        make_baseline(tmp_path / "b.json", controllers=["tracer", "tracer"], workers=1)
    with pytest.raises(BadArgumentError, match="tolerance.coverage"):
        make_baseline(
            tmp_path / "b.json",
            controllers=["tracer"],
            tolerance={"coverage": 5.0, "consistency": 0.01},
            workers=1,
        )
    assert not (tmp_path / "b.json").exists()


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--substitute", "acord=tracer", "--substitute", "acord=library"], "given twice"),
        (["--substitute", "acord"], "NAME=SPEC"),
        (["--substitute", "nosuch=tracer"], "has no controller 'nosuch'"),
    ],
)
def test_bad_substitutes_are_one_line_exit_2(tmp_path: Path, extra: list[str], words: str, capsys):
    code = main(["check", "--baseline", str(write(tmp_path, valid_baseline())), *extra])
    err = capsys.readouterr().err
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1


def test_a_huge_matrix_is_refused_before_anything_runs(tmp_path: Path, capsys):
    data = valid_baseline()
    data["matrix"]["seeds"] = list(range(25_001))  # 2 x 2 x 1 x 25,001 > 100,000 episodes
    for per_scenario in data["scores"].values():
        for cell in per_scenario.values():
            cell["episodes"] = 25_001
    code = main(["check", "--baseline", str(write(tmp_path, data))])
    err = capsys.readouterr().err
    assert code == 2 and "field 'matrix': runs 100,004 episodes" in err
