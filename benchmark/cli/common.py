"""What the subcommands share: argument types and the command line as typed."""

from __future__ import annotations

import argparse
import os
import shlex
import sys


def csv_list(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def seeds(text: str) -> list[int]:
    """``5`` means seeds 0..4; ``0,3,7`` or ``2-5`` name them."""
    try:
        if "," in text:
            return [int(t) for t in csv_list(text)]
        if "-" in text[1:]:
            lo, hi = text.split("-", 1)
            return list(range(int(lo), int(hi) + 1))
        return list(range(int(text)))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--seeds takes a count (5), a list (0,3,7) or a range (2-5), got {text!r}"
        ) from None


def workers(given: int | None) -> int:
    """``--workers``, defaulting to the number of CPU cores."""
    return given or os.cpu_count() or 1


def command_line() -> str:
    """This invocation as one could type it again."""
    return shlex.join(["acord-bench", *sys.argv[1:]])


def user_list(text: str) -> list[str]:
    """``--users``: names, user files or recordings, comma-separated; a folder stands for the
    recordings (``recording.json``) and user files under it."""
    from pathlib import Path

    out: list[str] = []
    for item in csv_list(text):
        path = Path(item)
        if path.is_dir():
            found = sorted({*path.rglob("recording.json"), *path.glob("*.toml")})
            out.extend(str(f) for f in found if "practice-" not in f.parent.name)
        else:
            out.append(item)
    return out
