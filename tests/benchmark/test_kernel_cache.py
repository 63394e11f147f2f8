"""Numba's on-disk cache of a kernel notices an edit to a kernel file it calls
(:mod:`acord_bench.kernel_cache`), and every kernel module of the package uses it."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import acord_bench

numba = pytest.importorskip("numba")

from numba.core.caching import CacheImpl, NullCache  # noqa: E402
from numba.core.registry import CPUDispatcher  # noqa: E402

from acord_bench import kernel_cache  # noqa: E402  (after the skip: it imports numba)

ROOT = Path(acord_bench.__file__).parent

CALLEE = """
from numba import njit

from acord_bench import kernel_cache  # noqa: F401


@njit(cache=True)
def callee(x):
    return x + {value}
"""

CALLER = """
from numba import njit

from acord_bench import kernel_cache  # noqa: F401
from acord_bench.kc_callee_kernels import callee


@njit(cache=True)
def caller(x):
    return callee(x) * 2
"""

# One fresh process: the temporary kernels joined to the package, the caller called once.
RUN = """
import json, sys
import acord_bench
acord_bench.__path__.append(sys.argv[1])
from acord_bench import kc_caller_kernels as k
value = k.caller(1)
impl = k.caller._cache._impl
print(json.dumps({
    "value": int(value),
    "hits": sum(k.caller.stats.cache_hits.values()),
    "locator": type(impl.locator).__name__,
    "folder": impl.locator.get_cache_path(),
}))
"""


def _run(folder: Path, env: dict[str, str]) -> dict[str, Any]:
    done = subprocess.run(
        [sys.executable, "-c", RUN, str(folder)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("where", ["in-tree", "read-only tree", "NUMBA_CACHE_DIR"])
def test_a_cached_caller_runs_the_edited_callee(tmp_path: Path, where: str) -> None:
    """The caller compiled and cached with one callee, the callee's file edited (only it):
    a fresh process runs the new callee, where numba alone would load the caller's cache
    with the old one linked in. The same in each of numba's cache folders."""
    kernels = tmp_path / "kernels"
    kernels.mkdir()
    (kernels / "kc_callee_kernels.py").write_text(CALLEE.format(value=1), encoding="utf-8")
    (kernels / "kc_caller_kernels.py").write_text(CALLER, encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "user-cache")
    expected_folder = kernels / "__pycache__"
    if where == "read-only tree":
        # numba cannot make __pycache__ here (a file stands in its way, as a read-only
        # folder would for a user without root): it falls back to the user-wide folder.
        (kernels / "__pycache__").write_text("", encoding="utf-8")
        expected_folder = tmp_path / "user-cache" / "numba"
    elif where == "NUMBA_CACHE_DIR":
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
        expected_folder = tmp_path / "numba-cache"

    first = _run(kernels, env)
    assert first["value"] == (1 + 1) * 2
    assert first["locator"].startswith("Covering")
    assert Path(first["folder"]).is_relative_to(expected_folder)
    again = _run(kernels, env)
    assert (again["value"], again["hits"]) == (4, 1), "the cache was not used at all"

    (kernels / "kc_callee_kernels.py").write_text(CALLEE.format(value=10), encoding="utf-8")
    edited = _run(kernels, env)
    assert edited["value"] == (1 + 10) * 2
    assert edited["hits"] == 0


def _kernel_modules() -> list[str]:
    """Every ``*_kernels`` module of the installed package."""
    return sorted(
        ".".join(("acord_bench", *path.relative_to(ROOT).with_suffix("").parts))
        for path in ROOT.rglob("*_kernels.py")
        if "__pycache__" not in path.parts
    )


def _origin(module: str) -> str:
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None, module
    return spec.origin


def test_the_package_has_its_kernel_modules() -> None:
    modules = _kernel_modules()
    assert "acord_bench.scenarios.paint_kernels" in modules
    assert "acord_bench.scoring_kernels" in modules
    assert len(modules) >= 10


