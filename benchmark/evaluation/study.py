"""Simulated studies: R replications of the paper's within-subject study, each of n
participants drawn from a population, analysed participant by participant.

A study's unit of analysis is the participant, never the seed: every participant paints every
scenario under every controller (the paper's within-subject design), and each of the paper's
findings is a Bayesian paired t-test over the study's n participants, per shape or over the
normalised sum of the two shapes (each shape's scores divided by their standard deviation
over that study's episodes of the shape, so the shapes weigh alike, then summed: the paper's
"normalized sum across both shapes"). Each study gives each finding a verdict (reproduced,
reversed, inconclusive, as :func:`verdict`), a BF10 and an effect size d_z with its interval.

Across replications this gives what a researcher needs before running a real study: how often
a study of n people reproduces each finding, and, from the pool of all simulated participants
(independent draws of the population), the n at which 80 % of studies would reach BF10 > 3
(:func:`participants_needed`, resampling studies of each size from the pool).

Episodes go through the sweep engine and its store (``--out``/results.sqlite), so a study is
resumable like ``run`` and a participant's episodes are reused by any later study that draws
the same participant.
"""

from __future__ import annotations

import hashlib
import math
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.evaluation.findings import FINDINGS, Finding, verdict
from acord_bench.provenance import Provenance
from acord_bench.stable_float import left_sum
from acord_bench.stats import (
    EffectSize,
    PairedComparison,
    bf_threshold_t,
    effect_size,
    paired_comparison,
    without_spread,
)

#: The paper's conditions, in its order.
STUDY_CONTROLLERS = ("library", "shared_autonomy", "acord")
STUDY_SCENARIOS = ("heart", "house")
#: Study sizes the power search tries (``participants_needed``).
SIZES = (
    5,
    8,
    10,
    12,
    15,
    18,
    20,
    23,
    26,
    30,
    35,
    40,
    50,
    60,
    75,
    100,
    125,
    150,
    200,
    250,
    300,
    400,
    500,
)
#: The share of studies that must reach BF10 > 3 (a study's power).
POWER = 0.8


#: The most participants a study design draws, over all its replications (the paper's 23 x
#: 1,000 replications is 23,000; x 2 shapes x 3 controllers, 138,000 episodes).
MAX_PEOPLE = 100_000


@dataclass(frozen=True)
class StudyDesign:
    """What to simulate: ``replications`` studies of ``participants`` people each."""

    population: str = "paper"
    participants: int = 23
    replications: int = 20
    protocol: str = "paper"
    controllers: tuple[str, ...] = STUDY_CONTROLLERS
    scenarios: tuple[str, ...] = STUDY_SCENARIOS
    #: extra controller keyword arguments (a sensitivity run of shared autonomy's constants)
    controller_kwargs: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # every participant and job is planned up front: 10^10 replications grew past 2 GB
        # before the first episode, and nothing was said
        from acord_bench.errors import BadArgumentError

        people = self.participants * self.replications
        design = (
            f"a study design of {self.replications:,} replications of {self.participants:,} "
            "participants"
        )
        if not (self.participants >= 1 and self.replications >= 1):
            raise BadArgumentError(f"{design}: it needs at least 1 participant and 1 replication")
        if people > MAX_PEOPLE:
            raise BadArgumentError(
                f"{design} is {people:,} participants in all, past the {MAX_PEOPLE:,} that can "
                f"be planned ({MAX_PEOPLE:,} x the scenarios x the controllers episodes): give "
                "fewer replications or participants"
            )

    def tested_findings(
        self, findings: Sequence[Finding] = FINDINGS
    ) -> tuple[tuple[Finding, ...], tuple[Finding, ...]]:
        """The findings this design tests (both their controllers and every shape of theirs
        in it), and those it does not: a finding without its episodes is "not tested", never
        "inconclusive"."""
        controllers, scenarios = set(self.controllers), set(self.scenarios)
        tested = tuple(
            f for f in findings if {f.a, f.b} <= controllers and set(f.scenarios) <= scenarios
        )
        return tested, tuple(f for f in findings if f not in tested)

    def participant_refs(self) -> dict[str, int]:
        """Every participant's user name, with the episode seed of their own."""
        from acord_bench.scenarios.population import load_population, participant_ref

        pop = load_population(self.population)
        return {
            participant_ref(pop.ref_name, r, i): participant_seed(pop.name, r, i)
            for r in range(self.replications)
            for i in range(self.participants)
        }


