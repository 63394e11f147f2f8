"""The one loader of the compiled kernels (:mod:`acord_bench.kernel_loader`) and the modules
that load through it."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from collections.abc import Callable, Iterator
from types import ModuleType

import pytest

from acord_bench import centreline, scoring
from acord_bench.kernel_loader import NUMPY_KERNELS_ENV, load_kernels, numpy_kernels_asked
from acord_bench.scenarios import paint, raster, waypoints

HAS_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(not HAS_NUMBA, reason="numba is not installed")

RASTER = "acord_bench.scenarios.raster_kernels"

#: Each module's loader and the kernel module it gives where numba is in use.
LOADERS: dict[str, tuple[Callable[[], ModuleType | None], str]] = {
    "scoring": (scoring._kernels, "acord_bench.scoring_kernels"),
    "centreline": (centreline._kernels, "acord_bench.centreline_kernels"),
    "waypoints": (waypoints._kernels, "acord_bench.scenarios.waypoint_kernels"),
    "raster": (raster._kernels, RASTER),
    "paint": (paint._brush_kernels, "acord_bench.scenarios.paint_kernels"),
}


@pytest.fixture(autouse=True)
def _fresh_answers() -> Iterator[None]:
    """Each test asks anew and leaves no answer behind (the loader keeps them per name)."""
    load_kernels.cache_clear()
    yield
    load_kernels.cache_clear()


@needs_numba
@pytest.mark.parametrize("value", ["", "0"])
def test_the_compiled_kernels_by_default(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    monkeypatch.setenv(NUMPY_KERNELS_ENV, value)
    assert not numpy_kernels_asked()
    assert load_kernels(RASTER) is sys.modules[RASTER]


@pytest.mark.parametrize("value", ["1", "yes"])
def test_the_environment_variable_asks_for_numpy(
    monkeypatch: pytest.MonkeyPatch, value: str
) -> None:
    monkeypatch.setenv(NUMPY_KERNELS_ENV, value)
    assert numpy_kernels_asked()
    assert load_kernels(RASTER) is None


def test_no_kernels_where_numba_cannot_be_imported(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(NUMPY_KERNELS_ENV, raising=False)
    monkeypatch.setitem(sys.modules, "numba", None)  # makes ``import numba`` fail
    assert load_kernels(RASTER) is None


@needs_numba
def test_the_answer_is_kept_per_module(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(NUMPY_KERNELS_ENV, raising=False)
    compiled = load_kernels(RASTER)
    assert compiled is not None
    monkeypatch.setenv(NUMPY_KERNELS_ENV, "1")
    assert load_kernels(RASTER) is compiled
    assert load_kernels("acord_bench.scoring_kernels") is None


@needs_numba
def test_an_error_in_a_kernel_module_is_not_hidden(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(NUMPY_KERNELS_ENV, raising=False)
    with pytest.raises(ModuleNotFoundError, match="no_such_kernels"):
        load_kernels("acord_bench.scenarios.no_such_kernels")


@pytest.mark.parametrize("name", sorted(LOADERS))
def test_each_module_loads_through_it(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    loader, module = LOADERS[name]
    monkeypatch.setenv(NUMPY_KERNELS_ENV, "1")
    assert loader() is None
    if HAS_NUMBA:
        load_kernels.cache_clear()
        monkeypatch.delenv(NUMPY_KERNELS_ENV)
        assert loader() is importlib.import_module(module)


def test_importing_the_loader_imports_no_numba() -> None:
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, acord_bench.kernel_loader; print('numba' in sys.modules)",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert done.stdout.strip() == "False"
