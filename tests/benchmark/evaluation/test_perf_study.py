"""``acord-bench perf``'s study machinery: a study timed by part, its analysis at a larger size,
the parent's own work per episode, the ceiling's episode loops, the study curves' files, and
a study run on Ray resuming a local store (no timing is asserted)."""

from __future__ import annotations

import math
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.evaluation import perf_parallel, perf_study, perf_study_curves
from acord_bench.evaluation.findings import FINDINGS
from acord_bench.evaluation.study import (
    ParticipantScores,
    StudyDesign,
    participant_scores,
    plan_study,
    study_result,
)
from acord_bench.metrics import METRICS
from acord_bench.stats import effect_size
from acord_bench.store import EpisodeRow, ResultsStore
from acord_bench.sweep.engine import SweepTimeline

#: A study of three episodes (one controller, one shape): the machinery, not the findings.
TINY = StudyDesign(participants=3, replications=1, controllers=("library",), scenarios=("heart",))


@given(
    st.lists(
        st.one_of(
            st.floats(-5, 5, allow_nan=False),
            st.just(float("nan")),
            st.just(0.25),  # repeated values: constant differences
        ),
        max_size=12,
    )
)
@settings(max_examples=60, deadline=None)
def test_a_studys_effect_size_is_effect_size_of_its_differences(diffs: list[float]) -> None:
    got = study_result(FINDINGS[0], 0, np.asarray(diffs, dtype=float)).effect
    want = effect_size(diffs)
    assert got.n == want.n
    for a, b in ((got.dz, want.dz), (got.low, want.low), (got.high, want.high)):
        assert (math.isnan(a) and math.isnan(b)) or a == b


def test_the_copied_table_holds_every_study_of_the_same_participants() -> None:
    table = ParticipantScores()
    for r in range(2):
        for i in range(3):
            table.values[(r, i)][("acord", "heart")] = {"coverage": float(10 * r + i)}
    big = perf_study.copied_table(table, 5)
    assert sorted({r for r, _ in big.values}) == [0, 1, 2, 3, 4]
    assert len(big.values) == 5 * 3
    for (r, i), cells in big.values.items():
        assert cells == table.values[(r % 2, i)]
    with pytest.raises(ValueError, match="no participant"):
        perf_study.copied_table(ParticipantScores(), 3)


@given(
    workers=st.integers(1, 4),
    episodes=st.integers(2, 30),
    startup=st.floats(0.0, 20.0),
    each=st.floats(0.01, 5.0),
    late=st.integers(0, 3),
)
@settings(max_examples=80, deadline=None)
def test_the_steady_rate_leaves_out_the_start_up_whatever_it_costs(
    workers: int, episodes: int, startup: float, each: float, late: int
) -> None:
    """Workers that start up for ``startup`` s, one of them ``late`` episodes later, then
    finish an episode every ``each`` s: the steady rate is the rows after the last first
    one over the time since, and the start-up is when that last first row came."""
    timeline = SweepTimeline(workers=workers, started=100.0)
    delay = late * each if workers > 1 else 0.0  # the last worker's, where it has others
    rows = []
    for w in range(workers):
        begin = 100.0 + startup + (delay if w == workers - 1 else 0.0)
        rows += [(begin + k * each, w) for k in range(1, episodes + 1)]
    timeline.rows = sorted(rows)
    got = perf_study.steady_rate(timeline)
    since = 100.0 + startup + delay + each
    after = sum(at > since for at, _ in rows)
    assert got["first_s"] == since - 100.0
    assert got["episodes_per_s"] == after / (max(at for at, _ in rows) - since)
    # without the workers' slots (Ray's rows): from the row that makes one per worker
    blind = SweepTimeline(
        workers=workers, started=100.0, rows=[(at, -1) for at, _ in timeline.rows]
    )
    assert perf_study.steady_rate(blind)["first_s"] == timeline.rows[workers - 1][0] - 100.0


def test_a_sweep_with_one_row_or_none_has_no_steady_rate() -> None:
    for rows in ([], [(1.0, 0)]):
        got = perf_study.steady_rate(SweepTimeline(workers=1, started=0.0, rows=rows))
        assert math.isnan(got["episodes_per_s"])
    two = SweepTimeline(workers=2, started=0.0, rows=[(1.0, 0)])
    assert math.isnan(perf_study.steady_rate(two)["episodes_per_s"])


def test_a_sample_of_jobs_keeps_the_plans_mix() -> None:
    jobs = list(plan_study(StudyDesign(participants=4, replications=1)))
    sample = perf_parallel.sample_jobs(jobs, 12)
    assert len(sample) == 12 and len({j.key for j in sample}) == 12
    assert {j.controller for j in sample} == {j.controller for j in jobs}
    assert {j.scenario for j in sample} == {j.scenario for j in jobs}
    assert perf_parallel.sample_jobs(jobs, 1000) == jobs
    with pytest.raises(ValueError):
        perf_parallel.sample_jobs(jobs, 0)


