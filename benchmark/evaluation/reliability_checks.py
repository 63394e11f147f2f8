"""The checks a reliability probe's right result is judged by (:data:`.reliability.Check`):
the store's rows and their reasons, what the command printed, files present, untouched or
holding given text, one clear error line, and no process of the probe left behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from acord_bench.evaluation.reliability import Check, Finished


def rows(done: Finished, store: str = "out/results.sqlite") -> list[dict[str, Any]]:
    """The store's episodes, read-only."""
    uri = f"file:{done.path(store)}?mode=ro"
    with contextlib.closing(sqlite3.connect(uri, uri=True)) as db:
        db.row_factory = sqlite3.Row
        return [
            dict(r)
            for r in db.execute(
                "SELECT controller, scenario, user, seed, status, failure, scores FROM episodes"
            )
        ]


def sweep_rows(expected: dict[str, tuple[str, str]], store: str = "out/results.sqlite") -> Check:
    """Each controller's rows have the status and a failure saying the words given."""

    def check(done: Finished) -> tuple[bool, str]:
        got = rows(done, store)
        found = []
        right = bool(got)
        for controller, (status, words) in expected.items():
            mine = [r for r in got if r["controller"] == controller]
            right &= bool(mine) and all(
                r["status"] == status and words in (r["failure"] or "") for r in mine
            )
            for r in mine[:1]:
                why = f" ({r['failure']})" if r["failure"] else ""
                found.append(f"{controller} {r['status']}{why}")
            if not mine:
                found.append(f"{controller}: no row")
        return right, f"exit 0; {len(got)} rows: " + "; ".join(found)

    return check


def stdout_says(*words: str) -> Check:
    def check(done: Finished) -> tuple[bool, str]:
        text = done.stdout + done.stderr
        lines = [line for line in done.stdout.splitlines() if any(w in line for w in words)]
        return all(w in text for w in words), (
            lines[0] if lines else (done.stdout.strip().splitlines() or [""])[-1]
        )

    return check


def all_of(*checks: Check) -> Check:
    def check(done: Finished) -> tuple[bool, str]:
        results = [c(done) for c in checks]
        return all(r for r, _ in results), "; ".join(f for _, f in results if f)

    return check


def exists(*rels: str) -> Check:
    def check(done: Finished) -> tuple[bool, str]:
        missing = [r for r in rels if not done.path(r).exists()]
        return not missing, (
            f"missing: {', '.join(missing)}" if missing else f"wrote {', '.join(rels)}"
        )

    return check


def unchanged(*rels: str) -> Check:
    def check(done: Finished) -> tuple[bool, str]:
        moved = [r for r in rels if not done.unchanged(r)]
        return not moved, (
            f"rewritten: {', '.join(moved)}"
            if moved
            else f"{', '.join(rels)} untouched (same bytes, same mtime)"
        )

    return check


def file_holds(rel: str, *present: str, absent: Iterable[str] = ()) -> Check:
    def check(done: Finished) -> tuple[bool, str]:
        text = done.path(rel).read_text(encoding="utf-8")
        missing = [p for p in present if p not in text]
        there = [a for a in absent if a in text]
        if missing or there:
            return False, (f"{rel} lacks {missing!r}" if missing else f"{rel} holds {there!r}")
        return True, f"{rel} holds {', '.join(repr(p) for p in present)}" + (
            f", no {', '.join(repr(a) for a in absent)}" if absent else ""
        )

    return check


def leftover_processes(done: Finished, grace_s: float = 5.0) -> list[int]:
    """Processes still alive that the probe started (they carry its TMPDIR)."""
    mark = f"TMPDIR={done.sandbox / 'tmp'}".encode()
    deadline = time.monotonic() + grace_s
    while True:
        alive = []
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit() or int(entry.name) == os.getpid():
                continue
            with contextlib.suppress(OSError):
                if (
                    mark in (entry / "environ").read_bytes().split(b"\0")
                    and (entry / "stat").read_text(encoding="utf-8").split()[2] != "Z"
                ):
                    alive.append(int(entry.name))
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.2)


def no_leftovers(done: Finished) -> tuple[bool, str]:
    alive = leftover_processes(done)
    return not alive, (
        f"{len(alive)} of its processes still running" if alive else "no process of it left"
    )


def json_out(test: Callable[[dict[str, Any]], tuple[bool, str]]) -> Check:
    """The last stdout line is JSON; ``test`` judges it."""

    def check(done: Finished) -> tuple[bool, str]:
        return test(json.loads(done.stdout.strip().splitlines()[-1]))

    return check


def one_line_error(*words: str, absent: Iterable[str] = ()) -> Check:
    """For RightResult(code=2) probes that need more than the fragment: one error line with
    ``words``, none of ``absent`` anywhere on stderr."""

    def check(done: Finished) -> tuple[bool, str]:
        from acord_bench.evaluation.reliability import error_text, meaningful_lines

        lines = meaningful_lines(done.stderr)
        bad = [a for a in absent if a in done.stderr]
        right = len(lines) == 1 and all(w in lines[0] for w in words) and not bad
        shown = error_text(lines[-1]) if lines else "(nothing)"
        return right, shown.encode("unicode_escape").decode() if bad else shown

    return check


def process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with contextlib.suppress(OSError):
        return Path(f"/proc/{pid}/stat").read_text(encoding="utf-8").split()[2] != "Z"
    return False


def inside_out(done: Finished) -> tuple[bool, str]:
    pages = list(done.path("out").rglob("*.html"))
    pictures = list(done.path("out").rglob("*.png"))
    return bool(pages) and bool(pictures), (
        f"exit 0; {len(pages)} page(s) and {len(pictures)} figures, all under --out"
    )
