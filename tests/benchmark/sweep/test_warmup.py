"""The warm-up (:mod:`acord_bench.sweep.warmup`): the recorded kernel calls read back as the
types numba dispatches on, the groups never share a kernel module, the cache folder is read
as numba writes it, and a warmed cache leaves real episodes nothing to compile."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from acord_bench.cli import main
from acord_bench.sweep import warmup
from acord_bench.sweep.warmup import KernelCall, groups, numba_type, recorded_calls

needs_numba = pytest.mark.skipif(
    not warmup.kernels_compiled(),
    reason="numba missing or ACORD_BENCH_NUMPY_KERNELS set: nothing is compiled",
)

#: What a fresh process runs to see what real episodes do after a warm-up in the same
#: process: the recorded kernels called with types not recorded (a caller's types changed),
#: and any kernel compiled (neither warmed nor in numba's cache: a kernel Python now calls
#: that is not recorded). A callee loaded from the cache on its own first Python call is
#: neither (its caller's warm-up compiled it into the cache).
AFTER_WARM_UP = """
import json, sys
from numba.core.registry import CPUDispatcher
from acord_bench.rollout import run_episode
from acord_bench.sweep.warmup import recorded_calls, warm_group

calls = recorded_calls()
warm_group(calls)
recorded = {(c.module, c.function) for c in calls}

def state():
    # every kernel of every kernel module loaded (a module no recorded call names too),
    # each under its own module's name
    kernels = {
        (d.py_func.__module__, d.py_func.__qualname__): d
        for m in [m for m in sys.modules if m.startswith("acord_bench.")]
        if m.endswith("_kernels")
        for d in vars(sys.modules[m]).values()
        if isinstance(d, CPUDispatcher)
    }
    return {
        key: (set(d.overloads), sum(d.stats.cache_misses.values()))
        for key, d in kernels.items()
    }

before = state()
for controller, scenario, user, protocol, seed in json.loads(sys.argv[1]):
    run_episode(controller, scenario, user, seed, protocol=protocol, trace="scored")
drift, compiled = [], []
for key, (sigs, misses) in state().items():
    old_sigs, old_misses = before.get(key, (set(), 0))
    new = sorted(str(s) for s in sigs - old_sigs)
    if key in recorded and new:
        drift.append(f"{key[0]}.{key[1]} called with {new}")
    if misses > old_misses:
        compiled.append(f"{key[0]}.{key[1]} compiled for {new}")
