"""What a controller hands :func:`~acord_bench.rollout.rollout`, checked: its action, its
menu's pick, its diagnostics, and a trace column of them. A plug-in that gets any of these
wrong (an action of text or NaN, a menu that raises, diagnostics that are no mapping) ends
its episode as a ``controller_error`` with the reason, never the sweep."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from acord_bench.controllers.base import Controller
from acord_bench.errors import CONTROLLER_ERROR as CONTROLLER_ERROR
from acord_bench.errors import ConfigFileError
from acord_bench.scenarios.env_args import action_array

_F32 = np.dtype(np.float32)
_isfinite = math.isfinite


class Chooser(Protocol):
    """What picks from a menu controller's options (the rollout's user)."""

    def choose(self, options: list[Any]) -> int: ...


def _check_action(action: Any, as_is: bool = False) -> tuple[np.ndarray | None, str | None]:
    if type(action) is np.ndarray and action.dtype is _F32 and action.shape == (4,):
        # a built-in controller's action: checked on its entries as floats, and its float64
        # copy (each entry exact) what the env is given and the trace records; or, ``as_is``
        # (no trace of actions; a painting env, which takes the same floats of it at once), itself
        a, b, c, d = action.tolist()
        if _isfinite(a) and _isfinite(b) and _isfinite(c) and _isfinite(d):
            return (action if as_is else action.astype(float)), None
    arr, problem = action_array(action)  # the env's own rule of what an action is
    if arr is None:
        return None, f"{CONTROLLER_ERROR}: {problem}"
    if not all(map(math.isfinite, arr.tolist())):
        return None, f"{CONTROLLER_ERROR}: action is not finite ({arr.tolist()})"
    return arr, None


def _menu_choice(controller: Controller, user: Chooser) -> tuple[int | None, str | None]:
    """The user's pick from a menu controller's options, or why there is none: a plug-in's
    ``menu()`` that raises, or offers what no one can choose from (no options, options that
    are not styles), ends its episode as a ``controller_error``, not the sweep."""
    try:
        options = controller.menu()
    except (KeyboardInterrupt, SystemExit):  # Ctrl-C, an exit: not the plug-in's result
        raise
    except BaseException as exc:  # a plug-in raising GeneratorExit or its own BaseException too
        return None, f"{CONTROLLER_ERROR}: menu raised {type(exc).__name__}: {exc}"
    try:
        return user.choose(options), None
    except ConfigFileError:  # the user's own file (a script's choice): its error, not the menu's
        raise
    except (KeyboardInterrupt, SystemExit):  # Ctrl-C, an exit: not the plug-in's result
        raise
    except BaseException as exc:  # a plug-in raising GeneratorExit or its own BaseException too
        return None, (
            f"{CONTROLLER_ERROR}: its menu cannot be chosen from ({type(exc).__name__}: {exc})"
        )


def _diagnostics(controller: Controller) -> tuple[Mapping[str, Any], str | None]:
    """The controller's diagnostics this step, or why its episode ends: a plug-in's
    ``diagnostics()`` that raises or gives no mapping of names to values."""
    try:
        mine = controller.diagnostics()
    except (KeyboardInterrupt, SystemExit):  # Ctrl-C, an exit: not the plug-in's result
        raise
    except BaseException as exc:  # a plug-in raising GeneratorExit or its own BaseException too
        return {}, f"{CONTROLLER_ERROR}: diagnostics raised {type(exc).__name__}: {exc}"
    if not isinstance(mine, Mapping):
        return {}, (
            f"{CONTROLLER_ERROR}: diagnostics returned {type(mine).__name__}, not a mapping "
            "of names to values"
        )
    return mine, None


def _column(values: list[Any]) -> np.ndarray:
    """A trace column as an array: its values' own, or, where they do not make one (a
    plug-in's diagnostic of a different length each step), an array of them as objects."""
    try:
        return np.asarray(values)
    except ValueError:
        column = np.empty(len(values), dtype=object)
        column[:] = values
        return column
