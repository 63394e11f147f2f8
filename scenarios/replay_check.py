"""Where a recording replays: only on the **scenario and protocol it was recorded on**
(:func:`replay_problem`). The person's inputs answer what they saw on that shape under that
painting policy, so on another one they are not that person's session. Other seeds and other
controllers of the same input kind may replay it (a sweep's seeds; a controller compared on
the same inputs).

A scenario is told by its content (:func:`scenario_digest`), a protocol by its definition
(``Protocol.as_dict()``), neither by its name or file. Protocols are the harness's
(:mod:`acord_bench.protocol`, which reads the arm's constants from this package): the caller
gives the protocol resolved and the way to resolve the name an early recording holds, so this
package never imports it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from acord_bench.errors import AcordBenchError
from acord_bench.scenarios.recording import Recording

if TYPE_CHECKING:
    from acord_bench.scenarios.shapes import Scenario


class ProtocolLike(Protocol):
    """What a replay check reads of a protocol (:class:`acord_bench.protocol.Protocol` is one)."""

    @property
    def name(self) -> str: ...

    def as_dict(self) -> dict[str, Any]: ...


#: How a protocol's name or path resolves (:func:`acord_bench.protocol.load_protocol`).
ProtocolLoader = Callable[[str], ProtocolLike]


#: What names a scenario or a protocol but does not change an episode.
_LABELS = ("name", "description", "source")


def scenario_digest(scenario: Scenario) -> str:
    """sha256 of a resolved scenario's content (its shape, placement and task; not its name,
    description or file), so the same shape from another path or name has the same digest."""
    from acord_bench.jsonable import to_jsonable

    content = {
        f.name: getattr(scenario, f.name)
        for f in dataclasses.fields(scenario)
        if f.name not in _LABELS
    }
    return hashlib.sha256(json.dumps(to_jsonable(content), sort_keys=True).encode()).hexdigest()


def _protocol_content(definition: Mapping[str, Any]) -> dict[str, Any]:
    from acord_bench.jsonable import to_jsonable

    return to_jsonable({k: v for k, v in definition.items() if k not in _LABELS})


def _resolve_scenario(scenario: Scenario | str | Path) -> Scenario:
    from acord_bench.scenarios.shapes import Scenario, load_scenario

    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def _recorded_scenario_digest(rec: Recording) -> str | None:
    """The digest the recording holds, or (an early recording) that of its scenario if it
    still resolves here."""
    if rec.scenario_digest is not None:
        return rec.scenario_digest
    try:
        return scenario_digest(_resolve_scenario(rec.scenario))
    except AcordBenchError:
        return None


def _recorded_protocol(rec: Recording, load_protocol: ProtocolLoader) -> dict[str, Any] | None:
    """The definition the recording holds, or (an early recording) that of its protocol if
    its name still resolves here."""
    if rec.protocol_definition is not None:
        return _protocol_content(rec.protocol_definition)
    try:
        return _protocol_content(load_protocol(rec.protocol).as_dict())
    except AcordBenchError:
        return None


def _differences(recorded: Mapping[str, Any], now: Mapping[str, Any], shown: int = 3) -> str:
    """What differs between two protocol definitions, as ``key: recorded -> now`` (the first
    ``shown``; nested tables by dotted key)."""

    def flat(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in d.items():
            if isinstance(v, Mapping):
                out.update(flat(v, f"{prefix}{k}."))
            else:
                out[f"{prefix}{k}"] = v
        return out

    a, b = flat(recorded), flat(now)
    keys = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    parts = [f"{k}: {a.get(k)!r} recorded, {b.get(k)!r} now" for k in keys[:shown]]
    more = f", and {len(keys) - shown} more" if len(keys) > shown else ""
    return "; ".join(parts) + more if parts else "the same fields, other values"


def _names(text: str) -> set[str]:
    return {text, Path(text).stem}


def replay_problem(
    rec: Recording,
    scenario: Scenario | str | Path,
    protocol: ProtocolLike,
    load_protocol: ProtocolLoader,
) -> str:
    """Why ``rec`` cannot replay on ``scenario`` (a name, a path or the resolved one) under
    ``protocol`` (resolved) ("" if it can). ``load_protocol`` resolves the protocol's name an
    early recording holds instead of its definition
    (:func:`acord_bench.protocol.load_protocol`)."""
    sc = _resolve_scenario(scenario)
    made = _recorded_scenario_digest(rec)
    # An early recording whose scenario file is gone can only be told by its name.
    same_shape = (
        (made == scenario_digest(sc))
        if made is not None
        else bool(_names(rec.scenario) & {sc.name, Path(str(sc.source).split(" ")[0]).stem})
    )
    if not same_shape:
        if _names(rec.scenario) & {sc.name, Path(str(sc.source).split(" ")[0]).stem}:
            # the name the recording gives, but not the shape: the file was changed since
            return (
                f"was recorded on scenario {rec.scenario!r} as it was then; {sc.name!r} "
                f"({sc.source}) is another shape now (its content differs from the recorded "
                "one's digest): a person's inputs answer the shape they saw, so replay it on "
                "the scenario file as it was recorded"
            )
        return (
            f"was recorded on scenario {rec.scenario!r}, this episode is on {sc.name!r} "
            f"({sc.source}); a person's inputs answer the shape they saw, so a recording "
            f"replays only on its own scenario: give --scenario {rec.scenario}"
        )
    recorded = _recorded_protocol(rec, load_protocol)
    same_protocol = (
        (recorded == _protocol_content(protocol.as_dict()))
        if recorded is not None
        else bool(_names(rec.protocol) & {protocol.name})
    )
    if not same_protocol:
        differs = (
            f" (here {_differences(recorded, _protocol_content(protocol.as_dict()))})"
            if recorded is not None
            else ""
        )
        return (
            f"was recorded under protocol {rec.protocol!r}, this episode runs under "
            f"{protocol.name!r}{differs}; a recording replays only under its own protocol, "
            f"as it was recorded: give --protocol {rec.protocol} with the definition it had"
        )
    return ""
