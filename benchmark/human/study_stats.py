"""The statistics of the paper's study: a Bayesian Wilcoxon signed-rank test for the
rankings and a Bayesian repeated-measures ANOVA for the questionnaire's scales.

**Rankings** (the paper: "we encoded responses as pairwise comparisons between two of the
three conditions ... 1 if the 'left' condition was preferred, -1 if the 'right' condition
was preferred, and 0 if the participant ranked the two conditions equally ... a Bayesian
Wilcoxon Signed Ranked test with a Cauchy prior distribution with r = 1/sqrt(2)").
:func:`ranking_differences` does the encoding; :func:`signed_rank_bf` is the test of van
Doorn, Ly, Marsman and Wagenmakers (2020), "Bayesian rank-based hypothesis testing for the
rank sum test, the signed rank test, and Spearman's rho", Journal of Applied Statistics
47(16), 2984-3006, the one JASP runs. No well-kept Python package has it (pingouin 0.5-0.7
has Bayes factors for the t-test, a binomial and Pearson's r only), so it is implemented here
from the paper: the differences' signs and the ranks of their sizes are the data; latent
normal values ``z_i ~ N(delta, 1)`` are drawn (data augmentation) under the constraint that
their signs and the order of their sizes are the observed ones, with ``delta ~ Cauchy(0, r)``
(as ``delta | g ~ N(0, g)``, ``g ~ InvGamma(1/2, r^2/2)``); a Gibbs sampler alternates the
latent values (truncated normals; a zero difference takes its sign at random, in proportion
to each sign's probability), a joint rescaling of all of them (which keeps their signs and
order: without it delta and the latent values creep together and the BF's Monte Carlo error
is some 20 % at BF ~ 7; with it about 3 %), ``delta`` and ``g``. BF10 is the Savage-Dickey
ratio of the prior's density at ``delta = 0`` to the posterior's, the posterior's density
averaged over the draws of its normal full conditional (a Rao-Blackwell estimate, steadier than the
kernel-density estimate of the draws JASP uses). Seeded, so the same data give the same BF.
Two details differ from JASP's R code (rankBasedCommonFunctions.R) on purpose, both as the
paper's model has them: a size is drawn with mean ``sign * delta`` (JASP uses
``|delta|`` for every sign), and one Gibbs update of (delta, g) per sweep (JASP runs ten
inner updates of a fresh chain per sweep); the rescaling move is ours.

**Likert items** (the paper: "a Bayesian Repeated Measures ANOVA"): :func:`rm_anova_bf` is
the default JZS Bayes factor of Rouder, Morey, Speckman and Province (2012), "Default Bayes
factors for ANOVA designs", Journal of Mathematical Psychology 56, 356-374, the one
BayesFactor's ``anovaBF`` and JASP compute: the condition's effects (sum-to-zero,
orthonormal coding) with a g-prior of scale ``r_fixed`` (default 1/2, "medium"), the
participants as a random effect of scale ``r_random`` (default 1), Jeffreys priors on the
grand mean and the variance; BF10 = p(data | condition + participant) / p(data |
participant). In a complete within-subject design (every participant answers after every
condition) the two effects are orthogonal, so the g-integrals reduce to sums of squares and
are done by numerical quadrature (no Monte Carlo error), rather than BayesFactor's
importance sampling. We chose it over the BIC approximation (Wagenmakers 2007; Masson 2011)
because it is the test the paper's tool (JASP) runs, with its default priors, where the BIC
approximation's unit-information prior is a different, wider one.

Interpretation (the paper, after van Doorn et al. 2021): BF10 from 3 to 10 moderate, 10 to
30 strong, 30 and above very strong evidence for a difference
(:func:`acord_bench.stats.evidence_label`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from acord_bench.errors import BadArgumentError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

#: The paper's Cauchy prior scale for the signed-rank test (and JASP's default).
WILCOXON_R = 1 / math.sqrt(2)
#: BayesFactor's and JASP's default prior scales for a fixed and a random effect.
ANOVA_R_FIXED = 0.5
ANOVA_R_RANDOM = 1.0


# ---- the rankings' encoding -----------------------------------------------------------------


def ranking_differences(rankings: Sequence[Mapping[str, int]], left: str, right: str) -> list[int]:
    """The paper's encoding of ``left`` against ``right``, one value per participant's
    ranking (``{condition: rank}``, 1 best): 1 where ``left`` was ranked better, -1 where
    ``right`` was, 0 where they share a rank. A ranking without both is left out."""
    out = []
    for ranks in rankings:
        if left in ranks and right in ranks:
            a, b = ranks[left], ranks[right]
            out.append(1 if a < b else -1 if a > b else 0)
    return out


# ---- the Bayesian signed-rank test ------------------------------------------------------------


@dataclass(frozen=True)
class SignedRankResult:
    """A Bayesian signed-rank test's outcome."""

    n: int
    #: BF10 for delta != 0 (two-sided)
    bf10: float
    #: the posterior median of delta (the latent effect size) and its 95 % interval
    delta_median: float
    delta_low: float
    delta_high: float
    #: Gelman-Rubin R-hat of delta over the chains (near 1: the chains agree)
    rhat: float
    r: float
    seed: int

    @property
    def evidence(self) -> str:
        from acord_bench.stats import evidence_label

        return evidence_label(self.bf10)


