"""The ``acord-bench`` command line: one module per subcommand (or group of them)."""

from __future__ import annotations

import argparse
import codecs
import io
import os
import sys
import traceback
import warnings
from collections.abc import Sequence

from acord_bench.errors import AcordBenchError
from acord_bench.quiet import import_pybullet_quietly


def build_parser() -> argparse.ArgumentParser:
    from acord_bench import __version__
    from acord_bench.cli import (
        episode,
        export,
        learned_reports,
        listing,
        play,
        regression,
        reports,
        run,
        simulate_study,
        study,
        trace,
        train,
        warmup,
    )

    parser = argparse.ArgumentParser(
        prog="acord-bench",
        description="Benchmark for online behavior modification: a simulated Kinova Gen3 "
        "paints a shape while a simulated person changes its style.",
    )
    parser.add_argument("--version", action="version", version=f"acord-bench {__version__}")
    parser.add_argument(
        "--debug",
        action="store_true",
        help="show the full traceback of an error (before the subcommand)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    run.add_parser(sub)
    episode.add_parser(sub)
    trace.add_parser(sub)
    listing.add_parser(sub)
    regression.add_parsers(sub)
    train.add_parser(sub)
    reports.add_parsers(sub)
    learned_reports.add_parsers(sub)
    play.add_parser(sub)
    study.add_parsers(sub)
    simulate_study.add_parser(sub)
    export.add_parser(sub)
    warmup.add_parser(sub)
    return parser


def _console_never_fails() -> None:
    """A console whose encoding cannot show a character (an ASCII or Latin-1 locale) shows
    it as an escape rather than ending the command with a UnicodeEncodeError (tables print
    "≥", "µs", "±"). Files are always written in UTF-8, whatever the locale."""
    for stream in (sys.stdout, sys.stderr):
        encoding = getattr(stream, "encoding", None) or "utf-8"
        try:
            utf8 = codecs.lookup(encoding).name == "utf-8"
        except LookupError:
            utf8 = False
        if not utf8 and isinstance(stream, io.TextIOWrapper):
            stream.reconfigure(errors="backslashreplace")


def main(argv: Sequence[str] | None = None) -> int:
    _console_never_fails()
    import_pybullet_quietly()  # before any subcommand's imports: no banner on the console
    parser = build_parser()
    words = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in words  # also after the subcommand
    if debug:
        words = [w for w in words if w != "--debug"]
    args = parser.parse_args(words)
    # The policies are small MLPs evaluated one observation at a time: one torch thread is
    # the fastest, and a second thread on a busy core made each action 100x slower
    # (measured: 0.03 ms against 5 ms). Set before torch is first imported; an explicit
    # OMP_NUM_THREADS wins.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    # A name in a script no installed font has (CJK, emoji) draws as boxes in the plots;
    # matplotlib's warning for each glyph, with its own paths, says nothing the plot does not.
    warnings.filterwarnings("ignore", message=r"Glyph .* missing from font", category=UserWarning)
    args.argv = words  # what the manifests and reports record as the command
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from acord_bench.outputs import drop_unused_folders, forget_made_folders

    forget_made_folders()
    code = _call(args, debug)
    if code != 0:
        drop_unused_folders()  # a failed command leaves no --out folder of only its marker
    return code


def _call(args: argparse.Namespace, debug: bool) -> int:
    """The subcommand's exit code; an error in one line (``debug``: its traceback too)."""
    try:
        return int(args.func(args) or 0)
    except AcordBenchError as exc:
        if debug:
            traceback.print_exc()
        print(f"acord-bench: error: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        print("acord-bench: interrupted (Ctrl-C); nothing half-written is kept", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `acord-bench list | head`
        return 0
    except Exception as exc:  # a bug, in acord-bench or a plug-in: one line, --debug for more
        if debug:
            traceback.print_exc()
        print(
            f"acord-bench: error: {type(exc).__name__}: {_one_line(exc)} (an unexpected "
            "error; run again with --debug for the traceback and report it)",
            file=sys.stderr,
        )
        return 1


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
