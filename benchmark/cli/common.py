"""What the subcommands share: argument types, the ``--out`` and ``--force`` options, and the
command line as typed."""

from __future__ import annotations

import argparse
import functools
import math
import os
import shlex
import sys
from collections.abc import Callable
from pathlib import Path

from acord_bench.errors import BadArgumentError
from acord_bench.seeding import MAX_SEED


def _items(text: str) -> list[str]:
    """Comma-separated items, stripped (at least one)."""
    out = [t.strip() for t in text.split(",") if t.strip()]
    if not out:
        raise argparse.ArgumentTypeError(
            f"expected one or more comma-separated names, got {text!r}"
        )
    return out


def csv_list(text: str) -> list[str]:
    """Comma-separated names (at least one, each once: a name given twice would run its
    episodes twice and count them twice)."""
    out = _items(text)
    twice = sorted({t for t in out if out.count(t) > 1})
    if twice:
        raise argparse.ArgumentTypeError(
            f"{', '.join(repr(t) for t in twice)} given more than once in {text!r}: name each once"
        )
    return out


#: The most seeds one ``--seeds`` may name (a typo like 10000000 asks for a sweep of millions).
MAX_SEEDS = 100_000
#: ``--workers`` may be at most this many times the number of CPU cores.
WORKERS_PER_CORE = 4


def _whole(text: str, what: str) -> int:
    text = text.strip()
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} must be a whole number, got {text!r}") from None


def seeds(text: str) -> list[int]:
    """``5`` means seeds 0..4; ``0,3,7`` or ``2-5`` name them. Seeds are 0 or more and
    distinct (a seed given twice would be one episode counted twice)."""
    usage = f"--seeds takes a count (5), a list (0,3,7) or a range (2-5), got {text!r}"
    text = str(text).strip()
    try:
        if "," in text:
            out = [int(t) for t in _items(text)]
        elif "-" in text[1:]:
            lo, hi = (int(t) for t in text.split("-", 1))
            if hi < lo:
                raise argparse.ArgumentTypeError(
                    f"--seeds range {text!r} is empty (end before start); write it as LOW-HIGH"
                )
            if hi - lo + 1 > MAX_SEEDS:
                raise argparse.ArgumentTypeError(
                    f"--seeds {text!r} names more than {MAX_SEEDS:,} seeds"
                )
            out = list(range(lo, hi + 1))
        else:
            n = int(text)
            if n < 1:
                raise argparse.ArgumentTypeError(
                    f"--seeds count must be 1 or more, got {n} (a count N runs seeds 0 to N-1; "
                    "seed 0 alone is --seeds 1, or a list or range: --seeds 0-0, --seeds 3,5)"
                )
            if n > MAX_SEEDS:
                raise argparse.ArgumentTypeError(f"--seeds {n} is more than {MAX_SEEDS:,} seeds")
            out = list(range(n))
    except ValueError:
        raise argparse.ArgumentTypeError(usage) from None
    if not out:
        raise argparse.ArgumentTypeError(usage)
    negative = [s for s in out if s < 0]
    if negative:
        raise argparse.ArgumentTypeError(f"seeds must be 0 or more, got {negative[0]} in {text!r}")
    huge = [s for s in out if s > MAX_SEED]
    if huge:
        raise argparse.ArgumentTypeError(
            f"seeds must be at most {MAX_SEED} (what the results store keeps), got {huge[0]} "
            f"in {text!r}"
        )
    seen: set[int] = set()
    for s in out:
        if s in seen:
            raise argparse.ArgumentTypeError(
                f"seed {s} is given twice in {text!r}; give each seed once"
            )
        seen.add(s)
    return out


def seed(text: str) -> int:
    """One seed: a whole number from 0 to :data:`~acord_bench.seeding.MAX_SEED`."""
    value = _whole(text, "--seed")
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"--seed must be from 0 to {MAX_SEED}, got {value}")
    return value


def int_at_least(lo: int, what: str, hi: int | None = None) -> Callable[[str], int]:
    """An argparse type: a whole number in [lo, hi]."""

    def parse(text: str) -> int:
        value = _whole(text, what)
        if value < lo or (hi is not None and value > hi):
            span = f"from {lo} to {hi}" if hi is not None else f"{lo} or more"
            raise argparse.ArgumentTypeError(f"{what} must be {span}, got {value}")
        return value

    parse.__name__ = what.lstrip("-")
    return parse


