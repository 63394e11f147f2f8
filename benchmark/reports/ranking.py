"""What the leaderboard ranks by, shared by its tables (:mod:`acord_bench.reports.leaderboard`)
and its figures (:mod:`acord_bench.reports.html_pictures`): a mean with its interval
(:class:`Cell`), a group's summary (:class:`GroupSummary`), the two axes (:data:`CONTROL`
against :data:`RELIABILITY`), non-dominated sorting (:func:`pareto_layers`) and a protocol's
order (:class:`Ranking`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from acord_bench.metrics import SHOWN, Metric


@dataclass(frozen=True)
class Cell:
    mean: float
    low: float
    high: float
    n_seeds: int

    def fmt(self, digits: int = 3) -> str:
        if math.isnan(self.mean):
            return "n/a"
        if math.isnan(self.low):
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} ± {(self.high - self.low) / 2:.{digits}f}"


@dataclass(frozen=True)
class GroupSummary:
    """One group of a leaderboard table (a controller, overall or on one scenario): how many
    episodes ran, could not run and failed the task, and each metric's :class:`Cell`."""

    episodes: int
    errors: int
    task_failures: int
    #: by metric name
    cells: dict[str, Cell]


#: The group of a controller's every episode (its overall row) in a :data:`SummaryTable`,
#: beside its scenarios' names; a sweep labels a scenario of this name with its content hash
#: (:func:`acord_bench.sweep.plan.plan`), so no scenario's rows are read as the overall ones.
OVERALL = "all"

#: A summary table: {(controller, scenario or :data:`OVERALL`): its :class:`GroupSummary`}.
SummaryTable = dict[tuple[str, str], GroupSummary]


#: Control: how closely the painting follows what the user asks (lower is better).
CONTROL = "intent_error"


#: Task reliability: the paper's consistency, and the centre-line error width cannot fill.
RELIABILITY = ("consistency", "centreline_error_mm")


def pareto_layers(points: Mapping[str, Sequence[float]], higher: Sequence[bool]) -> dict[str, int]:
    """Non-dominated sorting: layer 1 holds the points no other point matches or beats on
    every objective (``higher[i]``: objective i is better higher); layer 2 the same among the
    rest, and so on. A point with a missing (NaN) objective is in no layer."""
    signed = {
        c: tuple(v if up else -v for v, up in zip(p, higher))
        for c, p in points.items()
        if not any(math.isnan(v) for v in p)
    }

    def dominates(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
        return all(x >= y for x, y in zip(a, b)) and any(x > y for x, y in zip(a, b))

    layers: dict[str, int] = {}
    left = dict(signed)
    layer = 1
    while left:
        front = [
            c
            for c, p in left.items()
            if not any(dominates(q, p) for d, q in left.items() if d != c)
        ]
        for c in front:
            layers[c] = layer
            del left[c]
        layer += 1
    return layers


@dataclass(frozen=True)
class Ranking:
    """A protocol's leaderboard order: the ranked controllers by Pareto layer (then name),
    then the references; each ranked controller's layer; the metrics left out as equal for
    all, with their shared value."""

    order: list[str]
    layers: dict[str, int]
    references: set[str]
    equal: dict[str, str]

    @property
    def ranked(self) -> list[str]:
        return [c for c in self.order if c not in self.references]

    @property
    def metrics(self) -> list[Metric]:
        """The leaderboard's columns: the shown metrics that tell controllers apart."""
        return [m for m in SHOWN if m.name not in self.equal]

    def layer_text(self, controller: str) -> str:
        if controller in self.references:
            return "reference (no input)"
        layer = self.layers.get(controller)
        return "n/a" if layer is None else str(layer)
