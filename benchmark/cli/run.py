"""``acord-bench run``: the leaderboard sweep."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from acord_bench.cli.common import (
    FORCE_FOLDER,
    add_force_option,
    add_out_option,
    add_scenario_and_user_options,
    command_line,
    csv_list,
    number_in,
    seeds,
    workers,
    workers_arg,
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="the leaderboard: every controller x scenario x user x seed",
        description="Run a sweep (resumable: episodes already in DIR's store "
        "are not run again) and write DIR/leaderboard.md, "
        "DIR/results.csv and DIR/report/index.html.",
    )
    p.add_argument(
        "--protocol",
        type=csv_list,
        default=["paper"],
        metavar="NAME[,NAME]",
        help="paper (default: one painting policy moves x-y for every controller; "
        "they command press and pitch), open (each controller commands all "
        "four axes), paper-dynamic / open-dynamic (the same on the dynamic "
        "arm), a protocol .toml, or several comma-separated (each gets its own "
        "leaderboard section)",
    )
    p.add_argument(
        "--controllers",
        type=csv_list,
        default=None,
        help="comma-separated names or module:Class (default: every registered)",
    )
    add_scenario_and_user_options(p)
    p.add_argument(
        "--seeds",
        type=seeds,
        default=list(range(5)),
        help="a count (5: seeds 0-4, the default), a list (0,3,7) or a range (2-5)",
    )
    p.add_argument(
        "--workers",
        type=workers_arg,
        default=None,
        help="parallel episodes (default: the number of CPU cores)",
    )
    p.add_argument("--backend", choices=["local", "ray"], default="local")
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster address (with --backend ray; default: a local Ray)",
    )
    p.add_argument("--no-report", action="store_true", help="skip the HTML report")
    p.add_argument(
        "--episode-timeout",
        type=number_in(0, None, "--episode-timeout", above=True),
        default=600.0,
        metavar="SECONDS",
        help="wall-clock limit of one episode (default 600); an episode over it is "
        "stopped and recorded as failure 'timeout'",
    )
    p.add_argument(
        "--yes",
        action="store_true",
        help="run a sweep of more than 100,000 episodes without asking",
    )
    add_out_option(
        p,
        "out/leaderboard",
        metavar="DIR",
        help="the run's folder: created if missing; a folder an earlier run made "
        "is resumed (episodes in its store are not run again); a folder of "
        "other files is refused unless --force",
    )
    add_force_option(p, help=FORCE_FOLDER)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from acord_bench.sweep.leaderboard_run import run_leaderboard

    if args.address is not None and args.backend != "ray":
        from acord_bench.errors import BadArgumentError

        raise BadArgumentError(
            "--address is the Ray cluster's address: give it with "
            "--backend ray (the local backend has none)"
        )

    result = run_leaderboard(
        out=args.out,
        controllers=args.controllers,
        scenarios=args.scenarios,
        users=args.users,
        seeds=args.seeds,
        protocols=args.protocol,
        workers=workers(args.workers),
        backend=args.backend,
        address=args.address,
        report=not args.no_report,
        command=command_line(args),
        yes=args.yes,
        episode_timeout=args.episode_timeout,
        force=args.force,
    )
    return could_not_run(result["rows"])


def could_not_run(rows: Any) -> int:
    """The exit status of a sweep: 1 where episodes could not run (harness errors, not
    results: left out of the tables, so a table with holes never passes as whole), else 0."""
    errors = sum(r.status == "error" for r in rows)
    if not errors:
        return 0
    print(
        f"acord-bench: {errors} episode{'s' if errors > 1 else ''} could not run (harness "
        "errors: not results, left out of every mean); fix what they say and run the same "
        "command again, which runs only them",
        file=sys.stderr,
    )
    return 1
