"""``acord-bench export``: every episode of a results store as one CSV or Parquet table."""

from __future__ import annotations

import argparse
from pathlib import Path

from acord_bench.cli.common import add_force_option, add_out_option


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="every episode of a results store as a table (CSV or Parquet)",
        description="Write one row per episode of STORE (a run's --out folder or its "
        "results.sqlite), with every score and its provenance (protocol, "
        "controller and its version, scenario, user, seed, the store's key, "
        "package versions), for R, JASP or pandas. Parquet needs pyarrow.",
    )
    p.add_argument(
        "store",
        type=Path,
        metavar="STORE",
        help="a run's folder (holding results.sqlite) or a results.sqlite",
    )
    p.add_argument(
        "--format", choices=["csv", "parquet"], default="csv", help="csv (default) or parquet"
    )
    add_out_option(
        p,
        None,
        required=True,
        help="the table's file (e.g. episodes.csv); an earlier export is replaced",
    )
    add_force_option(p, help="replace a FILE that acord-bench did not write")
    p.set_defaults(func=run)


def store_path(given: Path) -> Path:
    """The results store ``given`` names: itself, or the results.sqlite in that folder."""
    from acord_bench.errors import BadArgumentError

    path = given / "results.sqlite" if given.is_dir() else given
    if not path.is_file():
        where = f"{given} holds no results.sqlite" if given.is_dir() else f"{given} does not exist"
        raise BadArgumentError(f"STORE: {where}; give a run's --out folder or its results.sqlite")
    return path


def run(args: argparse.Namespace) -> int:
    from acord_bench.errors import BadArgumentError
    from acord_bench.reports.export import is_export, write_episodes
    from acord_bench.store import ResultsStore

    source = store_path(args.store)
    out: Path = args.out
    suffix = out.suffix.lower()
    if suffix in (".csv", ".parquet") and suffix[1:] != args.format:
        raise BadArgumentError(
            f"--out {out} ends in {suffix} but --format is {args.format}; "
            f"give --format {suffix[1:]} or another file name"
        )
    if out.is_dir():
        raise BadArgumentError(
            f"--out {out} is a folder; give the table's file name "
            f"(e.g. {out / ('episodes.' + args.format)})"
        )
    if out.exists() and not args.force and not is_export(out):
        raise BadArgumentError(
            f"--out {out} exists and was not written by acord-bench "
            "export; choose another file, or pass --force to replace it"
        )
    if out.resolve() == source.resolve():
        raise BadArgumentError(f"--out {out} is the results store itself; give another file")
    with ResultsStore(source, create=False) as store:  # a store to read, never one to make
        rows = list(store.rows())
    n = write_episodes(rows, out, args.format)
    print(f"wrote {n} episode(s) of {source} to {out}")
    return 0