def participant_seed(population: str, replication: int, index: int) -> int:
    """A participant's episode seed (the env, user and controller streams derive from it),
    different for every participant, the same every time."""
    text = f"{population}|{replication}|{index}".encode()
    return int.from_bytes(hashlib.sha256(text).digest()[:4], "big") & 0x7FFFFFFF


def plan_study(design: StudyDesign, *, yes: bool = True) -> Any:
    """The study's episodes as a sweep plan (every participant x scenario x controller)."""
    import dataclasses

    from acord_bench.sweep.engine import plan

    refs = design.participant_refs()
    jobs = plan(
        list(design.controllers),
        list(design.scenarios),
        list(refs),
        [],
        protocols=[design.protocol],
        user_seeds=refs,
        yes=yes,
    )
    # participant by participant (study by study), so a study stopped part-way holds whole
    # studies, and the first R of a longer run are a run of R
    order = {ref: n for n, ref in enumerate(refs)}
    ordered = sorted(jobs, key=lambda j: order[j.user])
    if design.controller_kwargs:
        ordered = [
            dataclasses.replace(
                j, controller_kwargs=dict(design.controller_kwargs.get(j.controller, {}))
            )
            for j in ordered
        ]
    return ordered


# ---- the participant table --------------------------------------------------------------------


@dataclass
class ParticipantScores:
    """Scores by participant: ``values[(replication, index)][(controller, scenario)][metric]``."""

    values: dict[tuple[int, int], dict[tuple[str, str], dict[str, float]]] = field(
        default_factory=lambda: defaultdict(dict)
    )
    failed: int = 0  #: episodes that did not run (error rows), left out
    plans: dict[tuple[int, int], str] = field(default_factory=dict)
    traits: dict[tuple[int, int], tuple[str, ...]] = field(default_factory=dict)

    def replications(self) -> list[int]:
        return sorted({r for r, _ in self.values})

    def of(self, replication: int) -> dict[int, dict[tuple[str, str], dict[str, float]]]:
        return {i: v for (r, i), v in self.values.items() if r == replication}


def participant_scores(rows: Iterable[Any], metrics: Sequence[str]) -> ParticipantScores:
    """The participant table of a study's rows (streamed: paintings are not kept)."""
    from acord_bench.scenarios.population import is_participant_ref, parse_participant_ref

    table = ParticipantScores()
    for row in rows:
        if not is_participant_ref(row.user):
            continue
        _, r, i = parse_participant_ref(row.user)
        if row.status == "error":
            table.failed += 1
            continue
        scores = {m: _value(row, m) for m in metrics}
        table.values[(r, i)][(row.controller, row.scenario)] = scores
    return table


def _value(row: Any, metric: str) -> float:
    if row.status != "ok" and metric == "success":  # it painted what it painted; no success
        return 0.0
    value = row.scores.get(metric)
    return math.nan if value is None else float(value)


# ---- one study's analysis ---------------------------------------------------------------------


