"""Measure the sweep: wall times (1 vs N workers, local vs Ray) and a SIGKILL-and-resume run.

    acord-bench sweep-report --out results/sweep.md

Every run is a real ``acord-bench run`` subprocess on the default matrix (or the one given),
into its own fresh directory; the tables of the runs are compared cell by cell.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from acord_bench.provenance import describe_machine


def _reader(db: Path, timeout: float = 5.0) -> contextlib.closing[sqlite3.Connection]:
    """A read-only connection to a store a sweep is writing: it never makes the file (a
    read-write connect made an empty one in the run's new folder before its store existed,
    and the run then refused its store as damaged)."""
    uri = f"{Path(db).resolve().as_uri()}?mode=ro"
    return contextlib.closing(sqlite3.connect(uri, uri=True, timeout=timeout))


def _count(db: Path) -> int:
    """The episodes in the store so far (0 while it does not exist yet)."""
    try:
        with _reader(db, timeout=1) as con:
            return int(con.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])
    except sqlite3.OperationalError:
        return 0


def _keys(db: Path) -> list[str]:
    with _reader(db) as con:
        return [k for (k,) in con.execute("SELECT key FROM episodes")]


def _run(args: list[str], out: Path) -> float:
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "acord_bench.cli", "run", *args, "--no-report", "--out", str(out)],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return time.perf_counter() - start


def _scores(db: Path) -> dict[str, dict]:
    """Every episode's scores, without its wall time (the one thing that may differ)."""
    with _reader(db) as con:
        rows = dict(con.execute("SELECT key, scores FROM episodes"))
    out = {}
    for key, text in rows.items():
        scores = json.loads(text)
        scores.pop("wall_time_s", None)
        out[key] = scores
    return out


def measure_sweep(out: Path, matrix: list[str] | None = None) -> Path:
    """Time the sweep ``acord-bench run MATRIX`` every way; write the markdown to ``out``."""
    matrix = list(matrix or [])
    workers = os.cpu_count() or 1
    lines = [
        "# The sweep: wall time, scale-out and resume",
        "",
        f"Made by `acord-bench sweep-report --out {out}` on "
        f"{describe_machine()}. Matrix: `acord-bench run {' '.join(matrix) or '(defaults)'}`"
        " (without the HTML report, which is timed separately below).",
        "",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t1 = _run([*matrix, "--workers", "1"], root / "w1")
        tn = _run([*matrix, "--workers", str(workers)], root / "wn")
        rerun = _run([*matrix, "--workers", str(workers)], root / "wn")
        try:
            import ray  # noqa: F401

            tray = _run([*matrix, "--backend", "ray"], root / "ray")
        except ImportError:
            tray = float("nan")
        n = _count(root / "w1" / "results.sqlite")
        same_workers = _scores(root / "w1" / "results.sqlite") == _scores(
            root / "wn" / "results.sqlite"
        )
        same_ray = (tray == tray) and _scores(root / "ray" / "results.sqlite") == _scores(
            root / "wn" / "results.sqlite"
        )

        # SIGKILL half way, then the same command again.
        killed = root / "killed"
        cmd = [
            sys.executable,
            "-m",
            "acord_bench.cli",
            "run",
            *matrix,
            "--no-report",
            "--workers",
            str(workers),
            "--out",
            str(killed),
        ]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while _count(killed / "results.sqlite") < n // 2 and proc.poll() is None:
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        at_kill = _count(killed / "results.sqlite")
        t_resume = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t_resume = time.perf_counter() - t_resume
        keys = _keys(killed / "results.sqlite")
        same_killed = _scores(killed / "results.sqlite") == _scores(root / "wn" / "results.sqlite")
        csv_equal = (killed / "results.csv").read_text(encoding="utf-8") == (
            root / "wn" / "results.csv"
        ).read_text(encoding="utf-8")

        # the report on its own
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "acord_bench.cli", "run", *matrix, "--out", str(root / "wn")],
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        t_report = time.perf_counter() - start

    lines += [
        f"{n} episodes.",
        "",
        "| run | wall time (s) | episodes/s |",
        "|---|---|---|",
        f"| local, 1 worker | {t1:.1f} | {n / t1:.2f} |",
        f"| local, {workers} workers | {tn:.1f} | {n / tn:.2f} |",
        f"| Ray (local cluster, {workers} CPUs) | {tray:.1f} | {n / tray:.2f} |",
        f"| re-run of the finished sweep | {rerun:.1f} | (nothing to run) |",
        f"| leaderboard + HTML report from the finished store | {t_report:.1f} | |",
        "",
        f"Speed-up from 1 to {workers} workers: {t1 / tn:.2f}x.",
        "",
        f"- 1 worker and {workers} workers give identical scores for every episode: "
        f"{same_workers}.",
        f"- Ray and the local backend give identical scores for every episode: {same_ray}.",
        f"- SIGKILL after {at_kill} of {n} episodes, then the same command again "
        f"({t_resume:.1f} s to finish): {len(keys)} rows, {len(set(keys))} distinct "
        f"(no duplicates: {len(keys) == len(set(keys)) == n}); every episode's scores equal "
        f"the uninterrupted run's: {same_killed}; results.csv byte-identical: {csv_equal}.",
        "",
    ]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines), encoding="utf-8")
    return out
