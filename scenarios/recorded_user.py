"""Users whose input comes from a person: live (through an input source) or recorded.

A **recording** (``recording.json``, written by ``acord-bench play``) holds what a person gave
a controller, step by step: the menu pick, the input at every control step (with the time
and the path progress it was given at), and the scenario, controller, protocol, seed and
versions of the session. :class:`RecordedUser` replays it **open loop by time step**: step
``i`` of the replay gets the input of step ``i`` of the session, whatever the replay shows.
With the same controller, scenario, seed and protocol the replay is the live session again,
score for score.

:class:`InputUser` is what the live user and the recorded one share: the device effort and
the comparable input counts, computed from the inputs alone (so the live session and its
replay count them alike), and the intent the person was asked to paint (if any).

Recordings load through :func:`acord_bench.scenarios.users.load_user` like any user file
(a ``.json`` path), so ``acord-bench episode --user rec.json`` and
``acord-bench run --users rec.json`` run them beside the simulated users.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.errors import AcordBenchError, ConfigFileError
from acord_bench.scenarios.inputs import InputKind
from acord_bench.scenarios.intents import Intent
from acord_bench.scenarios.perception import Seen

#: The ``format`` field of a recording file.
RECORDING_FORMAT = "acord-bench-recording"
RECORDING_VERSION = 1
#: A joystick deflection below this is the hand at rest (as the metrics read it).
JOYSTICK_REST = 0.05
SLIDER_REST = 1e-4


@dataclass
class Recording:
    """One person's session with one controller: the inputs over time and over the path."""

    controller: str
    input_kind: str
    scenario: str
    protocol: str
    seed: int
    control_dt: float
    t: list[float] = field(default_factory=list)
    progress: list[float] = field(default_factory=list)
    inputs: list[list[float] | None] = field(default_factory=list)
    menu_choice: int | None = None
    name: str = "recording"
    participant: str = ""
    intent: str | None = None
    source: str = ""  #: the input source the person used (gui-sliders, keyboard, gamepad, ...)
    versions: dict[str, Any] = field(default_factory=dict)
    scores: dict[str, Any] = field(default_factory=dict)
    questionnaire: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        out = {"format": RECORDING_FORMAT, "format_version": RECORDING_VERSION}
        for key in ("name", "participant", "controller", "input_kind", "scenario", "protocol",
                    "seed", "control_dt", "menu_choice", "intent", "source", "versions",
                    "scores", "questionnaire", "extra", "t", "progress", "inputs"):
            out[key] = getattr(self, key)
        return out

    def save(self, path: str | Path) -> Path:
        from acord_bench.jsonable import to_jsonable

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(to_jsonable(self.as_dict()), indent=1) + "\n")
        return path

    def input_array(self) -> np.ndarray:
        """The inputs as an (N, 2) array (NaN where there was none)."""
        return np.array([[math.nan, math.nan] if u is None else u for u in self.inputs],
                        dtype=float).reshape(-1, 2)


def is_recording_file(path: str | Path) -> bool:
    p = Path(path)
    if p.suffix.lower() != ".json" or not p.is_file():
        return False
    try:
        head = p.read_text()[:400]
    except OSError:
        return False
    return RECORDING_FORMAT in head


def load_recording(path: str | Path) -> Recording:
    """A recording file; every problem names the file and the field."""
    p = Path(path)
    source = str(p)
    if not p.is_file():
        raise ConfigFileError(source, None, "no such file")
    try:
        raw = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigFileError(source, None, f"not valid JSON ({exc})") from None
    if not isinstance(raw, dict) or raw.get("format") != RECORDING_FORMAT:
        raise ConfigFileError(source, "format", f"must be {RECORDING_FORMAT!r}")
    if int(raw.get("format_version", 0)) > RECORDING_VERSION:
        raise ConfigFileError(source, "format_version",
                              f"{raw.get('format_version')} is newer than this acord-bench "
                              f"reads ({RECORDING_VERSION})")
    for key in ("controller", "input_kind", "scenario", "protocol", "seed", "control_dt",
                "inputs"):
        if key not in raw:
            raise ConfigFileError(source, key, "missing")
    try:
        kind = InputKind(raw["input_kind"]).value
    except ValueError:
        raise ConfigFileError(source, "input_kind",
                              f"unknown input kind {raw['input_kind']!r}") from None
    inputs = raw["inputs"]
    if not isinstance(inputs, list):
        raise ConfigFileError(source, "inputs", "must be a list")
    clean: list[list[float] | None] = []
    for i, u in enumerate(inputs):
        if u is None:
            clean.append(None)
            continue
        if not (isinstance(u, list) and len(u) == 2
                and all(isinstance(v, (int, float)) for v in u)):
            raise ConfigFileError(source, f"inputs[{i}]", f"must be [a, b] or null, got {u!r}")
        clean.append([float(u[0]), float(u[1])])
    known = {f for f in Recording.__dataclass_fields__}
    kwargs = {k: v for k, v in raw.items() if k in known}
    kwargs.update(input_kind=kind, inputs=clean, seed=int(raw["seed"]),
                  control_dt=float(raw["control_dt"]))
    return Recording(**kwargs)


