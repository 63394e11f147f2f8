"""The resolved scenario an episode record keeps (``EpisodeRecord.scenario_definition``):
:func:`definition`, the scenario's fields as JSON values, made once per distinct scenario in
a process (a worker runs the same few every episode) and handed out as a new copy each call.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The JSON values of each plain scenario's definition this process made, by every field's
#: value (:func:`definition`); :data:`DEFINITIONS_KEPT` at most, the oldest going first.
_DEFINITIONS: dict[tuple[Any, ...], dict[str, Any]] = {}
DEFINITIONS_KEPT = 32


def definition(scenario: Any) -> dict[str, Any]:
    """``to_jsonable(asdict(scenario))``, a new dict each call. A plain
    :class:`~acord_bench.scenarios.shapes.Scenario` (a worker's: the same few every episode)
    comes from the JSON text of that dict, decoded once per distinct content (each field's
    type and value: an array's bytes, any other value's repr, so 1 is not 1.0 nor -0.0 0.0)
    and copied (:func:`_copy`: new dicts and lists, the same numbers); JSON gives back every
    float to the bit."""
    import json
    from dataclasses import asdict, fields

    from acord_bench.jsonable import to_jsonable
    from acord_bench.scenarios.shapes import Scenario

    if type(scenario) is not Scenario:
        return to_jsonable(asdict(scenario))
    key: list[tuple[Any, ...]] = []
    for f in fields(scenario):
        value = getattr(scenario, f.name)
        if isinstance(value, np.ndarray):
            key.append((f.name, "ndarray", value.dtype.str, value.shape, value.tobytes()))
        else:
            key.append((f.name, type(value).__name__, repr(value)))
    made = tuple(key)
    decoded = _DEFINITIONS.get(made)
    if decoded is None:
        decoded = json.loads(json.dumps(to_jsonable(asdict(scenario)), allow_nan=False))
        while len(_DEFINITIONS) >= DEFINITIONS_KEPT:
            del _DEFINITIONS[next(iter(_DEFINITIONS))]
        _DEFINITIONS[made] = decoded
    return _copy(decoded)


def _copy(value: Any) -> Any:
    """A JSON value with every dict and list in it new (strings, numbers, booleans and None
    are immutable: shared)."""
    if type(value) is dict:
        return {k: _copy(v) for k, v in value.items()}
    if type(value) is list:
        if all(type(v) is float for v in value):  # a point, a centre: one copy
            return value[:]
        if all(type(v) is list for v in value) and all(
            type(x) is float for v in value for x in v
        ):  # the points: one copy each
            return [v[:] for v in value]
        return [_copy(v) for v in value]
    return value
