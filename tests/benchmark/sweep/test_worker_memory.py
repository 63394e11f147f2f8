"""A worker takes what it has loaded out of Python's cyclic garbage collector after an episode
that imported something (:func:`acord_bench.sweep.worker.freeze_what_is_loaded`): the rows are
the same, later garbage cycles are still collected, and nothing is frozen again while the
imports stay the same. Run in a process of its own: a freeze is for the process's life."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

_DATA = Path(__file__).parent.parent / "data"

SCRIPT = textwrap.dedent("""
    import gc, json, sys
    from acord_bench.sweep.engine import plan, run_job
    from acord_bench.sweep.worker import _run_in_worker

    job = next(iter(plan(["tracer"], [sys.argv[1]], ["steady"], [0])))
    frozen, rows = [gc.get_freeze_count()], []
    for _ in range(3):
        rows.append(_run_in_worker(job))
        frozen.append(gc.get_freeze_count())
    class Node:
        pass
    a, b = Node(), Node()
    a.other, b.other = b, a  # a cycle made after the freeze
    del a, b
    collected = gc.collect()
    plain = run_job(job)
    print(json.dumps({
        "frozen": frozen,
        "collected": collected,
        "same": all(
            {**r.scores, "wall_time_s": 0} == {**plain.scores, "wall_time_s": 0}
            and r.paint_blob == plain.paint_blob
            for r in rows
        ),
    }))
""")


def test_a_worker_freezes_what_it_loaded_and_its_rows_do_not_change(tmp_path: Path) -> None:
    line = tmp_path / "line.toml"
    line.write_text((_DATA / "line.toml").read_text(encoding="utf-8"), encoding="utf-8")
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(line)],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    before, first, *later = got["frozen"]
    assert before == 0 and first > 10_000  # the modules, numpy, pybullet, the world
    # nothing new imported: nothing frozen again (a frozen object that is freed leaves it)
    assert later[0] == later[1] <= first
    assert got["collected"] >= 2  # the cycle made after it: still collected
    assert got["same"]
