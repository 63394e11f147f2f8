"""The consistency baseline as data: the file's one model (:class:`Baseline`: strict types, no
unknown keys, finite numbers in each metric's range, a recorded protocol, a score for every
controller x scenario its matrix runs, each recorded tolerance the one its per-seed means give),
the tolerances (:func:`spread_tolerance`, :func:`tolerance_of`) and reading a file
(:func:`load_baseline`). Running a baseline's matrix and checking a fresh run against it is
:mod:`acord_bench.sweep.regression`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import AfterValidator, Strict, create_model, model_validator

from acord_bench import tomlfile
from acord_bench.errors import ConfigFileError
from acord_bench.metrics import BY_NAME, REGRESSION_TOLERANCE, Metric
from acord_bench.seeding import MAX_SEED

BASELINE_KIND = "acord-bench/consistency-baseline"
DEFAULT_USERS = ("steps", "noisy-sweep")
#: Three seeds: the fewest whose per-seed means give a spread with more than one degree of
#: freedom.
DEFAULT_SEEDS = (0, 1, 2)
#: The floors: no cell's tolerance is below its metric's (see the module docstring).
DEFAULT_TOLERANCE = dict(REGRESSION_TOLERANCE)
#: A cell's tolerance is this many standard errors of its per-seed means (or the floor).
STANDARD_ERRORS = 3.0
#: How close a recorded tolerance or mean must be to what its per-seed means give (JSON
#: round-trips floats exactly; this only absorbs the order of a sum).
_SAME = 1e-9
#: The metrics a baseline records and ``check`` compares (those with a regression tolerance).
CHECKED = tuple(REGRESSION_TOLERANCE)


def metric_bounds(metric: Metric) -> tuple[float, float]:
    """The range a metric's score lies in: [0, 1] for a share, unbounded otherwise."""
    return (0.0, 1.0) if metric.share else (-math.inf, math.inf)


def _worst(metric: Metric) -> float:
    """The score an episode that did not finish counts as (the bad end of the range)."""
    lo, hi = metric_bounds(metric)
    return lo if metric.higher_is_better else hi


def _tolerance_type(metric: Metric) -> Any:
    """A tolerance: finite, 0 or more, and below the metric's range (a tolerance as wide as
    the range lets every score pass, so the check would guard nothing)."""
    lo, hi = metric_bounds(metric)

    def check(value: float) -> float:
        if value < 0:
            raise tomlfile.fail(f"must be 0 or more, got {value!r}")
        if value >= hi - lo:
            raise tomlfile.fail(
                f"must be below {metric.name}'s range ({hi - lo:g}), got "
                f"{value!r}: a tolerance that wide lets every score pass"
            )
        return value

    return Annotated[float, Strict(), AfterValidator(check)]


def _check_controller(name: str) -> str:
    # A name is looked up in the registry (built-ins and installed entry points, neither
    # imported here); a module:Class in a data file would make reading it run code.
    from acord_bench.controllers.registry import available

    if ":" in name:
        raise tomlfile.fail(
            f"{name!r} is a module:Class spec, and a baseline names registered controllers "
            "only (reading it never imports anything); record a registered name and check "
            f"the plug-in against it with `acord-bench check --substitute NAME={name}`"
        )
    known = available()
    if name not in known:
        raise tomlfile.fail(tomlfile.unknown_problem("controller", name, list(known)))
    return name


def _check_protocol(text: str) -> str:
    from acord_bench.protocol import builtin_protocols

    if text.endswith(".toml") or "/" in text:  # a protocol file (data; read by the check)
        return text
    known = builtin_protocols()
    if text not in known:
        raise tomlfile.fail(tomlfile.unknown_problem("protocol", text, known))
    return text


def _check_standard_errors(value: float) -> float:
    if not 0 < value <= 100:
        raise tomlfile.fail(f"must be above 0 and at most 100, got {value!r}")
    return value


def _check_seed(value: int) -> int:
    if not 0 <= value <= MAX_SEED:
        raise tomlfile.fail(f"must be a whole number from 0 to {MAX_SEED}, got {value!r}")
    return value


