"""The local pool: its workers are tended by a thread of their own, so a row's write (an SQLite
commit, which waits on the disk) never holds up the next job of a worker that finished during
it; Ctrl-C and SIGTERM stop the sweep, keep every finished episode and leave no worker."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from acord_bench.store import EpisodeRow, ResultsStore
from acord_bench.sweep.engine import plan, run_sweep

_DATA = Path(__file__).parent.parent / "data"

#: A tracer that notes, in the folder $POOL_STARTS, each episode it starts (in its worker).
PLUGIN = textwrap.dedent("""
    import os
    import uuid
    from pathlib import Path
    from acord_bench.controllers.tracer import TracerController

    class Noted(TracerController):
        name = "noted"
        def reset(self, task, seed, choice=None):
            (Path(os.environ["POOL_STARTS"]) / uuid.uuid4().hex).touch()
            super().reset(task, seed, choice)
""")


def _line(tmp_path: Path) -> str:
    path = tmp_path / "line.toml"
    path.write_text((_DATA / "line.toml").read_text(encoding="utf-8"), encoding="utf-8")
    return str(path)


class _SlowFirstWrite(ResultsStore):
    """A store whose first row's write waits until ``enough`` episodes have started (or 120
    s have passed): a commit that takes as long as the rest of the sweep."""

    def __init__(self, path: Path, starts: Path, enough: int) -> None:
        super().__init__(path)
        self.starts, self.enough = starts, enough
        self.started_during_first_write = 0

    def add(self, row: EpisodeRow) -> bool:
        if not self.started_during_first_write:
            deadline = time.monotonic() + 120.0
            while time.monotonic() < deadline and self._started() < self.enough:
                time.sleep(0.05)
            self.started_during_first_write = self._started()
        return super().add(row)

    def _started(self) -> int:
        return len(list(self.starts.iterdir()))


def test_workers_get_their_next_jobs_while_a_row_is_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "pool_plugin.py").write_text(PLUGIN, encoding="utf-8")
    starts = tmp_path / "starts"
    starts.mkdir()
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    monkeypatch.setenv("POOL_STARTS", str(starts))
    jobs = plan(["pool_plugin:Noted"], [_line(tmp_path)], ["steady"], list(range(6)))
    store = _SlowFirstWrite(tmp_path / "r.sqlite", starts, enough=6)
    with store:
        counts = run_sweep(jobs, store, workers=2, progress=False)
        rows = list(store.rows())
    # Written by the thread that gave out the jobs, the first write held up every worker
    # that finished during it: 3 episodes at most (2 at the start, 1 given out before it).
    assert store.started_during_first_write == 6
    assert counts["ran"] == 6 and len(rows) == 6 and all(r.status == "ok" for r in rows)


# A process started with SIGINT ignored keeps ignoring it (as Python does): a suite run in
# the background of a script (`.ci/run &`, nohup) would hand that on to this child, and the
# test would fail for a reason of its launcher's. So it takes Ctrl-C as a terminal gives it.
_INTERRUPTED = textwrap.dedent("""
    import multiprocessing, signal, sys
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from pathlib import Path
    from acord_bench.errors import SweepInterrupted
    from acord_bench.store import ResultsStore
    from acord_bench.sweep.engine import plan, run_sweep

    jobs = plan(["tracer"], [sys.argv[2]], ["steady"], list(range(40)))
    with ResultsStore(Path(sys.argv[1])) as store:
        try:
            run_sweep(jobs, store, workers=2, progress=False,
                      on_row=lambda row: print("row", flush=True))
        except SweepInterrupted as exc:
            children = len(multiprocessing.active_children())
            print("interrupted", children, exc.exit_code, exc, flush=True)
