"""Simulated studies: participants are the unit of analysis, and power is measured."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from acord_bench.cli import main
from acord_bench.evaluation.findings import FINDINGS, Finding
from acord_bench.evaluation.study import (
    ParticipantScores,
    StudyDesign,
    finding_differences,
    participants_needed,
    plan_study,
    summarise,
)
from acord_bench.evaluation.study_report import findings_table
from acord_bench.stats import bf_threshold_t, effect_size, implied_dz, paired_bf10


def test_the_bf_threshold_is_where_the_paired_test_reaches_3() -> None:
    for n in (5, 23, 100):
        t = bf_threshold_t(n)
        assert paired_bf10(t, n) == pytest.approx(3.0, rel=1e-3)
        assert paired_bf10(t * 0.95, n) < 3.0 < paired_bf10(t * 1.05, n)
    assert implied_dz(paired_bf10(2.0 * math.sqrt(23) * 0.5, 23), 23) == pytest.approx(
        1.0, rel=1e-3
    )


def test_effect_size_interval_covers_the_true_effect_about_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(1)
    covered = 0
    for _ in range(200):
        e = effect_size(rng.normal(0.5, 1.0, 23))
        covered += e.low <= 0.5 <= e.high
        assert e.low < e.dz < e.high
    assert 180 <= covered <= 198


def test_power_finds_the_sample_size_a_real_effect_needs_and_none_for_no_effect() -> None:
    rng = np.random.default_rng(0)
    big = participants_needed(rng.normal(1.0, 1.0, 4000), +1)
    medium = participants_needed(rng.normal(0.5, 1.0, 4000), +1)
    assert big is not None and medium is not None
    assert big < medium  # a smaller effect needs more people
    assert 5 <= big <= 15 and 20 <= medium <= 60
    assert participants_needed(rng.normal(0.0, 1.0, 4000), +1) is None
    assert participants_needed(rng.normal(0.5, 1.0, 4000), -1) is None  # the wrong way


def _cells(values: dict[tuple[str, str], float]) -> dict[tuple[str, str], dict[str, float]]:
    return {k: {"consistency": v} for k, v in values.items()}


def test_a_finding_pairs_by_participant_and_sums_normalised_shapes() -> None:
    f = Finding("x", "", "acord", "library", "consistency", +1, ("heart", "house"))
    participants = {
        0: _cells(
            {
                ("acord", "heart"): 0.99,
                ("library", "heart"): 0.98,
                ("acord", "house"): 0.90,
                ("library", "house"): 0.80,
            }
        ),
        1: _cells(
            {
                ("acord", "heart"): 0.97,
                ("library", "heart"): 0.98,
                ("acord", "house"): 0.85,
                ("library", "house"): 0.80,
            }
        ),
        2: _cells({("acord", "heart"): 0.99}),  # missing episodes: drops out
    }
    d = finding_differences(f, participants)
    assert len(d) == 2  # one difference per participant, never per episode or seed
    heart = np.std([0.99, 0.98, 0.97, 0.98, 0.99], ddof=1)
    house = np.std([0.90, 0.80, 0.85, 0.80], ddof=1)
    assert d[0] == pytest.approx(0.01 / heart + 0.10 / house)
    one = Finding("x", "", "acord", "library", "consistency", +1, ("heart",))
    assert finding_differences(one, participants) == pytest.approx([0.01, -0.01])


def _study(difference: object) -> ParticipantScores:
    """Two studies of three participants on the heart, ACORD's consistency the library's
    plus ``difference(replication, index)``."""
    table = ParticipantScores()
    for r in range(2):
        for i in range(3):
            table.values[(r, i)] = _cells(
                {
                    ("library", "heart"): 0.9,
                    ("acord", "heart"): 0.9 + difference(r, i),  # type: ignore[operator]
                }
            )
    return table


def test_a_finding_every_participant_shows_alike_is_no_test_and_needs_no_number() -> None:
    # Three participants with the same whole-number difference (corrections, say) are a study
    # a small population can give: no t-test can be made of them at any n, which the table
    # said as "> 500 participants" (as for an effect too small to find); now it says n/a.
    f = Finding("x", "", "acord", "library", "consistency", +1, ("heart",))
    (same,) = summarise(_study(lambda r, i: -0.05), [f])
    assert not same.spread and same.needed is None
    assert all(s.verdict == "inconclusive" for s in same.studies)
    assert findings_table([same])[-1].endswith(
        "| n/a (every participant has the same difference) |"
    )
    (varied,) = summarise(_study(lambda r, i: 0.05 + 0.01 * i + 0.001 * r), [f])
    assert varied.spread and varied.needed is not None
    assert findings_table([varied])[-1].endswith(f"| {varied.needed} (the paper's direction) |")
    # the CSVs' NaNs say why (they were bare nan)
    from acord_bench.evaluation.study_report import findings_rows, no_statistic

    (row,) = findings_rows([same])
    assert math.isnan(float(str(row["median_bf10"]))) and "the same difference" in str(
        row["no_statistic"]
    )
    assert findings_rows([varied])[0]["no_statistic"] == ""
    assert all("the same difference" in no_statistic(st.comparison) for st in same.studies)
    assert all(no_statistic(st.comparison) == "" for st in varied.studies)


def test_a_study_plans_every_participant_on_every_shape_and_controller_with_own_seeds() -> None:
    design = StudyDesign(participants=4, replications=2)
    jobs = list(plan_study(design))
    assert len(jobs) == 4 * 2 * 2 * 3
    seeds = {j.user: j.seed for j in jobs}
    assert len(seeds) == 8 and len(set(seeds.values())) == 8
    for user in seeds:  # the same participant under each controller, on each shape
        mine = [j for j in jobs if j.user == user]
        assert {(j.controller, j.scenario) for j in mine} == {
            (c, s) for c in design.controllers for s in design.scenarios
        }


def test_simulate_study_writes_its_files_and_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "study"
    args = [
        "simulate-study",
        "--participants",
        "3",
        "--replications",
        "1",
        "--quiet",
        "--workers",
        "2",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    text = (out / "study.md").read_text(encoding="utf-8")
    for f in FINDINGS:
        assert f.claim in text
    assert (out / "verdicts.png").stat().st_size > 10_000
    studies = (out / "studies.csv").read_text(encoding="utf-8").splitlines()
    assert len(studies) == 1 + len(FINDINGS)  # one study, every finding
    assert ",3," in studies[1]  # n = 3 participants
    from acord_bench.store import ResultsStore

    with ResultsStore(out / "results.sqlite") as st:
        before = st.count()
    assert before == 3 * 2 * 3
    assert main(args) == 0  # resumed: nothing new to run, the same table
    # the same page but its "Made by" line (each run names the git commit of its own start)
    again = (out / "study.md").read_text(encoding="utf-8")
    assert again.split("\n", 3)[3] == text.split("\n", 3)[3]
    assert again.split("\n")[2].startswith("Made by `acord-bench simulate-study")


def test_simulate_study_refuses_a_folder_of_other_files(tmp_path: Path) -> None:
    (tmp_path / "mine.txt").write_text("keep", encoding="utf-8")
    assert (
        main(
            ["simulate-study", "--participants", "3", "--replications", "1", "--out", str(tmp_path)]
        )
        == 2
    )
    assert (tmp_path / "mine.txt").read_text(encoding="utf-8") == "keep"


def test_simulate_study_refuses_an_address_without_ray_and_one_nothing_answers_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["simulate-study", "--participants", "3", "--replications", "1", "--quiet"]
    out = tmp_path / "study"
    assert main([*base, "--address", "127.0.0.1:1", "--out", str(out)]) == 2
    assert "--backend ray" in capsys.readouterr().err
    assert not out.exists()  # refused before anything was written
    pytest.importorskip("ray")
    ray_args = ["--backend", "ray", "--address", "127.0.0.1:1", "--out", str(out)]
    assert main([*base, *ray_args]) == 2
    err = capsys.readouterr().err
    assert "nothing answers at the Ray address '127.0.0.1:1'" in err and "ray start" in err
    assert not (out / "study.md").exists()


@pytest.mark.parametrize(
    ("participants", "replications"), [(3, 10_000_000_000), (100_000_000, 1), (0, 5), (23, 0)]
)
def test_a_study_design_past_what_can_be_planned_is_refused_at_once(
    participants: int, replications: int
) -> None:
    """Every participant and job is planned up front: 10^10 replications grew past 2 GB
    before the first episode, and said nothing."""
    from acord_bench.errors import BadArgumentError
    from acord_bench.evaluation.study import StudyDesign

    # each says what is wrong with it: too few, or too many (which said "at least 1" too)
    says = "past the 100,000 that can" if participants and replications else "at least 1"
    with pytest.raises(BadArgumentError, match=says):
        StudyDesign(participants=participants, replications=replications)


def test_a_study_reports_the_findings_it_cannot_test_as_not_tested(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A finding without its controllers' or shapes' episodes is not tested, never
    "inconclusive" (which says the episodes were run and were not enough); a design that
    tests none says so."""
    design = StudyDesign(controllers=("acord", "shared_autonomy"), scenarios=("house",))
    tested, untested = design.tested_findings()
    assert tested and untested and set(tested) | set(untested) == set(FINDINGS)
    for f in tested:
        assert {f.a, f.b} == {"acord", "shared_autonomy"} and f.scenarios == ("house",)
    out = tmp_path / "study"
    base = ["simulate-study", "--participants", "3", "--replications", "1", "--quiet"]
    pair = ["--controllers", "acord,shared_autonomy", "--scenarios", "house"]
    assert main([*base, *pair, "--workers", "1", "--out", str(out)]) == 0
    text = (out / "study.md").read_text(encoding="utf-8")
    table, rest = text.split("Not tested", 1)
    for f in tested:
        assert f.claim in table
    for f in untested:
        assert f.claim not in table and f.claim in rest
    studies = (out / "studies.csv").read_text(encoding="utf-8").splitlines()
    assert len(studies) == 1 + len(tested)
    none = tmp_path / "none"  # its episodes are there for an analysis of the user's own
    only = ["--controllers", "tracer,acord", "--scenarios", "house", "--workers", "1"]
    assert main([*base, *only, "--out", str(none)]) == 0
    text = (none / "study.md").read_text(encoding="utf-8")
    assert "No finding of the paper's is tested here" in text and "inconclusive 0" in text
    assert not (none / "verdicts.png").exists()
    assert (none / "findings.csv").read_text(encoding="utf-8").startswith("finding,measured_as")


def test_a_name_given_twice_on_the_command_line_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--controllers acord,acord`` would run each of its episodes twice and count it
    twice in every paired comparison."""
    out = tmp_path / "study"
    args = ["simulate-study", "--controllers", "acord, shared_autonomy,acord", "--out", str(out)]
    with pytest.raises(SystemExit):
        main(args)
    assert "'acord' given more than once" in capsys.readouterr().err
    assert not out.exists()


def test_a_second_study_on_one_store_is_refused_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """As `run` refuses a second sweep on its store: a second study used to wait on the
    first's writes, then run every episode again from a stale list of what was done."""
    from acord_bench.store import lock_store

    out = tmp_path / "study"
    args = ["simulate-study", "--participants", "3", "--replications", "1", "--quiet"]
    assert main([*args, "--workers", "1", "--scenarios", "house", "--out", str(out)]) == 0
    capsys.readouterr()
    held = lock_store(out / "results.sqlite")  # the first study, still running
    try:
        assert main([*args, "--workers", "1", "--scenarios", "house", "--out", str(out)]) == 2
    finally:
        held.release()
    assert "is in use by another sweep" in capsys.readouterr().err