def finding_differences(
    finding: Finding, participants: dict[int, dict[tuple[str, str], dict[str, float]]]
) -> np.ndarray:
    """Each participant's a - b on the finding's metric: on its one shape, or the normalised
    sum over its shapes (each shape's values divided by their standard deviation over this
    study's episodes of that shape, every controller pooled)."""
    shapes = finding.scenarios
    scale = {}
    for s in shapes:
        pool = [
            v[(c, s)][finding.metric]
            for v in participants.values()
            for c in (finding.a, finding.b)
            if (c, s) in v
        ]
        pool = [x for x in pool if math.isfinite(x)]
        sd = float(np.std(pool, ddof=1)) if len(pool) > 1 else 0.0
        scale[s] = sd if len(shapes) > 1 and sd > 1e-12 else 1.0
    diffs = []
    for i in sorted(participants):
        cells = participants[i]
        if not all((c, s) in cells for c in (finding.a, finding.b) for s in shapes):
            continue  # a participant missing an episode drops out of this comparison
        d = left_sum(  # left to right, as 3.11's sum(): the same bits on every Python
            (cells[(finding.a, s)][finding.metric] - cells[(finding.b, s)][finding.metric])
            / scale[s]
            for s in shapes
        )
        diffs.append(d)
    return np.asarray(diffs, dtype=float)


@dataclass(frozen=True)
class StudyResult:
    """One finding in one simulated study."""

    replication: int
    comparison: PairedComparison
    effect: EffectSize
    verdict: str


def analyse_study(finding: Finding, replication: int, participants: dict[int, dict]) -> StudyResult:
    return study_result(finding, replication, finding_differences(finding, participants))


def study_result(finding: Finding, replication: int, diffs: np.ndarray) -> StudyResult:
    """One study's statistic and verdict from its participants' differences (the effect
    size is the comparison's own: :func:`~acord_bench.stats.paired_comparison` computes
    :func:`~acord_bench.stats.effect_size` of the same differences, the costly part of a
    study's analysis, so it is not computed twice)."""
    cmp = paired_comparison(finding.a, finding.b, finding.metric, diffs.tolist())
    effect = EffectSize(cmp.dz, cmp.dz_low, cmp.dz_high, cmp.n)
    return StudyResult(replication, cmp, effect, verdict(finding, cmp))


# ---- across studies ---------------------------------------------------------------------------


@dataclass(frozen=True)
class FindingSummary:
    """One finding over every simulated study."""

    finding: Finding
    studies: tuple[StudyResult, ...]
    pooled: EffectSize  #: d_z over every simulated participant
    needed: int | None  #: participants for 80 % of studies to reach BF10 > 3 (None: > max)
    needed_direction: int  #: the direction ``needed`` is for (+1: a above b, -1: below)
    #: whether the participants' differences vary at all: where every participant has the
    #: same difference no paired t-test can be made, at any n (``needed`` is then None too)
    spread: bool = True

    def share(self, what: str) -> float:
        if not self.studies:
            return math.nan
        return sum(s.verdict == what for s in self.studies) / len(self.studies)

    def median_bf(self) -> float:
        bfs = [s.comparison.bf10 for s in self.studies if math.isfinite(s.comparison.bf10)]
        return float(np.median(bfs)) if bfs else math.nan

    def dz_spread(self) -> tuple[float, float, float]:
        """Median d_z over studies and its 2.5 / 97.5 percentiles."""
        dz = [s.effect.dz for s in self.studies if math.isfinite(s.effect.dz)]
        if not dz:
            return (math.nan,) * 3  # type: ignore[return-value]
        q = np.percentile(dz, [50, 2.5, 97.5])
        return float(q[0]), float(q[1]), float(q[2])


