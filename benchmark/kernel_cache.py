"""Numba's on-disk cache of acord-bench's kernels, made to notice an edit to any kernel a
function can call.

Every ``*_kernels`` module compiles with ``@njit(cache=True)``: the machine code is kept in
``__pycache__`` and loaded by the next process. Numba links a jitted callee into its
caller's machine code, but keys the cache index on the caller's own source file only
(numba's docs, "Notes on caching": "Cache invalidation fails to recognize changes in
functions defined in a different file"). So after an edit to
:mod:`.scenarios.raster_kernels` alone, :mod:`.scenarios.paint_kernels`, which calls its
stamps, would keep running the old ones from its cache.

Importing this module (each ``*_kernels`` module does, before its first ``@njit``) puts in
front of each of numba's cache locators a twin that takes only functions of this package's
modules and gives the same cache folder (the in-tree ``__pycache__``, or numba's fall-backs
where that is read-only or ``NUMBA_CACHE_DIR`` is set), with one difference: its source
stamp is the SHA-256 of every source of this package the function's file imports at module
level, followed through their imports (:func:`covered_sources`), not of that file alone.
An edit to a callee's file changes the caller's stamp, so numba finds the caller's index
stale and compiles it again. The compiled code is what it was; other packages' functions
get numba's own locators untouched. Where ``NUMBA_CACHE_LOCATOR_CLASSES`` names the
locators (newer numba), numba uses those and this module has no effect.

The imports are read from the sources (:mod:`ast`), so nothing is imported to find them
beyond the packages the import statements themselves import; the reading happens when numba
asks for a stamp (each ``@njit(cache=True)`` as its module is imported) and is kept per file
version.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import os
import warnings
from collections.abc import Callable, Iterator
from functools import cache
from importlib.machinery import ModuleSpec
from typing import Any, cast

from numba.core.caching import CacheImpl, _CacheLocator

#: The top-level package whose functions get the covering stamp.
PACKAGE = __name__.partition(".")[0]
#: A stamp's entry for an import whose source cannot be found (a namespace or built-in
#: module): constant, so the stamp stays the same from process to process.
UNFOUND = "unfound"


def covered_sources(module: str, path: str) -> dict[str, str]:
    """The sources whose text a cached function of ``module`` (at ``path``) depends on:
    ``path`` and every module of this package it imports as it is imported (module-level
    imports outside ``if TYPE_CHECKING:``, :func:`_module_level`), and theirs in turn, each
    module name with the SHA-256 of its source (:data:`UNFOUND` where its source is not a
    file). This module itself is left out: it holds no jitted code."""
    covered: dict[str, str] = {}
    todo: list[tuple[str, str | None]] = [(module, path)]
    while todo:
        name, source = todo.pop()
        if name in covered:
            continue
        if source is None or not os.path.isfile(source):
            covered[name] = UNFOUND
            continue
        digest, imports = _read(source, *_version(source))
        covered[name] = digest
        todo.extend(
            (imported, _source_of(imported))
            for imported in _package_imports(name, imports, _is_package(source))
            if imported not in covered and imported != __name__
        )
    return covered


def _version(path: str) -> tuple[int, int]:
    """The file's modification time (ns) and size: the key :func:`_read` is kept by, as
    numba keeps its own source hashes."""
    stat = os.stat(path)
    return stat.st_mtime_ns, stat.st_size


def _is_package(path: str) -> bool:
    return os.path.basename(path) == "__init__.py"


@cache
def _read(
    path: str, mtime_ns: int, size: int
) -> tuple[str, tuple[tuple[str, int, tuple[str, ...]], ...]]:
    """The SHA-256 of the source at ``path`` and the import statements run when it is
    imported (:func:`_module_level`), each as (module as written, relative level, names
    imported from it; ``import a.b`` gives ``("a.b", 0, ())``)."""
    with open(path, "rb") as file:
        text = file.read()
    imports: list[tuple[str, int, tuple[str, ...]]] = []
    for node in _module_level(ast.parse(text, filename=path).body):
        if isinstance(node, ast.Import):
            imports.extend((alias.name, 0, ()) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            names = tuple(alias.name for alias in node.names)
            imports.append((node.module or "", node.level, names))
    return hashlib.sha256(text).hexdigest(), tuple(imports)


def _module_level(body: list[ast.stmt]) -> Iterator[ast.stmt]:
    """The statements of ``body`` that run when the module is imported: the module's own and
    those in its ``if``, ``try``, ``with`` and loop blocks, not a function's or a class's
    body and not an ``if TYPE_CHECKING:`` block. A jitted function reads only its module's
    globals, so only these imports can put a callee or a constant into its machine code."""
    for node in body:
        yield node
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            continue
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            yield from _module_level(node.orelse)
            continue
        for block in ("body", "orelse", "finalbody"):
            inner = getattr(node, block, None)
            if isinstance(inner, list):
                yield from _module_level(cast("list[ast.stmt]", inner))
        for handler in getattr(node, "handlers", None) or ():
            if isinstance(handler, ast.ExceptHandler):
                yield from _module_level(handler.body)


def _is_type_checking(test: ast.expr) -> bool:
    """Whether an ``if``'s test is ``TYPE_CHECKING`` (or ``typing.TYPE_CHECKING``)."""
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _package_imports(
    name: str, imports: tuple[tuple[str, int, tuple[str, ...]], ...], is_package: bool
) -> list[str]:
    """The modules of this package among ``imports`` (of the module ``name``): for ``from
    m import x``, ``m.x`` where that is a module of its own, else ``m``."""
    anchor = name if is_package else name.rpartition(".")[0]
    found: list[str] = []
    for written, level, names in imports:
        target = importlib.util.resolve_name("." * level + written, anchor) if level else written
        if target.partition(".")[0] != PACKAGE:
            continue
        submodules = [f"{target}.{x}" for x in names if _is_submodule(target, x)]
        found.extend(submodules or [target])
    return found


