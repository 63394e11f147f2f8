"""The subcommands that measure and write a report under ``results/`` (but the learned
policies' reports, :mod:`acord_bench.cli.learned_reports`): ``speed``, ``scene-report``,
``condition-report``, ``validity-report``, ``sa-constants-report``, ``dynamics-report``,
``perf``, ``sweep-report`` and ``reliability-report``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from acord_bench.cli.common import (
    add_force_option,
    add_out_option,
    add_scenario_and_user_options,
    command_line,
    csv_list,
    int_at_least,
    seeds,
    set_claimed_report,
    workers,
    workers_arg,
)
from acord_bench.errors import AcordBenchError


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "speed",
        help="measure env steps/s (with and without paint) and milliseconds per consistency score",
    )
    p.add_argument("--scenario", default="heart")
    p.add_argument("--steps", type=int_at_least(1, "--steps"), default=2000)
    add_out_option(p, None, help="also write the measurements as JSON here")
    add_force_option(p, help="replace a FILE acord-bench did not write")
    p.set_defaults(func=speed)

    p = sub.add_parser(
        "scene-report",
        help="trace the showcase matrix (shapes x press x pitch "
        "x drag), measure speed, write a markdown report",
    )
    add_out_option(p, "results/scene.md")
    p.add_argument("--no-speed", action="store_true", help="skip the speed measurement")
    set_claimed_report(p, scene_report, folder=False)

    p = sub.add_parser(
        "condition-report",
        help="one controller on every scenario x user, with scores, paintings and style plots",
    )
    p.add_argument("--controller", required=True)
    add_scenario_and_user_options(p)
    p.add_argument("--seeds", type=seeds, default=list(range(5)))
    p.add_argument("--workers", type=workers_arg, default=None)
    add_out_option(p, None, metavar="FILE.md", required=True)
    set_claimed_report(p, condition_report, folder=False)

    p = sub.add_parser(
        "validity-report",
        help="the paper's findings beside replicated simulated studies, under each protocol",
    )
    add_out_option(p, "results/validity.md")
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
    set_claimed_report(p, validity_report, folder=False)

    p = sub.add_parser(
        "sa-constants-report",
        help="shared autonomy's unsourced constants: fitted on a calibration "
        "persona, and the paper's verdicts with each halved and doubled",
    )
    add_out_option(p, "results/shared_autonomy_constants.md")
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
    set_claimed_report(p, sa_constants_report, folder=False)

    p = sub.add_parser(
        "dynamics-report",
        help="what the dynamic arm does to the tracing: "
        "tracking error against press, pitch rate and "
        "curvature, both arms paired, transfer",
        description="Write FILE (markdown), its plots and figures.json in FILE's stem folder.",
    )
    add_out_option(p, "results/dynamics.md")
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
    set_claimed_report(p, dynamics_report, folder=True)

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
    p.add_argument(
        "--page",
        type=Path,
        default=None,
        metavar="FILE",
        help="also write the performance page (Markdown: the targets, a 100-replication "
        "study's cost, the cluster bound, the growth plots of --curves DIR) here",
    )
    p.add_argument(
        "--from",
        dest="from_json",
        type=Path,
        default=None,
        metavar="JSON",
        help="measure nothing: write --page from a report an earlier --json wrote "
        "(and the curves already in --curves DIR)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="every measurement at its smallest: a check that perf runs end to end, "
        "not figures to report",
    )
    add_force_option(
        p, help="replace a --page FILE or write into a --curves DIR acord-bench did not write"
    )
    p.set_defaults(func=perf)

    p = sub.add_parser(
        "sweep-report",
        help="time the leaderboard sweep: 1 vs N workers, Ray vs local, SIGKILL and resume",
    )
    add_out_option(p, "results/sweep.md")
    p.add_argument(
        "--matrix",
        nargs=argparse.REMAINDER,
        default=[],
        help="extra `acord-bench run` options for the matrix",
    )
    set_claimed_report(p, sweep_report, folder=False)

    p = sub.add_parser(
        "reliability-report",
        help="run the reliability probes (hostile and careless inputs) and write their verdicts",
        description="Run every probe of benchmark/evaluation/"
        "reliability_probes.py, each in a sandbox of its own, 2 at "
        "a time, and write FILE (markdown): the verdict counts and "
        "one table per class.",
    )
    add_out_option(p, "results/reliability.md")
    p.add_argument(
        "--only",
        default=None,
        metavar="CLASS",
        help="run one class of probes (a section's title or its slug, e.g. plug-ins)",
    )
    set_claimed_report(p, reliability_report, folder=False)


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
        args.out.write_text(
            json.dumps({"made_by": "acord-bench speed", **report}, indent=2) + "\n",
            encoding="utf-8",
        )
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
        scenarios=args.scenarios,
        users=args.users,
        seeds=args.seeds,
        workers=workers(args.workers),
        command=command_line(args),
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
    from acord_bench.scenarios.users import load_user

    for user in args.users or ():  # every name known before the first episode runs
        load_user(user)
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


def _claim_perf_json(path: Path, *, force: bool) -> None:
    """``--json FILE``: new, or a perf report (its own earlier one); else only with --force."""
    from acord_bench.evaluation.perf_table import read_json

    if path.is_dir():
        raise AcordBenchError(f"--json {path} is a folder; give the report's file name")
    if path.is_file() and not force:
        try:
            read_json(path)
        except AcordBenchError:
            raise AcordBenchError(
                f"--json {path} exists and is not a perf report acord-bench wrote; choose "
                "another file, or pass --force to replace it"
            ) from None


def perf(args: argparse.Namespace) -> int:
    import tempfile

    from acord_bench.cli.common import command_line
    from acord_bench.evaluation.perf_page import write_page
    from acord_bench.evaluation.perf_table import parts_tables, read_json, table, write_json
    from acord_bench.outputs import claim_folder, claim_report

    if args.curves_only and args.curves is None:
        raise AcordBenchError("--curves-only needs --curves DIR (where the plots go)")
    if args.from_json is not None and args.page is None:
        raise AcordBenchError("--from JSON writes the page: give --page FILE too")
    if args.page is not None:
        claim_report(args.page, force=args.force)
    if args.json is not None and args.from_json is None:  # claimed before the measuring
        _claim_perf_json(Path(args.json), force=args.force)
    if args.curves is not None and args.from_json is None:
        claim_folder(args.curves, force=args.force, what="--curves", ours_if=("curves.json",))
    if args.from_json is not None:
        assert args.page is not None  # refused above without it
        report = read_json(args.from_json)
        command = str(report.get("command") or "acord-bench perf")
        try:
            write_page(
                report, args.page, command=command, json_path=args.from_json, curves_dir=args.curves
            )
        except (KeyError, TypeError, IndexError) as exc:  # a report of other fields
            raise AcordBenchError(
                f"--from {args.from_json} is not a complete perf report ({type(exc).__name__}: "
                f"{exc}); give the file `acord-bench perf --json FILE` wrote"
            ) from None
        print(f"wrote {args.page}")
        return 0
    from acord_bench.evaluation.perf import QUICK, Sizes, measure
    from acord_bench.evaluation.perf_scale import research_scale
    from acord_bench.provenance import capture_provenance

    command = command_line(args)
    provenance = capture_provenance()  # the curves' and the figures': the code of the start
    with tempfile.TemporaryDirectory() as tmp:
        if args.curves is not None:
            from acord_bench.evaluation.perf_curves import measure_curves, write_curves

            curves = measure_curves(
                Path(tmp), ray=not args.no_ray, quick=args.quick, provenance=provenance
            )
            path = write_curves(curves, args.curves)
            print(f"wrote {path} and its plots")
            if args.curves_only:
                return 0
        report = measure(
            Path(tmp),
            training=not args.no_training,
            ray=not args.no_ray,
            sizes=QUICK if args.quick else Sizes(),
            provenance=provenance,
        )
        report["command"] = command
        if args.research_scale:
            report["research_scale"] = research_scale(args.research_scale, args.source, Path(tmp))
    print("\n".join(table(report)))
    print()
    print("\n".join(parts_tables(report)))
    if args.json:
        write_json(report, args.json)
        print(f"wrote {args.json}")
    if args.page is not None:
        write_page(report, args.page, command=command, json_path=args.json, curves_dir=args.curves)
        print(f"wrote {args.page}")
    return 0


def sweep_report(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.sweep_timing import measure_sweep

    path = measure_sweep(args.out, args.matrix)
    print(path.read_text(encoding="utf-8"))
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
