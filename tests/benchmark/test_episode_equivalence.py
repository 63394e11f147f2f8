"""The cheaper simulated user, shared autonomy, tracer and rollout loop (issue 38) run the
episodes of the code before them to the bit: every trace entry (the user's percepts,
requests, slopes and inputs, the controllers' actions and diagnostics, the env's fields), the
painting, the final info and every score, on the full episodes recorded by
``tests/data/make_episode_digests.py`` before that work.
"""

from __future__ import annotations

import importlib.util
import json
import struct
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

DATA = Path(__file__).resolve().parents[1] / "data"


def _maker() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "make_episode_digests", DATA / "make_episode_digests.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MAKER = _maker()
RECORDED: list[dict[str, Any]] = json.loads(
    (DATA / "episode_digests.json").read_text(encoding="utf-8")
)["episodes"]


def _label(e: dict[str, Any]) -> str:
    return f"{e['controller']}-{e['scenario']}-{e['user']}-{e['protocol']}-{e['seed']}"


@pytest.fixture(scope="module")
def world() -> Iterator[Any]:
    from acord_bench.scenarios.world import PaintingWorld

    with PaintingWorld() as w:
        yield w


#: What to do when an episode differs on purpose.
REMAKE = (
    "if this change of behaviour is on purpose, re-make the digests "
    "(python tests/data/make_episode_digests.py) and say why in the commit"
)


def _differences(want: dict[str, Any], got: dict[str, Any]) -> list[str]:
    """The entries of two digests that differ, named (a trace entry by its key)."""
    out = [
        f"trace[{k}]"
        for k in sorted(set(want["trace"]) | set(got["trace"]))
        if want["trace"].get(k) != got["trace"].get(k)
    ]
    out += [
        f"scores[{k}]: {want['scores'].get(k)} != {got['scores'].get(k)}"
        for k in sorted(set(want["scores"]) | set(got["scores"]))
        if want["scores"].get(k) != got["scores"].get(k)
    ]
    out += [k for k in want if k not in ("trace", "scores") and want[k] != got.get(k)]
    return out


def test_the_recording_covers_every_controller_input_and_protocol() -> None:
    controllers = {e["controller"] for e in RECORDED}
    assert controllers == {"tracer", "shared_autonomy", "acord", "library"}
    assert {e["protocol"] for e in RECORDED} == {"paper", "open"}
    assert {e["scenario"] for e in RECORDED} == {"heart", "house"}
    users = {e["user"] for e in RECORDED}
    assert {"steps", "sweep", "compensating", "noisy-sweep", "laggy-return"} <= users
    assert sum(u.startswith("population:") for u in users) >= 3
    # real episodes: finished, hundreds of steps, the user's internals in the trace
    for e in RECORDED:
        d = e["digest"]
        assert d["success"] and d["steps"] > 200 and d["paint"] is not None
        assert {"user_perceived", "user_request", "user_slopes", "input", "action"} <= set(
            d["trace"]
        )


@pytest.mark.parametrize("episode", RECORDED, ids=_label)
def test_an_episode_runs_to_the_same_bits(episode: dict[str, Any], world: Any) -> None:
    got = MAKER.run(
        episode["controller"],
        episode["scenario"],
        episode["user"],
        episode["seed"],
        episode["protocol"],
        world,
    )
    assert _differences(episode["digest"], got) == [], REMAKE


def test_a_fresh_world_runs_the_same_bits() -> None:
    # the recording borrowed one world for every episode, as a sweep worker does
    episode = next(e for e in RECORDED if e["controller"] == "shared_autonomy")
    got = MAKER.run(
        episode["controller"],
        episode["scenario"],
        episode["user"],
        episode["seed"],
        episode["protocol"],
    )
    assert _differences(episode["digest"], got) == [], REMAKE


