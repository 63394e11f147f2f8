"""Record which kernels Python calls, with which argument types: the list
:mod:`.warmup` compiles (:mod:`.kernel_signatures`, written by this module).

``python -m acord_bench.sweep.warmup_record`` runs :func:`covering` (every built-in
controller on the four built-in protocols) in a child process whose numba cache is an empty
folder of its own, so every kernel compiles there; each compile a Python call started (not
a kernel's callee, which compiles with it) is one :class:`~.warmup.KernelCall`, with the CPU
seconds it took. Run it after changing the argument types of a kernel's call (the warm-up
test says when).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from acord_bench.sweep.warmup import PACKAGE, KernelCall, numba_type

#: One episode whose kernel calls are recorded: (controller, scenario, user, protocol, seed).
Episode = tuple[str, str, str, str, int]

#: The controllers and the protocols recorded: every built-in one.
CONTROLLERS = ("tracer", "shared_autonomy", "acord", "library")
PROTOCOLS = ("paper", "paper-dynamic", "open", "open-dynamic")


def covering() -> list[Episode]:
    """The episodes whose kernel calls are recorded: every built-in controller with every
    built-in user on the paper protocol (heart), on the house too with one user, and with
    two users and two seeds on each other protocol: a kernel's types can depend on the path
    an episode takes (a stamp the brush step leaves to Python, say)."""
    from acord_bench.scenarios.users import builtin_users

    episodes: list[Episode] = [
        (c, "heart", u, "paper", 0) for c in CONTROLLERS for u in builtin_users()
    ]
    episodes += [(c, "house", "steady", "paper", 0) for c in CONTROLLERS]
    episodes += [
        (c, "heart", u, p, seed)
        for p in PROTOCOLS[1:]
        for c in CONTROLLERS
        for u in ("steady", "steps")
        for seed in (0, 1)
    ]
    return episodes


#: The module :func:`write` writes.
TARGET = Path(os.path.realpath(__file__)).with_name("kernel_signatures.py")


def record_here(episodes: list[Episode] | None = None) -> list[KernelCall]:
    """Run ``episodes`` (by default :func:`covering`) in this process and return each
    kernel compile a Python call started, in the order they came, once per kernel and
    types. Only a cold cache shows them all: :func:`record` runs this in a child with an
    empty one."""
    from numba.core import event

    from acord_bench.rollout import run_episode

    stack: list[float] = []
    found: dict[tuple[str, str, tuple[str, ...]], float] = {}

    class Recorder(event.Listener):
        def on_start(self, event: event.Event) -> None:
            stack.append(time.thread_time())

        def on_end(self, event: event.Event) -> None:
            start = stack.pop()
            if stack:
                return  # a callee, compiled with its caller
            data: dict[str, Any] = event.data or {}
            func = data["dispatcher"].py_func
            module = str(func.__module__)
            if module.partition(".")[0] != PACKAGE:
                return
            args = tuple(repr(a) for a in data["args"])
            key = (module, str(func.__qualname__), args)
            found[key] = found.get(key, 0.0) + time.thread_time() - start

    recorder = Recorder()
    event.register("numba:compile", recorder)
    try:
        for controller, scenario, user, protocol, seed in episodes or covering():
            run_episode(controller, scenario, user, seed, protocol=protocol, trace="scored")
    finally:
        event.unregister("numba:compile", recorder)
    return [KernelCall(m, f, a, round(c, 2)) for (m, f, a), c in found.items()]


def record() -> list[KernelCall]:
    """:func:`record_here` in a child process with an empty numba cache of its own."""
    with tempfile.TemporaryDirectory(prefix="acord-bench-record-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        env.pop("ACORD_BENCH_NUMPY_KERNELS", None)
        code = (
            "import json, sys; from acord_bench.sweep.warmup_record import record_here; "
            "json.dump([c.__dict__ for c in record_here()], sys.stdout)"
        )
        done = subprocess.run(
            [sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True
        )
    calls = [
        KernelCall(d["module"], d["function"], tuple(d["args"]), d["cost_s"])
        for d in json.loads(done.stdout)
    ]
    for call in calls:
        for arg in call.args:
            numba_type(arg)  # every type must read back
    return calls


def module_text(calls: list[KernelCall]) -> str:
    """The source of :mod:`.kernel_signatures` holding ``calls``."""
    rows: list[Any] = [(c.module, c.function, c.args, c.cost_s) for c in calls]
    lines = [
        '"""The kernels Python calls, with their argument types and recorded compile CPU',
        "seconds: written by ``python -m acord_bench.sweep.warmup_record`` (do not edit by",
        'hand); :mod:`.warmup` compiles them."""',
        "",
        "from __future__ import annotations",
        "",
        "#: (module, function, argument types, compile CPU seconds when recorded)",
        "CALLS: tuple[tuple[str, str, tuple[str, ...], float], ...] = (",
        *(f"    {row!r}," for row in rows),
        ")",
        "",
    ]
    return "\n".join(lines)


def write(calls: list[KernelCall], path: Path = TARGET) -> None:
    """Write ``calls`` as :mod:`.kernel_signatures` (formatted by ruff where it is
    installed, as CI asks)."""
    import shutil

    path.write_text(module_text(calls), encoding="utf-8")
    ruff = shutil.which("ruff")
    if ruff is not None:
        subprocess.run([ruff, "format", "-q", str(path)], check=False)


if __name__ == "__main__":
    recorded = record()
    write(recorded)
    print(
        f"{len(recorded)} kernel calls, {sum(c.cost_s for c in recorded):.1f} s of compile "
        f"CPU, written to {TARGET}"
    )