""")


@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_an_interrupted_sweep_keeps_its_rows_and_stops_its_workers(
    tmp_path: Path, how: signal.Signals
) -> None:
    db = tmp_path / "r.sqlite"
    proc = subprocess.Popen(
        [sys.executable, "-c", _INTERRUPTED, str(db), _line(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert proc.stdout is not None
    rows = 0
    while rows < 3:  # three episodes written, then the signal
        line = proc.stdout.readline()
        assert line, "the sweep ended before its third row"
        rows += line.startswith("row")
    proc.send_signal(how)
    rest = proc.communicate(timeout=120)[0].splitlines()
    (said,) = [line for line in rest if line.startswith("interrupted")]
    assert proc.returncode == 0
    assert said.startswith("interrupted 0 ")  # no worker left running
    assert said.split()[2] == str(128 + how)  # the shell's status: 130 Ctrl-C, 143 SIGTERM
    assert "finished in this run are kept" in said
    written = rows + sum(line.startswith("row") for line in rest)
    with ResultsStore(db) as store:
        stored = len(list(store.rows()))
        # every episode that was written is kept, counted and reported (the signal is read
        # between two rows, never inside one's write), and the next run resumes from them
        assert stored == written < 40 and f" the {stored} episode(s) " in said
        again = plan(["tracer"], [_line(tmp_path)], ["steady"], list(range(40)))
        assert run_sweep(again, store, workers=2, progress=False)["ran"] == 40 - stored


def test_a_failing_write_stops_the_sweep_and_its_workers(tmp_path: Path) -> None:
    class Full(ResultsStore):
        def add(self, row: EpisodeRow) -> bool:
            raise OSError("disk full")

    jobs = plan(["tracer"], [_line(tmp_path)], ["steady"], list(range(8)))
    before = threading.active_count()
    with Full(tmp_path / "r.sqlite") as store, pytest.raises(OSError, match="disk full"):
        run_sweep(jobs, store, workers=2, progress=False)
    import multiprocessing

    assert multiprocessing.active_children() == []
    assert threading.active_count() == before  # the tending thread ended too


#: A sweep from a script with no ``if __name__ == "__main__":``: each worker that Python
#: starts imports the script again, whose sweep cannot start processes there.
#: (Each run of it a store of its own, its path printed first: a worker's import of it does
#: not wait on the store the sweep holds.)
_UNGUARDED = textwrap.dedent("""
    import tempfile
    from pathlib import Path
    from acord_bench.store import ResultsStore
    from acord_bench.sweep.engine import plan, run_sweep

    jobs = plan(["tracer"], ["LINE"], ["steady"], [0, 1, 2])
    db = Path(tempfile.mkdtemp(dir="TMP")) / "r.sqlite"
    print(db, flush=True)
    with ResultsStore(db) as store:
        run_sweep(jobs, store, workers=2, progress=False)
""")


@pytest.mark.parametrize("how", ["file", "stdin"])
def test_workers_that_cannot_start_stop_the_sweep_and_no_episode_counts_as_failed(
    tmp_path: Path, how: str
) -> None:
    # The workers end before their loop begins: that is the harness's fault, not the
    # tracer's, so no row may say the tracer failed (a 'failed' row is a result, kept).
    script = _UNGUARDED.replace("LINE", _line(tmp_path)).replace("TMP", str(tmp_path))
    (tmp_path / "sweep.py").write_text(script, encoding="utf-8")
    args = [sys.executable, str(tmp_path / "sweep.py")] if how == "file" else [sys.executable, "-"]
    done = subprocess.run(
        args,
        input=None if how == "file" else script,
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert done.returncode != 0
    assert "WorkerStartError: a sweep worker process could not start" in done.stderr
    assert 'if __name__ == "__main__":' in done.stderr
    with ResultsStore(Path(done.stdout.splitlines()[0])) as store:  # the sweep's own
        assert list(store.rows()) == []


def test_a_worker_that_has_not_begun_by_the_episode_timeout_stops_the_sweep(tmp_path: Path) -> None:
    # Each worker imports the script again (as __mp_main__), and here hangs there: no
    # episode began, so no row may say the tracer timed out.
    db = tmp_path / "r.sqlite"
    script = textwrap.dedent(f"""
        import time
        from pathlib import Path
        from acord_bench.store import ResultsStore
        from acord_bench.sweep.engine import plan, run_sweep

        if __name__ == "__mp_main__":
            time.sleep(60)
        if __name__ == "__main__":
            jobs = plan(["tracer"], [{_line(tmp_path)!r}], ["steady"], [0, 1])
            with ResultsStore(Path({str(db)!r})) as store:
                run_sweep(jobs, store, workers=2, progress=False, episode_timeout=3.0)
    """)
    (tmp_path / "sweep.py").write_text(script, encoding="utf-8")
    done = subprocess.run(
        [sys.executable, str(tmp_path / "sweep.py")], capture_output=True, text=True, timeout=120
    )
    assert done.returncode != 0
    assert "could not start (it had not begun after 3 s)" in done.stderr
    with ResultsStore(db) as store:
        assert list(store.rows()) == []
