"""``acord-bench baseline`` and ``acord-bench check``: CI regression on consistency."""

from __future__ import annotations

import argparse
from pathlib import Path

from acord_bench.cli.common import add_out_option, csv_list, number_in, seeds, workers, workers_arg
from acord_bench.errors import BadArgumentError


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "baseline",
        help="write the consistency baseline CI checks against",
        description="Run the baseline's matrix (the controllers x heart, house x two users x "
        "the seeds) and write each controller x scenario's mean coverage and "
        "consistency, its per-seed means, and its tolerance: three standard "
        "errors of the per-seed means, never below the metric's floor.",
    )
    add_out_option(p, "results/baseline.json")
    p.add_argument(
        "--controllers",
        type=csv_list,
        default=None,
        help="comma-separated (default: every built-in controller)",
    )
    p.add_argument("--protocol", default="paper", help="paper (default), open or a .toml")
    p.add_argument(
        "--seeds",
        type=seeds,
        default=None,
        help="the seeds whose spread sets the tolerances (default 3: seeds 0-2; a "
        "count, a list or a range as for `run`; one seed measures no spread, "
        "and the floors apply)",
    )
    p.add_argument("--workers", type=workers_arg, default=None)
    p.set_defaults(func=baseline)
    p = sub.add_parser(
        "check",
        help="re-run the baseline's matrix; exit 1 where consistency "
        "or coverage got worse beyond its cell's tolerance "
        "(its measured seed-to-seed spread)",
    )
    p.add_argument("--baseline", type=Path, default=Path("results/baseline.json"), metavar="FILE")
    p.add_argument(
        "--substitute",
        action="append",
        default=[],
        metavar="NAME=SPEC",
        help="check another controller against NAME's baseline "
        "(e.g. acord=my_pkg:MyAcord); repeatable",
    )
    p.add_argument("--workers", type=workers_arg, default=None)
    p.add_argument(
        "--episode-timeout",
        type=number_in(0, None, "--episode-timeout", above=True),
        default=None,
        metavar="SECONDS",
        help="wall-clock limit of one episode (default 600, as run's); a substitute over it "
        "fails that episode",
    )
    p.set_defaults(func=check)


def baseline(args: argparse.Namespace) -> int:
    from acord_bench.controllers.registry import BUILTIN
    from acord_bench.sweep.regression import DEFAULT_SEEDS, make_baseline

    make_baseline(
        args.out,
        controllers=args.controllers or list(BUILTIN),
        workers=workers(args.workers),
        protocol=args.protocol,
        seeds=args.seeds if args.seeds is not None else DEFAULT_SEEDS,
    )
    print(f"wrote {args.out}")
    return 0


def check(args: argparse.Namespace) -> int:
    from acord_bench.sweep.regression import check as check_baseline

    passed, table = check_baseline(
        args.baseline,
        workers=workers(args.workers),
        substitute=substitutes(args.substitute),
        episode_timeout=args.episode_timeout,
    )
    print(table)
    return 0 if passed else 1


def substitutes(items: list[str]) -> dict[str, str]:
    """``--substitute NAME=SPEC`` options -> {NAME: SPEC}; a NAME given twice is refused
    (the last would otherwise win silently)."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, spec = (part.strip() for part in item.partition("="))
        if not sep or not name or not spec:
            raise BadArgumentError(
                f"--substitute takes NAME=SPEC (e.g. acord=my_pkg:MyAcord), got {item!r}"
            )
        if name in out:
            raise BadArgumentError(
                f"--substitute {name}=... is given twice ({out[name]!r} and "
                f"{spec!r}); give each controller one substitute"
            )
        out[name] = spec
    return out