def number_in(
    lo: float | None, hi: float | None, what: str, *, above: bool = False
) -> Callable[[str], float]:
    """An argparse type: a finite number in [lo, hi] (``above``: strictly above ``lo``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{what} must be a finite number, got {text!r}")
        low_bad = lo is not None and (value <= lo if above else value < lo)
        if low_bad or (hi is not None and value > hi):
            if lo is not None and hi is not None:
                span = f"in ({lo:g}, {hi:g}]" if above else f"in [{lo:g}, {hi:g}]"
            elif lo is not None:
                span = f"above {lo:g}" if above else f"{lo:g} or more"
            else:
                span = f"{hi:g} or less"
            raise argparse.ArgumentTypeError(f"{what} must be {span}, got {value:g}")
        return value

    parse.__name__ = what.lstrip("-")
    return parse


def max_workers() -> int:
    return WORKERS_PER_CORE * (os.cpu_count() or 1)


def workers_arg(text: str) -> int:
    """``--workers``: 1 to a small multiple of the cores."""
    return int_at_least(1, "--workers", max_workers())(text)


def workers(given: int | None) -> int:
    """``--workers``, defaulting to the number of CPU cores."""
    if given is not None and not 1 <= given <= max_workers():
        raise BadArgumentError(
            f"--workers must be from 1 to {max_workers()} "
            f"({WORKERS_PER_CORE} x the {os.cpu_count()} cores), got {given}"
        )
    return given or os.cpu_count() or 1


def command_line(args: object = None) -> str:
    """This invocation as one could type it again: the words :func:`acord_bench.cli.main`
    parsed (``args.argv``; a caller of ``main([...])`` is not its own process's argv), else
    the process's."""
    words = getattr(args, "argv", None)
    return shlex.join(["acord-bench", *(sys.argv[1:] if words is None else words)])


def user_list(text: str) -> list[str]:
    """``--users``: names, user files or recordings, comma-separated; a folder stands for the
    recordings (``recording.json``) and user files under it."""
    from pathlib import Path

    out: list[str] = []
    for item in csv_list(text):
        path = Path(item)
        if path.is_dir():
            found = sorted({*path.rglob("recording.json"), *path.glob("*.toml")})
            found = [f for f in found if "practice-" not in f.parent.name]
            if not found:  # else an empty list, which stood for the built-in users
                deeper = next(path.glob("*/**/*.toml"), None)
                raise argparse.ArgumentTypeError(
                    f"folder {item!r} holds no user files (*.toml in the folder itself) and no "
                    "recordings (recording.json anywhere under it)"
                    + (
                        f"; user files in its subfolders are not read (one is {deeper}): "
                        "give that subfolder or the files"
                        if deeper is not None
                        else ""
                    )
                )
            out.extend(str(f) for f in found)
        else:
            out.append(item)
    return out


def claiming(
    report: Callable[[argparse.Namespace], int | None], *, folder: bool
) -> Callable[[argparse.Namespace], int]:
    """``report``, after checking that its --out FILE (and, with ``folder``, the folder of
    figures beside it) is this tool's to write (:func:`acord_bench.outputs.claim_report`)."""

    def run(args: argparse.Namespace) -> int:
        from acord_bench.outputs import claim_report

        claim_report(args.out, force=args.force, folder=folder)
        return int(report(args) or 0)

    return functools.wraps(report)(run)  # report's name and module (the subcommand table's)


#: ``--force``'s help where ``--out`` is a report FILE (its figures' folder beside it).
FORCE_REPORT = "replace a FILE acord-bench did not write (and write into its folder)"
#: ``--force``'s help where ``--out`` is a folder of an episode's files.
FORCE_FOLDER = (
    "write into an --out folder that holds files acord-bench did not "
    "make (files of the same names are replaced)"
)


def add_scenario_and_user_options(p: argparse.ArgumentParser) -> None:
    """``--scenarios`` (default the heart and the house) and ``--users`` (default every
    built-in), as every command that sweeps a scenario x user matrix takes them."""
    p.add_argument(
        "--scenarios",
        type=csv_list,
        default=["heart", "house"],
        help="comma-separated scenario names or .toml paths (default: heart,house)",
    )
    p.add_argument(
        "--users",
        type=user_list,
        default=None,
        help="comma-separated user names, .toml paths, recordings (recording.json) or "
        "folders of them (default: every built-in)",
    )


def add_out_option(
    parser: argparse.ArgumentParser,
    default: str | None,
    *,
    metavar: str = "FILE",
    help: str | None = None,
    required: bool = False,
) -> None:
    """``--out`` as a path (``default`` None: none unless given; ``required``: it must be)."""
    parser.add_argument(
        "--out",
        type=Path,
        default=None if default is None else Path(default),
        required=required,
        metavar=metavar,
        help=help,
    )


def add_force_option(parser: argparse.ArgumentParser, help: str = FORCE_REPORT) -> None:
    """``--force``: write where an output that acord-bench did not write stands."""
    parser.add_argument("--force", action="store_true", help=help)


def set_claimed_report(
    parser: argparse.ArgumentParser,
    report: Callable[[argparse.Namespace], int | None],
    *,
    folder: bool,
) -> None:
    """The last options of a report's subcommand: ``--force`` (:data:`FORCE_REPORT`), and the
    subcommand itself, ``report`` run once its ``--out`` FILE is claimed (:func:`claiming`)."""
    add_force_option(parser)
    parser.set_defaults(func=claiming(report, folder=folder))
