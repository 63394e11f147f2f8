"""Statistics shared by the reports, the evaluations and training: rank correlation with its
sign, and paired comparisons as the paper made them (mean paired difference with its 95 %
interval and a Bayesian paired t-test)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def spearman_rho(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> float:
    """Spearman's rank correlation, *signed*; NaN when either side is constant."""
    from scipy.stats import rankdata

    rx, ry = rankdata(np.asarray(x, float)), rankdata(np.asarray(y, float))
    if len(rx) < 2 or np.ptp(rx) == 0 or np.ptp(ry) == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


@dataclass(frozen=True)
class PairedComparison:
    """``a`` against ``b`` on one metric, paired over the same scenario x user x seed."""

    a: str
    b: str
    metric: str
    n: int
    mean_difference: float  # mean of a - b
    ci_low: float
    ci_high: float
    t: float
    bf10: float  # Bayes factor for a difference (JZS prior, Cauchy r = 1/sqrt(2))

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


def paired_comparison(a: str, b: str, metric: str, diffs: Sequence[float],
                      level: float = 0.95) -> PairedComparison:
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
    if sd <= 1e-12 * max(1.0, abs(mean)):  # constant differences: no test to make
        return PairedComparison(a, b, metric, n, mean, mean, mean, nan, nan)
    se = sd / np.sqrt(n)
    half = float(sps.t.ppf(0.5 + level / 2, n - 1) * se)
    t = mean / se
    from pingouin import bayesfactor_ttest

    bf = float(bayesfactor_ttest(t, n, paired=True, r=0.707))
    return PairedComparison(a, b, metric, n, mean, mean - half, mean + half, float(t), bf)
