"""A sweep's unit: the :class:`Job` (one episode) and the content digests its key is made of.

A job's key names the content of everything that decides its result: the resolved scenario's
fields (points included), the resolved user (persona and intent), the controller's identity,
version and fingerprint (a learned controller's weights' sha256), the protocol, the scoring
version, the seed and the env and controller kwargs. The sweep skips a job whose key already
has a result in the store.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any


def content_digest(value: Any, *, skip: Sequence[str] = ("source",)) -> str:
    """sha256 of ``value``'s content: dataclasses by their fields (``skip`` left out at every
    level), mappings, sequences, arrays and plain values, so equal content gives equal digests
    whatever file or name it came from."""
    text = json.dumps(_canonical(value, tuple(skip)), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _user_digest(spec: Any) -> str:
    """A user's digest: its content and the version of the simulated user's behaviour, so
    results made by an older user model are not reused."""
    from acord_bench.scenarios.simulated_user import USER_MODEL_VERSION

    return content_digest(
        {"user_model": USER_MODEL_VERSION, "user": spec}, skip=("source", "description")
    )


def _canonical(value: Any, skip: tuple[str, ...]) -> Any:
    import dataclasses
    import enum

    import numpy as np

    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            "__type__": type(value).__qualname__,
            **{
                f.name: _canonical(getattr(value, f.name), skip)
                for f in dataclasses.fields(value)
                if f.name not in skip
            },
        }
    if isinstance(value, Mapping):
        return {str(k): _canonical(v, skip) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_canonical(v, skip) for v in value]
    if isinstance(value, np.ndarray):
        return {
            "__array__": str(value.dtype),
            "shape": list(value.shape),
            "data": [repr(float(v)) for v in value.ravel()],
        }
    if isinstance(value, enum.Enum):
        return _canonical(value.value, skip)
    if isinstance(value, (bool, str)) or value is None:
        return value
    if isinstance(value, (int, float, np.generic)):
        return repr(float(value)) if isinstance(value, (float, np.floating)) else int(value)
    if hasattr(value, "__dict__"):
        return {
            "__type__": type(value).__qualname__,
            **{
                k: _canonical(v, skip)
                for k, v in sorted(vars(value).items())
                if k not in skip and not k.startswith("_")
            },
        }
    return repr(value)


@dataclass(frozen=True)
class Job:
    controller: str
    scenario: str
    user: str
    seed: int
    env_kwargs: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    controller_kwargs: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    controller_version: str = "1"
    protocol: str = "paper"
    #: the resolved protocol (its fields), so an edited protocol file never reuses a row
    protocol_definition: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    #: sha256 of the resolved scenario's fields, points included (not the name typed)
    scenario_digest: str = ""
    #: sha256 of the resolved user (persona and intent content)
    user_digest: str = ""
    #: ``module:Class`` of the controller
    controller_identity: str = ""
    #: :meth:`Controller.fingerprint` (learned controllers: their weights' sha256)
    controller_fingerprint: str = ""
    #: :data:`acord_bench.metrics.SCORING_VERSION` when planned
    scoring_version: str = ""
    #: the scenario and user as rows show them: the resolved name, plus a short content hash
    #: where two different contents share that name
    scenario_label: str = ""
    user_label: str = ""
    #: the user as the key names it, however its file was spelled (``./u.toml``, an absolute
    #: path): its resolved name (a participant's: its population's resolved name), so that
    #: one user's episodes are found again under another spelling of its path
    user_identity: str = ""
    #: the protocol as rows show it: its name, plus a short content hash where a built-in or
    #: another protocol of the plan has that name and other content ("" before labels: the
    #: name)
    protocol_label: str = ""

    @property
    def protocol_name(self) -> str:
        """The protocol as the key and the rows name it (:attr:`protocol_label`, else the
        resolved protocol's name)."""
        return self.protocol_label or self.protocol_definition.get("name", self.protocol)

    @cached_property  # a sweep reads it to count, to skip, to run and to store
    def key(self) -> str:
        settings = json.dumps(
            {
                "env": self.env_kwargs,
                "controller": self.controller_kwargs,
                "controller_version": self.controller_version,
                "protocol": self.protocol_definition,
                "scenario": self.scenario_digest,
                "user": self.user_digest,
                "identity": self.controller_identity,
                "fingerprint": self.controller_fingerprint,
                "scoring": self.scoring_version,
            },
            sort_keys=True,
        )
        digest = hashlib.sha256(settings.encode()).hexdigest()[:12]
        return (
            f"{self.protocol_name}|{self.controller}|{self.scenario_label or self.scenario}|"
            f"{self.user_label or self.user_identity or self.user}|{self.seed}|{digest}"
        )


class Pending:
    """The jobs still to give out, drawn from an iterator one at a time."""

    def __init__(self, jobs: Iterable[Job]) -> None:
        self._jobs = iter(jobs)
        self._next: Job | None = next(self._jobs, None)

    def __bool__(self) -> bool:
        return self._next is not None

    def popleft(self) -> Job:
        job = self._next
        assert job is not None
        self._next = next(self._jobs, None)
        return job

    def peek(self) -> Job:
        """The job :meth:`popleft` gives next (there must be one)."""
        assert self._next is not None
        return self._next
