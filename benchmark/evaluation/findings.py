"""The paper's findings that a simulation can speak to, each as a paired comparison, with the
paper's own evidence for it, and the rule that gives a benchmark statistic its verdict."""

from __future__ import annotations

import math
from dataclasses import dataclass

from acord_bench.stats import PairedComparison

PAPER_SHAPES = ("heart", "house")
#: The paper's names for the conditions.
CONDITION = {"library": "RL", "shared_autonomy": "SA", "acord": "ACORD"}
#: The paper's number of participants analysed.
PAPER_N = 23


@dataclass(frozen=True)
class Finding:
    """One of the paper's findings, as a paired comparison the benchmark can make."""

    claim: str  # the paper's words
    source: str  # where in the paper, with its statistic
    a: str
    b: str
    metric: str
    #: +1: the paper found a above b on the metric; -1: below; 0: about equal
    direction: int
    scenarios: tuple[str, ...]  # the shapes it is about (two: their normalised sum)
    note: str = ""  # how the benchmark's measure relates to the paper's
    #: the paper's BF10 for it (a lower bound where it reports "> 10000"; None: no statistic)
    paper_bf: float | None = None

    @property
    def label(self) -> str:
        return f"{self.metric} ({CONDITION.get(self.a, self.a)} - {CONDITION.get(self.b, self.b)})"


FINDINGS: tuple[Finding, ...] = (
    Finding(
        "Control: ACORD (82 %) and SA (73 %) gave users control, RL (30 %) far less",
        "Likert 'I had control', BF = 6318.61",
        "acord",
        "library",
        "intent_error",
        -1,
        PAPER_SHAPES,
        "proxy: how closely the painted style follows the request",
        paper_bf=6318.61,
    ),
    Finding(
        "Control: SA far above RL",
        "Likert 'I had control', BF = 40.31",
        "shared_autonomy",
        "library",
        "intent_error",
        -1,
        PAPER_SHAPES,
        "proxy: intent error",
        paper_bf=40.31,
    ),
    Finding(
        "Control: ACORD about equal to SA",
        "Likert, 82 % vs 73 %, BF = 2",
        "acord",
        "shared_autonomy",
        "intent_error",
        0,
        PAPER_SHAPES,
        "proxy: intent error; 'about equal' is read as BF10 < 3",
        paper_bf=2.0,
    ),
    Finding(
        "Coverage: ACORD above RL",
        "Bayesian paired t-test, BF > 10000",
        "acord",
        "library",
        "coverage",
        +1,
        PAPER_SHAPES,
        paper_bf=10000.0,
    ),
    Finding(
        "Coverage: SA above RL",
        "Bayesian paired t-test, BF = 1095.2",
        "shared_autonomy",
        "library",
        "coverage",
        +1,
        PAPER_SHAPES,
        paper_bf=1095.2,
    ),
    Finding(
        "Consistency: RL above ACORD (heart)",
        "Figure 5; normalised sum BF > 10000",
        "library",
        "acord",
        "consistency",
        +1,
        ("heart",),
    ),
    Finding(
        "Consistency: RL above ACORD (house)",
        "Figure 5; normalised sum BF > 10000",
        "library",
        "acord",
        "consistency",
        +1,
        ("house",),
    ),
    Finding(
        "Consistency: RL above SA (heart)",
        "Figure 5; normalised sum BF > 10000",
        "library",
        "shared_autonomy",
        "consistency",
        +1,
        ("heart",),
    ),
    Finding(
        "Consistency: RL above SA (house)",
        "Figure 5; normalised sum BF > 10000",
        "library",
        "shared_autonomy",
        "consistency",
        +1,
        ("house",),
    ),
    Finding(
        "Consistency: ACORD above SA on the heart",
        "Bayesian paired t-test, BF > 10000",
        "acord",
        "shared_autonomy",
        "consistency",
        +1,
        ("heart",),
        paper_bf=10000.0,
    ),
    Finding(
        "Consistency: ACORD above SA overall",
        "Bayesian paired t-test, BF = 11.67",
        "acord",
        "shared_autonomy",
        "consistency",
        +1,
        PAPER_SHAPES,
        paper_bf=11.67,
    ),
    Finding(
        "Consistency: SA above ACORD on the house",
        "Bayesian paired t-test, BF = 1884.64",
        "shared_autonomy",
        "acord",
        "consistency",
        +1,
        ("house",),
        paper_bf=1884.64,
    ),
    Finding(
        "RL the least demanding (vs ACORD)",
        "NASA-TLX mental demand, BF = 45.92",
        "library",
        "acord",
        "input_activity",
        -1,
        PAPER_SHAPES,
        "proxy: share of the episode with the hand on a moving input; a menu pick is "
        "none, so this holds by construction",
        paper_bf=45.92,
    ),
    Finding(
        "SA more demanding than ACORD",
        "SA described as 'mentally demanding' and 'too sensitive' (no statistic)",
        "shared_autonomy",
        "acord",
        "corrections",
        +1,
        PAPER_SHAPES,
        "proxy: the number of distinct input movements",
    ),
)

#: What a simulation cannot speak to.
NOT_MEASURABLE = (
    "83 % preferred ACORD over RL (a preference of people)",
    "Felt control, ease of use, mental demand as people rate them (Likert items): the "
    "benchmark reports behavioural proxies only (intent error, input activity, corrections)",
)


def verdict(finding: Finding, cmp: PairedComparison) -> str:
    """*reproduced*: the paper's direction with BF10 > 3 (for "about equal": BF10 < 3);
    *reversed*: the opposite direction with BF10 > 3; *inconclusive*: otherwise."""
    if math.isnan(cmp.bf10):
        return "inconclusive"
    if finding.direction == 0:
        return "reproduced" if cmp.bf10 < 3 else "reversed"
    if cmp.bf10 <= 3:
        return "inconclusive"
    same = (cmp.mean_difference > 0) == (finding.direction > 0)
    return "reproduced" if same else "reversed"


__all__ = [
    "CONDITION",
    "FINDINGS",
    "NOT_MEASURABLE",
    "PAPER_N",
    "PAPER_SHAPES",
    "Finding",
    "verdict",
]