def _distinct(values: list[Any]) -> list[Any]:
    """At least one entry, each once (the sweep would run a repeated entry once)."""
    if not values:
        raise tomlfile.fail("must list at least one entry, got []")
    seen: set[Any] = set()
    for i, value in enumerate(values):
        if value in seen:
            raise tomlfile.fail(f"lists {value!r} twice; list each once", i)
        seen.add(value)
    return values


ControllerName = Annotated[tomlfile.Name, AfterValidator(_check_controller)]
ProtocolName = Annotated[tomlfile.Name, AfterValidator(_check_protocol)]
Seed = Annotated[int, Strict(), AfterValidator(_check_seed)]
Text = Annotated[str, Strict()]


class Matrix(tomlfile.FileModel):
    """What a baseline ran: every controller x scenario x user x seed, under one protocol."""

    protocol: ProtocolName
    controllers: Annotated[list[ControllerName], AfterValidator(_distinct)]
    scenarios: Annotated[list[tomlfile.Name], AfterValidator(_distinct)]
    users: Annotated[list[tomlfile.Name], AfterValidator(_distinct)]
    seeds: Annotated[list[Seed], AfterValidator(_distinct)]

    @property
    def episodes_per_cell(self) -> int:
        return len(self.users) * len(self.seeds)


def _per_metric(
    name: str, field_type: Callable[[Metric], Any], base: type[tomlfile.FileModel]
) -> Any:
    """A model of ``base``'s fields and one required field per checked metric (built from the
    metric list, so a new guarded metric is a new required key; a key that names no checked
    metric is refused with a hint)."""
    fields: dict[str, Any] = {m: (field_type(BY_NAME[m]), ...) for m in CHECKED}
    return create_model(name, __base__=base, **fields)


if TYPE_CHECKING:
    # The checker's view of the models built from the metric list: each has one field per
    # name in CHECKED, read with getattr (score_of, tolerance_of).

    class Tolerance(tomlfile.FileModel):
        def __getattr__(self, metric: str) -> float: ...

    class SeedMeans(tomlfile.FileModel):
        def __getattr__(self, metric: str) -> list[float]: ...

else:
    #: One tolerance per checked metric.
    Tolerance = _per_metric("Tolerance", _tolerance_type, tomlfile.FileModel)
    #: Per checked metric, one mean per seed of the matrix (over that seed's users).
    SeedMeans = _per_metric(
        "SeedMeans", lambda m: list[tomlfile.between(*metric_bounds(m))], tomlfile.FileModel
    )


class _CellCounts(tomlfile.FileModel):
    """A cell's fields that are not a metric's mean (see :data:`Cell`)."""

    episodes: tomlfile.PositiveInt
    failures: list[Text]
    seed_means: SeedMeans | None = None
    tolerance: Tolerance | None = None


if TYPE_CHECKING:

    class Cell(_CellCounts):
        def __getattr__(self, metric: str) -> float: ...

else:
    #: One controller x scenario of the baseline: each checked metric's mean over the cell's
    #: users x seeds, how many episodes that is, and what went wrong in them; and (written by
    #: ``acord-bench baseline``) the per-seed means and the tolerance they give.
    Cell = _per_metric("Cell", lambda m: tomlfile.between(*metric_bounds(m)), _CellCounts)


class Provenance(tomlfile.FileModel):
    """Where the baseline was made (informational; the check does not read it)."""

    machine: Text
    versions: dict[str, Text]
    command: Text


def score_of(cell: Any, metric: str) -> float:
    """A baseline cell's mean of ``metric``."""
    return float(getattr(cell, metric))


def tolerance_of(baseline: Baseline, metric: str, cell: Any = None) -> float:
    """The tolerance of ``metric`` in ``cell`` (its recorded one), or the baseline's floor."""
    own = getattr(cell, "tolerance", None)
    return float(getattr(own if own is not None else baseline.tolerance, metric))