def test_a_timed_study_names_its_parts_and_the_parent_writes_its_rows_again(tmp_path: Path) -> None:
    run = perf_study.timed_study(TINY, tmp_path / "s", workers=1)
    for part in ("plan_s", "sweep_s", "table_s", "analysis_s", "files_s", "total_s"):
        assert run[part] >= 0.0
    assert run["planned"] == run["ran"] == 3.0
    assert run["episodes_per_s"] == run["ran"] / run["sweep_s"]
    # 1 worker: its 2 episodes after the first, from the first row to the last
    assert 0.0 < run["first_s"] < run["sweep_s"] and run["steady_episodes_per_s"] > 0.0
    assert run["fixed_s"] == run["sweep_s"] - 3.0 / run["steady_episodes_per_s"]
    assert (tmp_path / "s" / "study.md").is_file()
    again = perf_study.timed_study(TINY, tmp_path / "s", workers=1)  # resumed: nothing to run
    assert again["planned"] == 3.0 and again["ran"] == 0.0
    cost = perf_study.parent_cost(tmp_path / "s" / "results.sqlite", tmp_path)
    assert cost["rows"] == 3.0 and cost["write_ms"] > 0.0 and cost["transfer_ms"] > 0.0
    with (
        ResultsStore(tmp_path / "s" / "results.sqlite") as a,
        ResultsStore(tmp_path / "parent-cost.sqlite") as b,
    ):
        assert [r.scores for r in a.rows()] == [r.scores for r in b.rows()]
        assert a.templates().keys() == b.templates().keys()


@pytest.mark.slow  # three processes, each starting up: about 30 s
def test_the_ceiling_times_one_loop_alone_and_two_side_by_side(tmp_path: Path) -> None:
    jobs = list(plan_study(TINY))[:2]
    out = perf_parallel.parallel_ceiling(jobs, tmp_path, repeats=1)
    assert out["episodes"] == 2 and out["processes"] == 2
    assert len(out["alone_s"]) == len(out["side_by_side_s"]) == 1
    assert out["speedup"] == pytest.approx(2 * out["alone_s"][0] / out["side_by_side_s"][0])


def test_the_study_curves_are_drawn_and_tabled(tmp_path: Path) -> None:
    def point(backend: str, workers: int, participants: int, protocol: str = "paper") -> dict:
        episodes = participants * 6
        return {
            "participants": participants,
            "replications": 1,
            "protocol": protocol,
            "backend": backend,
            "workers": workers,
            "episodes": episodes,
            "total_s": 2.0 + 0.2 * episodes,
            "startup_s": 0.0,
            "sweep_s": 0.2 * episodes,
            "fixed_s": 2.0,
            "episodes_per_s": 5.0 * workers,
            "steady_episodes_per_s": 6.0 * workers,
            "sweep_fixed_s": 1.5,
            "s_per_episode": 0.2,
        }

    curves = {
        "study_scaling": [point(b, w, 23) for b in ("local", "ray") for w in (1, 2)],
        "study_growth": {
            "participants": [point("local", 2, p) for p in (4, 8)],
            "replications": [point("local", 2, 4), point("local", 2, 4)],
            "arms": [point("local", 2, 4, arm) for arm in perf_study_curves.ARMS],
        },
    }
    lines = perf_study_curves.write_study_curves(curves, tmp_path)
    text = "\n".join(lines)
    assert "| ray | 2 | 138 |" in text
    assert "| 10.00 | 12.00 | 1.5 |" in text  # whole run, steady, fixed
    assert "| arms | 4 | 1 | paper-dynamic | 24 |" in text
    for png in ("study_scaling.png", "study_growth.png"):
        assert (tmp_path / png).stat().st_size > 1000
    assert perf_study_curves.write_study_curves({}, tmp_path / "none") == []


@pytest.mark.slow
def test_a_ray_study_resumes_a_local_store_with_the_same_rows(tmp_path: Path) -> None:
    """The store is the same whatever ran it: Ray runs only the episodes a local run left, and
    they come out as the local run made them."""
    pytest.importorskip("ray")
    local, mixed = tmp_path / "local", tmp_path / "mixed"
    perf_study.timed_study(TINY, local, workers=1)
    shutil.copytree(local, mixed)
    with sqlite3.connect(mixed / "results.sqlite") as db:
        keys = [k for (k,) in db.execute("SELECT key FROM episodes ORDER BY key")]
        db.execute("DELETE FROM episodes WHERE key != ?", (keys[0],))
    run = perf_study.timed_study(TINY, mixed, backend="ray", workers=1)
    assert run["planned"] == 3.0 and run["ran"] == 2.0
    with ResultsStore(local / "results.sqlite") as a, ResultsStore(mixed / "results.sqlite") as b:
        ra, rb = list(a.rows()), list(b.rows())
    assert [r.key for r in ra] == [r.key for r in rb]

    def result(row: EpisodeRow) -> tuple:  # all but the episode's wall-clock time
        scores = {k: v for k, v in row.scores.items() if k != "wall_time_s"}
        return (scores, row.paint_blob, row.status, row.config)

    assert [result(x) for x in ra] == [result(y) for y in rb]
    names = [m.name for m in METRICS if m.name != "wall_time_s"]
    assert participant_scores(ra, names).values == participant_scores(rb, names).values
    # the same page but its "Made by" line (each run names the git commit of its own start)
    assert (mixed / "study.md").read_text(encoding="utf-8").split("\n", 3)[3] == (
        (local / "study.md").read_text(encoding="utf-8").split("\n", 3)[3]
    )
