"""``acord-bench simulate-study``: replicated simulated studies of a population, and the
power of each of the paper's findings."""

from __future__ import annotations

import argparse

from acord_bench.cli.common import (
    add_force_option,
    add_out_option,
    command_line,
    csv_list,
    int_at_least,
    workers,
    workers_arg,
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate-study",
        help="R simulated studies of n participants: how often each paper finding holds",
        description="Draw R independent studies of n participants from a population, run "
        "every participant on every scenario under every controller (resumable: "
        "episodes already in DIR's store are not run again), and write "
        "DIR/study.md: for each of the paper's findings the share of studies "
        "reproducing, reversing or inconclusive, the median BF10, d_z with its "
        "spread, and the participants needed for 80 % of studies at BF10 > 3.",
    )
    p.add_argument(
        "--population",
        default="paper",
        metavar="NAME|FILE",
        help="a built-in population (paper) or a population .toml (default paper)",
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
        type=int_at_least(1, "--replications"),
        default=20,
        metavar="R",
        help="independent studies (default 20)",
    )
    p.add_argument(
        "--protocol",
        default="paper",
        metavar="NAME|FILE",
        help="paper (default), open, paper-dynamic, open-dynamic or a protocol .toml",
    )
    p.add_argument(
        "--controllers",
        type=csv_list,
        default=None,
        help="comma-separated (default: the paper's three, library,shared_autonomy,acord)",
    )
    p.add_argument(
        "--scenarios",
        type=csv_list,
        default=None,
        help="comma-separated (default: the paper's heart,house)",
    )
    p.add_argument(
        "--workers",
        type=workers_arg,
        default=None,
        help="parallel episodes on the local backend (default: the number of CPU cores; "
        "on Ray, the cluster's CPUs)",
    )
    p.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="where the episodes run: worker processes here (local, default) or a Ray "
        "cluster; the store is the same, so a study stopped on one resumes on either",
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster address, host:port as `ray start --head` printed (with "
        "--backend ray; default: a Ray started here for this run)",
    )
    add_out_option(
        p,
        "out/study",
        metavar="DIR",
        help="the study's folder (created if missing; a folder an earlier run "
        "made is resumed; a folder of other files is refused unless --force)",
    )
    add_force_option(p, help="write into an --out folder that holds files acord-bench did not make")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from acord_bench.errors import BadArgumentError
    from acord_bench.evaluation.study import STUDY_CONTROLLERS, STUDY_SCENARIOS, StudyDesign
    from acord_bench.evaluation.study_report import simulate_study

    if args.address is not None and args.backend != "ray":
        raise BadArgumentError(
            "--address is the Ray cluster's address: give it with "
            "--backend ray (the local backend has none)"
        )
    design = StudyDesign(
        population=args.population,
        participants=args.participants,
        replications=args.replications,
        protocol=args.protocol,
        controllers=tuple(args.controllers or STUDY_CONTROLLERS),
        scenarios=tuple(args.scenarios or STUDY_SCENARIOS),
    )
    path = simulate_study(
        design,
        args.out,
        workers=workers(args.workers),
        backend=args.backend,
        address=args.address,
        progress=not args.quiet,
        command=command_line(args),
        force=args.force,
    )
    print(path.read_text(encoding="utf-8").split("\n\n| the paper's finding")[0].strip())
    print(f"\nwrote {path} (and findings.csv, studies.csv, verdicts.png beside it)")
    return 0