print(json.dumps([drift, compiled]))
"""

#: A few of the recorded episodes (each controller, the kinematic and the dynamic arm):
#: their calls must be in the record as it is now; the slow test runs the whole list.
FEW = [
    ["tracer", "heart", "steady", "paper", 0],
    ["shared_autonomy", "heart", "steps", "paper", 0],
    ["acord", "heart", "steady", "paper", 0],
    ["library", "heart", "steps", "paper-dynamic", 1],
]


def _run(code: str, *args: str, env: dict[str, str] | None = None) -> str:
    done = subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


@needs_numba
def test_every_recorded_type_reads_back_as_itself() -> None:
    calls = recorded_calls()
    assert calls, "kernel_signatures.CALLS is empty: run python -m acord_bench.sweep.warmup_record"
    for call in calls:
        for text in call.args:
            assert repr(numba_type(text)) == text


@needs_numba
@pytest.mark.parametrize(
    "text", ["Literal[int](3)", "__import__('os')", "float65", "Array(float64, 1, 'Q')", "1 +"]
)
def test_a_type_it_does_not_know_is_refused_by_name(text: str) -> None:
    with pytest.raises(ValueError, match="numba type"):
        numba_type(text)


def test_groups_share_no_kernel_module_and_hold_every_call() -> None:
    calls = recorded_calls()
    found = groups(calls)
    assert sorted(c.name for g in found for c in g) == sorted(c.name for c in calls)
    seen: dict[str, int] = {}
    for i, group in enumerate(found):
        for call in group:
            for module in warmup._kernel_imports(call.module):
                assert seen.setdefault(module, i) == i, f"{module} is in two groups"
    costs = [sum(c.cost_s for c in g) for g in found]
    assert costs == sorted(costs, reverse=True)


def test_a_callee_module_puts_its_callers_in_one_group() -> None:
    paint = KernelCall("acord_bench.scenarios.paint_kernels", "brush_step", ())
    raster = KernelCall("acord_bench.scenarios.raster_kernels", "hull", (), 9.0)
    user = KernelCall("acord_bench.scenarios.user_kernels", "step", (), 1.0)
    found = groups([user, paint, raster])
    assert [[c.name for c in g] for g in found] == [
        ["scenarios.paint_kernels.brush_step", "scenarios.raster_kernels.hull"],
        ["scenarios.user_kernels.step"],
    ]


@needs_numba
def test_the_cache_folder_is_read_where_numba_writes(tmp_path: Path) -> None:
    calls = recorded_calls()
    cheapest = min(calls, key=lambda c: c.cost_s)
    env = {"NUMBA_CACHE_DIR": str(tmp_path)}
    code = (
        "import sys, json; from acord_bench.sweep.warmup import cold_calls, recorded_calls, "
        "warm_group; calls = recorded_calls(); before = len(cold_calls(calls)); "
        "done = warm_group([c for c in calls if c.name == sys.argv[1]]); "
        "print(json.dumps([before, [c.name for c in cold_calls(calls)], done[0].compiled]))"
    )
    before, cold, compiled = json.loads(_run(code, cheapest.name, env=env))
    assert before == len(calls)  # an empty folder: every kernel cold
    assert compiled
    assert cold == [c.name for c in calls if c.name != cheapest.name]
    # a later process loads it from there: nothing compiled
    again = json.loads(_run(code, cheapest.name, env=env))
    assert again[2] is False


@needs_numba
def test_real_episodes_after_a_warm_up_compile_nothing_more() -> None:
    drift, compiled = json.loads(_run(AFTER_WARM_UP, json.dumps(FEW)))
    assert (drift, compiled) == ([], []), (
        "kernel calls not in acord_bench/sweep/kernel_signatures.py (new types, new "
        "kernels): run python -m acord_bench.sweep.warmup_record\n" + "\n".join(drift + compiled)
    )


@needs_numba
@pytest.mark.slow
def test_warm_up_command_fills_an_empty_cache_that_every_recorded_episode_uses(
    tmp_path: Path,
) -> None:
    from acord_bench.sweep.warmup_record import covering

    env = {"NUMBA_CACHE_DIR": str(tmp_path)}
    out = _run("from acord_bench.cli import main; main(['warm-up', '--workers', '2'])", env=env)
    calls = recorded_calls()
    assert f"{len(calls)} of {len(calls)} kernels compiled" in out
    # an empty cache warmed: every kernel any recorded episode runs is in it
    drift, compiled = json.loads(_run(AFTER_WARM_UP, json.dumps(covering()), env=env))
    assert (drift, compiled) == ([], []), "\n".join(drift + compiled)
    out = _run("from acord_bench.cli import main; main(['warm-up', '--workers', '1'])", env=env)
    assert f"0 of {len(calls)} kernels compiled, {len(calls)} already in the cache" in out


def test_warm_up_without_numba_kernels_says_so(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("ACORD_BENCH_NUMPY_KERNELS", "1")
    assert main(["warm-up"]) == 0
    assert "nothing to compile" in capsys.readouterr().out
    assert warmup.warm_before_sweep(2, progress=False) == []
    assert warmup.warm_up(workers=2, progress=False) == []


def test_warm_up_refuses_a_bad_worker_count(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["warm-up", "--workers", "0"])
    assert exc.value.code == 2
    assert "--workers" in capsys.readouterr().err


@needs_numba
def test_a_warm_cache_needs_no_warm_up() -> None:
    # where every index file is there (this process warmed them), a sweep starts its
    # workers at once
    _run("from acord_bench.sweep.warmup import recorded_calls as r, warm_group; warm_group(r())")
    # a sweep's parent finds it warm from the folder alone: it imports neither numba nor torch
    code = (
        "import sys; from acord_bench.sweep.warmup import cold_calls, recorded_calls, "
        "warm_before_sweep; n = len(cold_calls(recorded_calls())); "
        "print(n, len(warm_before_sweep(2, progress=False)), 'numba' in sys.modules, "
        "'torch' in sys.modules)"
    )
    assert _run(code).split() == ["0", "0", "False", "False"]
