"""``acord-bench sa-constants-report``: shared autonomy's three unsourced constants, fitted on
a calibration persona no population uses, and the paper's verdicts under each halved and
doubled.

- **The fit.** Javdani et al. publish the Huber costs but not how one unit of a style axis
  compares with a metre of end-effector travel (``metres_per_unit``), nor a goal-switching
  rate for goals that are not terminal (``switch_rate``), nor this port's approach rate of
  the assistance (``assist_gain``). They are fitted here: a grid over the three, every point
  scored by the mean intent error (how closely the painted style follows the request: what
  the assistance is for) of the ``calibration`` persona (``personas.toml``; no built-in user
  and no population draws it) pursuing four built-in intents on two shapes no study uses
  (``CALIBRATION_SHAPES``). The best point is the fit; the controller's defaults are set to it
  by hand, and the page says whether they are.
- **The sensitivity.** A simulated study (:mod:`acord_bench.evaluation.study`) with each
  constant at half and at twice its value, the other two at theirs, beside the same study at
  the defaults: the share of studies reproducing each finding that involves shared autonomy,
  and which verdicts move (the most common verdict changes).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from acord_bench.provenance import Provenance

#: The three constants and the controller's defaults (``assist_gain`` from this fit; the
#: other two are priors the fit cannot tell apart: see the page's profile table).
CONSTANTS: dict[str, float] = {"metres_per_unit": 0.5, "switch_rate": 0.1, "assist_gain": 1.0}
#: The fit's grid (each axis a few octaves around the default).
GRID: dict[str, tuple[float, ...]] = {
    "metres_per_unit": (0.25, 0.5, 1.0, 2.0),
    "switch_rate": (0.025, 0.05, 0.1, 0.2, 0.4, 0.8),
    "assist_gain": (0.5, 1.0, 2.0, 4.0, 8.0),
}
CALIBRATION_PERSONA = "calibration"
CALIBRATION_INTENTS = ("steps", "sweep", "between", "return")
#: Shapes neither the paper nor the simulated studies use.
CALIBRATION_SHAPES = ("triangle", "wave")
CALIBRATION_SEEDS = (0,)


@dataclass(frozen=True)
class FitPoint:
    constants: dict[str, float]
    intent_error: float
    coverage: float
    consistency: float
    episodes: int


def calibration_users(folder: Path) -> list[str]:
    """User files pairing the calibration persona with each calibration intent (written
    into ``folder``; the sweep reads them like any user file)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for intent in CALIBRATION_INTENTS:
        path = folder / f"calibration-{intent}.toml"
        path.write_text(
            f'[user]\nname = "calibration-{intent}"\n'
            f'description = "The calibration persona on the {intent} intent."\n'
            f'persona = "{CALIBRATION_PERSONA}"\nintent = "{intent}"\n',
            encoding="utf-8",
        )
        paths.append(str(path))
    return paths


def fit(
    store_path: Path,
    users: Sequence[str],
    *,
    workers: int = 2,
    progress: bool = True,
    protocol: str = "paper",
    provenance: Provenance | None = None,
) -> list[FitPoint]:
    """Every grid point's calibration scores, best (lowest intent error) first (the rows
    record ``provenance``'s versions: the run's start, taken here without one)."""
    import dataclasses

    from acord_bench.store import ResultsStore, lock_store
    from acord_bench.sweep.engine import plan, run_sweep

    base = list(
        plan(
            ["shared_autonomy"],
            list(CALIBRATION_SHAPES),
            list(users),
            list(CALIBRATION_SEEDS),
            protocols=[protocol],
        )
    )
    points = [dict(zip(GRID, values)) for values in itertools.product(*GRID.values())]
    jobs = [(p, dataclasses.replace(j, controller_kwargs=dict(p))) for p in points for j in base]
    with lock_store(Path(store_path)), ResultsStore(store_path) as st:
        run_sweep(
            [j for _, j in jobs], st, workers=workers, progress=progress, provenance=provenance
        )
        by_key = {r.key: r for r in st.rows(j.key for _, j in jobs)}
    out = []
    for p in points:
        rows = [by_key[j.key] for q, j in jobs if q is p and j.key in by_key]
        ok = [r for r in rows if r.status == "ok"]

        def mean(metric: str, ok: list[Any] = ok) -> float:
            vals = [float(r.scores[metric]) for r in ok if r.scores.get(metric) is not None]
            return float(np.mean(vals)) if vals else math.nan

        out.append(
            FitPoint(p, mean("intent_error"), mean("coverage"), mean("consistency"), len(ok))
        )
    return sorted(out, key=lambda f: (math.isnan(f.intent_error), f.intent_error))


def variants(defaults: dict[str, float] | None = None) -> list[tuple[str, float, dict]]:
    """(constant, factor, shared autonomy's keyword arguments) for each halved and doubled."""
    defaults = defaults or CONSTANTS
    return [
        (name, factor, {name: defaults[name] * factor})
        for name in defaults
        for factor in (0.5, 2.0)
    ]


