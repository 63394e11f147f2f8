"""The validity report's verdicts: computed from paired episodes, in the finding's direction."""

from __future__ import annotations

import numpy as np

from acord_bench.evaluation.validity import FINDINGS, findings_table
from acord_bench.sweep.store import EpisodeRow

USERS = ("steps", "wander", "hold")


def rows(scores: dict[str, dict[str, float]], noise: float = 0.01,
         seeds: int = 8) -> list[EpisodeRow]:
    """Episodes of every controller in ``scores`` on the paper's shapes: each metric its
    given mean plus seeded noise of ``noise``, the same (shape, user, seed) for all."""
    rng = np.random.default_rng(0)
    out = []
    for controller, means in scores.items():
        for shape in ("heart", "house"):
            for user in USERS:
                for seed in range(seeds):
                    values = {m: v + noise * float(rng.standard_normal())
                              for m, v in means.items()}
                    out.append(EpisodeRow(
                        key=f"{controller}/{shape}/{user}/{seed}", controller=controller,
                        scenario=shape, user=user, seed=seed, status="ok", failure=None,
                        scores=values, config={"protocol": "paper"}, versions={},
                        controller_version=None, paint_blob=None))
    return out


def verdict(table: list[str], claim: str) -> str:
    line = next(x for x in table if x.startswith(f"| {claim} |"))
    return line.split("**")[1]


def test_a_finding_in_the_papers_direction_is_reproduced_the_opposite_reversed() -> None:
    coverage = "Coverage: ACORD above RL"
    ahead = findings_table(rows({"acord": {"coverage": 0.9}, "library": {"coverage": 0.6}}))
    behind = findings_table(rows({"acord": {"coverage": 0.6}, "library": {"coverage": 0.9}}))
    assert verdict(ahead, coverage) == "reproduced"
    assert verdict(behind, coverage) == "reversed"
    # The difference is reported as the finding reads it (a - b), whatever the name order.
    assert "| +0.29" in next(x for x in ahead if x.startswith(f"| {coverage} |"))
    assert "| -0.30" in next(x for x in behind if x.startswith(f"| {coverage} |"))


def test_a_difference_lost_in_noise_is_inconclusive() -> None:
    table = findings_table(rows({"acord": {"coverage": 0.70}, "library": {"coverage": 0.70}},
                                noise=0.05))
    assert verdict(table, "Coverage: ACORD above RL") == "inconclusive"


def test_about_equal_is_reproduced_only_without_evidence_of_a_difference() -> None:
    claim = "Control: ACORD about equal to SA"
    same = findings_table(rows({"acord": {"intent_error": 0.2},
                                "shared_autonomy": {"intent_error": 0.2}}, noise=0.05))
    apart = findings_table(rows({"acord": {"intent_error": 0.1},
                                 "shared_autonomy": {"intent_error": 0.3}}))
    assert verdict(same, claim) == "reproduced"
    assert verdict(apart, claim) == "reversed"


def test_a_finding_about_one_shape_reads_only_that_shape() -> None:
    heart_only = rows({"library": {"consistency": 0.9}, "acord": {"consistency": 0.6}})
    # On the house the order is the other way round.
    for r in heart_only:
        if r.scenario == "house":
            r.scores["consistency"] = 1.5 - r.scores["consistency"]
    table = findings_table(heart_only)
    assert verdict(table, "Consistency: RL above ACORD (heart)") == "reproduced"
    assert verdict(table, "Consistency: RL above ACORD (house)") == "reversed"


def test_a_finding_without_both_controllers_is_not_run() -> None:
    table = findings_table(rows({"acord": {"coverage": 0.9}}))
    assert all("not run" in x for x in table if x.startswith("| Coverage: SA above RL |"))
    assert len([x for x in table if x.startswith("| ") and "not run" in x]) == len(FINDINGS)


def test_validity_report_command_passes_its_options_through(
        tmp_path, monkeypatch, capsys) -> None:
    import acord_bench.evaluation.validity as validity
    from acord_bench.cli import main

    seen: dict = {}

    def fake(out_md, **kwargs):
        seen.update(kwargs)
        out_md.write_text("# Validity\n\nMade by `acord-bench validity-report`.\n")
        return out_md

    monkeypatch.setattr(validity, "write_validity", fake)
    out = tmp_path / "validity.md"
    assert main(["validity-report", "--out", str(out), "--seeds", "2", "--no-progress",
                 "--store", str(tmp_path / "s.sqlite")]) == 0
    assert seen["progress"] is False and list(seen["seeds"]) == [0, 1]
    assert "--no-progress" in seen["command"]
    assert main(["validity-report", "--out", str(out), "--store",
                 str(tmp_path / "s.sqlite")]) == 0
    assert seen["progress"] is True
    assert "# Validity" in capsys.readouterr().out


def test_condition_report_command_reaches_its_writer(tmp_path, monkeypatch) -> None:
    import acord_bench.reports.condition as condition
    from acord_bench.cli import main

    seen: dict = {}

    def fake(controller, out_md, **kwargs):
        seen.update(controller=controller, **kwargs)
        return out_md

    monkeypatch.setattr(condition, "write_condition_report", fake)
    assert main(["condition-report", "--controller", "tracer", "--out",
                 str(tmp_path / "c.md")]) == 0
    assert seen["controller"] == "tracer" and "condition-report" in seen["command"]