class InputUser:
    """A person at the controls: effort and input counts from the inputs, an optional intent.

    Subclasses give :meth:`next_input` (this step's input) and :meth:`choose`.
    """

    name = "person"

    def __init__(self, intent: Intent | None = None, name: str | None = None) -> None:
        self.intent = intent
        if name:
            self.name = name
        self._reset_counts(InputKind.NONE, 0.05)

    def _reset_counts(self, kind: InputKind, control_dt: float) -> None:
        self.input_kind, self.control_dt = kind, float(control_dt)
        self.effort = 0.0
        self.last_effort = 0.0
        self.moving_steps = 0
        self.corrections = 0
        self.last_moving = False
        self.last_correction = False
        self._previous: np.ndarray | None = None
        self.steps = 0
        self.choice: int | None = None

    def reset(self, seed: int, input_kind: InputKind | str, control_dt: float) -> None:
        self._reset_counts(InputKind(input_kind), control_dt)

    def choose(self, options: list[Any]) -> int:  # pragma: no cover - subclasses
        raise NotImplementedError

    def _chose(self, choice: int) -> int:
        self.choice = int(choice)
        self.corrections += 1
        return self.choice

    def intended(self, t: float, progress: float) -> np.ndarray:
        if self.intent is None:
            return np.full(2, np.nan)
        return self.intent.at(t, progress)

    def next_input(self, seen: Seen) -> Sequence[float] | None:  # pragma: no cover
        raise NotImplementedError

    def act(self, seen: Seen) -> np.ndarray | None:
        kind = self.input_kind
        if kind in (InputKind.NONE, InputKind.MENU):
            self.steps += 1
            self.last_effort, self.last_moving, self.last_correction = 0.0, False, False
            return None
        raw = self.next_input(seen)
        lo = -1.0 if kind is InputKind.JOYSTICK else 0.0
        u = np.clip(np.asarray(raw if raw is not None else [0.0, 0.0], dtype=float)
                    .reshape(2), lo, 1.0)
        if kind is InputKind.JOYSTICK:
            moving = bool(np.any(np.abs(u) > JOYSTICK_REST))
            self.last_effort = float(np.abs(u).sum() * self.control_dt)
        else:
            moved = np.zeros(2) if self._previous is None else u - self._previous
            moving = bool(np.any(np.abs(moved) > SLIDER_REST))
            self.last_effort = float(np.abs(moved).sum())
        self.last_correction = moving and not self.last_moving
        self.last_moving = moving
        self.moving_steps += int(moving)
        self.corrections += int(self.last_correction)
        self.effort += self.last_effort
        self._previous = u
        self.steps += 1
        return u

    def diagnostics(self) -> Mapping[str, Any]:
        return {"user_moving": float(self.last_moving),
                "user_correction": float(self.last_correction),
                "user_effort": self.last_effort}


class RecordedUser(InputUser):
    """A recording replayed open loop by time step (see the module's docstring)."""

    def __init__(self, recording: Recording, intent: Intent | None = None,
                 name: str | None = None) -> None:
        self.recording = recording
        super().__init__(intent, name or recording.name)

    def reset(self, seed: int, input_kind: InputKind | str, control_dt: float) -> None:
        kind = InputKind(input_kind)
        rec = self.recording
        if kind.value != rec.input_kind:
            raise AcordBenchError(
                f"recording {self.name!r} holds {rec.input_kind} input (controller "
                f"{rec.controller!r}); a controller that takes {kind.value} input cannot "
                f"replay it: pair it with a {rec.input_kind} controller")
        if not math.isclose(float(control_dt), rec.control_dt, rel_tol=1e-9):
            raise AcordBenchError(
                f"recording {self.name!r} was made at a control period of {rec.control_dt} s, "
                f"this env steps every {control_dt} s")
        super().reset(seed, kind, control_dt)

    def choose(self, options: list[Any]) -> int:
        choice = self.recording.menu_choice
        if choice is None:
            raise AcordBenchError(f"recording {self.name!r} has no menu choice")
        if not 0 <= choice < len(options):
            raise AcordBenchError(f"recording {self.name!r} chose option {choice}, the menu "
                                  f"has {len(options)}")
        return self._chose(choice)

    def next_input(self, seen: Seen) -> Sequence[float] | None:
        inputs = self.recording.inputs
        if not inputs:
            return None
        if self.steps < len(inputs):
            return inputs[self.steps]
        # past the end of the session: the joystick springs back, a slider stays
        if self.input_kind is InputKind.JOYSTICK:
            return [0.0, 0.0]
        return inputs[-1]


@dataclass(frozen=True)
class RecordingSpec:
    """A recording as a user file: what :func:`~acord_bench.scenarios.users.make_user` turns
    into a :class:`RecordedUser`."""

    name: str
    description: str
    recording: Recording = field(repr=False)
    intent: Intent | None = None
    source: str = "<memory>"


__all__ = [
    "RECORDING_FORMAT",
    "InputUser",
    "RecordedUser",
    "Recording",
    "RecordingSpec",
    "is_recording_file",
    "load_recording",
]