def spread_tolerance(
    seed_means: Sequence[float], floor: float, standard_errors: float = STANDARD_ERRORS
) -> float:
    """``standard_errors`` standard errors of the per-seed means, at least ``floor`` (the
    floor alone for fewer than two seeds: no spread is measured)."""
    n = len(seed_means)
    if n < 2:
        return float(floor)
    mean = math.fsum(seed_means) / n
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in seed_means) / (n - 1))
    return max(float(floor), standard_errors * sd / math.sqrt(n))


class Baseline(tomlfile.FileModel):
    """A consistency baseline file (``acord-bench baseline`` writes it)."""

    kind: Literal["acord-bench/consistency-baseline"]
    matrix: Matrix
    #: the floors (and the tolerance of cells that record no per-seed means)
    tolerance: Tolerance
    #: how many standard errors of its per-seed means a cell's tolerance is
    standard_errors: Annotated[float, Strict(), AfterValidator(_check_standard_errors)] | None = (
        None
    )
    scores: dict[str, dict[str, Cell]]
    provenance: Provenance | None = None

    @model_validator(mode="after")
    def _covers_the_matrix(self) -> Baseline:
        """Scores for exactly the matrix's controllers x scenarios, each able to fail."""
        m = self.matrix
        if not self.scores:
            raise tomlfile.fail("is empty, so a check would compare nothing", "scores")
        for controller, per_scenario in self.scores.items():
            if controller not in m.controllers:
                raise tomlfile.fail(
                    f"controller {controller!r} is not in matrix.controllers "
                    f"({', '.join(m.controllers)})",
                    "scores",
                    controller,
                )
            for scenario in per_scenario:
                if scenario not in m.scenarios:
                    raise tomlfile.fail(
                        f"scenario {scenario!r} is not in matrix.scenarios "
                        f"({', '.join(m.scenarios)})",
                        "scores",
                        controller,
                        scenario,
                    )
        for controller in m.controllers:
            if controller not in self.scores:
                raise tomlfile.fail(
                    f"missing: matrix.controllers runs {controller!r}, so a "
                    "check would run it and compare nothing",
                    "scores",
                    controller,
                )
            for scenario in m.scenarios:
                cell = self.scores[controller].get(scenario)
                if cell is None:
                    raise tomlfile.fail(
                        f"missing: the matrix runs {controller!r} on {scenario!r}",
                        "scores",
                        controller,
                        scenario,
                    )
                self._check_cell(cell, ("scores", controller, scenario))
        return self

    def _check_cell(self, cell: Any, at: tuple[str, ...]) -> None:
        n = self.matrix.episodes_per_cell
        if cell.episodes != n:
            raise tomlfile.fail(
                f"is {cell.episodes}, but the matrix runs "
                f"{len(self.matrix.users)} user(s) x {len(self.matrix.seeds)} "
                f"seed(s) = {n} episode(s) per controller and scenario",
                *at,
                "episodes",
            )
        if len(cell.failures) > n:
            raise tomlfile.fail(
                f"lists {len(cell.failures)} failed episodes of {n}", *at, "failures"
            )
        self._check_spread(cell, at)
        for metric in CHECKED:
            problem = _vacuous(
                BY_NAME[metric], score_of(cell, metric), tolerance_of(self, metric, cell)
            )
            if problem:
                raise tomlfile.fail(problem, *at, metric)

    def _check_spread(self, cell: Any, at: tuple[str, ...]) -> None:
        """Per-seed means and the tolerance they give come together, and agree."""
        if cell.seed_means is None and cell.tolerance is None:
            return
        if cell.seed_means is None or cell.tolerance is None:
            have, lacks = (
                ("tolerance", "seed_means")
                if cell.seed_means is None
                else ("seed_means", "tolerance")
            )
            raise tomlfile.fail(
                f"missing: a cell with {have} records its {lacks} too (the "
                "tolerance is what the per-seed means give)",
                *at,
                lacks,
            )
        if self.standard_errors is None:
            raise tomlfile.fail(
                "missing: the baseline records per-seed means, so it says "
                "how many standard errors of them a tolerance is",
                "standard_errors",
            )
        n = len(self.matrix.seeds)
        for metric in CHECKED:
            means = list(getattr(cell.seed_means, metric))
            if len(means) != n:
                raise tomlfile.fail(
                    f"has {len(means)} value(s), but the matrix runs {n} "
                    "seed(s): one mean per seed",
                    *at,
                    "seed_means",
                    metric,
                )
            overall = math.fsum(means) / n
            if not math.isclose(overall, score_of(cell, metric), rel_tol=_SAME, abs_tol=_SAME):
                raise tomlfile.fail(
                    f"averages {overall!r}, but the cell's {metric} is {score_of(cell, metric)!r}",
                    *at,
                    "seed_means",
                    metric,
                )
            want = spread_tolerance(means, tolerance_of(self, metric), self.standard_errors)
            got = float(getattr(cell.tolerance, metric))
            if not math.isclose(got, want, rel_tol=_SAME, abs_tol=_SAME):
                raise tomlfile.fail(
                    f"is {got!r}, but its per-seed means give {want!r} (the larger of the "
                    f"floor tolerance.{metric} and {self.standard_errors:g} standard errors); "
                    "to allow more, raise the floor",
                    *at,
                    "tolerance",
                    metric,
                )