def participants_needed(
    pool: np.ndarray,
    direction: int,
    *,
    power: float = POWER,
    sizes: Sequence[int] = SIZES,
    draws: int = 2000,
    seed: int = 0,
) -> int | None:
    """The fewest participants (of ``sizes``) for which ``power`` of studies resampled from
    ``pool`` (every simulated participant's difference) reach BF10 > 3 in ``direction``.

    At a fixed n the paired test's BF10 grows with |t|, so "BF10 > 3" is "|t| above
    :func:`bf_threshold_t`"; each size draws ``draws`` studies with replacement from the pool
    (the pool is independent draws of the population, so this is the study a researcher
    would run, not a parametric guess)."""
    pool = np.asarray([x for x in pool if math.isfinite(x)], dtype=float)
    if len(pool) < 3 or direction == 0:
        return None
    rng = np.random.default_rng(seed)
    for n in sizes:
        sample = pool[rng.integers(0, len(pool), size=(draws, n))]
        sd = sample.std(axis=1, ddof=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(sd > 0, sample.mean(axis=1) / (sd / math.sqrt(n)), 0.0)
        reached = np.mean(direction * t > bf_threshold_t(n))
        if reached >= power:
            return int(n)
    return None


def summarise(
    table: ParticipantScores, findings: Sequence[Finding] = FINDINGS
) -> list[FindingSummary]:
    """Every finding over every simulated study of the table."""
    out = []
    by_study = {r: table.of(r) for r in table.replications()}
    for f in findings:
        studies, pool = [], []
        for r, participants in by_study.items():
            diffs = finding_differences(f, participants)
            studies.append(study_result(f, r, diffs))
            pool.extend(diffs)
        pooled = effect_size(pool)
        direction = f.direction or (1 if (math.isfinite(pooled.dz) and pooled.dz > 0) else -1)
        if math.isfinite(pooled.dz) and f.direction and np.sign(pooled.dz) != f.direction:
            direction = -f.direction  # the simulation's own direction: when would it show?
        needed = participants_needed(np.asarray(pool), direction)
        finite = np.asarray([x for x in pool if math.isfinite(x)], dtype=float)
        spread = len(finite) > 1 and not without_spread(finite)
        out.append(FindingSummary(f, tuple(studies), pooled, needed, direction, spread))
    return out


def run_study(
    design: StudyDesign,
    store_path: Path,
    *,
    workers: int = 2,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    on_row: Callable[[Any], None] | None = None,
    timings: dict[str, float] | None = None,
    provenance: Provenance | None = None,
) -> ParticipantScores:
    """Run (or resume) the study's episodes into ``store_path``; its participant table.
    ``provenance``: the study's start provenance, which every row records (``run_sweep``'s).

    ``timings``: filled with the seconds of each part (``plan_s``, ``sweep_s``: the
    episodes, workers' start-up included; ``table_s``: the rows read back and each
    participant's plan drawn) and the episodes ``planned`` and ``ran`` in this call."""
    import time

    from acord_bench.metrics import METRICS
    from acord_bench.scenarios.population import load_population
    from acord_bench.store import ResultsStore, lock_store
    from acord_bench.sweep.engine import run_sweep

    laps = {} if timings is None else timings
    start = time.perf_counter()
    jobs = plan_study(design)
    planned = time.perf_counter()
    # one study at a time on a store, refused at once as `run` refuses a second sweep (a
    # second study used to wait on the first's writes, then run its episodes again)
    with lock_store(Path(store_path)), ResultsStore(store_path) as st:
        counts = run_sweep(
            jobs,
            st,
            workers=workers,
            backend=backend,
            address=address,
            progress=progress,
            on_row=on_row,
            provenance=provenance,
        )
        swept = time.perf_counter()
        # streamed, so a study of thousands of episodes never holds their paintings
        table = participant_scores(st.rows(j.key for j in jobs), [m.name for m in METRICS])
    pop = load_population(design.population)
    for r, i in table.values:
        drawn = pop.participant(r, i)
        table.plans[(r, i)], table.traits[(r, i)] = drawn.plan, drawn.traits
    laps.update(
        plan_s=planned - start,
        sweep_s=swept - planned,
        table_s=time.perf_counter() - swept,
        planned=float(counts["planned"]),
        ran=float(counts["ran"]),
    )
    return table


__all__ = [
    "POWER",
    "STUDY_CONTROLLERS",
    "STUDY_SCENARIOS",
    "FindingSummary",
    "ParticipantScores",
    "StudyDesign",
    "StudyResult",
    "analyse_study",
    "finding_differences",
    "participant_scores",
    "participant_seed",
    "participants_needed",
    "plan_study",
    "run_study",
    "study_result",
    "summarise",
]
