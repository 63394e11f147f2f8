"""The ``acord-bench`` command line: one module per subcommand (or group of them)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from acord_bench.errors import AcordBenchError


def build_parser() -> argparse.ArgumentParser:
    from acord_bench import __version__
    from acord_bench.cli import (
        episode,
        listing,
        play,
        regression,
        reports,
        run,
        study,
        trace,
        train,
    )

    parser = argparse.ArgumentParser(
        prog="acord-bench",
        description="Benchmark for online behavior modification: a simulated Kinova Gen3 "
                    "paints a shape while a simulated person changes its style.")
    parser.add_argument("--version", action="version", version=f"acord-bench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    run.add_parser(sub)
    episode.add_parser(sub)
    trace.add_parser(sub)
    listing.add_parser(sub)
    regression.add_parsers(sub)
    train.add_parser(sub)
    reports.add_parsers(sub)
    play.add_parser(sub)
    study.add_parsers(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except AcordBenchError as exc:
        print(f"acord-bench: error: {exc}", file=sys.stderr)
        return 2