def _vacuous(metric: Metric, value: float, tol: float) -> str:
    """Why a baseline score could never be fallen below by more than ``tol`` ("" if it can)."""
    lo, hi = metric_bounds(metric)
    if metric.higher_is_better and value - tol <= lo:
        return (
            f"is {value!r}, within its tolerance ({tol:g}) of the worst {metric.name} "
            f"({lo:g}), so no score could fall below it; a baseline records controllers "
            "that work"
        )
    if not metric.higher_is_better and value + tol >= hi:
        return (
            f"is {value!r}, within its tolerance ({tol:g}) of the worst {metric.name} "
            f"({hi:g}), so no score could rise above it"
        )
    return ""


class _NotJson(ValueError):
    """A JSON document the baseline reader refuses although Python's parser would take it."""


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):  # 1e999 parses to inf
        raise _NotJson(f"{text} is not a finite number")
    return value


def _no_constant(name: str) -> Any:
    raise _NotJson(f"{name} is not a number (JSON has no NaN or Infinity)")


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:  # json would keep the last silently
            raise _NotJson(f"key {key!r} appears twice in one object")
        out[key] = value
    return out


def _regenerate(path: Path) -> str:
    return f"write a fresh one with `acord-bench baseline --out {path}`"


def _read_json(path: Path) -> Any:
    if not path.exists():
        raise ConfigFileError(path, None, f"baseline does not exist; {_regenerate(path)}")
    if not path.is_file():
        raise ConfigFileError(path, None, "is not a file (a baseline is one JSON file)")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigFileError(path, None, f"cannot be read ({exc})") from None
    try:
        return json.loads(
            text, parse_float=_finite, parse_constant=_no_constant, object_pairs_hook=_no_duplicates
        )
    except RecursionError:
        problem = "nested too deeply"
    except ValueError as exc:  # JSONDecodeError, _NotJson, an integer of 4300+ digits
        problem = str(exc)
    raise ConfigFileError(
        path, None, f"is not valid JSON for a baseline ({problem}); {_regenerate(path)}"
    )


def load_baseline(path: Path) -> Baseline:
    """The baseline at ``path``; any problem is a :class:`ConfigFileError` naming the field."""
    path = Path(path)
    data = _read_json(path)
    if not isinstance(data, dict) or data.get("kind") != BASELINE_KIND:
        raise ConfigFileError(
            path,
            "kind" if isinstance(data, dict) else None,
            f"not an acord-bench consistency baseline (expected a JSON "
            f'object with "kind": "{BASELINE_KIND}"); {_regenerate(path)}',
        )
    try:
        return tomlfile.validate(Baseline, data, path)
    except ConfigFileError as exc:
        raise ConfigFileError(
            path, _shown(exc.field), f"{exc.problem}; fix it, or {_regenerate(path)}"
        ) from None


def _shown(field: str | None) -> str | None:
    """A dotted field as it may reach a terminal: a key the file made up may hold escape
    sequences or right-to-left overrides, which are written out as escapes instead."""
    if field is None or field.isprintable():
        return field
    return field.encode("unicode_escape").decode("ascii")
