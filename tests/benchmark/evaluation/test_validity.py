"""The validity report's verdicts: computed per simulated study, participant by participant,
in the finding's direction."""

from __future__ import annotations

import numpy as np

from acord_bench.evaluation.findings import FINDINGS
from acord_bench.evaluation.study import ParticipantScores, summarise

SHAPES = ("heart", "house")


def table(
    scores: dict[str, dict[str, float]],
    noise: float = 0.01,
    participants: int = 23,
    replications: int = 10,
) -> ParticipantScores:
    """Studies of every controller in ``scores``: each metric its given mean plus seeded
    per-participant noise of ``noise``, every participant on both shapes."""
    rng = np.random.default_rng(0)
    t = ParticipantScores()
    for r in range(replications):
        for i in range(participants):
            for controller, means in scores.items():
                for shape in SHAPES:
                    t.values[(r, i)][(controller, shape)] = {
                        m: v + noise * float(rng.standard_normal()) for m, v in means.items()
                    }
    return t


def share(t: ParticipantScores, claim: str, verdict: str) -> float:
    found = next(f for f in FINDINGS if f.claim == claim)
    return summarise(t, [found])[0].share(verdict)


def test_a_finding_in_the_papers_direction_is_reproduced_the_opposite_reversed() -> None:
    coverage = "Coverage: ACORD above RL"
    ahead = table({"acord": {"coverage": 0.9}, "library": {"coverage": 0.6}})
    behind = table({"acord": {"coverage": 0.6}, "library": {"coverage": 0.9}})
    assert share(ahead, coverage, "reproduced") == 1.0
    assert share(behind, coverage, "reversed") == 1.0


def test_a_difference_lost_in_noise_is_mostly_inconclusive() -> None:
    t = table(
        {"acord": {"coverage": 0.70}, "library": {"coverage": 0.70}}, noise=0.05, replications=40
    )
    assert share(t, "Coverage: ACORD above RL", "inconclusive") >= 0.8


def test_about_equal_is_reproduced_only_without_evidence_of_a_difference() -> None:
    claim = "Control: ACORD about equal to SA"
    same = table(
        {"acord": {"intent_error": 0.2}, "shared_autonomy": {"intent_error": 0.2}},
        noise=0.05,
        replications=40,
    )
    apart = table({"acord": {"intent_error": 0.1}, "shared_autonomy": {"intent_error": 0.3}})
    assert share(same, claim, "reproduced") >= 0.8
    assert share(apart, claim, "reversed") == 1.0


def test_a_finding_about_one_shape_reads_only_that_shape() -> None:
    t = table({"library": {"consistency": 0.9}, "acord": {"consistency": 0.6}})
    for cells in t.values.values():  # on the house the order is the other way round
        for (_controller, shape), values in cells.items():
            if shape == "house":
                values["consistency"] = 1.5 - values["consistency"]
    assert share(t, "Consistency: RL above ACORD (heart)", "reproduced") == 1.0
    assert share(t, "Consistency: RL above ACORD (house)", "reversed") == 1.0


def test_n_is_the_number_of_participants() -> None:
    t = table(
        {"acord": {"coverage": 0.9}, "library": {"coverage": 0.6}}, participants=7, replications=2
    )
    found = next(f for f in FINDINGS if f.claim == "Coverage: ACORD above RL")
    s = summarise(t, [found])[0]
    assert [st.comparison.n for st in s.studies] == [7, 7]
    assert s.pooled.n == 14


def test_validity_report_command_passes_its_options_through(tmp_path, monkeypatch, capsys) -> None:
    import acord_bench.evaluation.validity as validity
    from acord_bench.cli import main

    seen: dict = {}

    def fake(out_md, **kwargs):
        seen.update(kwargs)
        out_md.write_text(
            "# Validity\n\nMade by `acord-bench validity-report`.\n", encoding="utf-8"
        )
        return out_md

    monkeypatch.setattr(validity, "write_validity", fake)
    out = tmp_path / "validity.md"
    assert (
        main(
            [
                "validity-report",
                "--out",
                str(out),
                "--replications",
                "7",
                "--no-progress",
                "--store",
                str(tmp_path / "s"),
            ]
        )
        == 0
    )
    assert seen["progress"] is False and seen["replications"] == [7]
    assert seen["participants"] == 23 and list(seen["protocols"]) == ["paper", "open"]
    assert "--no-progress" in seen["command"]
    assert main(["validity-report", "--out", str(out), "--store", str(tmp_path / "s")]) == 0
    assert seen["progress"] is True and seen["replications"] == [100]
    assert "wrote" in capsys.readouterr().out


def test_condition_report_command_reaches_its_writer(tmp_path, monkeypatch) -> None:
    import acord_bench.evaluation.condition as condition
    from acord_bench.cli import main

    seen: dict = {}

    def fake(controller, out_md, **kwargs):
        seen.update(controller=controller, **kwargs)
        return out_md

    monkeypatch.setattr(condition, "write_condition_report", fake)
    assert (
        main(["condition-report", "--controller", "tracer", "--out", str(tmp_path / "c.md")]) == 0
    )
    assert seen["controller"] == "tracer" and "condition-report" in seen["command"]
    assert seen["scenarios"] == ["heart", "house"] and seen["users"] is None  # the defaults
    line = tmp_path / "line.toml"
    line.write_text("", encoding="utf-8")  # a path is passed on as given; the writer reads it
    out = str(tmp_path / "d.md")
    argv = ["condition-report", "--controller", "tracer", "--out", out]
    assert main([*argv, "--scenarios", f"star,{line}", "--users", "dots,steady"]) == 0
    assert seen["scenarios"] == ["star", str(line)] and seen["users"] == ["dots", "steady"]
