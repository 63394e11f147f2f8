"""ACORD on unseen shapes against the tracer at the style ACORD held."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acord_bench.evaluation.unseen import compare, write_report
from acord_bench.scenarios.shapes import UNSEEN_FAMILIES, random_scenario, unseen_scenarios


def test_unseen_shapes_are_seeded_and_unlike_the_training_generator() -> None:
    shapes = unseen_scenarios(per_family=1)
    assert [s.name for s in shapes] == [f"{f}-1" for f in UNSEEN_FAMILIES]
    again = unseen_scenarios(per_family=1)
    assert all(np.array_equal(a.points_mm, b.points_mm) for a, b in zip(shapes, again, strict=True))
    # the training generator's shapes have 3-7 points (open) or 48 (closed); a star has
    # 10-14, a spiral dozens, and the zigzag turns back and forth at every point
    training = {len(random_scenario(np.random.default_rng(s)).points_mm) for s in range(50)}
    corners, _, spiral = shapes
    assert len(corners.points_mm) not in training and corners.closed
    assert len(spiral.points_mm) > 48 and not spiral.closed


def test_the_tracer_is_compared_at_the_style_acord_held(tmp_path: Path) -> None:
    shape = unseen_scenarios(per_family=1)[0]
    result = compare("paper", k_levels=[(0.5, 0.5), (0.8, 0.2)], shapes=[shape])
    assert len(result["rows"]) == 2
    for row in result["rows"]:
        assert abs(row["tracer_press_mm"] - row["press_mm"]) < 0.5
        assert abs(row["tracer_pitch_deg"] - row["pitch_deg"]) < 2.0
        assert row["difference"] == row["acord_consistency"] - row["tracer_consistency"]
    out = write_report([result], tmp_path / "unseen.md", "acord-bench unseen-report")
    text = out.read_text(encoding="utf-8")
    assert f"| {shape.name} | 2 |" in text
    assert (tmp_path / "unseen" / "paintings_paper.png").stat().st_size > 0


def test_under_open_the_gap_is_split_into_path_and_style_wobble(tmp_path: Path) -> None:
    shape = unseen_scenarios(per_family=1)[1]  # an open zigzag: short
    result = compare("open", k_levels=[(0.8, 0.2)], shapes=[shape])
    (row,) = result["rows"]
    # the replay of ACORD's own path and style repeats its painting
    assert abs(row["replay_own_consistency"] - row["acord_consistency"]) < 0.005
    assert row["path_part"] == row["replay_held_consistency"] - row["tracer_consistency"]
    assert row["wobble_part"] == row["replay_own_consistency"] - row["replay_held_consistency"]
    assert 0 < row["tracer_line_miss_mm"] < 5 and 0 < row["acord_line_miss_mm"] < 10
    text = write_report([result], tmp_path / "unseen.md", "acord-bench unseen-report").read_text(
        encoding="utf-8"
    )
    assert (
        "Where the gap comes from" in text
        and f"| {shape.name} | {row['difference']:+.3f} |" in text
    )


def test_another_policy_serves_when_given_and_must_fit_the_protocol(tmp_path: Path) -> None:
    import pytest

    from acord_bench.errors import BadArgumentError
    from acord_bench.policies.serving import shipped_policy_path

    shape = unseen_scenarios(per_family=1)[1]
    paper = shipped_policy_path("acord-paper").with_suffix(".json")
    result = compare("paper", k_levels=[(0.5, 0.5)], shapes=[shape], policy=paper)
    shipped = compare("paper", k_levels=[(0.5, 0.5)], shapes=[shape])
    assert result["rows"] == shipped["rows"]  # the shipped paper policy, named explicitly
    text = write_report([result], tmp_path / "u.md", "acord-bench unseen-report").read_text(
        encoding="utf-8"
    )
    assert f"ACORD serves `{paper}`" in text
    with pytest.raises(BadArgumentError, match="--protocol open"):
        compare("paper", shapes=[shape], policy=shipped_policy_path("acord").with_suffix(".json"))