def _is_submodule(package: str, name: str) -> bool:
    """Whether ``package.name`` is a module (looked up only where ``package`` is a package,
    so nothing is imported that ``from package import name`` would not import)."""
    spec = _spec(package)
    if spec is None or spec.submodule_search_locations is None:
        return False
    return _spec(f"{package}.{name}") is not None


def _spec(module: str) -> ModuleSpec | None:
    try:
        return importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return None


def _source_of(module: str) -> str | None:
    spec = _spec(module)
    return None if spec is None or not spec.has_location else spec.origin


class _CoversKernels(_CacheLocator):
    """A twin of one of numba's cache locators (the class after this one in the twin's
    bases) for functions of this package: the same cache folder, the stamp of
    :func:`covered_sources`."""

    _py_file: str  # set by the locator twinned
    _module: str = ""

    @classmethod
    def from_function(cls, py_func: Callable[..., Any], py_file: str) -> _CacheLocator | None:
        module = getattr(py_func, "__module__", None) or ""
        if module.partition(".")[0] != PACKAGE or not os.path.isfile(py_file):
            return None
        locator = super().from_function(py_func, py_file)
        if isinstance(locator, _CoversKernels):
            locator._module = module
        return locator

    # numba's abstract method has no annotation and an empty body, so its return type is
    # read as None; numba asks only for a picklable object that is equal when fresh.
    def get_source_stamp(self) -> tuple[str, tuple[tuple[str, str], ...]]:  # pyright: ignore[reportIncompatibleMethodOverride]
        """:func:`covered_sources` of the function's module, in name order."""
        return (
            "acord_bench.kernel_cache",
            tuple(sorted(covered_sources(self._module, self._py_file).items())),
        )


def _covering(locator: type[_CacheLocator]) -> type[_CacheLocator]:
    """``locator``'s twin for this package's functions."""
    name = f"Covering{locator.__name__}"
    return type(name, (_CoversKernels, locator), {"__module__": __name__, "__qualname__": name})


def install() -> None:
    """Put the covering twins in numba's list of cache locators, each just before the
    locator it twins, so a function of this package gets the same folder numba would pick
    for it (with its fall-backs) and any other function numba's own locator. Done once per
    process; later calls do nothing."""
    classes: list[type[_CacheLocator]] | None = getattr(CacheImpl, "_locator_classes", None)
    if not isinstance(classes, list):
        warnings.warn(
            "acord_bench.kernel_cache: this numba has no CacheImpl._locator_classes list; "
            "a kernel's on-disk cache will not notice an edit to the kernels it calls "
            "(delete the __pycache__ folders after such an edit)",
            stacklevel=2,
        )
        return
    if any(issubclass(c, _CoversKernels) for c in classes):
        return
    classes[:] = [twin for base in classes for twin in (_covering(base), base)]


install()