def _numpy_dispatch_off() -> str:
    """numpy's CPU dispatch targets this CPU has (``X86_V3``, ``X86_V4``, ``AVX512_ICL``,
    ...), as ``NPY_DISABLE_CPU_FEATURES`` names them; empty where none is present."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy 1.x
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    return " ".join(f for f in __cpu_dispatch__ if __cpu_features__.get(f))


def test_an_episode_does_not_depend_on_numpys_simd_code() -> None:
    # numpy picks its float64 exp, log, arctan2, tanh... by the CPU it finds (SIMD code for
    # AVX2 or AVX-512, libm's loop else), and they differ in the last bit: an episode that
    # called them would not run to the same bits on another machine (shared autonomy's
    # belief did, on an AVX-512 CPU). With numpy's dispatch switched off (its baseline
    # code only), one episode of each controller under both protocols must give the digests
    # recorded, as it does with the dispatch on (above).
    import os
    import subprocess
    import sys

    picked = {}
    for e in RECORDED:
        picked.setdefault((e["controller"], e["protocol"]), e)
    maker = str(DATA / "make_episode_digests.py")
    script = (
        "import json, sys, importlib.util\n"
        f"spec = importlib.util.spec_from_file_location('m', {maker!r})\n"
        "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)\n"
        "for c, s, u, seed, p in json.loads(sys.argv[1]):\n"
        "    print(json.dumps(m.run(c, s, u, seed, p)))\n"
    )
    runs = [
        [e["controller"], e["scenario"], e["user"], e["seed"], e["protocol"]]
        for e in picked.values()
    ]
    env = {**os.environ, "NPY_DISABLE_CPU_FEATURES": _numpy_dispatch_off()}
    done = subprocess.run(
        [sys.executable, "-c", script, json.dumps(runs)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    got = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    assert len(got) == len(picked) >= 8
    for e, digest in zip(picked.values(), got, strict=True):
        assert _differences(e["digest"], digest) == [], (_label(e), REMAKE)


def test_a_changed_bit_is_found() -> None:
    # the comparison sees the last bit of one float of one trace entry
    from acord_bench.rollout import run_episode

    episode = RECORDED[0]
    record = run_episode(
        episode["controller"],
        episode["scenario"],
        episode["user"],
        episode["seed"],
        protocol=episode["protocol"],
    )
    want = MAKER.digest(record)
    assert _differences(episode["digest"], want) == []
    t = record.trace["intended_press"]
    t[7] = np.nextafter(t[7], np.inf)
    record.scores["coverage"] = float(np.nextafter(record.scores["coverage"], 0.0))
    assert _differences(want, MAKER.digest(record)) == [
        "trace[intended_press]",
        f"scores[coverage]: {want['scores']['coverage']} != "
        f"{float(record.scores['coverage']).hex()}",
    ]


# ---- the building blocks, against the numpy code they replaced, on any input ------------------


def _bits(v: float) -> bytes:
    return struct.pack("<d", v)


def _numpy_nearest_runs(on: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The run search before issue 38 (per row: found, start, stop of the run nearest the
    middle sample)."""
    k, n = on.shape
    idx = np.arange(n)
    dist = np.abs(idx - n // 2)
    found = np.asarray(on.any(axis=1))
    hit = np.where(on, dist, n + 1).argmin(axis=1) + np.arange(0, k * n, n)
    last_off = np.maximum.accumulate(np.where(on, -1, idx), axis=1)
    next_off = np.minimum.accumulate(np.where(on, n, idx)[:, ::-1], axis=1)[:, ::-1]
    return found, last_off.ravel().take(hit) + 1, next_off.ravel().take(hit)


@settings(max_examples=300, deadline=None)
@given(
    st.integers(1, 12).flatmap(
        lambda k: st.integers(1, 60).flatmap(
            lambda n: st.lists(st.booleans(), min_size=k * n, max_size=k * n).map(
                lambda bits: np.array(bits, dtype=bool).reshape(k, n)
            )
        )
    ),
    st.integers(1, 12),
)
def test_the_run_search_finds_what_the_numpy_search_found(on: np.ndarray, limit: int) -> None:
    from acord_bench.scenarios.perception import _nearest_runs

    found, start, stop = _numpy_nearest_runs(on)
    want = [(int(r), int(start[r]), int(stop[r])) for r in np.flatnonzero(found)][:limit]
    assert _nearest_runs(on, limit) == want


_FLOATS = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [0.0, -0.0, 1e-8, -1e-8, 1.0, 1.0 + 1e-5, 0.5]
)


