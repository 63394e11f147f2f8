"""Protocols: who moves the brush in x-y, as data (``benchmark/data/protocols/*.toml`` or any
file with the same fields).

- ``paper`` (the default for ``run``, ``episode`` and the baseline): one painting policy
  moves x-y for every controller, the env's reference follower at the scripted tracer's speed
  (``xy = "reference"``); controllers command press and pitch only. The same scenario x user x
  seed then gives the same x-y path and the same number of steps for every controller.
- ``open``: each controller commands all four axes (``xy = "controller"``).
- ``paper-dynamic`` and ``open-dynamic``: the same on the dynamic arm (``arm = "dynamic"``,
  :mod:`acord_bench.scenarios.arm_dynamics`): physics steps the Gen3 after the IK's plan and
  the brush pushes back, so a press or a tilt can disturb the tracing. ``arm = "kinematic"``
  (the default) puts the tip exactly where IK says.

A protocol is recorded with every result and is part of the store's key; rows of different
protocols are never averaged together.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

from pydantic import model_validator

from acord_bench import tomlfile
from acord_bench.errors import UnknownNameError

DEFAULT = "paper"


class DynamicsTable(tomlfile.FileModel):
    """The dynamic arm's constants (:class:`~acord_bench.scenarios.arm_dynamics.ArmDynamics`)."""

    physics_hz: Annotated[float, tomlfile.Between(240.0, 10000.0)] = 240.0
    joint_bandwidth_hz: tomlfile.Positive = 8.0
    # a joint's damping against its critical damping: 0.01 (ringing) to 100 (creeping)
    damping_ratio: Annotated[float, tomlfile.Between(0.01, 100.0)] = 1.0
    tuft_stiffness: Annotated[float, tomlfile.Between(0.0, 1.0e5)] = 150.0
    friction_coefficient: Annotated[float, tomlfile.Between(0.0, 10.0)] = 0.6
    # m/s: the speed the friction coefficient is quoted at (1e-300 made friction infinite)
    friction_reference_speed: Annotated[float, tomlfile.Between(1.0e-4, 1.0)] = 0.04


class ProtocolTable(tomlfile.FileModel):
    name: tomlfile.Name
    description: str = ""
    xy: Literal["reference", "controller"]
    # at most the action scale's speed (ActionScale.speed, 80 mm/s), which the reference
    # path is driven with; at least 1 mm/s, where a shape takes minutes (at 1e-6 the path
    # was 7.5 billion points before any check)
    reference_speed_mm_s: Annotated[float, tomlfile.Between(1.0, 80.0)] = 40.0
    settle_s: Annotated[float, tomlfile.Between(0.0, 10.0)] = 1.0
    arm: Literal["kinematic", "dynamic"] = "kinematic"
    dynamics: DynamicsTable | None = None

    @model_validator(mode="after")
    def _dynamics_for_dynamic_arm(self) -> ProtocolTable:
        if self.dynamics is None:
            return self
        if self.arm != "dynamic":
            raise tomlfile.fail(
                'is for arm = "dynamic" only: remove the table or set arm = "dynamic"', "dynamics"
            )
        from acord_bench.scenarios.arm_dynamics import ArmDynamics

        try:
            ArmDynamics.from_dict(self.dynamics.model_dump())
        except ValueError as exc:
            raise tomlfile.fail(str(exc), "dynamics") from exc
        return self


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
    arm: str = "kinematic"
    #: the dynamic arm's constants (all of them, resolved), empty for the kinematic arm
    dynamics: dict[str, float] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        # a protocol made in code gets the checks a protocol file's fields get (a typo in xy
        # ran the open protocol without a word; a speed of 1e-6 mm/s asked for 24 GiB)
        problem = None
        if self.xy not in ("reference", "controller"):
            problem = f"xy must be 'reference' or 'controller', got {self.xy!r}"
        elif self.arm not in ("kinematic", "dynamic"):
            problem = f"arm must be 'kinematic' or 'dynamic', got {self.arm!r}"
        elif self.dynamics and self.arm != "dynamic":
            problem = "dynamics are for arm='dynamic' only"
        else:
            for key, lo, hi in (("reference_speed_mm_s", 1.0, 80.0), ("settle_s", 0.0, 10.0)):
                wrong = tomlfile.range_problem(getattr(self, key), lo, hi)
                if wrong:
                    problem = f"{key} {wrong}"
                    break
        if problem is not None:
            raise ValueError(f"protocol {self.name!r}: {problem}")

    def env_kwargs(self) -> dict[str, Any]:
        """What the painting env needs to run under this protocol."""
        out: dict[str, Any] = {}
        if self.xy == "reference":
            out = {"reference_speed": self.reference_speed_mm_s / 1000.0, "settle_s": self.settle_s}
        if self.arm != "kinematic":
            out.update(arm=self.arm, arm_dynamics=dict(self.dynamics))
        return out

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "xy": self.xy,
            "reference_speed_mm_s": self.reference_speed_mm_s,
            "settle_s": self.settle_s,
        }
        # The kinematic arm adds nothing, so every row stored before the dynamic arm existed
        # keeps its key (a protocol's fields are part of the store's key).
        if self.arm != "kinematic":
            out.update(arm=self.arm, dynamics=dict(self.dynamics))
        return out


def _root() -> Any:
    return resources.files("acord_bench") / "data" / "protocols"


def builtin_protocols() -> list[str]:
    return sorted(p.name[:-5] for p in _root().iterdir() if p.name.endswith(".toml"))


@cache
def load_protocol(name_or_path: str | Path) -> Protocol:
    """A built-in protocol by name (``paper``, ``open``) or a protocol file by path."""
    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text:
        data = tomlfile.read_file(ProtocolFile, Path(text), what="protocol")
    elif text in builtin_protocols():
        data = tomlfile.read_file(
            ProtocolFile, _root() / f"{text}.toml", source=f"data/protocols/{text}.toml (built-in)"
        )
    else:
        raise UnknownNameError("protocol", text, builtin_protocols())
    t = data.protocol
    dynamics: dict[str, float] = {}
    if t.arm == "dynamic":
        from acord_bench.scenarios.arm_dynamics import ArmDynamics

        given = t.dynamics.model_dump() if t.dynamics is not None else {}
        dynamics = ArmDynamics.from_dict(given).as_dict()  # checked by the file's model
    return Protocol(
        t.name,
        t.description,
        t.xy,
        float(t.reference_speed_mm_s),
        float(t.settle_s),
        t.arm,
        dynamics,
    )
