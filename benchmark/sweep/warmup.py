"""Compile the kernels once, split between processes, before a first run needs them.

On a fresh install numba's on-disk cache is empty and every ``*_kernels`` function compiles
on its first call: 34 s of CPU for one paper-protocol episode of each built-in controller
against 3.2 s on a warm cache (measured: 132 compiles, 31 s of them inside numba; the
recorded list below, 25 kernels Python calls, takes 45-48 s over the four protocols). In a
sweep each worker met them in its first episodes and compiled the same kernels at the same
time as the others, for nothing: the second worker's copy is the first's (a 16-episode
``run`` with 2 workers on a cold cache: 83 s of user CPU, 51 s with this warm-up; the same
rows). :func:`warm_up` compiles each kernel once, into the cache the workers read, with the
kernels split into groups that share no kernel module (:func:`groups`: a kernel's callees
are compiled with it, so two groups never compile the same callee) and the groups spread
over processes, the largest first.

Sharing one cache folder between processes is safe: numba writes each index and data file
to a temporary file and renames it into place (``os.replace``), and a kernel compiled in
one process is loaded by the next (``tests/benchmark/sweep/test_warmup.py``). What is not
safe is two processes adding *different* signatures of one function at once (numba reads,
extends and rewrites the function's index, so one entry can be lost, or both can pick the
same data file name); the groups never compile one function in two processes.

What to compile is :data:`~acord_bench.sweep.kernel_signatures.CALLS`: each kernel a
Python caller calls, with the argument types of its calls, recorded from real episodes by
``python -m acord_bench.sweep.warmup_record`` (:mod:`.warmup_record`: on an empty cache,
every compile a Python call started). A kernel called with other types than recorded is
compiled on its first call, as before; the warm-up test fails, naming it, until the list is
recorded again.

Nothing runs where :func:`~acord_bench.kernel_loader.load_kernels` would give the numpy
references (numba missing or ``ACORD_BENCH_NUMPY_KERNELS=1``). A warm cache is found from
numba's index files alone (:func:`cold_calls`), without importing numba, a kernel or torch.
"""

from __future__ import annotations

import ast
import glob
import importlib
import importlib.util
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

#: The package the kernels belong to.
PACKAGE = __name__.partition(".")[0]


@dataclass(frozen=True)
class KernelCall:
    """One kernel and the argument types a Python caller calls it with: ``module`` (a full
    name), ``function`` (its name there), ``args`` (each type as numba writes it,
    ``repr(numba.typeof(value))``), ``cost_s`` (the CPU seconds its compile took, callees
    included, when recorded: what :func:`groups` balances)."""

    module: str
    function: str
    args: tuple[str, ...]
    cost_s: float = 0.0

    @property
    def name(self) -> str:
        return f"{self.module.removeprefix(PACKAGE + '.')}.{self.function}"


@dataclass(frozen=True)
class Warmed:
    """What warming one :class:`KernelCall` did: ``compiled`` (False: numba's cache had it),
    the CPU seconds it took in its process, and its compiles (callees included)."""

    call: KernelCall
    compiled: bool
    cpu_s: float
    compiles: int


def kernels_compiled() -> bool:
    """Whether this process would run compiled kernels (numba importable and not
    ``ACORD_BENCH_NUMPY_KERNELS``), without importing numba."""
    from acord_bench.kernel_loader import numpy_kernels_asked

    return not numpy_kernels_asked() and importlib.util.find_spec("numba") is not None


def recorded_calls() -> tuple[KernelCall, ...]:
    """The kernel calls recorded from real episodes (:mod:`.kernel_signatures`)."""
    from acord_bench.sweep.kernel_signatures import CALLS

    return tuple(KernelCall(m, f, tuple(a), c) for m, f, a, c in CALLS)


def groups(calls: Iterable[KernelCall]) -> list[list[KernelCall]]:
    """``calls`` in groups that share no kernel module: two calls are in one group where
    their modules' kernel imports (:func:`~acord_bench.kernel_cache.covered_sources`, the
    ``*_kernels`` modules among them) meet, so no two groups compile the same callee. The
    largest group (its recorded cost) first, each group's calls in their given order."""
    calls = list(calls)
    parent: dict[str, str] = {}

    def find(x: str) -> str:
        while parent.setdefault(x, x) != x:
            x = parent[x]
        return x

    for call in calls:
        for other in _kernel_imports(call.module):
            parent[find(other)] = find(call.module)
    by_root: dict[str, list[KernelCall]] = {}
    for call in calls:
        by_root.setdefault(find(call.module), []).append(call)
    return sorted(by_root.values(), key=lambda g: -sum(c.cost_s for c in g))


def _kernel_imports(module: str) -> list[str]:
    """The ``*_kernels`` modules ``module``'s source imports, itself included."""
    from acord_bench.kernel_cache import covered_sources

    path = _source_file(module)
    if path is None:
        return [module]
    return [m for m in covered_sources(module, path) if m.endswith("_kernels")]


def _source_file(module: str) -> str | None:
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return None
    return spec.origin if spec is not None and spec.has_location else None


def cold_calls(calls: Iterable[KernelCall]) -> list[KernelCall]:
    """The calls whose kernel has no index file in numba's cache folder (the in-tree
    ``__pycache__``, or ``NUMBA_CACHE_DIR``'s folder for the module's): never compiled
    there. Read from the folder alone; a kernel compiled before an edit counts as warm
    (numba compiles it again on its first call, as it always did)."""
    return [c for c in calls if not _indexed(c)]


