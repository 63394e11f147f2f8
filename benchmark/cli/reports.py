"""The subcommands that measure and write a report under ``results/``: ``speed``,
``scene-report``, ``condition-report``, ``unseen-report``, ``learned-report``,
``ablation-report``, ``validity-report``, ``dynamics-report``, ``sweep-report`` and
``reliability-report``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from acord_bench.cli.common import command_line, csv_list, int_at_least, seeds, workers, workers_arg
from acord_bench.errors import AcordBenchError


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "speed",
        help="measure env steps/s (with and without paint) and milliseconds per consistency score",
    )
    p.add_argument("--scenario", default="heart")
    p.add_argument("--steps", type=int_at_least(1, "--steps"), default=2000)
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE",
        help="also write the measurements as JSON here",
    )
    p.add_argument("--force", action="store_true", help="replace a FILE acord-bench did not write")
    p.set_defaults(func=speed)

    p = sub.add_parser(
        "scene-report",
        help="trace the showcase matrix (shapes x press x pitch "
        "x drag), measure speed, write a markdown report",
    )
    p.add_argument("--out", type=Path, default=Path("results/scene.md"), metavar="FILE")
    p.add_argument("--no-speed", action="store_true", help="skip the speed measurement")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace a FILE acord-bench did not write (and write into its folder)",
    )
    p.set_defaults(func=_claiming(scene_report, folder=False))

    p = sub.add_parser(
        "condition-report",
        help="one controller on every scenario x user, with scores, paintings and style plots",
    )
    p.add_argument("--controller", required=True)
    p.add_argument("--seeds", type=seeds, default=list(range(5)))
    p.add_argument("--workers", type=workers_arg, default=None)
    p.add_argument("--out", type=Path, required=True, metavar="FILE.md")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace a FILE acord-bench did not write (and write into its folder)",
    )
    p.set_defaults(func=_claiming(condition_report, folder=False))

    from acord_bench.evaluation.learned_report import SECTIONS

    p = sub.add_parser(
        "unseen-report",
        help="ACORD on shapes it never trained on, against the tracer at the style ACORD held",
        description="Write FILE (markdown), a PNG per protocol and figures.json "
        "in FILE's stem folder.",
    )
    p.add_argument("--out", type=Path, default=Path("results/acord-unseen.md"), metavar="FILE")
    p.add_argument(
        "--protocol",
        action="append",
        choices=("paper", "open"),
        default=None,
        help="repeatable (default: paper and open)",
    )
    p.add_argument(
        "--policy",
        type=Path,
        default=None,
        metavar="MANIFEST",
        help="ACORD serves this policy (trained for the one --protocol given) "
        "instead of the shipped one",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace a FILE acord-bench did not write (and write into its folder)",
    )
    p.set_defaults(func=_claiming(unseen_report, folder=True))

    p = sub.add_parser(
        "learned-report",
        help="evaluate the shipped ACORD and style-library "
        "policies: maps, step response, completion, cost",
        description="Write DIR/acord.md, DIR/acord/figures.json and plots.",
    )
    p.add_argument("--out", type=Path, default=Path("results"), metavar="DIR")
    p.add_argument(
        "--episodes",
        type=int_at_least(1, "--episodes"),
        default=50,
        help="random-schedule episodes per shape",
    )
    p.add_argument(
        "--library-episodes",
        type=int_at_least(1, "--library-episodes"),
        default=10,
        help="per shape and style",
    )
    p.add_argument(
        "--runner-seeds",
        type=int_at_least(1, "--runner-seeds"),
        default=2,
        help="seeds per controller, shape and user in the runner section",
    )
    p.add_argument("--no-throughput", action="store_true")
    p.add_argument(
        "--protocol",
        default="paper",
        choices=("paper", "open"),
        help="evaluate under this protocol, with its policies (paper: acord-paper "
        "and library-paper-*; open: acord and library-*)",
    )
    p.add_argument(
        "--sections",
        type=csv_list,
        default=None,
        help=f"comma-separated subset of {','.join(SECTIONS)} to measure; the "
        "rest come from the earlier figures.json",
    )
    p.set_defaults(func=learned_report)

    p = sub.add_parser(
        "ablation-report",
        help="trained ACORD runs side by side (the ablations): "
        "completion, maps, step response, smoothness, "
        "training cost",
        description="Measure each run's policy on the heart and the house with "
        "learned-report's measurements; write FILE.md and its "
        "figures in FILE/.",
    )
    p.add_argument(
        "runs",
        nargs="*",
        type=Path,
        metavar="RUN",
        help="a `train acord` run directory (its policy.json) or a policy manifest",
    )
    p.add_argument("--out", type=Path, default=Path("results/acord-ablation.md"), metavar="FILE.md")
    p.add_argument(
        "--episodes",
        type=int_at_least(1, "--episodes"),
        default=10,
        help="random-schedule episodes per shape and run (default 10)",
    )
    p.add_argument(
        "--levels",
        type=int_at_least(2, "--levels"),
        default=11,
        help="levels of each k in the maps (default 11, as learned-report)",
    )
    p.add_argument("--title", default=None, help="the page's heading (default: the ablations')")
    p.add_argument(
        "--render-only",
        action="store_true",
        help="measure nothing: write FILE.md again from FILE/figures.json (after "
        "editing FILE/notes.md)",
    )
    p.add_argument(
        "--fresh",
        action="store_true",
        help="measure every RUN again (by default a RUN that FILE/figures.json "
        "measured from the same manifest, with the same parameters, is "
        "reused); use it after changing the measuring code",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace a FILE acord-bench did not write (and write into its folder)",
    )
    p.set_defaults(func=_claiming(ablation_report, folder=True))

    p = sub.add_parser(
        "validity-report",
        help="the paper's findings beside replicated simulated studies, under each protocol",
    )
    p.add_argument("--out", type=Path, default=Path("results/validity.md"), metavar="FILE")
    p.add_argument(
        "--protocols",
        type=csv_list,
        default=["paper", "open"],
        help="comma-separated protocols, each its own section (default: paper,open)",
    )
    p.add_argument(
        "--population",
        default="paper",
        metavar="NAME|FILE",
        help="the population participants are drawn from (default paper)",
    )
    p.add_argument(
        "--participants",
        type=int_at_least(3, "--participants"),
        default=23,
        metavar="N",
        help="participants per study (default 23, the paper's n)",
    )
    p.add_argument(
        "--replications",
        type=_counts,
        default=[100],
        metavar="R[,R]",
        help="simulated studies per protocol (default 100), or one count per protocol",
    )
    p.add_argument(
        "--store",
        type=Path,
        default=Path("out/validity"),
        metavar="DIR",
        help="the studies' resumable stores, one folder per protocol",
    )
    p.add_argument("--workers", type=workers_arg, default=None)
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="hide the progress bar (for a log file: it rewrites one line)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace a FILE acord-bench did not write (and write into its folder)",
    )
    p.set_defaults(func=_claiming(validity_report, folder=False))

    p = sub.add_parser(
        "sa-constants-report",
        help="shared autonomy's unsourced constants: fitted on a calibration "
        "persona, and the paper's verdicts with each halved and doubled",
    )
    p.add_argument(
        "--out", type=Path, default=Path("results/shared_autonomy_constants.md"), metavar="FILE"
    )
    p.add_argument(
        "--store",
        type=Path,
        default=Path("out/sa-constants"),
        metavar="DIR",
        help="the fit's and the studies' resumable stores",
    )
    p.add_argument(
        "--replications",
        type=int_at_least(1, "--replications"),
        default=20,
        metavar="R",
        help="simulated studies per variant (default 20)",
    )
    p.add_argument(
        "--studies-store",
        type=Path,
        default=None,
        metavar="FILE",
        help="the studies' results store (default DIR/studies.sqlite; a "
        "validity-report store of the same population reuses its episodes)",
    )
    p.add_argument(
        "--participants", type=int_at_least(3, "--participants"), default=23, metavar="N"
    )
    p.add_argument("--population", default="paper", metavar="NAME|FILE")
    p.add_argument("--workers", type=workers_arg, default=None)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace a FILE acord-bench did not write (and write into its folder)",
    )
    p.set_defaults(func=_claiming(sa_constants_report, folder=False))

    p = sub.add_parser(
        "dynamics-report",
        help="what the dynamic arm does to the tracing: "
        "tracking error against press, pitch rate and "
        "curvature, both arms paired, transfer",
        description="Write FILE (markdown), its plots and figures.json in FILE's stem folder.",
    )
    p.add_argument("--out", type=Path, default=Path("results/dynamics.md"), metavar="FILE")
    p.add_argument("--seeds", type=seeds, default=list(range(2)))
    p.add_argument(
        "--users", type=csv_list, default=None, help="comma-separated built-in users (default: all)"
    )
    p.add_argument(
        "--no-transfer",
        action="store_true",
        help="skip the shipped policies' transfer test (the slowest part)",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace a FILE acord-bench did not write (and write into its folder)",
    )
    p.set_defaults(func=_claiming(dynamics_report, folder=True))

    p = sub.add_parser(
        "perf",
        help="each part's speed as a ratio to the limit it rides on "
        "(raw PyBullet, the env alone, plain SAC, 1 worker)",
    )
    p.add_argument(
        "--json",
        type=Path,
        default=None,
        metavar="FILE",
        help="also write every measurement as JSON here",
    )
    p.add_argument("--no-training", action="store_true", help="skip ACORD vs plain SAC")
    p.add_argument("--no-ray", action="store_true", help="skip the Ray sweep")
    p.add_argument(
        "--research-scale",
        type=int,
        default=0,
        metavar="N",
        help="also build a synthetic store of N episodes (copies of DIR's "
        "--source store) and time its leaderboard and report",
    )
    p.add_argument(
        "--source",
        type=Path,
        default=Path("results/leaderboard/results.sqlite"),
        metavar="FILE",
        help="the store the synthetic episodes copy",
    )
    p.add_argument(
        "--curves",
        type=Path,
        default=None,
        metavar="DIR",
        help="also measure how cost grows (canvas resolution, shape length, "
        "sweep size; 1, 2 workers and Ray): plots, curves.md and curves.json "
        "in DIR",
    )
    p.add_argument(
        "--curves-only", action="store_true", help="with --curves: measure only the curves"
    )
    p.set_defaults(func=perf)

    p = sub.add_parser(
        "sweep-report",
        help="time the leaderboard sweep: 1 vs N workers, Ray vs local, SIGKILL and resume",
    )
    p.add_argument("--out", type=Path, default=Path("results/sweep.md"), metavar="FILE")
    p.add_argument(
        "--matrix",
        nargs=argparse.REMAINDER,
        default=[],
        help="extra `acord-bench run` options for the matrix",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace a FILE acord-bench did not write (and write into its folder)",
    )
    p.set_defaults(func=_claiming(sweep_report, folder=False))

    p = sub.add_parser(
        "reliability-report",
        help="run the reliability probes (hostile and careless inputs) and write their verdicts",
        description="Run every probe of benchmark/evaluation/"
        "reliability_probes.py, each in a sandbox of its own, 2 at "
        "a time, and write FILE (markdown): the verdict counts and "
        "one table per class.",
    )
    p.add_argument("--out", type=Path, default=Path("results/reliability.md"), metavar="FILE")
    p.add_argument(
        "--only",
        default=None,
        metavar="CLASS",
        help="run one class of probes (a section's title or its slug, e.g. plug-ins)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace a FILE acord-bench did not write (and write into its folder)",
    )
    p.set_defaults(func=_claiming(reliability_report, folder=False))


def _claiming(report: Any, *, folder: bool) -> Any:
    """``report``, after checking that its --out FILE (and, with ``folder``, the folder of
    figures beside it) is this tool's to write (:func:`acord_bench.outputs.claim_report`)."""

    def run(args: argparse.Namespace) -> int:
        from acord_bench.outputs import claim_report

        claim_report(args.out, force=args.force, folder=folder)
        return int(report(args) or 0)

    run.__name__ = run.__qualname__ = report.__name__
    return run


