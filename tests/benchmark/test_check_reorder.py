"""``acord-bench check`` catches a regression smaller than the gaps between controllers: a
tracer that lifts its brush for a short stretch (about 0.005 less consistency, more than the
0.003 between the leaderboard's 1st and 3rd places) fails against a baseline whose tolerances
come from its measured seed-to-seed spread, where the old fixed 0.01 let it pass."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from acord_bench.cli import main
from acord_bench.controllers.base import TaskInfo, UserInput
from acord_bench.controllers.tracer import TracerController
from acord_bench.sweep.regression import load_baseline, make_baseline, spread_tolerance

HERE = Path(__file__).resolve().parent


class LiftingTracer(TracerController):
    """The tracer, but it asks for the brush above the paper for a few control steps midway
    (the height rate limit makes that a lift of a few mm of path, then back down): a real
    controller whose painting loses a little consistency, about 0.005 on the heart."""

    name = "lifting_tracer"
    #: control steps: from the 120th, for 5 (measured: 0.0040 and 0.0048 on the heart, seeds
    #: 0 and 1)
    START, STEPS = 120, 5
    LIFTED_PRESS = -0.003  # m: above the paper

    def reset(self, task: TaskInfo, seed: int, choice: int | None = None) -> None:
        super().reset(task, seed, choice)
        assert self._tracer is not None
        self._press = self._tracer.press
        self._step = 0

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        assert self._tracer is not None
        self._step += 1
        lifted = self.START <= self._step < self.START + self.STEPS
        self._tracer.press = self.LIFTED_PRESS if lifted else self._press
        return super().act(obs, user_input)


@pytest.fixture()
def importable(monkeypatch) -> str:
    """This module as a plug-in spec that spawned sweep workers can import too."""
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.setenv("PYTHONPATH", f"{HERE}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return f"{Path(__file__).stem}:LiftingTracer"


def _row(table: str, controller: str, scenario: str, metric: str) -> list[str]:
    (line,) = [
        ln
        for ln in table.splitlines()
        if ln.startswith(f"| {controller} | {scenario} | {metric} |")
    ]
    return [c.strip() for c in line.strip("|").split("|")]


def test_check_fails_on_a_controller_0005_worse_in_consistency(
    tmp_path: Path, importable: str, capsys
):
    out = tmp_path / "baseline.json"
    make_baseline(
        out, controllers=["tracer"], scenarios=["heart"], users=["steps"], seeds=[0, 1], workers=1
    )
    written = json.loads(out.read_text(encoding="utf-8"))
    cell = written["scores"]["tracer"]["heart"]
    # what the baseline records: per-seed means and the tolerance their spread gives
    assert len(cell["seed_means"]["consistency"]) == 2
    floor = written["tolerance"]["consistency"]
    assert cell["tolerance"]["consistency"] == spread_tolerance(
        cell["seed_means"]["consistency"], floor
    )
    assert cell["tolerance"]["consistency"] < 0.004
    load_baseline(out)  # and the reader takes it

    capsys.readouterr()
    code = main(
        ["check", "--baseline", str(out), "--workers", "1", "--substitute", f"tracer={importable}"]
    )
    table = capsys.readouterr().out
    assert code == 1, table
    _, _, _, before, now, change, tolerance, status = _row(table, "tracer", "heart", "consistency")
    assert status == "WORSE" and "rows marked WORSE" in table
    # the substitute really paints about 0.005 less consistency
    assert -0.008 < float(change) < -0.003
    assert float(now) == pytest.approx(float(before) + float(change), abs=1e-4)
    assert re.fullmatch(r"0\.00\d\d \((floor|3 SE)\)", tolerance)

    # The same baseline with the old fixed tolerances (no per-seed spread) lets it pass: the
    # regression was smaller than 0.01.
    fixed = json.loads(out.read_text(encoding="utf-8"))
    fixed["tolerance"] = {"coverage": 0.02, "consistency": 0.01}
    del fixed["standard_errors"]
    for per in fixed["scores"].values():
        for c in per.values():
            del c["seed_means"], c["tolerance"]
    old = tmp_path / "fixed.json"
    old.write_text(json.dumps(fixed), encoding="utf-8")
    code = main(
        ["check", "--baseline", str(old), "--workers", "1", "--substitute", f"tracer={importable}"]
    )
    table = capsys.readouterr().out
    assert code == 0, table
    assert _row(table, "tracer", "heart", "consistency")[-1] == "ok"
