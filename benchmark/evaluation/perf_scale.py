"""``acord-bench perf --research-scale N``: a synthetic store of N episodes (copies of a real
store's rows under new seeds) and the wall time and peak memory of its leaderboard and HTML
report, built in a fresh process."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any


def synthetic_store(path: Path, n: int, source: Path) -> int:
    """A store of ``n`` episodes: the rows of ``source`` repeated under new seeds (their
    paintings, scores and templates as they are), for measuring reports at scale."""
    from dataclasses import replace

    from acord_bench.sweep.store import ResultsStore

    with ResultsStore(source) as src:
        rows = [r for r in src.rows() if r.status == "ok"]
        templates = src.templates()
    if not rows:
        raise ValueError(f"{source} holds no episodes to copy")
    with ResultsStore(path) as dst:
        batch = []
        for i in range(n):
            r = rows[i % len(rows)]
            copy = replace(
                r,
                key=f"{r.key}|copy{i}",
                seed=r.seed + 1000 * (i // len(rows)),
                template=templates.get(r.template_digest or ""),
            )
            batch.append(copy)
            if len(batch) == 5000:
                dst.add_many(batch)
                batch = []
        dst.add_many(batch)
        return dst.count()


def build_reports(store: Path, out: Path) -> dict[str, float]:
    """The leaderboard, results.csv and the HTML report from ``store``; their wall times."""
    from acord_bench.outputs import safe_stem
    from acord_bench.reports.html import write_report
    from acord_bench.reports.leaderboard import by_protocol, protocol_tables, write_leaderboard
    from acord_bench.sweep.store import ResultsStore

    start = time.perf_counter()
    with ResultsStore(store) as st:
        rows = list(st.rows())
        templates = st.templates()
    loaded = time.perf_counter()
    summaries = protocol_tables(rows)
    write_leaderboard(rows, out, title="research scale", provenance=[], tables=summaries)
    tables = time.perf_counter()
    for protocol, members in by_protocol(rows).items():
        write_report(
            members,
            out,
            title=f"research scale: {protocol}",
            provenance=[],
            templates=templates,
            folder=f"report/{safe_stem(protocol)}",
            paired=summaries[protocol][1],
            table=summaries[protocol][0],
        )
    done = time.perf_counter()
    return {
        "rows": len(rows),
        "load_s": loaded - start,
        "leaderboard_s": tables - loaded,
        "report_s": done - tables,
        "total_s": done - start,
    }


def research_scale(n: int, source: Path, work: Path) -> dict[str, Any]:
    """Build a synthetic store of ``n`` episodes, then its reports in a fresh process, with
    that process's wall time and peak memory."""
    import resource
    import subprocess
    import sys

    store = work / "synthetic.sqlite"
    start = time.perf_counter()
    count = synthetic_store(store, n, source)
    built = time.perf_counter() - start
    code = (
        "import json, sys; from pathlib import Path; "
        "from acord_bench.evaluation.perf_scale import build_reports; "
        "print(json.dumps(build_reports(Path(sys.argv[1]), Path(sys.argv[2]))))"
    )
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    proc = subprocess.run(
        [sys.executable, "-c", code, str(store), str(work / "out")],
        capture_output=True,
        text=True,
        check=True,
    )
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    times = json.loads(proc.stdout.strip().splitlines()[-1])
    return {
        "episodes": count,
        "store_build_s": built,
        **times,
        "peak_rss_mb": max(peak_kb, before) / 1024,
        "store_mb": store.stat().st_size / 2**20,
    }