def _check_values(x: Sequence[float] | np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float).reshape(-1)
    if not np.all(np.isfinite(arr)):
        raise BadArgumentError(f"{what} must be finite numbers; drop the missing ones first")
    return arr


def signed_rank_bf(
    x: Sequence[float] | np.ndarray,
    y: Sequence[float] | np.ndarray | None = None,
    *,
    r: float = WILCOXON_R,
    samples: int = 1000,
    burn: int = 100,
    chains: int = 4,
    seed: int = 0,
) -> SignedRankResult:
    """The Bayesian Wilcoxon signed-rank test of van Doorn et al. (2020) on the differences
    ``x - y`` (or on ``x``): BF10 for a latent effect delta != 0 under delta ~ Cauchy(0, r).
    ``samples`` kept draws per chain after ``burn``; seeded (see the module's notes)."""
    d = _check_values(x, "x")
    if y is not None:
        yy = _check_values(y, "y")
        if yy.shape != d.shape:
            raise BadArgumentError(
                f"x and y are paired: they must be as long, got {d.size} and {yy.size}"
            )
        d = d - yy
    n = d.size
    if n < 2:
        raise BadArgumentError(f"a signed-rank test needs at least 2 pairs, got {n}")
    if not (math.isfinite(r) and r > 0):
        raise BadArgumentError(f"the prior scale r must be above 0, got {r!r}")
    if samples < 10 or burn < 0 or chains < 2:
        raise BadArgumentError("give samples >= 10, burn >= 0 and chains >= 2")
    from scipy.special import ndtr

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5752]))
    sign = np.sign(d)
    # group the observations by the size of their difference (ties share a group; a zero
    # difference is the smallest size), groups in increasing size
    sizes, group = np.unique(np.abs(d), return_inverse=True)
    k = sizes.size
    order = np.argsort(group, kind="stable")
    g_sorted = group[order]
    starts = np.flatnonzero(np.r_[True, g_sorted[1:] != g_sorted[:-1]])
    parity = [np.flatnonzero(group % 2 == p) for p in (0, 1)]
    zero = sign == 0

    # start: sizes in the observed order, delta 0, g 1
    a = np.sort(np.abs(rng.standard_normal((chains, n))), axis=1)
    ranks = np.argsort(np.argsort(np.abs(d) + 1e-12 * np.arange(n), kind="stable"))
    a = np.take_along_axis(a, np.broadcast_to(ranks, (chains, n)), axis=1)
    delta = np.zeros(chains)
    g = np.ones(chains)
    s = np.where(zero, 1.0, sign)[None, :].repeat(chains, axis=0)
    kept_delta = np.empty((chains, samples))
    log_dens = np.empty((chains, samples))

    for t in range(burn + samples):
        for idx in parity:
            if idx.size == 0:
                continue
            srt = a[:, order]
            gmax = np.maximum.reduceat(srt, starts, axis=1)  # (chains, k)
            gmin = np.minimum.reduceat(srt, starts, axis=1)
            gi = group[idx]
            lower = np.where(gi > 0, gmax[:, np.maximum(gi - 1, 0)], 0.0)
            upper = np.where(gi < k - 1, gmin[:, np.minimum(gi + 1, k - 1)], np.inf)
            sg = s[:, idx]
            zi = zero[idx]
            if zi.any():  # a zero difference's sign, in proportion to each sign's mass
                dl = delta[:, None]
                mass_pos = ndtr(upper - dl) - ndtr(lower - dl)
                mass_neg = ndtr(upper + dl) - ndtr(lower + dl)
                p_pos = mass_pos / np.maximum(mass_pos + mass_neg, 1e-300)
                drawn = np.where(rng.random(p_pos.shape) < p_pos, 1.0, -1.0)
                sg = np.where(zi[None, :], drawn, sg)
                s[:, idx] = sg
            mean = sg * delta[:, None]
            a[:, idx] = mean + _truncated_normal(lower - mean, upper - mean, rng)
        # a joint rescaling of every size keeps their signs and order, so it is a move the
        # constraint allows (Liu and Sabatti 2000): a Metropolis step on log c, target
        # c^n * prod N(c z_i; delta, 1), so that delta and the sizes need not creep together
        z = s * a
        step = rng.standard_normal(chains) / math.sqrt(n)
        c = np.exp(step)
        zz, zsum = (z * z).sum(axis=1), z.sum(axis=1)
        log_ratio = n * step - 0.5 * ((c * c - 1.0) * zz - 2.0 * (c - 1.0) * delta * zsum)
        take = np.log(rng.random(chains)) < log_ratio
        a = np.where(take[:, None], a * c[:, None], a)
        z = s * a
        precision = n + 1.0 / g
        m = z.sum(axis=1) / precision
        v = 1.0 / precision
        if t >= burn:
            log_dens[:, t - burn] = -0.5 * (m * m / v + np.log(2 * math.pi * v))
        delta = m + np.sqrt(v) * rng.standard_normal(chains)
        g = ((delta**2 + r**2) / 2.0) / rng.standard_gamma(1.0, chains)
        if t >= burn:
            kept_delta[:, t - burn] = delta

    log_post0 = _logsumexp(log_dens) - math.log(log_dens.size)
    log_prior0 = -math.log(math.pi * r)
    bf10 = math.exp(min(log_prior0 - log_post0, 700.0))
    flat = kept_delta.reshape(-1)
    lo, med, hi = np.quantile(flat, [0.025, 0.5, 0.975])
    return SignedRankResult(
        n=n,
        bf10=bf10,
        delta_median=float(med),
        delta_low=float(lo),
        delta_high=float(hi),
        rhat=_rhat(kept_delta),
        r=float(r),
        seed=int(seed),
    )


