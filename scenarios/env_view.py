"""The window a person sees after an env step (``info["view"]``), cut from the canvas when
someone reads it.

A step's view is a :class:`~acord_bench.scenarios.perception.CanvasWindow` of copies, the
canvas around the brush as that step left it. Most are never read: the simulated user looks
at the stroke every ``glance_interval`` (0.3 s, one step in six), a sweep keeps none, a speed
loop drops each step's info at once. A :class:`StepView` holds the canvas, the template and
the tip instead, and cuts its copies (:func:`~acord_bench.scenarios.perception.canvas_window`,
the same pixels and corner the compiled step cut) the first time any of its fields is read.

The canvas changes only in the env's next step (or reset), and :func:`settle`,
called by the env before it paints again, cuts the copies then wherever anything besides the
env still holds the view: a view read later, after any number of steps, shows its own
step's canvas, exactly as a view cut at once. One nobody holds is dropped uncut (a weak
reference to it dies with it). Code that writes into the env's canvas itself, between steps,
should read the views it keeps first.
"""

from __future__ import annotations

import sys
from functools import cache
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from acord_bench.kernel_loader import load_kernels
from acord_bench.scenarios.perception import WINDOW_RADIUS, CanvasWindow, canvas_window, window_of

if TYPE_CHECKING:
    from acord_bench.scenarios.canvas import Canvas

#: The fields a :class:`CanvasWindow` holds, each cut on first reading.
_FIELDS = frozenset(("paint", "template", "x_max", "y_max", "resolution"))


class StepView(CanvasWindow):
    """``canvas_window(canvas, template, (tx, ty))``, cut when first read (module doc).

    Equal, as a :class:`CanvasWindow`, to the window cut at once; a copy or a pickle of it
    is a plain :class:`CanvasWindow`.
    """

    def __init__(self, canvas: Canvas, template: np.ndarray | None, tx: float, ty: float) -> None:
        # Not the dataclass's fields (cut on first reading, __getattr__): the source only.
        self.__dict__["_source"] = (canvas, template, (tx, ty))

    def __getattr__(self, name: str) -> Any:
        # Called only for what the instance lacks: a field, before the cut.
        source = self.__dict__.pop("_source", None) if name in _FIELDS else None
        if source is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        canvas, template, (tx, ty) = source
        kernels = _kernels() if template is not None else None
        if kernels is None:
            window = canvas_window(canvas, template, (tx, ty))
        else:  # the compiled cut, as the compiled brush step made it
            res = canvas.resolution
            both, r0, c0 = kernels.cut_around(
                canvas.paint, template, canvas.x_max, canvas.y_max, res, tx, ty, WINDOW_RADIUS
            )
            window = window_of(canvas, both[0], both[1], r0, c0)
        self.__dict__.update(window.__dict__)
        return self.__dict__[name]

    def __reduce__(self) -> tuple[Any, ...]:
        return (CanvasWindow, (self.paint, self.template, self.x_max, self.y_max, self.resolution))

    def uncut(self) -> tuple[Canvas, np.ndarray | None, tuple[float, float]] | None:
        """What the copies are to be cut of (the canvas, the template and the tip) while
        they are not, else None: a reader that reads the window in place (the simulated
        user's glance, :meth:`.user_eye.Eye.glance_at`) cuts none. The canvas is as the
        view's step left it until the env's next step or reset (module doc)."""
        return self.__dict__.get("_source")

    @property
    def cut(self) -> bool:
        """Whether the copies are made (read, or settled while held)."""
        return "_source" not in self.__dict__


def _kernels() -> ModuleType | None:
    """The compiled cut (:mod:`.window_kernels`), or None where the numpy one runs."""
    return load_kernels("acord_bench.scenarios.window_kernels")


def settle(view: StepView) -> None:
    """Before the canvas changes: cut ``view``'s copies if anything besides the caller's one
    name for it holds it (the caller then drops that name)."""
    if "_source" in view.__dict__ and _count(view) > _unheld():
        view.paint  # noqa: B018  (the read cuts the copies)


def _count(view: object) -> int:
    """:func:`sys.getrefcount` of ``view``, as :func:`settle` takes it."""
    return sys.getrefcount(view)


def _twin(view: object) -> int:
    """:func:`settle`'s count, by the same calls (:func:`_unheld`)."""
    return _count(view)


@cache
def _unheld() -> int:
    """What :func:`settle` counts for a view held by the caller's name alone: measured once,
    by the same calls on an object so held (the interpreter decides what a call adds)."""
    probe = object()
    return _twin(probe)
