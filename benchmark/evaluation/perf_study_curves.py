"""How a simulated study's cost grows (``acord-bench perf --curves DIR``): ``simulate-study``
of the paper's three controllers with 1 and 2 workers, local and on Ray (the scaling curve),
and its cost as participants, replications and the arm (kinematic ``paper`` against dynamic
``paper-dynamic``) grow. Each point is a study run into a fresh folder and timed by part
(:func:`~acord_bench.evaluation.perf_study.timed_study`); the tables go in ``curves.md``,
the plots beside it (``study_scaling.png``, ``study_growth.png``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class StudyCurveSizes:
    """The studies the curves run."""

    scaling: tuple[int, int] = (23, 1)  #: (participants, replications) of the scaling curve
    workers: tuple[int, ...] = (1, 2)
    participants: tuple[int, ...] = (4, 8, 16)  #: at 1 replication
    replications: tuple[int, ...] = (1, 2, 4)  #: at ``replications_at`` participants
    replications_at: int = 4
    arm_participants: tuple[int, ...] = (4, 8)  #: at 1 replication, on each arm


#: The smallest curves (``perf --quick``): a check that they run, not figures to report.
QUICK_STUDY_CURVES = StudyCurveSizes(
    scaling=(3, 1),
    participants=(3, 4),
    replications=(1, 2),
    replications_at=3,
    arm_participants=(3,),
)
ARMS = ("paper", "paper-dynamic")


def _point(run: dict[str, Any], design: Any) -> dict[str, Any]:
    episodes = int(run["ran"])
    fixed = run["plan_s"] + run["table_s"] + run["analysis_s"] + run["files_s"]
    return {
        "participants": design.participants,
        "replications": design.replications,
        "protocol": design.protocol,
        "backend": run["backend"],
        "workers": run["workers"],
        "episodes": episodes,
        "total_s": run["total_s"],
        "startup_s": run["startup_s"],
        "sweep_s": run["sweep_s"],
        "fixed_s": fixed,
        "episodes_per_s": run["episodes_per_s"],
        "steady_episodes_per_s": run["steady_episodes_per_s"],
        "sweep_fixed_s": run["fixed_s"],
        "s_per_episode": run["sweep_s"] / episodes if episodes else math.nan,
    }


def study_scaling(
    out_root: Path, sizes: StudyCurveSizes = StudyCurveSizes(), *, ray: bool = True
) -> list[dict[str, Any]]:
    """The same study with each number of workers, on the local pool and on Ray."""
    from acord_bench.evaluation.perf_study import timed_study
    from acord_bench.evaluation.study import StudyDesign

    participants, replications = sizes.scaling
    design = StudyDesign(participants=participants, replications=replications)
    out = []
    for backend in ("local", "ray") if ray else ("local",):
        for workers in sizes.workers:
            folder = out_root / f"scaling-{backend}-{workers}"
            try:
                run = timed_study(design, folder, backend=backend, workers=workers)
            except Exception as exc:  # Ray missing or failing to start: the table says so
                if backend != "ray":
                    raise
                out.append({"backend": backend, "workers": workers, "error": str(exc)})
                continue
            out.append(_point(run, design))
    return out


def study_growth(
    out_root: Path, sizes: StudyCurveSizes = StudyCurveSizes(), *, workers: int = 2
) -> dict[str, list[dict[str, Any]]]:
    """A study's cost as its participants, its replications and its arm change (2 workers)."""
    from acord_bench.evaluation.perf_study import timed_study
    from acord_bench.evaluation.study import StudyDesign

    def run(name: str, design: Any) -> dict[str, Any]:
        folder = out_root / f"growth-{name}-{design.participants}x{design.replications}"
        return _point(timed_study(design, folder, workers=workers), design)

    return {
        "participants": [
            run("participants", StudyDesign(participants=p, replications=1))
            for p in sizes.participants
        ],
        "replications": [
            run("replications", StudyDesign(participants=sizes.replications_at, replications=r))
            for r in sizes.replications
        ],
        "arms": [
            run(arm, StudyDesign(participants=p, replications=1, protocol=arm))
            for arm in ARMS
            for p in sizes.arm_participants
        ],
    }