def _truncated_normal(lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Standard normal draws truncated to [lo, hi] (elementwise), by the inverse CDF on the
    side of zero where the tail probabilities are exact (a bound far out in the right tail is
    drawn as the mirror of the left one)."""
    from scipy.special import ndtr, ndtri

    right = lo > 0
    a = np.where(right, -hi, lo)
    b = np.where(right, -lo, hi)
    pa, pb = ndtr(a), ndtr(b)
    x = ndtri(pa + (pb - pa) * rng.random(np.shape(lo)))
    x = np.where(right, -x, x)
    return np.clip(np.where(np.isfinite(x), x, np.where(right, lo, hi)), lo, hi)


def _rhat(draws: np.ndarray) -> float:
    """Gelman-Rubin's potential scale reduction over chains (rows)."""
    m, n = draws.shape
    w = float(np.mean(np.var(draws, axis=1, ddof=1)))
    b = float(n * np.var(np.mean(draws, axis=1), ddof=1))
    if w == 0:
        return math.nan
    return math.sqrt(((n - 1) / n * w + b / n) / w)


# ---- the JZS Bayes factor for balanced ANOVA designs ------------------------------------------


@dataclass(frozen=True)
class _Effect:
    """One effect of a balanced design: its sum of squares, the observations per level, its
    degrees of freedom and its prior scale."""

    ss: float
    per_level: float
    df: int
    r: float


def _log_prior_u(u: np.ndarray | float, r: float) -> np.ndarray | float:
    """log density of u = log g for g ~ InvGamma(1/2, r^2/2)."""
    b = r * r / 2.0
    return 0.5 * math.log(b / math.pi) - np.multiply(u, 0.5) - b * np.exp(-np.asarray(u))


def _log_bf_given_g(
    effects: Sequence[_Effect], us: Sequence[np.ndarray | float], ss_total: float, n_obs: int
) -> np.ndarray | float:
    """log BF of the model with ``effects`` against the grand mean alone, at g = exp(u)
    (Rouder et al. 2012, their g-prior Bayes factor; orthogonal effects)."""
    out: np.ndarray | float = 0.0
    explained: np.ndarray | float = 0.0
    for e, u in zip(effects, us):
        ng = e.per_level * np.exp(np.asarray(u))
        out = out - 0.5 * e.df * np.log1p(ng)
        explained = explained + e.ss * ng / (1.0 + ng)
    share = np.clip(1.0 - np.asarray(explained) / ss_total, 1e-300, 1.0)
    return out - 0.5 * (n_obs - 1) * np.log(share)


#: The log g range integrated over, and its step (the integrand is smooth, and negligible
#: beyond: the prior falls off double-exponentially below, the likelihood at least as
#: exp(-u) above), by the trapezoid rule, which converges fast on such a function: steps of
#: 0.05, 0.1 and 0.2 agree to 6 digits on designs of 5 to 40 people, BF 0.8 to 1e10.
_U_RANGE = (-25.0, 45.0)
_U_STEP = 0.1


def _logsumexp(a: ArrayLike) -> float:
    """log(sum(exp(a))) over all of ``a``, computed without overflow (scipy's ``logsumexp``,
    which returns the value alone unless asked for its sign as well)."""
    from scipy.special import logsumexp

    out = logsumexp(a)
    assert not isinstance(out, tuple)  # no return_sign: the value alone
    return float(out)


def _log_integral(effects: Sequence[_Effect], ss_total: float, n_obs: int) -> float:
    """log of the BF of ``effects`` (1 or 2 of them) against the grand mean, their g's
    integrated over their priors (in u = log g, on a grid: see :data:`_U_STEP`)."""
    u = np.arange(_U_RANGE[0], _U_RANGE[1] + _U_STEP / 2, _U_STEP)
    if len(effects) == 1:
        e = effects[0]
        f = _log_bf_given_g(effects, [u], ss_total, n_obs) + _log_prior_u(u, e.r)
        return _logsumexp(f) + math.log(_U_STEP)
    if len(effects) != 2:
        raise ValueError("one or two effects")
    e1, e2 = effects
    u2 = u[None, :]
    total: list[float] = []
    for chunk in np.array_split(u, 8):  # rows of the grid, a few at a time
        u1 = chunk[:, None]
        f = (
            _log_bf_given_g(effects, [u1, u2], ss_total, n_obs)
            + _log_prior_u(u1, e1.r)
            + _log_prior_u(u2, e2.r)
        )
        total.append(_logsumexp(f))
    return _logsumexp(total) + 2 * math.log(_U_STEP)


@dataclass(frozen=True)
class AnovaResult:
    """A Bayesian repeated-measures ANOVA's outcome."""

    #: the participants with an answer in every condition (the others are left out)
    n: int
    conditions: tuple[str, ...]
    means: tuple[float, ...]
    #: BF10 of condition + participant against participant alone
    bf10: float
    r_fixed: float
    r_random: float

    @property
    def evidence(self) -> str:
        from acord_bench.stats import evidence_label

        return evidence_label(self.bf10)


def rm_anova_bf(
    table: Sequence[Sequence[float]] | np.ndarray,
    conditions: Sequence[str] | None = None,
    *,
    r_fixed: float = ANOVA_R_FIXED,
    r_random: float = ANOVA_R_RANDOM,
) -> AnovaResult:
    """The JZS Bayes factor of a one-way repeated-measures design (Rouder et al. 2012):
    ``table`` has a row per participant and a column per condition; a row with a missing
    value (NaN) is left out. BF10 for an effect of condition (see the module's notes)."""
    y = np.asarray(table, dtype=float)
    if y.ndim != 2 or y.shape[1] < 2:
        raise BadArgumentError(
            f"a repeated-measures ANOVA needs a participants x conditions "
            f"table of at least 2 conditions, got shape {y.shape}"
        )
    names = (
        tuple(conditions)
        if conditions is not None
        else tuple(f"c{i + 1}" for i in range(y.shape[1]))
    )
    if len(names) != y.shape[1]:
        raise BadArgumentError(f"{len(names)} condition names for {y.shape[1]} columns")
    y = y[np.all(np.isfinite(y), axis=1)]
    n_s, a = y.shape
    if n_s < 2:
        raise BadArgumentError(
            f"a repeated-measures ANOVA needs at least 2 participants with "
            f"every condition answered, got {n_s}"
        )
    for what, r in (("r_fixed", r_fixed), ("r_random", r_random)):
        if not (math.isfinite(r) and r > 0):
            raise BadArgumentError(f"{what} must be above 0, got {r!r}")
    grand = float(y.mean())
    ss_total = float(((y - grand) ** 2).sum())
    ss_cond = float(n_s * ((y.mean(axis=0) - grand) ** 2).sum())
    ss_subj = float(a * ((y.mean(axis=1) - grand) ** 2).sum())
    means = tuple(float(v) for v in y.mean(axis=0))
    if ss_total - ss_subj <= 1e-12 * max(ss_total, 1.0):
        # every participant answered alike in every condition: no within-person variation,
        # so the data cannot tell an effect of condition from none
        return AnovaResult(n_s, names, means, 1.0, r_fixed, r_random)
    n_obs = n_s * a
    cond = _Effect(ss_cond, n_s, a - 1, r_fixed)
    subj = _Effect(ss_subj, a, n_s - 1, r_random)
    log_full = _log_integral([cond, subj], ss_total, n_obs)
    log_null = _log_integral([subj], ss_total, n_obs)
    bf = math.exp(min(log_full - log_null, 700.0))
    return AnovaResult(n_s, names, means, bf, r_fixed, r_random)


def oneway_anova_bf(
    groups: Sequence[Sequence[float] | np.ndarray], *, r: float = ANOVA_R_FIXED
) -> float:
    """The JZS Bayes factor of a balanced one-way between-subjects design (equal group
    sizes): BF10 for a difference between the groups (Rouder et al. 2012). With two groups
    and r = 1/2 it is the JZS two-sample t-test's with r = sqrt(2)/2."""
    y = [np.asarray(g, dtype=float).reshape(-1) for g in groups]
    if len(y) < 2 or len({g.size for g in y}) != 1 or y[0].size < 2:
        raise BadArgumentError(
            "a balanced one-way design needs at least 2 groups of the same size (2 or more each)"
        )
    data = np.stack(y, axis=1)
    grand = float(data.mean())
    ss_total = float(((data - grand) ** 2).sum())
    per = data.shape[0]
    ss = float(per * ((data.mean(axis=0) - grand) ** 2).sum())
    return math.exp(
        min(_log_integral([_Effect(ss, per, len(y) - 1, r)], ss_total, data.size), 700.0)
    )


__all__ = [
    "ANOVA_R_FIXED",
    "ANOVA_R_RANDOM",
    "WILCOXON_R",
    "AnovaResult",
    "SignedRankResult",
    "oneway_anova_bf",
    "ranking_differences",
    "rm_anova_bf",
    "signed_rank_bf",
]