@pytest.mark.parametrize("module", _kernel_modules())
def test_every_kernel_module_is_cached_under_the_covering_stamp(module: str) -> None:
    """Each kernel module imports :mod:`acord_bench.kernel_cache` before its first jitted
    function, and every cached function of it gets a covering locator."""
    source = Path(_origin(module)).read_text(encoding="utf-8")
    body = ast.parse(source).body
    first_def = next(i for i, node in enumerate(body) if isinstance(node, ast.FunctionDef))
    assert any(
        isinstance(node, ast.ImportFrom)
        and node.module == "acord_bench"
        and any(alias.name == "kernel_cache" for alias in node.names)
        for node in body[:first_def]
    ), f"{module} does not import acord_bench.kernel_cache before its functions"
    try:
        loaded = importlib.import_module(module)
    except ImportError as error:  # an optional dependency (torch for the actor's pass)
        pytest.skip(f"{module} needs {error.name}")
    cached = [
        value
        for value in vars(loaded).values()
        if isinstance(value, CPUDispatcher)
        and value.py_func.__module__ == module
        and not isinstance(getattr(value, "_cache", None), NullCache)
    ]
    assert cached, f"{module} has no cached compiled function"
    for dispatcher in cached:
        assert isinstance(_locator(dispatcher), kernel_cache._CoversKernels)


def _locator(dispatcher: object) -> object:
    """The cache locator numba chose for a ``cache=True`` dispatcher (set on it by
    numba's ``enable_caching``)."""
    return dispatcher._cache._impl.locator  # pyright: ignore[reportAttributeAccessIssue]


def test_paint_kernels_stamp_covers_the_kernels_it_calls() -> None:
    paint = "acord_bench.scenarios.paint_kernels"
    covered = kernel_cache.covered_sources(paint, _origin(paint))
    assert set(covered) == {
        paint,
        "acord_bench.scenarios.raster_kernels",
        "acord_bench.scenarios.waypoint_kernels",
    }
    raster = "acord_bench.scenarios.raster_kernels"
    alone = kernel_cache.covered_sources(raster, _origin(raster))
    assert alone == {raster: covered[raster]}


def test_other_packages_keep_numbas_own_locators() -> None:
    @numba.njit(cache=True)
    def elsewhere(x: float) -> float:
        return x

    locator = _locator(elsewhere)
    assert not isinstance(locator, kernel_cache._CoversKernels)
    assert type(locator) in CacheImpl._locator_classes


def test_install_is_done_once() -> None:
    before = list(CacheImpl._locator_classes)
    kernel_cache.install()
    assert CacheImpl._locator_classes == before
    twins = [c for c in before if issubclass(c, kernel_cache._CoversKernels)]
    assert len(twins) == len(before) // 2


IMPORTS = """
from __future__ import annotations

from typing import TYPE_CHECKING

from numba import njit

from acord_bench import kernel_cache
from acord_bench.scenarios import raster_kernels
from .window_kernels import cut_window

try:
    from acord_bench.scenarios.waypoint_kernels import update
except ImportError:
    pass

if TYPE_CHECKING:
    from acord_bench.scenarios.paint import Brush


def plan():
    from acord_bench import scoring
"""


def test_the_stamp_covers_what_the_module_imports_as_it_is_imported(tmp_path: Path) -> None:
    """Module-level imports (also in ``try``), absolute and relative, count; an ``if
    TYPE_CHECKING:`` block and a function's imports, which no jitted code can read, do not;
    an edit to the file changes its digest."""
    path = tmp_path / "probe_kernels.py"
    path.write_text(IMPORTS, encoding="utf-8")
    name = "acord_bench.scenarios.probe_kernels"
    covered = kernel_cache.covered_sources(name, str(path))
    assert set(covered) == {
        name,
        "acord_bench.scenarios.raster_kernels",
        "acord_bench.scenarios.window_kernels",
        "acord_bench.scenarios.waypoint_kernels",
    }
    path.write_text(IMPORTS + "\nX = 1\n", encoding="utf-8")
    edited = kernel_cache.covered_sources(name, str(path))
    assert edited[name] != covered[name]
    assert {k: v for k, v in edited.items() if k != name} == {
        k: v for k, v in covered.items() if k != name
    }