def write_sa_constants(
    out_md: Path,
    *,
    store: Path,
    replications: int = 20,
    participants: int = 23,
    population: str = "paper",
    workers: int = 2,
    progress: bool = True,
    command: str = "acord-bench sa-constants-report",
    studies_store: Path | None = None,
) -> Path:
    """Fit, then the sensitivity studies (in ``studies_store``, default ``store``/studies.sqlite:
    a validity run's store of the same population and protocol gives the defaults' column
    for free)."""
    from acord_bench.evaluation.findings import FINDINGS
    from acord_bench.evaluation.study import StudyDesign, run_study, summarise
    from acord_bench.evaluation.study_report import VERDICTS
    from acord_bench.outputs import claim_folder, md_code, md_text
    from acord_bench.provenance import capture_provenance

    claim_folder(store, what="--store", ours_if=("*.sqlite",), can_force=False)
    provenance = capture_provenance()  # the code this report runs is the code of its start
    users = calibration_users(store / "calibration-users")
    points = fit(
        store / "calibration.sqlite",
        users,
        workers=workers,
        progress=progress,
        provenance=provenance,
    )
    best = points[0]
    at_default = next(p for p in points if p.constants == CONSTANTS)
    sa_findings = [f for f in FINDINGS if "shared_autonomy" in (f.a, f.b)]

    def study(kwargs: dict[str, Any]) -> dict[str, Any]:
        design = StudyDesign(
            population=population,
            participants=participants,
            replications=replications,
            controller_kwargs={"shared_autonomy": kwargs} if kwargs else {},
        )
        table = run_study(
            design,
            studies_store or store / "studies.sqlite",
            workers=workers,
            progress=progress,
            provenance=provenance,
        )
        return {s.finding.claim: s for s in summarise(table, sa_findings)}

    base = study({})
    columns = [("defaults", base)] + [
        (f"{name} x{factor:g}", study(kw)) for name, factor, kw in variants()
    ]

    def cell(s: Any, ref: Any) -> str:
        top = max(VERDICTS, key=s.share)
        moved = top != max(VERDICTS, key=ref.share)
        text = f"{top} {100 * s.share(top):.0f} %"
        return f"**{text}**" if moved else text

    fit_lines = [
        "| " + " | ".join(GRID) + " | intent error | coverage | consistency | episodes |",
        "|" + "---|" * (len(GRID) + 4),
    ]
    for p in points[:8] + ([at_default] if at_default not in points[:8] else []):
        mark = " (defaults)" if p.constants == CONSTANTS else ""
        fit_lines.append(
            "| "
            + " | ".join(f"{p.constants[k]:g}" for k in GRID)
            + f" | {p.intent_error:.4f}{mark} | {p.coverage:.3f} | "
            f"{p.consistency:.3f} | {p.episodes} |"
        )
    widest = max(len(v) for v in GRID.values())
    profile = [
        "| constant | " + " | ".join(f"value {i + 1}" for i in range(widest)) + " | spread |",
        "|---|" + "---|" * (widest + 1),
    ]
    for name, values in GRID.items():
        best_at = [
            min(
                (
                    p.intent_error
                    for p in points
                    if p.constants[name] == v and math.isfinite(p.intent_error)
                ),
                default=math.nan,
            )
            for v in values
        ]
        cells = [
            f"{v:g}: {e:.4f}" + (" (default)" if v == CONSTANTS[name] else "")
            for v, e in zip(values, best_at)
        ]
        cells += [""] * (widest - len(cells))
        spread = max(best_at) - min(best_at)
        profile.append(f"| {name} | " + " | ".join(cells) + f" | {spread:.4f} |")
    head = "| finding | " + " | ".join(md_text(c) for c, _ in columns) + " |"
    sens = [head, "|---|" + "---|" * len(columns)]
    for f in sa_findings:
        ref = base[f.claim]
        sens.append(
            f"| {md_text(f.claim)} | "
            + " | ".join(cell(col[f.claim], ref) for _, col in columns)
            + " |"
        )
    moved = sum(c.startswith("**") for line in sens[2:] for c in line.split(" | "))
    same = best.constants == CONSTANTS
    lines = [
        "# Shared autonomy's constants: fitted on a calibration persona, and their sensitivity",
        "",
        f"Made by `{command}` on {provenance.machine}; git {provenance.git_commit}.",
        "",
        "## The fit",
        "",
        f"The `{CALIBRATION_PERSONA}` persona (no built-in user, no population draws it) on "
        f"the intents {', '.join(CALIBRATION_INTENTS)}, on {', '.join(CALIBRATION_SHAPES)} "
        f"(shapes no study uses), seeds {', '.join(map(str, CALIBRATION_SEEDS))}, under "
        "`paper`; every grid point scored by the mean intent error (lower is better). The "
        f"best {min(8, len(points))} points, and the defaults:",
        "",
        *fit_lines,
        "",
        (
            "The controller's defaults are the fit's best point."
            if same
            else f"The best point is {best.constants} (intent error "
            f"{best.intent_error:.4f} against {at_default.intent_error:.4f} at the defaults)."
        ),
        "",
        "Each constant's profile: at each of its values, the best intent error over the other "
        "two. A constant whose profile spreads little is one the fit cannot tell apart; its "
        "default is then a prior, and the sensitivity below says what it decides.",
        "",
        *profile,
        "",
        "## The sensitivity",
        "",
        f"{replications} simulated studies of {participants} participants of "
        f"`{md_code(population)}` under `paper`, each constant halved and doubled with the "
        "others at their defaults. Each cell: the most common verdict over the studies and "
        "its share; **bold** where it differs from the defaults' column "
        f"({moved} cells).",
        "",
        *sens,
        "",
    ]
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.write_text("\n".join(lines), encoding="utf-8")
    return out_md


__all__ = [
    "CALIBRATION_INTENTS",
    "CALIBRATION_PERSONA",
    "CALIBRATION_SHAPES",
    "CONSTANTS",
    "GRID",
    "FitPoint",
    "calibration_users",
    "fit",
    "variants",
    "write_sa_constants",
]
