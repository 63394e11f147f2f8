"""The rollout's per-step trace (:class:`Trace`) and what the painting env's info adds to it.

A trace is a column per key, as if each step's values were appended to their keys' columns
one by one. :func:`acord_bench.rollout.rollout` keeps one of two:

* ``full`` (:data:`FULL`): per step ``t``, the env's fields, the intended press and pitch (a
  painting env), ``input``, ``action``, ``reward``, and the controller's and the user's
  diagnostics;
* ``scored`` (:data:`SCORED`): what the scores read (:func:`acord_bench.metrics.
  episode_scores`): the env's fields, the intended press and pitch and ``input``, made from
  the same values, so each of its columns is the full trace's to the bit. A sweep keeps this
  one: its rows hold the scores, not the trace, and the diagnostics are not even asked for.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["FULL", "PAINTING_FIELDS", "SCORED", "TRACES", "Trace", "given_input", "painting_fields"]

#: The trace of everything a step gives (the default).
FULL = "full"
#: The trace of what the scores read only.
SCORED = "scored"
TRACES = (FULL, SCORED)

#: The keys :func:`painting_fields` gives, in its order.
PAINTING_FIELDS = ("tip_x", "tip_y", "press", "pitch", "in_contact", "waypoint_index")
_F64 = np.dtype(np.float64)


def painting_fields(info: Mapping[str, Any]) -> dict[str, Any]:
    """What the painting env's info contributes to each step of the trace."""
    return dict(zip(PAINTING_FIELDS, painting_values(info), strict=True))


def painting_values(info: Mapping[str, Any]) -> tuple[Any, ...]:
    """:func:`painting_fields`' values, in the order of :data:`PAINTING_FIELDS`."""
    tip = info["tip_xy"]
    # The painting env's tip is a (2,) float array: its two numbers as Python floats in one
    # call (a column of them is the same float64 array as one of numpy's scalars).
    x, y = tip.tolist() if type(tip) is np.ndarray and tip.dtype is _F64 else (tip[0], tip[1])
    return (x, y, info["press"], info["pitch"], info["in_contact"], info["waypoint_index"])


def given_input(user_input: Any) -> np.ndarray:
    """The user's input as a trace keeps it (its ``input``): ``np.asarray(user_input,
    dtype=float)`` reshaped to (2,), the input itself where it is that already."""
    if type(user_input) is np.ndarray and user_input.dtype is _F64 and user_input.shape == (2,):
        return user_input
    return np.asarray(user_input, dtype=float).reshape(2)


class Trace:
    """A rollout's per-step trace, a column per key: as if each step's values were appended
    to their keys' columns one by one (a key's column in step order, the columns in the
    order their keys first came, a key twice in a step appended twice), but kept as one row
    per step while the steps' keys stay the same, as they do in an episode, and turned into
    columns once at the end (one transposition of the rows): a step costs one append, not
    one per key.

    ``kind`` is :data:`FULL` or :data:`SCORED` (module docstring); it decides the keys a
    step's values stand for (:meth:`add`).
    """

    def __init__(self, painting: bool, kind: str = FULL) -> None:
        if kind not in TRACES:
            raise ValueError(f"a trace is one of {', '.join(TRACES)}; got {kind!r}")
        self._intended = ("intended_press", "intended_pitch") if painting else ()
        self._full = kind == FULL
        self._columns: dict[str, list[Any]] = {}
        self._layout: tuple[tuple[str, ...], ...] | None = None
        self._keys: tuple[str, ...] = ()
        self._rows: list[list[Any]] = []

    def add(self, entries: tuple[tuple[str, ...], ...], values: list[Any]) -> None:
        """One step. A full trace's ``entries``: the keys of the env's fields, the
        controller's and the user's diagnostics; its ``values``: those of ``t``, the env's
        fields, the intended press and pitch (a painting env), ``input``, ``action``,
        ``reward``, the diagnostics. A scored trace's ``entries``: the env's fields' keys
        alone; its ``values``: the env's fields, the intended press and pitch, ``input``."""
        if entries != self._layout:
            self._flush()
            self._layout = entries
            if self._full:
                env_keys, mine, users = entries
                self._keys = ("t", *env_keys, *self._intended, "input", "action", "reward")
                self._keys += (*mine, *users)
            else:
                (env_keys,) = entries
                self._keys = (*env_keys, *self._intended, "input")
        self._rows.append(values)

    def _flush(self) -> None:
        rows, self._rows = self._rows, []
        if not rows:
            return
        try:
            by_place = list(zip(*rows, strict=True))
        except ValueError:
            raise ValueError("the steps of one layout gave different numbers of values") from None
        if len(by_place) != len(self._keys):
            raise ValueError(
                f"a step gave {len(by_place)} values for {len(self._keys)} keys {self._keys}"
            )
        where: dict[str, list[int]] = {}
        for i, key in enumerate(self._keys):
            where.setdefault(key, []).append(i)
        for key, at in where.items():
            column = self._columns.setdefault(key, [])
            if len(at) == 1:
                column.extend(by_place[at[0]])
            else:
                column.extend([row[i] for row in rows for i in at])

    def columns(self) -> dict[str, list[Any]]:
        """Every key's values, in the order the steps gave them."""
        self._flush()
        return self._columns
