"""``acord-bench warm-up``: compile every kernel into numba's cache, once."""

from __future__ import annotations

import argparse

from acord_bench.cli.common import workers, workers_arg


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "warm-up",
        help="compile the benchmark's kernels into numba's cache (a first run's minute)",
        description="Compile every compiled kernel acord-bench's episodes call into "
        "numba's on-disk cache, split between processes, and say what each took. "
        "A first `run` or `simulate-study` does this by itself where the cache is "
        "empty; later runs load the kernels. NUMBA_CACHE_DIR moves the cache.",
    )
    p.add_argument(
        "--workers",
        type=workers_arg,
        default=None,
        help="processes compiling at once (default: the number of CPU cores)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import time

    from acord_bench.sweep.warmup import kernels_compiled, recorded_calls, warm_up

    if not kernels_compiled():
        print(
            "nothing to compile: the kernels run as numpy here (numba is not installed, "
            "or ACORD_BENCH_NUMPY_KERNELS is set)"
        )
        return 0
    started = time.perf_counter()
    warmed = warm_up(recorded_calls(), workers=workers(args.workers))
    wall = time.perf_counter() - started
    compiled = [w for w in warmed if w.compiled]
    for w in sorted(warmed, key=lambda w: -w.cpu_s):
        what = f"compiled ({w.compiles} function(s))" if w.compiled else "in the cache"
        print(f"{w.cpu_s:7.2f} s  {w.call.name}  {what}")
    print(
        f"{len(compiled)} of {len(warmed)} kernels compiled, {len(warmed) - len(compiled)} "
        f"already in the cache; {sum(w.cpu_s for w in warmed):.1f} s of CPU, {wall:.1f} s "
        "wall"
    )
    return 0
