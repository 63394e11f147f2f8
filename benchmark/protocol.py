"""Protocols: who moves the brush in x-y, as data (``benchmark/data/protocols/*.toml`` or any
file with the same fields).

- ``paper`` (the default for ``run``, ``episode`` and the baseline): one painting policy
  moves x-y for every controller, the env's reference follower at the scripted tracer's speed
  (``xy = "reference"``); controllers command press and pitch only. The same scenario x user x
  seed then gives the same x-y path and the same number of steps for every controller.
- ``open``: each controller commands all four axes (``xy = "controller"``).

A protocol is recorded with every result and is part of the store's key; rows of different
protocols are never averaged together.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, Literal

from acord_bench import tomlfile
from acord_bench.errors import UnknownNameError

DEFAULT = "paper"


class ProtocolTable(tomlfile.FileModel):
    name: tomlfile.Name
    description: str = ""
    xy: Literal["reference", "controller"]
    reference_speed_mm_s: tomlfile.Positive = 40.0
    settle_s: tomlfile.between(0.0, 10.0) = 1.0  # type: ignore[valid-type]


class ProtocolFile(tomlfile.FileModel):
    entry: ClassVar[str] = "table"
    protocol: ProtocolTable


@dataclass(frozen=True)
class Protocol:
    name: str
    description: str
    xy: str
    reference_speed_mm_s: float = 40.0
    settle_s: float = 1.0

    def env_kwargs(self) -> dict[str, Any]:
        """What the painting env needs to run under this protocol."""
        if self.xy == "reference":
            return {"reference_speed": self.reference_speed_mm_s / 1000.0,
                    "settle_s": self.settle_s}
        return {}

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "description": self.description, "xy": self.xy,
                "reference_speed_mm_s": self.reference_speed_mm_s, "settle_s": self.settle_s}


def _root() -> Any:
    return resources.files("acord_bench") / "data" / "protocols"


def builtin_protocols() -> list[str]:
    return sorted(p.name[:-5] for p in _root().iterdir() if p.name.endswith(".toml"))


@cache
def load_protocol(name_or_path: str | Path) -> Protocol:
    """A built-in protocol by name (``paper``, ``open``) or a protocol file by path."""
    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text:
        data = tomlfile.read_file(ProtocolFile, Path(text), what="no such protocol file")
    elif text in builtin_protocols():
        data = tomlfile.read_file(ProtocolFile, _root() / f"{text}.toml",
                                  source=f"data/protocols/{text}.toml (built-in)")
    else:
        raise UnknownNameError("protocol", text, builtin_protocols())
    t = data.protocol
    return Protocol(t.name, t.description, t.xy, float(t.reference_speed_mm_s),
                    float(t.settle_s))

