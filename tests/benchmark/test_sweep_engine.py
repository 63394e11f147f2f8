"""The sweep engine's own workings: a worker that ends still runs its atexit handlers, a
sweep's row arrivals as perf reads them, and a worker's templates packed once per content."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.store import ResultsStore, StoredTemplate
from acord_bench.sweep import worker
from acord_bench.sweep.engine import plan, run_sweep, select_rows, sweep_timeline

PLUGIN = textwrap.dedent("""
    import atexit
    import os
    from acord_bench.controllers.tracer import TracerController

    EPISODES = []

    def _goodbye():
        if EPISODES:  # a process that ran an episode (not the one that read its metadata)
            with open(os.environ["ATEXIT_NOTE"], "a") as fh:
                fh.write(f"{os.getpid()} {len(EPISODES)}\\n")

    atexit.register(_goodbye)

    class Polite(TracerController):
        '''The tracer, from a module that says goodbye when its process ends.'''
        name = "polite"
        def reset(self, task, seed, choice=None):
            EPISODES.append(seed)
            super().reset(task, seed, choice)
""")


def test_a_plugins_atexit_handler_runs_when_its_worker_ends(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "polite_plugin.py").write_text(PLUGIN, encoding="utf-8")
    note = tmp_path / "goodbye.txt"
    monkeypatch.setenv("ATEXIT_NOTE", str(note))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    jobs = plan(["polite_plugin:Polite"], ["heart"], ["steady"], [0])
    with ResultsStore(tmp_path / "r.sqlite") as store:
        counts = run_sweep(jobs, store, workers=1, progress=False)
        (row,) = select_rows(store, jobs)
    assert counts["ran"] == 1 and row.status == "ok", row.failure
    (goodbye,) = note.read_text(
        encoding="utf-8"
    ).splitlines()  # the worker's, once, after its episode
    pid, episodes = map(int, goodbye.split())
    assert pid != os.getpid() and episodes == 1


def test_the_timeline_holds_every_row_as_it_came_and_which_worker_ran_it(tmp_path: Path) -> None:
    jobs = plan(["tracer"], ["heart"], ["steady"], [0, 1, 2])
    with ResultsStore(tmp_path / "r.sqlite") as store:
        with sweep_timeline() as timeline:
            counts = run_sweep(jobs, store, workers=2, progress=False)
        assert counts["ran"] == 3 and timeline.workers == 2
        times = [at for at, _ in timeline.rows]
        assert len(times) == 3 and times == sorted(times)
        assert timeline.started < times[0] and times[-1] <= timeline.ended
        assert {slot for _, slot in timeline.rows} <= {0, 1}
        with sweep_timeline() as again:  # nothing left to run: no row
            run_sweep(jobs, store, workers=2, progress=False)
        assert again.rows == []


@given(
    cells=st.lists(st.booleans(), min_size=12, max_size=12),
    resolution=st.sampled_from([0.0, -0.0, 0.001, 0.002]),
    scenario=st.sampled_from(["heart", "house"]),
    points=st.lists(st.floats(-1, 1, allow_nan=False), max_size=4),
    shape=st.sampled_from([(3, 4), (4, 3), (2, 6)]),
)
@settings(max_examples=80, deadline=None)
def test_a_workers_stored_template_is_the_one_made_afresh(
    cells: list[bool], resolution: float, scenario: str, points: list[float], shape: tuple
) -> None:
    raster = np.asarray(cells).reshape(shape)
    definition = {"name": scenario, "points": points}
    want = StoredTemplate.make(scenario, definition, raster, resolution)
    assert worker._stored_template(scenario, definition, raster, resolution) == want
    assert worker._stored_template(scenario, definition, raster.copy(), resolution) == want
    assert len(worker._TEMPLATES) <= worker.TEMPLATES_KEPT
