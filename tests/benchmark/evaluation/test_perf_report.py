"""``acord-bench perf``'s table and page: every target beside its figure, a figure not measured
said so, the page written from a report's JSON by a command (no timing is asserted here)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from acord_bench.cli import main
from acord_bench.evaluation import perf_page, perf_table
from acord_bench.evaluation.perf_table import TARGETS


def _run(backend: str, workers: int, sweep_s: float) -> dict[str, Any]:
    return {
        "backend": backend,
        "workers": workers,
        "plan_s": 0.4,
        "sweep_s": sweep_s,
        "table_s": 0.2,
        "analysis_s": 1.5,
        "files_s": 1.0,
        "planned": 276.0,
        "ran": 276.0,
        "startup_s": 3.0 if backend == "ray" else 0.0,
        "total_s": sweep_s + 3.1,
        "episodes_per_s": 276.0 / sweep_s,
        "steady_episodes_per_s": 280.0 / (sweep_s - 4.0),
        "first_s": 4.5,
        "fixed_s": sweep_s - 276.0 * (sweep_s - 4.0) / 280.0,
    }


def report() -> dict[str, Any]:
    """A report shaped as ``perf.measure`` makes it (the figures made up)."""
    study = {
        "participants": 23,
        "replications": 2,
        "controllers": ["library", "shared_autonomy", "acord"],
        "protocol": "paper",
        "episodes": 276,
        "runs": {
            "1 worker": _run("local", 1, 60.0),
            "2 workers": _run("local", 2, 33.0),
            "ray": _run("ray", 2, 35.0),
        },
        "two_workers_speedup": 56.0 / 29.0,
        "two_workers_whole_run_speedup": 60.0 / 33.0,
        "ceiling": {
            "episodes": 40,
            "processes": 2,
            "alone_s": [8.0, 8.2, 8.1],
            "side_by_side_s": [8.6, 8.9, 8.8],
            "speedup": 1.84,
        },
        "two_workers_of_ceiling": (56.0 / 29.0) / 1.84,
        "parent": {
            "rows": 200.0,
            "write_ms": 12.0,
            "transfer_ms": 0.1,
            "plan_ms": 0.15,
            "analysis_ms": 0.6,
            "per_episode_ms": 12.25,
        },
        "projection": {
            "replications": 100,
            "episodes": 13800,
            "plan_s": 2.0,
            "episodes_s": 1650.0,
            "sweep_fixed_s": 4.4,
            "steady_episodes_per_s": 280.0 / 29.0,
            "table_s": 10.0,
            "analysis_s": 9.0,
            "files_s": 1.0,
            "total_s": 1672.0,
        },
        "projected_minutes": 1672.0 / 60.0,
        "ray_over_local": 36.1 / 41.1,
        "ray_over_local_started": 33.0 / 35.0,
    }
    physics = {
        arm: {"physics_us": 80.0, "calls_per_step": 8.0, "env_us": 190.0, "protocol": proto}
        for arm, proto in (("kinematic", "paper"), ("dynamic", "paper-dynamic"))
    }
    return {
        "machine": "a test machine",
        "git": "0123456789abcdef",
        "command": "acord-bench perf --json perf.json",
        "env_over_physics": 0.41,
        "dynamic_env_over_physics": 0.55,
        "env_over_raw": 0.3,
        "physics": physics,
        "env_steps_per_s_paint": 4000.0,
        "raw_steps_per_s": 13000.0,
        "episodes": {"tracer": {"ratio": 1.2}, "acord": {"ratio": 1.35}},
        "episode_over_env": 1.35,
        "arms": {"tracer": {"ratio": 2.1}},
        "dynamic_over_kinematic": 2.1,
        "consistency_ms": 3.9,
        "coverage_ms": 0.05,
        "training": {"acord_steps_per_s": [120.0], "sac_steps_per_s": [130.0]},
        "acord_over_sac": 120.0 / 130.0,
        "study": study,
        "two_workers_of_ceiling": study["two_workers_of_ceiling"],
        "ray_over_local": study["ray_over_local"],
        "study_minutes": study["projected_minutes"],
    }


def _rows(lines: list[str]) -> dict[str, list[str]]:
    return {
        cells[0]: cells
        for cells in ([c.strip() for c in line.strip("|").split(" | ")] for line in lines[2:])
    }


def test_every_target_has_a_row_with_its_value_target_and_verdict() -> None:
    rep = report()
    lines = perf_table.table(rep)
    assert lines[0] == "| figure | value | target | verdict | detail |"
    titles = {key: title for title, key, _ in perf_table.rows(rep)}
    assert set(titles) == set(TARGETS)  # one row per target, none without one
    rows = _rows(lines)
    for key, (op, bound) in TARGETS.items():
        cells = rows[titles[key]]
        assert cells[2] == f"{op} {bound:g}"
        assert cells[3] in ("met", "missed")
        value = float(cells[1])
        assert cells[3] == (
            "met" if (value >= bound if op == ">=" else value <= bound) else "missed"
        )
    assert rows[titles["episode_over_env"]][2] == "<= 1.3"  # issue 38's bound, not 1.5
    assert rows[titles["study_minutes"]][2] == "<= 15"
    assert "a projection" in rows[titles["study_minutes"]][4]
    assert "ceiling 1.84" in rows[titles["two_workers_of_ceiling"]][4]
    assert "steady 9.66 / 5.00 episodes/s" in rows[titles["two_workers_of_ceiling"]][4]
    assert "4 s fixed + 13800 episodes at 9.66" in rows[titles["study_minutes"]][4]


def _before_steady_rates(rep: dict[str, Any]) -> dict[str, Any]:
    """``rep`` as a report made before the steady rates were measured."""
    study = rep["study"]
    for run in study["runs"].values():
        for key in ("steady_episodes_per_s", "first_s", "fixed_s"):
            run.pop(key, None)
    for key in ("sweep_fixed_s", "steady_episodes_per_s"):
        study["projection"].pop(key)
    study.pop("two_workers_whole_run_speedup")
    return rep


def test_a_report_from_before_the_steady_rates_still_makes_its_table_and_page() -> None:
    rep = _before_steady_rates(report())
    rows = _rows(perf_table.table(rep))
    titles = {key: title for title, key, _ in perf_table.rows(rep)}
    assert "60.0 s / 33.0 s" in rows[titles["two_workers_of_ceiling"]][4]
    assert "13800 episodes at 8.36 episodes/s" in rows[titles["study_minutes"]][4]
    text = "\n".join(perf_page.study_cost_lines(rep["study"]))
    assert "(workers' start-up included)" in text
    assert perf_page.cluster_lines(rep["study"])


def test_a_figure_not_measured_says_so() -> None:
    rep = report()
    for key in ("acord_over_sac", "ray_over_local"):
        rep[key] = float("nan")
    del rep["training"]
    rep["study"]["runs"]["ray"] = {"error": "ModuleNotFoundError: No module named 'ray'"}
    rows = _rows(perf_table.table(rep))
    titles = {key: title for title, key, _ in perf_table.rows(rep)}
    for key in ("acord_over_sac", "ray_over_local"):
        assert rows[titles[key]][1:4] == [
            "n/a",
            f"{TARGETS[key][0]} {TARGETS[key][1]:g}",
            "not measured",
        ]
    assert "No module named 'ray'" in rows[titles["ray_over_local"]][4]
    assert perf_table.verdict("consistency_ms", None) == "not measured"


def test_the_page_holds_the_targets_the_study_cost_and_the_cluster_bound(tmp_path: Path) -> None:
    curves = tmp_path / "performance"
    curves.mkdir()
    (curves / "curves.md").write_text("tables\n", encoding="utf-8")
    (curves / "study_scaling.png").write_bytes(b"png")
    page = perf_page.write_page(
        report(),
        tmp_path / "performance.md",
        command="acord-bench perf --page performance.md",
        json_path=tmp_path / "performance.json",
        curves_dir=curves,
    )
    text = page.read_text(encoding="utf-8")
    assert "`acord-bench perf --page performance.md`" in text and "a test machine" in text
    assert "\n".join(perf_table.table(report())) in text
    assert "**projection**" in text and "13,800" in text
    # the parent's bound: 1000 / 12.25 ms an episode
    assert f"**{1000 / 12.25:.0f} episodes/s**" in text
    assert "![" in text and "(performance/study_scaling.png)" in text
    assert "sweep_rate.png" not in text  # only the plots that were made
    assert "[`performance.json`](performance.json)" in text


def test_the_pages_notes_are_kept_when_it_is_made_again(tmp_path: Path) -> None:
    curves = tmp_path / "performance"
    curves.mkdir()
    (curves / "curves.md").write_text("tables\n", encoding="utf-8")
    (curves / "notes.md").write_text(
        "## Measured at full size\n\nA 100-replication study.\n", encoding="utf-8"
    )
    kwargs = {"command": "acord-bench perf", "curves_dir": curves}
    page = perf_page.write_page(report(), tmp_path / "performance.md", **kwargs)
    first = page.read_text(encoding="utf-8")
    assert first.rstrip().endswith("## Measured at full size\n\nA 100-replication study.")
    assert perf_page.write_page(report(), page, **kwargs).read_text(encoding="utf-8") == first


def test_the_cluster_table_grows_linearly_until_the_parents_bound() -> None:
    study = report()["study"]
    lines = perf_page.cluster_lines(study)
    rates = {
        int(cells[0]): float(cells[1])
        for cells in ([c.strip() for c in line.strip("|").split("|")] for line in lines)
        if len(cells) == 3 and cells[0].isdigit()
    }
    per_worker = study["runs"]["1 worker"]["steady_episodes_per_s"]
    eff = study["ray_over_local_started"]
    bound = 1000 / study["parent"]["per_episode_ms"]
    for n, rate in rates.items():
        assert rate == pytest.approx(min(n * per_worker * eff, bound), abs=0.05)
    assert rates[max(rates)] == pytest.approx(bound, abs=0.05)


def test_perf_writes_the_page_from_a_json_report_without_measuring(tmp_path: Path) -> None:
    source = tmp_path / "perf.json"
    perf_table.write_json(report(), source)
    page = tmp_path / "out" / "performance.md"
    assert main(["perf", "--from", str(source), "--page", str(page)]) == 0
    text = page.read_text(encoding="utf-8")
    assert "acord-bench perf --json perf.json" in text  # the command that measured it
    assert "| worst sweep episode / env alone (same steps) | 1.35 | <= 1.3 | missed |" in text
    # written again from the same JSON: the same page
    assert main(["perf", "--from", str(source), "--page", str(page)]) == 0
    assert page.read_text(encoding="utf-8") == text


def test_perf_refuses_a_page_source_that_is_not_a_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"not": "a report"}), encoding="utf-8")
    page = tmp_path / "performance.md"
    assert main(["perf", "--from", str(bad), "--page", str(page)]) == 2
    assert "not a perf report" in capsys.readouterr().err
    assert not page.exists()
    assert main(["perf", "--from", str(bad)]) == 2  # --from writes a page: --page is needed
    assert "--page" in capsys.readouterr().err
    other = tmp_path / "notes.md"
    other.write_text("my own notes\n", encoding="utf-8")
    good = tmp_path / "perf.json"
    perf_table.write_json(report(), good)
    assert main(["perf", "--from", str(good), "--page", str(other)]) == 2  # not ours
    assert other.read_text(encoding="utf-8") == "my own notes\n"


def test_a_report_round_trips_through_json_with_nan_as_not_measured(tmp_path: Path) -> None:
    rep = report()
    rep["acord_over_sac"] = math.nan
    path = tmp_path / "perf.json"
    perf_table.write_json(rep, path)
    back = perf_table.read_json(path)
    assert perf_table.verdict("acord_over_sac", back["acord_over_sac"]) == "not measured"
    assert perf_table.table(back)[2:] != []
