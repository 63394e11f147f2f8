"""The comparable effort and path-quality metrics, and the paired statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from acord_bench.metrics import COMPARED, METRICS, SHOWN, input_scores, path_scores
from acord_bench.stats import evidence_label, paired_comparison


def test_every_metric_is_described_and_raw_effort_is_not_ranked() -> None:
    names = [m.name for m in METRICS]
    assert len(names) == len(set(names))
    assert all(m.description and m.unit for m in METRICS)
    assert "effort" in names and "effort" not in {m.name for m in SHOWN}
    assert {"input_activity", "corrections"} <= {m.name for m in COMPARED}


def test_menu_pick_is_one_correction_and_no_activity() -> None:
    assert input_scores(None, "menu") == {"input_activity": 0.0, "corrections": 1.0}
    assert input_scores(None, "none") == {"input_activity": 0.0, "corrections": 0.0}


def test_joystick_activity_counts_deflected_steps_and_distinct_movements() -> None:
    u = np.zeros((10, 2))
    u[2:4, 0] = 0.5  # one movement
    u[6:9, 1] = -0.3  # another
    u[5, 0] = 0.01  # inside the rest band: not a movement
    s = input_scores(u, "joystick")
    assert s["input_activity"] == pytest.approx(0.5) and s["corrections"] == 2


def test_slider_activity_counts_moving_steps() -> None:
    k = np.full((8, 2), 0.5)
    k[3:, 0] = [0.55, 0.6, 0.6, 0.6, 0.6]  # moves on steps 3 and 4, then rests
    s = input_scores(k, "sliders")
    assert s["input_activity"] == pytest.approx(2 / 8) and s["corrections"] == 1


def test_path_ratio_and_chatter() -> None:
    waypoints = np.array([[0.0, 0.0], [0.1, 0.0]])
    x = np.linspace(0.0, 0.1, 41)
    straight = {"tip_x": x, "tip_y": np.zeros_like(x), "waypoint_index": np.ones(41)}
    s = path_scores(straight, waypoints, 0.05)
    assert s["path_ratio"] == pytest.approx(1.0) and s["chatter"] == 0.0
    zig = dict(straight, tip_y=0.002 * (-1.0) ** np.arange(41))
    z = path_scores(zig, waypoints, 0.05)
    assert z["path_ratio"] > 1.5 and z["chatter"] > 15  # a flip every step, 20 steps/s


def test_paired_comparison_matches_the_jzs_bayes_factor() -> None:
    rng = np.random.default_rng(0)
    diffs = 1.0 + rng.standard_normal(30)
    c = paired_comparison("a", "b", "coverage", diffs.tolist())
    assert c.n == 30 and c.ci_low < c.mean_difference < c.ci_high
    from pingouin import bayesfactor_ttest

    t = diffs.mean() / (diffs.std(ddof=1) / math.sqrt(30))
    assert c.bf10 == pytest.approx(float(bayesfactor_ttest(t, 30, paired=True, r=0.707)))
    assert c.bf10 > 10 and "for a difference" in c.evidence
    same = paired_comparison("a", "b", "coverage", (rng.standard_normal(40) * 0.01).tolist())
    assert same.bf10 < 1
    assert evidence_label(0.02) == "very strong for no difference"
    assert math.isnan(paired_comparison("a", "b", "x", [0.1, 0.1, 0.1]).bf10)


# ---- Spearman's rho (scipy.stats.spearmanr behind acord_bench.stats.spearman_rho) ----------


def test_spearman_rho_with_ties_is_pearson_of_average_ranks() -> None:
    from acord_bench.stats import spearman_rho

    # ranks x 1..5, y 1, 2, 3.5, 5, 3.5: cov 8, variances 10 and 9.5
    assert spearman_rho([1, 2, 3, 4, 5], [5, 6, 7, 8, 7]) == pytest.approx(8 / math.sqrt(95))
    assert spearman_rho([1, 2, 3, 4, 5], [5, 6, 7, 8, 7]) > 0  # signed
    assert spearman_rho([1, 2, 3, 4, 5], [7, 8, 7, 6, 5]) < 0


def test_spearman_rho_is_nan_without_a_ranking_and_never_warns() -> None:
    import warnings

    from acord_bench.stats import spearman_rho

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SciPy warns on constant input; we answer NaN
        assert math.isnan(spearman_rho([1.0, 2.0, 3.0], [0.5, 0.5, 0.5]))
        assert math.isnan(spearman_rho([2.0, 2.0], [1.0, 3.0]))
        assert math.isnan(spearman_rho([1.0], [2.0]))
        assert math.isnan(spearman_rho([], []))
        assert math.isnan(spearman_rho([1.0, math.nan, 3.0], [1.0, 2.0, 3.0]))


@given(st.lists(st.integers(-1000, 1000), min_size=2, max_size=30, unique=True))
def test_spearman_rho_reads_only_the_order(xs: list[int]) -> None:
    from acord_bench.stats import spearman_rho

    x = np.asarray(xs, dtype=float)
    assert spearman_rho(x, np.exp(x / 1000)) == pytest.approx(1.0)  # any increasing map
    assert spearman_rho(x, -(x**3)) == pytest.approx(-1.0)  # any decreasing one
    y = np.random.default_rng(len(xs)).permutation(x)
    assert spearman_rho(x, y) == pytest.approx(spearman_rho(y, x))
    assert spearman_rho(x, y) == pytest.approx(spearman_rho(np.arctan(x), 2 * y + 1))
