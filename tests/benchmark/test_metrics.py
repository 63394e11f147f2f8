"""The comparable effort and path-quality metrics, and the paired statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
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


def test_differences_that_are_one_value_up_to_rounding_are_no_test_everywhere() -> None:
    # 0.1 + 0.2 and 0.3 differ in the last bit: a study whose participants all differ by
    # "the same" amount must be no test in the comparison, the effect size and a study's
    # power search alike (one rule, stats.without_spread), never a t of 10^15
    from acord_bench.stats import effect_size, without_spread

    for diffs in ([0.3, 0.1 + 0.2, 0.3], [0.0, 0.0, 0.0], [-2.0, -2.0, -2.0, -2.0]):
        assert without_spread(np.asarray(diffs))
        c = paired_comparison("a", "b", "x", diffs)
        assert math.isnan(c.t) and math.isnan(c.bf10) and math.isnan(c.dz)
        assert c.ci_low == c.mean_difference == c.ci_high
        assert math.isnan(effect_size(diffs).dz)
    spread = [0.1, 0.2, 0.4]
    assert not without_spread(np.asarray(spread))
    c = paired_comparison("a", "b", "x", spread)
    assert math.isfinite(c.t) and math.isfinite(c.bf10) and c.dz == effect_size(spread).dz
    two = paired_comparison("a", "b", "x", [0.1, 0.3])  # n = 2: a test, no d_z interval
    assert math.isfinite(two.bf10) and math.isnan(two.dz)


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


# ---- the effort and path scores, held to the code before issue 38's episode work ----------


def _reference_input_scores(inputs: np.ndarray | None, input_kind: str) -> dict[str, float]:
    """``metrics.input_scores`` as it was (numpy's any, diff and mean)."""
    if input_kind == "menu":
        return {"input_activity": 0.0, "corrections": 1.0}
    if inputs is None or len(inputs) == 0 or input_kind == "none":
        return {"input_activity": 0.0, "corrections": 0.0}
    u = np.asarray(inputs, dtype=float)
    if input_kind == "joystick":
        moving = np.any(np.abs(u) > 0.05, axis=1)
    else:
        step = np.abs(np.diff(u, axis=0, prepend=u[:1]))
        moving = np.any(step > 1e-4, axis=1)
    starts = int(np.count_nonzero(moving[1:] & ~moving[:-1]) + (1 if moving[0] else 0))
    return {"input_activity": float(moving.mean()), "corrections": float(starts)}


def _reference_path_scores(
    trace: dict[str, np.ndarray], waypoints: np.ndarray, control_dt: float
) -> dict[str, float]:
    """``metrics.path_scores`` as it was (the tangents made again for every step)."""
    xy = np.stack([trace["tip_x"], trace["tip_y"]], axis=1)
    shape_length = float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())
    moves = np.diff(xy, axis=0)
    path_ratio = (
        float(np.linalg.norm(moves, axis=1).sum() / shape_length) if shape_length > 0 else math.nan
    )
    idx = np.clip(trace["waypoint_index"][1:].astype(int), 1, len(waypoints) - 1)
    tangent = waypoints[idx] - waypoints[idx - 1]
    norm = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = np.divide(tangent, norm, out=np.zeros_like(tangent), where=norm > 0)
    lateral = (moves[:, 0] * -tangent[:, 1] + moves[:, 1] * tangent[:, 0]) / control_dt
    signs = np.sign(lateral[np.abs(lateral) > 0.002])
    flips = int(np.count_nonzero(signs[1:] != signs[:-1]))
    duration = len(xy) * control_dt
    return {"path_ratio": path_ratio, "chatter": flips / duration if duration > 0 else 0.0}


def _bits(scores: dict[str, float]) -> dict[str, bytes]:
    return {k: np.float64(v).tobytes() for k, v in scores.items()}


@settings(max_examples=150, deadline=None)
@given(
    steps=st.integers(1, 40),
    columns=st.integers(1, 3),
    kind=st.sampled_from(["joystick", "sliders"]),
    seed=st.integers(0, 2**32 - 1),
    rest=st.floats(0.0, 1.0),
)
def test_input_scores_are_those_of_numpys_any_diff_and_mean(
    steps: int, columns: int, kind: str, seed: int, rest: float
) -> None:
    """The share of moving steps and the movements counted a column at a time are numpy's
    ``any``, ``diff`` and ``mean`` of them to the bit (held steps, tiny moves, NaN)."""
    rng = np.random.default_rng(seed)
    u = np.round(rng.normal(0.0, 0.1, (steps, columns)), 2)
    u[rng.random((steps, columns)) < rest] = 0.5  # held still
    if steps > 3:
        u[rng.integers(steps), 0] = math.nan
    assert _bits(input_scores(u, kind)) == _bits(_reference_input_scores(u, kind))


@settings(max_examples=150, deadline=None)
@given(
    steps=st.integers(1, 40),
    n_waypoints=st.integers(1, 9),
    repeat=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
    dt=st.sampled_from([0.05, 0.02, 0.1]),
    kind=st.sampled_from([np.float64, np.float32]),
)
def test_path_scores_are_those_of_the_tangents_made_every_step(
    steps: int, n_waypoints: int, repeat: bool, seed: int, dt: float, kind: type
) -> None:
    """The path ratio and the chatter from a shape's tangents made once are those of the
    tangents made again at every step, to the bit: repeated waypoints (a zero tangent),
    indices past either end, one waypoint, float32 waypoints."""
    rng = np.random.default_rng(seed)
    waypoints = rng.normal(0.0, 0.05, (n_waypoints, 2)).astype(kind)
    if repeat and n_waypoints > 1:
        waypoints[1] = waypoints[0]
    trace = {
        "tip_x": np.cumsum(rng.normal(0.0, 0.003, steps)),
        "tip_y": np.cumsum(rng.normal(0.0, 0.003, steps)),
        "waypoint_index": rng.integers(-1, n_waypoints + 2, steps),
    }
    assert _bits(path_scores(trace, waypoints, dt)) == _bits(
        _reference_path_scores(trace, waypoints, dt)
    )


def test_a_shapes_kept_geometry_follows_its_waypoints() -> None:
    """The length and tangents kept per shape are keyed on the waypoints themselves: the
    same array edited in place scores as its new points, and no more than the bound are
    kept."""
    from acord_bench import metrics

    waypoints = np.array([[0.0, 0.0], [0.1, 0.0]])
    x = np.linspace(0.0, 0.1, 11)
    trace = {"tip_x": x, "tip_y": np.zeros_like(x), "waypoint_index": np.ones(11)}
    assert path_scores(trace, waypoints, 0.05)["path_ratio"] == pytest.approx(1.0)
    waypoints[1] = [0.2, 0.0]  # the same array, a shape twice as long
    assert path_scores(trace, waypoints, 0.05)["path_ratio"] == pytest.approx(0.5)
    for k in range(2 * metrics._GEOMETRY_KEPT):
        path_scores(trace, np.array([[0.0, 0.0], [0.1 + k, 0.0]]), 0.05)
    assert len(metrics._GEOMETRY) <= metrics._GEOMETRY_KEPT
    length, tangents = metrics._waypoint_geometry(waypoints)
    with pytest.raises(ValueError, match="read-only"):
        tangents[1, 0] = 0.0