def write_study_curves(curves: dict[str, Any], folder: Path) -> list[str]:
    """The two plots in ``folder``, and the Markdown of their tables."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scaling = [p for p in curves.get("study_scaling", []) if "error" not in p]
    growth = curves.get("study_growth", {})
    lines: list[str] = []
    if scaling:
        fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
        for backend in ("local", "ray"):
            pts = [p for p in scaling if p["backend"] == backend]
            if pts:
                label = "local pool" if backend == "local" else "Ray (started cluster)"
                line = ax.plot(
                    [p["workers"] for p in pts],
                    [p["steady_episodes_per_s"] for p in pts],
                    marker="o",
                    label=f"{label}, steady",
                )
                ax.plot(
                    [p["workers"] for p in pts],
                    [p["episodes_per_s"] for p in pts],
                    marker="o",
                    ls=":",
                    color=line[0].get_color(),
                    label=f"{label}, whole run (start-up included)",
                )
        base = [p for p in scaling if p["backend"] == "local" and p["workers"] == 1]
        if base:
            ws = sorted({p["workers"] for p in scaling})
            rate = base[0]["steady_episodes_per_s"]
            ax.plot(
                ws,
                [rate * w for w in ws],
                ls="--",
                color="grey",
                label="linear (1 worker steady x n)",
            )
        ax.set_xlabel("workers")
        ax.set_ylabel("episodes per second")
        p0 = scaling[0]
        ax.set_title(
            f"simulate-study {p0['participants']} x {p0['replications']}: throughput vs workers"
        )
        ax.set_xticks(sorted({p["workers"] for p in scaling}))
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(folder / "study_scaling.png")
        plt.close(fig)
        lines += [
            f"### simulate-study {p0['participants']} participants x {p0['replications']} "
            "replication(s), the paper's three controllers: workers and backends",
            "",
            "Steady: the episodes finished once every worker had finished its first, per second "
            "from then to the last; fixed: the episodes' part less its episodes at that rate "
            "(the workers' start-up and end).",
            "",
            "| backend | workers | episodes | total s | Ray start-up s | episodes s | "
            "episodes/s | steady episodes/s | fixed s |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for p in scaling:
            lines.append(
                f"| {p['backend']} | {p['workers']} | {p['episodes']} | {p['total_s']:.1f} | "
                f"{p['startup_s']:.1f} | {p['sweep_s']:.1f} | {p['episodes_per_s']:.2f} | "
                f"{p['steady_episodes_per_s']:.2f} | {p['sweep_fixed_s']:.1f} |"
            )
        lines += ["", "![study scaling](study_scaling.png)", ""]
    if growth:
        fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
        names = {
            "participants": "participants (1 replication, paper)",
            "replications": "replications (paper)",
        }
        for key, label in names.items():
            pts = growth.get(key, [])
            ax.plot(
                [p["episodes"] for p in pts], [p["total_s"] for p in pts], marker="o", label=label
            )
        for arm in ARMS:
            pts = [p for p in growth.get("arms", []) if p["protocol"] == arm]
            ax.plot(
                [p["episodes"] for p in pts],
                [p["total_s"] for p in pts],
                marker="s",
                ls=":",
                label=f"arm: {arm} (1 replication)",
            )
        ax.set_xlabel("episodes in the study")
        ax.set_ylabel("seconds, the whole simulate-study (2 workers)")
        ax.set_title("simulate-study cost vs its size")
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(folder / "study_growth.png")
        plt.close(fig)
        lines += [
            "### simulate-study cost vs participants, replications and arm (2 workers)",
            "",
            "| grows | participants | replications | protocol | episodes | total s | "
            "episodes s | s per episode | plan + table + analysis + files s |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for key in ("participants", "replications", "arms"):
            for p in growth.get(key, []):
                lines.append(
                    f"| {key} | {p['participants']} | {p['replications']} | {p['protocol']} | "
                    f"{p['episodes']} | {p['total_s']:.1f} | {p['sweep_s']:.1f} | "
                    f"{p['s_per_episode']:.3f} | {p['fixed_s']:.1f} |"
                )
        lines += ["", "![study growth](study_growth.png)", ""]
    return lines