def _indexed(call: KernelCall) -> bool:
    path = _source_file(call.module)
    if path is None:
        return True  # nothing numba could cache either
    stem = os.path.splitext(os.path.basename(path))[0]
    name = f"{stem}.{call.function}-*.py{sys.version_info[0]}{sys.version_info[1]}.nbi"
    return any(glob.glob(os.path.join(glob.escape(folder), name)) for folder in _folders(path))


def _folders(path: str) -> list[str]:
    """Where numba keeps the cache of a function of the file ``path``: numba's locators'
    folders, in their order (``NUMBA_CACHE_DIR``'s, the in-tree ``__pycache__``)."""
    import hashlib

    user = os.environ.get("NUMBA_CACHE_DIR", "")
    if user:
        # numba's _CacheLocator.get_suitable_cache_subpath
        here = os.path.dirname(os.path.abspath(path))
        hashed = hashlib.sha1(here.encode()).hexdigest()
        return [os.path.join(user, f"{os.path.basename(here)}_{hashed}")]
    return [os.path.join(os.path.dirname(path), "__pycache__")]


def numba_type(text: str) -> Any:
    """The numba type written ``text`` (as ``repr()`` of the type writes it: ``float64``,
    ``Array(float64, 2, 'C', False, aligned=True)``, ``UniTuple(int64, 2)``,
    ``NumPyRandomGeneratorType``); :class:`ValueError` naming it for anything else."""
    from numba.core import types

    def build(node: ast.expr) -> Any:
        if isinstance(node, ast.Constant) and isinstance(node.value, (bool, int, str)):
            return node.value
        if isinstance(node, ast.Tuple):
            return tuple(build(e) for e in node.elts)
        if isinstance(node, ast.Name):
            if node.id == "bool":
                return types.boolean
            if node.id == "NumPyRandomGeneratorType":
                return types.NumPyRandomGeneratorType("NumPyRandomGeneratorType")
            found = getattr(types, node.id, None)
            if isinstance(found, types.Type):
                return found
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            maker = {"Array": types.Array, "UniTuple": types.UniTuple, "Tuple": types.Tuple}.get(
                node.func.id
            )
            if maker is not None:
                args = [build(a) for a in node.args]
                kwargs = {k.arg: build(k.value) for k in node.keywords if k.arg}
                try:
                    return maker(*args, **kwargs)
                except Exception as exc:  # numba's own errors are not ValueErrors
                    raise ValueError(
                        f"not a numba type acord-bench records: {text!r} ({exc})"
                    ) from exc
        raise ValueError(f"not a numba type acord-bench records: {text!r}")

    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError:
        raise ValueError(f"not a numba type acord-bench records: {text!r}") from None
    made = build(tree.body)
    if repr(made) != text:
        raise ValueError(f"the numba type {text!r} reads back as {made!r}")
    return made


def warm_group(calls: Sequence[KernelCall]) -> list[Warmed]:
    """Compile (or load from numba's cache) each call's kernel for its argument types, in
    this process."""
    from numba.core import event

    count = [0]

    class Counter(event.Listener):
        def on_start(self, event: event.Event) -> None:
            pass

        def on_end(self, event: event.Event) -> None:
            count[0] += 1

    counter = Counter()
    event.register("numba:compile", counter)
    try:
        done = []
        for call in calls:
            kernel = getattr(importlib.import_module(call.module), call.function)
            signature = tuple(numba_type(a) for a in call.args)
            before, start = count[0], time.thread_time()
            kernel.compile(signature)
            compiles = count[0] - before
            done.append(Warmed(call, compiles > 0, time.thread_time() - start, compiles))
        return done
    finally:
        event.unregister("numba:compile", counter)


def warm_up(
    calls: Sequence[KernelCall] | None = None,
    *,
    workers: int = 2,
    progress: bool = True,
    on_group: Callable[[list[Warmed]], None] | None = None,
) -> list[Warmed]:
    """Compile ``calls`` (by default every recorded one) into numba's cache, in up to
    ``workers`` fresh processes, each taking the next largest group (:func:`groups`) as it
    finishes one; a tqdm bar counts the kernels where ``progress``. Returns what each call
    did, in the order the groups finished. Nothing (an empty list) where kernels are not
    compiled (:func:`kernels_compiled`)."""
    if not kernels_compiled():
        return []
    calls = recorded_calls() if calls is None else calls
    todo = groups(calls)
    if not todo:
        return []
    import multiprocessing as mp

    from tqdm.auto import tqdm

    warmed: list[Warmed] = []
    context = mp.get_context("spawn")  # a clean process: no state of this one's
    pool = context.Pool(min(max(1, workers), len(todo)))
    try:
        with tqdm(total=len(calls), desc="kernels", unit="kernel", disable=not progress) as bar:
            for done in pool.imap_unordered(warm_group, todo):
                warmed.extend(done)
                bar.update(len(done))
                if on_group is not None:
                    on_group(done)
        pool.close()
    finally:
        pool.terminate()  # Ctrl-C or an error: no compile goes on behind it
        pool.join()
    return warmed


def warm_before_sweep(workers: int, *, progress: bool = True) -> list[Warmed]:
    """Where numba's cache has none of some recorded kernels (a fresh install), compile the
    groups that hold them (:func:`warm_up`) before a sweep's workers start, so they load
    them instead of each compiling them; else nothing (an empty list)."""
    if not kernels_compiled():
        return []
    calls = recorded_calls()
    cold = {c.name for c in cold_calls(calls)}
    if not cold:
        return []
    todo = [c for g in groups(calls) if any(c.name in cold for c in g) for c in g]
    if progress:
        print(
            f"acord-bench: compiling {len(cold)} kernel(s) once into numba's cache "
            f"(a first run; later runs load them), {min(workers, len(groups(todo)))} at a time",
            file=sys.stderr,
        )
    return warm_up(todo, workers=workers, progress=progress)
