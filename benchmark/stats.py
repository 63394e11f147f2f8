"""Statistics shared by the reports, the evaluations and training: rank correlation with its
sign, and paired comparisons as the paper made them (mean paired difference with its 95 %
interval and a Bayesian paired t-test)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np


def spearman_rho(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> float:
    """Spearman's rank correlation (:func:`scipy.stats.spearmanr`), *signed*; NaN when either
    side is constant or has fewer than two values (where SciPy would warn), or holds a NaN."""
    from scipy.stats import spearmanr

    xs, ys = np.asarray(x, float), np.asarray(y, float)
    if len(xs) < 2 or np.ptp(xs) == 0 or np.ptp(ys) == 0:
        return float("nan")
    return float(np.asarray(spearmanr(xs, ys)[0]))


@dataclass(frozen=True)
class PairedComparison:
    """``a`` against ``b`` on one metric, paired over the same participants (or episodes)."""

    a: str
    b: str
    metric: str
    n: int
    mean_difference: float  # mean of a - b
    ci_low: float
    ci_high: float
    t: float
    bf10: float  # Bayes factor for a difference (JZS prior, Cauchy r = 1/sqrt(2))
    #: Cohen's d_z (mean / sd of the differences) with its 95 % interval
    dz: float = float("nan")
    dz_low: float = float("nan")
    dz_high: float = float("nan")

    @property
    def evidence(self) -> str:
        """The paper's reading of the Bayes factor (Jeffreys' scale)."""
        return evidence_label(self.bf10)


def evidence_label(bf10: float) -> str:
    if not np.isfinite(bf10):
        return "n/a"
    if bf10 >= 1:
        for bound, word in ((30, "very strong"), (10, "strong"), (3, "moderate")):
            if bf10 > bound:
                return f"{word} for a difference"
        return "anecdotal"
    for bound, word in ((1 / 30, "very strong"), (1 / 10, "strong"), (1 / 3, "moderate")):
        if bf10 < bound:
            return f"{word} for no difference"
    return "anecdotal"


def without_spread(d: np.ndarray) -> bool:
    """Whether finite paired differences ``d`` (two or more) are one value: their sd is
    rounding of their mean at most, so no t statistic (nor d_z) can be made of them."""
    return float(d.std(ddof=1)) <= 1e-12 * max(1.0, abs(float(d.mean())))


def paired_comparison(
    a: str, b: str, metric: str, diffs: Sequence[float], level: float = 0.95
) -> PairedComparison:
    """Mean paired difference with its t interval and the Bayesian paired t-test's BF10
    (the paper's test; ``pingouin.bayesfactor_ttest``, r = 0.707)."""
    from scipy import stats as sps

    d = np.asarray([x for x in diffs if np.isfinite(x)], dtype=float)
    n = len(d)
    nan = float("nan")
    if n < 2:
        mean = float(d.mean()) if n else nan
        return PairedComparison(a, b, metric, n, mean, nan, nan, nan, nan)
    mean, sd = float(d.mean()), float(d.std(ddof=1))
    if without_spread(d):  # constant differences: no test to make
        return PairedComparison(a, b, metric, n, mean, mean, mean, nan, nan)
    se = sd / np.sqrt(n)
    half = float(sps.t.ppf(0.5 + level / 2, n - 1) * se)
    t = mean / se
    from pingouin import bayesfactor_ttest

    bf = float(bayesfactor_ttest(t, n, paired=True, r=0.707))
    e = effect_size(d)
    return PairedComparison(
        a, b, metric, n, mean, mean - half, mean + half, float(t), bf, e.dz, e.low, e.high
    )


def paired_bf10(t: float, n: int) -> float:
    """The Bayesian paired t-test's BF10 for ``t`` over ``n`` pairs (JZS, r = 0.707)."""
    from pingouin import bayesfactor_ttest

    return float(bayesfactor_ttest(float(t), int(n), paired=True, r=0.707))


def _root(f: Callable[[float], float], lo: float, hi: float, xtol: float) -> float:
    """The root of ``f`` in ``[lo, hi]`` by Brent's method (SciPy's ``brentq``, whose return
    is not annotated: a float, or a tuple with ``full_output``, which is not asked for)."""
    from scipy.optimize import brentq

    root = brentq(f, lo, hi, xtol=xtol)
    assert isinstance(root, float)
    return float(root)


def bf_threshold_t(n: int, bf: float = 3.0) -> float:
    """The ``|t|`` at which the paired test's BF10 over ``n`` pairs reaches ``bf`` (BF10
    rises with ``|t|`` at a fixed ``n``, so a study "reaches BF > bf" exactly when its
    ``|t|`` is above this)."""
    if n < 2:
        return float("inf")
    target = math.log(bf)

    def gap(t: float) -> float:
        return math.log(max(paired_bf10(t, n), 1e-300)) - target

    hi = 2.0
    while gap(hi) < 0:
        hi *= 2.0
        if hi > 1e4:
            return float("inf")
    if gap(0.0) >= 0:
        return 0.0
    return _root(gap, 0.0, hi, 1e-6)


def implied_dz(bf10: float, n: int) -> float:
    """The effect size d_z = t / sqrt(n) at which a paired test over ``n`` pairs gives
    ``bf10`` (what a published BF implies about the effect behind it)."""
    return bf_threshold_t(n, bf10) / math.sqrt(n)


@dataclass(frozen=True)
class EffectSize:
    """Cohen's d_z of paired differences (mean / sd), with its confidence interval."""

    dz: float
    low: float
    high: float
    n: int

    def fmt(self) -> str:
        if not math.isfinite(self.dz):
            return "n/a"
        return f"{self.dz:+.2f} [{self.low:+.2f}, {self.high:+.2f}]"


def effect_size(diffs: Sequence[float] | np.ndarray, level: float = 0.95) -> EffectSize:
    """d_z of paired differences with the exact interval from the noncentral t distribution
    (the t = d_z sqrt(n) statistic is noncentral t with n - 1 degrees of freedom and
    noncentrality delta sqrt(n); the interval inverts it: Cumming & Finch 2001, "A primer on
    the understanding, use, and calculation of confidence intervals that are based on central
    and noncentral distributions", Educ. Psychol. Meas. 61(4))."""
    # scipy.special's nctdtr is the function scipy.stats.nct.cdf evaluates (the same bits),
    # without the distribution machinery's argument checks: 30x cheaper per call, and a
    # simulated study's analysis solves two roots per finding and study
    from scipy.special import nctdtr

    d = np.asarray([x for x in diffs if np.isfinite(x)], dtype=float)
    n = len(d)
    nan = float("nan")
    if n < 3:
        return EffectSize(nan, nan, nan, n)
    if without_spread(d):
        return EffectSize(nan, nan, nan, n)
    sd = float(d.std(ddof=1))
    dz = float(d.mean()) / sd
    t, df, root = dz * math.sqrt(n), n - 1, math.sqrt(n)
    tail = (1.0 - level) / 2.0

    def solve(p: float) -> float:
        # the noncentrality at which P(T <= t) = p; the cdf falls as nc rises
        def f(nc: float) -> float:
            return float(nctdtr(df, nc, t)) - p

        lo, hi = t - 10.0 - abs(t), t + 10.0 + abs(t)
        return _root(f, lo, hi, 1e-8) / root

    try:
        return EffectSize(dz, solve(1.0 - tail), solve(tail), n)
    except ValueError:
        # far out in the tails (|t| in the tens) SciPy's noncentral t gives NaN; there the
        # large-sample normal interval (Hedges & Olkin 1985) is as good as exact
        from scipy.stats import norm

        half = float(norm.ppf(1.0 - tail)) * math.sqrt(1.0 / n + dz * dz / (2.0 * n))
        return EffectSize(dz, dz - half, dz + half, n)