@settings(max_examples=500, deadline=None)
@given(_FLOATS, _FLOATS, _FLOATS, _FLOATS, st.floats(-2e-5, 2e-5))
def test_allclose2_answers_as_np_allclose(
    a0: float, a1: float, b0: float, b1: float, nudge: float
) -> None:
    from acord_bench.scenarios.corners import allclose2

    a, b = np.array([a0, a1]), np.array([b0, b1])
    near = np.array([b0 * (1.0 + nudge), b1 + nudge])  # at the edge of the tolerance
    for x, y in ((a, b), (near, b), (b, near), (b, b)):
        with np.errstate(invalid="ignore", over="ignore"):
            assert allclose2(x, y) == bool(np.allclose(x, y))


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-1e3, 1e3) | st.sampled_from([0.0, -0.0]),
    st.floats(-1e3, 1e3) | st.sampled_from([0.0, -0.0]),
    st.floats(-1e3, 1e3) | st.sampled_from([0.0, -0.0]),
)
def test_python_min_max_is_np_clip_to_the_bit(x: float, lo: float, hi: float) -> None:
    # what the simulated user, shared autonomy and the tracer clip 2-vectors with
    assert _bits(min(max(x, lo), hi)) == _bits(float(np.clip(np.array([x]), lo, hi)[0]))


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-10.0, 10.0), min_size=2, max_size=2),
    st.lists(st.floats(-10.0, 10.0), min_size=12, max_size=12),
    st.floats(0.1, 2.0),
)
def test_the_goal_distances_are_numpys_to_the_bit(
    style: list[float], goals: list[float], metres: float
) -> None:
    from acord_bench.controllers.shared_autonomy import SharedAutonomyController

    c = SharedAutonomyController(metres_per_unit=metres)
    g = np.array(goals).reshape(6, 2)
    c._goal_pairs = [(float(x), float(y)) for x, y in g]
    want = metres * np.linalg.norm(g - np.array(style), axis=1)
    assert [_bits(v) for v in c._metres(*style)] == [_bits(float(v)) for v in want]


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(0.0, 0.2), min_size=1, max_size=40),
    st.floats(0.05, 1.0),
    st.lists(st.floats(-1.0, 12.0), min_size=1, max_size=10),
)
def test_the_history_looks_up_as_the_scan_did(
    gaps: list[float], horizon: float, queries: list[float]
) -> None:
    from acord_bench.scenarios.user_learning import History as _History

    times = np.cumsum(gaps).tolist()
    history: _History[float] = _History(horizon)
    kept: list[tuple[float, float]] = []  # the deque of the code before
    for i, t in enumerate(times):
        history.add(t, float(i))
        kept.append((t, float(i)))
        while len(kept) > 2 and kept[1][0] <= t - horizon:
            kept.pop(0)
        for q in queries:
            scan = next((v for ts, v in reversed(kept) if ts <= q + 1e-9), kept[0][1])
            assert history.at(q) == scan
    assert history.times == [t for t, _ in kept]


@given(st.integers(0, 2**63 - 1))
@settings(max_examples=50, deadline=None)
def test_one_draw_per_distribution_gives_the_numbers_of_drawing_in_turn(seed: int) -> None:
    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    for _ in range(5):
        old = np.concatenate([a.standard_normal(2), a.standard_normal(2), a.random(3), a.random(2)])
        new = np.concatenate([b.standard_normal(4), b.random(5)])
        assert old.tobytes() == new.tobytes()