def speed(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.speed import measure_scene_speed
    from acord_bench.outputs import claim_report

    if args.out:  # before measuring: a file of the user's is refused at once, unchanged
        claim_report(args.out, force=args.force)
    report = measure_scene_speed(args.scenario, steps=args.steps)
    print(json.dumps(report, indent=2))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        # "made_by" first: claim_report knows the file as this tool's when it is run again
        args.out.write_text(json.dumps({"made_by": "acord-bench speed", **report}, indent=2) + "\n")
    return 0


def scene_report(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.scene import main_report

    print(f"wrote {main_report(args.out, with_speed=not args.no_speed)}")
    return 0


def condition_report(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.condition import write_condition_report

    path = write_condition_report(
        args.controller,
        args.out,
        seeds=args.seeds,
        workers=workers(args.workers),
        command=command_line(args),
    )
    print(f"wrote {path}")
    return 0


def learned_report(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.learned_report import evaluate_all

    path = evaluate_all(
        args.out,
        args.episodes,
        args.library_episodes,
        runner_seeds=range(args.runner_seeds),
        throughput=not args.no_throughput,
        sections=args.sections,
        protocol=args.protocol,
    )
    print(f"wrote {path}")
    return 0


def ablation_report(args: argparse.Namespace) -> int:
    from acord_bench.errors import BadArgumentError
    from acord_bench.evaluation.ablation import render_ablation_report, write_ablation_report

    if args.render_only:
        if args.runs:
            raise BadArgumentError("--render-only takes no RUN (it reads FILE/figures.json)")
        print(f"wrote {render_ablation_report(args.out)}")
        return 0
    if not args.runs:
        raise BadArgumentError("give at least one RUN (a run directory or a policy manifest)")
    path = write_ablation_report(
        args.runs,
        args.out,
        episodes=args.episodes,
        levels=args.levels,
        command=command_line(args),
        title=args.title,
        fresh=args.fresh,
    )
    print(f"wrote {path}")
    return 0


def _counts(text: str) -> list[int]:
    parse = int_at_least(1, "--replications")
    return [parse(part) for part in csv_list(text)]


def validity_report(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.validity import write_validity

    path = write_validity(
        args.out,
        store=args.store,
        population=args.population,
        participants=args.participants,
        replications=args.replications,
        workers=workers(args.workers),
        command=command_line(args),
        progress=not args.no_progress,
        protocols=args.protocols,
    )
    print(f"wrote {path}")
    return 0


def sa_constants_report(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.sa_constants import write_sa_constants

    path = write_sa_constants(
        args.out,
        store=args.store,
        replications=args.replications,
        participants=args.participants,
        population=args.population,
        workers=workers(args.workers),
        progress=not args.no_progress,
        command=command_line(args),
        studies_store=args.studies_store,
    )
    print(f"wrote {path}")
    return 0


def dynamics_report(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.dynamics_report import write_dynamics

    path = write_dynamics(
        args.out,
        seeds=args.seeds,
        users=args.users,
        transfer=not args.no_transfer,
        command=command_line(args),
        progress=not args.no_progress,
    )
    print(f"wrote {path} and its plots in {path.parent / path.stem}/")
    return 0


def perf(args: argparse.Namespace) -> int:
    import tempfile

    from acord_bench.evaluation.perf import measure, parts_tables, research_scale, table, write_json

    if args.curves_only and args.curves is None:
        raise AcordBenchError("--curves-only needs --curves DIR (where the plots go)")
    with tempfile.TemporaryDirectory() as tmp:
        if args.curves is not None:
            from acord_bench.evaluation.perf_curves import measure_curves, write_curves

            path = write_curves(measure_curves(Path(tmp), ray=not args.no_ray), args.curves)
            print(f"wrote {path} and its plots")
            if args.curves_only:
                return 0
        report = measure(Path(tmp), training=not args.no_training, ray=not args.no_ray)
        if args.research_scale:
            report["research_scale"] = research_scale(args.research_scale, args.source, Path(tmp))
    print("\n".join(table(report)))
    print()
    print("\n".join(parts_tables(report)))
    if args.json:
        write_json(report, args.json)
        print(f"wrote {args.json}")
    return 0


def unseen_report(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.unseen import compare, write_report

    protocols = args.protocol or ["paper", "open"]
    if args.policy is not None and len(protocols) != 1:
        from acord_bench.errors import BadArgumentError

        raise BadArgumentError(
            "unseen-report --policy: name the one protocol the policy was "
            "trained for (--protocol paper or --protocol open)"
        )
    results = [compare(protocol, policy=args.policy) for protocol in protocols]
    path = write_report(results, args.out, command_line())
    print(path.read_text())
    return 0


def sweep_report(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.sweep_timing import measure_sweep

    path = measure_sweep(args.out, args.matrix)
    print(path.read_text())
    return 0


def reliability_report(args: argparse.Namespace) -> int:
    import sys

    from acord_bench.evaluation.reliability import PASSING, Outcome, select
    from acord_bench.evaluation.reliability_page import write_reliability
    from acord_bench.evaluation.reliability_probes import PROBES

    total = len(select(PROBES, args.only))  # an unknown --only fails here, before any run
    done = 0

    def progress(outcome: Outcome) -> None:
        nonlocal done
        done += 1
        mark = "" if outcome.verdict in PASSING else "  <-- "
        print(
            f"[{done}/{total}] {outcome.verdict:17} {outcome.probe.name}{mark}",
            file=sys.stderr,
            flush=True,
        )

    outcomes = write_reliability(
        args.out, only=args.only, command=command_line(args), progress=progress
    )
    failing = sum(o.verdict not in PASSING for o in outcomes)
    print(f"wrote {args.out}: {len(outcomes)} probes, {failing} not passing")
    return 0
