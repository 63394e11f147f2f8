"""The study's statistics: the JZS ANOVA Bayes factor against pingouin's JZS t-test where
the two are the same test, the repeated-measures one against the paired t-test, and the
Bayesian signed-rank test's properties (seeded, symmetric, growing with the effect, close to
the Bayesian paired t-test on normal data)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy import stats

from acord_bench.errors import BadArgumentError
from acord_bench.human.study_stats import (
    oneway_anova_bf,
    ranking_differences,
    rm_anova_bf,
    signed_rank_bf,
)


def _statistic(result: Any) -> float:
    """A scipy t-test's t (scipy builds its result's class at run time, so a type checker
    cannot see its fields)."""
    return float(result.statistic)


def _jzs_t(t: float, nx: int, ny: int | None = None, *, paired: bool = False) -> float:
    from pingouin import bayesfactor_ttest

    return float(bayesfactor_ttest(t, nx, ny, paired=paired, r=math.sqrt(2) / 2))


@pytest.mark.parametrize(("effect", "n"), [(0.0, 12), (0.4, 20), (0.9, 20), (1.5, 15)])
def test_two_groups_anova_is_the_jzs_t_test(effect: float, n: int) -> None:
    """Rouder et al. (2012): a one-way design of two groups with r = 1/2 is the two-sample
    JZS t-test with r = sqrt(2)/2 (pingouin computes that one by its own integral)."""
    rng = np.random.default_rng(int(effect * 10) + n)
    x, y = rng.normal(0, 1, n), rng.normal(effect, 1, n)
    t = _statistic(stats.ttest_ind(x, y))
    assert oneway_anova_bf([x, y]) == pytest.approx(_jzs_t(t, n, n), rel=2e-3)


@pytest.mark.parametrize("effect", [0.0, 0.5, 1.0])
def test_a_two_condition_rm_anova_is_near_the_paired_t_test(effect: float) -> None:
    """Two conditions within participants, the fixed effect's scale matched to the paired
    test's (r = 1/sqrt(2) on the condition effect is r = sqrt(2)/2 on the paired
    difference): the random-participant model and the test on differences agree closely."""
    rng = np.random.default_rng(7 + int(10 * effect))
    person = rng.normal(0, 1.0, (25, 1))
    table = 3 + person + rng.normal(0, 0.7, (25, 2)) + np.array([0.0, effect * 0.7])
    d = table[:, 1] - table[:, 0]
    t = _statistic(stats.ttest_1samp(d, 0))
    bf = rm_anova_bf(table, r_fixed=1 / math.sqrt(2)).bf10
    assert math.log(bf) == pytest.approx(math.log(_jzs_t(t, 25, paired=True)), abs=0.25)


def test_rm_anova_grows_with_the_effect_and_ignores_person_offsets() -> None:
    rng = np.random.default_rng(3)
    noise = rng.normal(0, 0.8, (23, 3))
    person = rng.normal(0, 1.0, (23, 1))
    bfs = [
        rm_anova_bf(3 + person + noise + np.array([0, e, -e])).bf10 for e in (0.0, 0.2, 0.4, 0.8)
    ]
    assert bfs == sorted(bfs) and bfs[0] < 1 < bfs[-1]
    assert bfs[-1] > 1000
    # larger differences between persons barely move it: they are the random effect
    shifted = rm_anova_bf(3 + 5 * person + noise + np.array([0, 0.4, -0.4])).bf10
    assert shifted == pytest.approx(bfs[2], rel=0.1)
    # a row with a missing answer is left out; the result names the rest
    table = 3 + person + noise
    table[0, 1] = np.nan
    res = rm_anova_bf(table, ("a", "b", "c"))
    assert res.n == 22 and res.conditions == ("a", "b", "c")
    # no variation within persons: nothing to tell
    assert rm_anova_bf(np.repeat(person, 3, axis=1)).bf10 == 1.0
    with pytest.raises(BadArgumentError, match="at least 2 conditions"):
        rm_anova_bf(np.ones((5, 1)))


def test_the_signed_rank_test_is_seeded_and_symmetric() -> None:
    d = np.random.default_rng(1).normal(0.6, 1, 23)
    a = signed_rank_bf(d, seed=4, samples=400)
    assert a == signed_rank_bf(d, seed=4, samples=400)  # the same seed, the same result
    flipped = signed_rank_bf(-d, seed=4, samples=400)
    assert math.log(flipped.bf10) == pytest.approx(math.log(a.bf10), abs=0.15)
    assert flipped.delta_median == pytest.approx(-a.delta_median, abs=0.05)
    assert a.rhat < 1.05
    # x - y is the same test as the differences
    y = np.random.default_rng(2).normal(0, 1, 23)
    assert signed_rank_bf(d + y, y, seed=4, samples=400) == a
    # only the signs and the order of the sizes count
    squashed = np.sign(d) * np.abs(d) ** 3
    assert signed_rank_bf(squashed, seed=4, samples=400) == a


def test_the_signed_rank_test_grows_with_the_effect() -> None:
    rng = np.random.default_rng(5)
    base = rng.normal(0, 1, 23)
    bfs = [signed_rank_bf(base + shift, seed=0, samples=600).bf10 for shift in (0.0, 0.4, 0.8, 1.4)]
    assert bfs == sorted(bfs)
    assert bfs[0] < 1 < 3 < bfs[2] and bfs[-1] > 1000


def test_the_signed_rank_test_agrees_with_the_bayesian_t_test_on_normal_data() -> None:
    """On normal data the rank-based BF and the JZS paired t-test's are close where the
    evidence is not overwhelming (van Doorn et al. 2020, their simulations: signs and ranks
    hold less than the values, so far out the rank test's BF stays lower): measured here on
    8 data sets, within a factor of 2 (mean log difference near 0) while the t-test's BF is
    below 30, and both above 30 past that."""
    rng = np.random.default_rng(11)
    diffs = []
    for i in range(8):
        d = rng.normal(0.1 * i, 1, 23)
        t = _statistic(stats.ttest_1samp(d, 0))
        rank, jzs = signed_rank_bf(d, seed=i, samples=500).bf10, _jzs_t(t, 23, paired=True)
        if jzs < 30:
            diffs.append(math.log(rank) - math.log(jzs))
        else:
            assert 30 < rank < jzs
    assert len(diffs) >= 6
    assert all(abs(x) < math.log(2) for x in diffs), diffs
    assert abs(float(np.mean(diffs))) < 0.15, diffs


def test_rankings_are_encoded_as_the_paper_did() -> None:
    rankings = [
        {"a": 1, "b": 2, "c": 3},
        {"a": 2, "b": 1, "c": 3},
        {"a": 1, "b": 1, "c": 3},
        {"b": 1, "c": 2},
    ]
    assert ranking_differences(rankings, "a", "b") == [1, -1, 0]  # the last ranks no 'a'
    assert ranking_differences(rankings, "b", "a") == [-1, 1, 0]
    assert ranking_differences(rankings, "a", "c") == [1, 1, 1]


def test_a_clear_preference_is_evidence_and_a_split_is_not() -> None:
    """23 people as in the paper: 16 rank one condition first, 4 tie, 3 the other is strong
    evidence; 8 / 7 / 8 is none either way."""
    clear = signed_rank_bf([1] * 16 + [0] * 4 + [-1] * 3, seed=0)
    split = signed_rank_bf([1] * 8 + [0] * 7 + [-1] * 8, seed=0)
    assert clear.bf10 > 10 and "strong" in clear.evidence
    assert split.bf10 < 1 and split.delta_low < 0 < split.delta_high


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (([1.0],), "at least 2 pairs"),
        (([1.0, math.nan, 2.0],), "finite"),
        (([1.0, 2.0], [1.0]), "as long"),
    ],
)
def test_the_signed_rank_test_refuses_what_it_cannot_test(args: tuple, words: str) -> None:
    with pytest.raises(BadArgumentError, match=words):
        signed_rank_bf(*args)
    with pytest.raises(BadArgumentError, match="r must be above 0"):
        signed_rank_bf([1.0, 2.0, 3.0], r=0.0)


def test_the_rm_anova_integral_matches_the_general_formula_by_quadrature() -> None:
    """Rouder et al. (2012)'s g-prior Bayes factor from the full design matrices (the
    condition in orthonormal sum-to-zero coding, the participants as indicators), its two g's
    integrated by scipy's adaptive quadrature: the same number as the balanced-design
    shortcut on its grid."""
    from scipy import integrate

    rng = np.random.default_rng(2)
    n_s, a = 6, 3
    y = 3 + rng.normal(0, 1, (n_s, 1)) + rng.normal(0, 0.7, (n_s, a)) + np.array([0.0, 0.6, -0.3])
    cond = np.tile(np.arange(a), n_s)
    subj = np.repeat(np.arange(n_s), a)
    yy = y.reshape(-1) - y.mean()
    w, v = np.linalg.eigh(np.eye(a) - np.ones((a, a)) / a)
    q = v[:, w > 0.5]  # a x (a-1), orthonormal, orthogonal to the constant
    xc = q[cond]
    xs = np.eye(n_s)[subj]
    n = yy.size

    def log_bf(x: np.ndarray, gdiag: np.ndarray) -> float:
        x = x - x.mean(axis=0)
        xtx = x.T @ x
        inner = xtx + np.diag(1 / gdiag)
        fit = yy @ x @ np.linalg.solve(inner, x.T @ yy)
        _, logdet = np.linalg.slogdet(np.eye(len(gdiag)) + np.diag(gdiag) @ xtx)
        return -0.5 * logdet - 0.5 * (n - 1) * math.log(1 - fit / (yy @ yy))

    def log_prior(u: float, r: float) -> float:
        b = r * r / 2
        return 0.5 * math.log(b / math.pi) - u / 2 - b * math.exp(-u)

    full_x = np.hstack([xc, xs])

    def full(us: float, uc: float) -> float:
        g = np.r_[np.full(a - 1, math.exp(uc)), np.full(n_s, math.exp(us))]
        return math.exp(log_bf(full_x, g) + log_prior(uc, 0.5) + log_prior(us, 1.0))

    def null(us: float) -> float:
        return math.exp(log_bf(xs, np.full(n_s, math.exp(us))) + log_prior(us, 1.0))

    num = integrate.dblquad(full, -15, 25, -15, 25, epsrel=1e-7)[0]
    den = integrate.quad(null, -15, 25, epsrel=1e-9, limit=200)[0]
    assert rm_anova_bf(y).bf10 == pytest.approx(num / den, rel=1e-4)
