"""One registry of controllers: built-in names, entry points, or ``module:Class``.

Third-party packages register controllers under the entry-point group
``acord_bench.controllers`` (``name = "package.module:Class"``); any importable class can
also be named directly as ``module:Class``.
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Iterable
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from acord_bench.controllers.base import Controller
from acord_bench.errors import AcordBenchError, PluginError, UnknownNameError

ENTRY_POINT_GROUP = "acord_bench.controllers"

BUILTIN: dict[str, str] = {
    "tracer": "acord_bench.controllers.tracer:TracerController",
    "shared_autonomy": "acord_bench.controllers.shared_autonomy:SharedAutonomyController",
    "acord": "acord_bench.controllers.acord:AcordController",
    "library": "acord_bench.controllers.library:StyleLibraryController",
}


def _entry_points() -> dict[str, str]:
    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def shadowed() -> dict[str, str]:
    """Installed entry points named as a built-in controller, name -> their ``module:Class``:
    the built-in wins (a sweep's name means one thing everywhere), so each runs only by its
    ``module:Class``. An entry point to the built-in's own class shadows nothing."""
    return {
        name: target
        for name, target in _entry_points().items()
        if name in BUILTIN and target != BUILTIN[name]
    }


def shadowed_note(name: str, target: str) -> str:
    """What to tell a user whose plug-in's entry point ``name`` a built-in shadows."""
    return (
        f"the installed entry point {name!r} ({target}) is not the built-in {name!r} "
        f"({BUILTIN[name]}), which the name runs; run the plug-in as {target!r}, or rename "
        "its entry point"
    )


def note_shadowed(names: Iterable[str]) -> None:
    """Say on stderr which of ``names`` an installed plug-in's entry point of the same name
    does not run (the built-in does: :func:`shadowed`)."""
    import sys

    wanted = set(names)
    for name, target in shadowed().items():
        if name in wanted:
            print(f"acord-bench: note: {shadowed_note(name, target)}", file=sys.stderr)


def available() -> dict[str, str]:
    """Controller name -> ``module:Class`` for every built-in and installed plug-in."""
    found = dict(BUILTIN)
    for name, target in _entry_points().items():
        found.setdefault(name, target)
    return found


def _import_target(target: str, shown_as: str) -> type[Controller]:
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise AcordBenchError(f"controller {shown_as!r}: expected 'module:Class', got {target!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        file_like = module_name.endswith(".py") or "/" in module_name or "\\" in module_name
        hint = (
            " name the module as Python imports it, not its file (its folder on "
            f"PYTHONPATH, then {Path(module_name).stem}:{attr})"
            if file_like
            else " is the package that provides it installed?"
        )
        raise PluginError(
            f"controller {shown_as!r}: cannot import module {module_name!r} ({exc});{hint}"
        ) from exc
    except SystemExit as exc:  # would end acord-bench with its status and without a word
        raise PluginError(
            f"controller {shown_as!r}: importing module {module_name!r} called "
            f"sys.exit({exc.code!r}) (a bug in the plug-in)"
        ) from None
    except Exception as exc:  # a plug-in's own bug at import time: name it, no traceback
        raise PluginError(
            f"controller {shown_as!r}: importing module {module_name!r} failed with "
            f"{type(exc).__name__}: {exc} (a bug in the plug-in; --debug shows the "
            "traceback)"
        ) from exc
    obj: Any = module
    where, walked = f"module {module_name!r}", []
    for part in attr.split("."):
        try:  # a module's own __getattr__ may raise anything
            found = hasattr(obj, part)
            value = getattr(obj, part) if found else None
        except Exception as exc:
            raise PluginError(
                f"controller {shown_as!r}: looking up {part!r} in {where} raised "
                f"{type(exc).__name__}: {exc} (a bug in the plug-in)"
            ) from exc
        if not found:
            names = [n for n in dir(obj) if not n.startswith("_")]
            close = difflib.get_close_matches(part, names, n=3, cutoff=0.6)
            hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise AcordBenchError(
                f"controller {shown_as!r}: {where} has no attribute {part!r}.{hint}"
            )
        walked.append(part)
        obj, where = value, repr(f"{module_name}:{'.'.join(walked)}")
    if not (isinstance(obj, type) and issubclass(obj, Controller)):
        raise AcordBenchError(
            f"controller {shown_as!r}: {target} is not a subclass of "
            "acord_bench.controllers.base.Controller"
        )
    return obj


def controller_class(spec: str) -> type[Controller]:
    """The class for a registered name or a ``module:Class`` spec."""
    if spec in BUILTIN:  # built-ins win over plug-ins of the same name: no need to look
        return _import_target(BUILTIN[spec], spec)
    known = available()  # scanning every installed package's entry points costs ~5 ms
    if spec in known:
        return _import_target(known[spec], spec)
    if ":" in spec:
        return _import_target(spec, spec)
    raise UnknownNameError("controller", spec, known)


def controller_identity(spec: str) -> str:
    """``module:Class`` of the class ``spec`` names (what a sweep records as its identity)."""
    cls = controller_class(spec)
    return f"{cls.__module__}:{cls.__qualname__}"


def make_controller(spec: str, **kwargs: Any) -> Controller:
    cls = controller_class(spec)
    try:
        return cls(**kwargs)
    except AcordBenchError:
        raise
    except SystemExit as exc:  # would end acord-bench with its status and without a word
        raise PluginError(
            f"controller {spec!r}: its constructor called "
            f"sys.exit({exc.code!r}) (a bug in the plug-in)"
        ) from None
    except Exception as exc:  # a plug-in's constructor failed: say which, no traceback
        raise PluginError(
            f"controller {spec!r}: its constructor raised {type(exc).__name__}: {exc} "
            "(--debug shows the traceback)"
        ) from exc
