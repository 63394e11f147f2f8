"""Users whose input comes from a person: live (through an input source) or recorded.

A **recording** (``recording.json``, written by ``acord-bench play``;
:class:`~acord_bench.scenarios.recording.Recording`) holds what a person gave a controller,
step by step: the menu pick, the input at every control step (with the time and the path
progress it was given at), the scenario, controller, protocol, seed and versions of the
session, its wall clock, and the person's answers to the questionnaire asked after it
(``survey``; none of it is an input of the replay). :class:`RecordedUser` replays it **open
loop by time step**: step ``i`` of the replay gets the input of step ``i`` of the session,
whatever the replay shows. With the same controller, scenario, seed and protocol the replay
is the live session again, score for score.

The parts, each in its own module (their public names importable from here too):

- the file's one schema, :class:`~acord_bench.scenarios.recording_schema.RecordingFile`
  (strict types, finite numbers, no unknown fields, step times ``i * control_dt``, progress
  in 0..1 and never going back, inputs in the device's range; every problem a
  :class:`~acord_bench.errors.ConfigFileError` naming the file and the field);
- the recording, read and written (:mod:`acord_bench.scenarios.recording`; strict JSON
  through :mod:`acord_bench.scenarios.json_files`);
- where it replays (:mod:`acord_bench.scenarios.replay_check`): only on the **scenario and
  protocol it was recorded on** (:meth:`RecordedUser.check_episode`).

:class:`InputUser` is what the live user and the recorded one share: the device effort and
the comparable input counts, computed from the inputs alone (so the live session and its
replay count them alike), and the intent the person was asked to paint (if any).

Recordings load through :func:`acord_bench.scenarios.users.load_user` like any user file
(a ``.json`` path), so ``acord-bench episode --user rec.json`` and
``acord-bench run --users rec.json`` run them beside the simulated users.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from acord_bench.errors import AcordBenchError
from acord_bench.scenarios.inputs import InputKind
from acord_bench.scenarios.intents import Intent
from acord_bench.scenarios.json_files import read_json, write_json_atomic
from acord_bench.scenarios.perception import Seen
from acord_bench.scenarios.recording import Recording, is_recording_file, load_recording
from acord_bench.scenarios.recording_schema import (
    LEGACY_ITEMS,
    RECORDING_FORMAT,
    RECORDING_VERSION,
    RecordingFile,
    SurveyTable,
    text_problem,
)
from acord_bench.scenarios.replay_check import (
    ProtocolLike,
    ProtocolLoader,
    replay_problem,
    scenario_digest,
)

if TYPE_CHECKING:
    from acord_bench.scenarios.shapes import Scenario

#: A joystick deflection below this is the hand at rest (as the metrics read it).
JOYSTICK_REST = 0.05
SLIDER_REST = 1e-4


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
        u = np.clip(
            np.asarray(raw if raw is not None else [0.0, 0.0], dtype=float).reshape(2), lo, 1.0
        )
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
        return {
            "user_moving": float(self.last_moving),
            "user_correction": float(self.last_correction),
            "user_effort": self.last_effort,
        }


class RecordedUser(InputUser):
    """A recording replayed open loop by time step (see the module's docstring)."""

    def __init__(
        self, recording: Recording, intent: Intent | None = None, name: str | None = None
    ) -> None:
        self.recording = recording
        super().__init__(intent, name or recording.name)

    def check_episode(
        self, scenario: Scenario | str | Path, protocol: ProtocolLike, load_protocol: ProtocolLoader
    ) -> None:
        """Refuse an episode on another scenario or protocol than the recording's (the
        scenario a name, a path or the resolved one, the protocol resolved; ``load_protocol``
        resolves an early recording's protocol name: see
        :func:`~acord_bench.scenarios.replay_check.replay_problem`)."""
        problem = replay_problem(self.recording, scenario, protocol, load_protocol)
        if problem:
            raise AcordBenchError(f"recording {self.name!r} {problem}")

    def reset(self, seed: int, input_kind: InputKind | str, control_dt: float) -> None:
        kind = InputKind(input_kind)
        rec = self.recording
        if kind.value != rec.input_kind:
            raise AcordBenchError(
                f"recording {self.name!r} holds {rec.input_kind} input (controller "
                f"{rec.controller!r}); a controller that takes {kind.value} input cannot "
                f"replay it: pair it with a {rec.input_kind} controller"
            )
        if not math.isclose(float(control_dt), rec.control_dt, rel_tol=1e-9):
            raise AcordBenchError(
                f"recording {self.name!r} was made at a control period of {rec.control_dt} s, "
                f"this env steps every {control_dt} s"
            )
        super().reset(seed, kind, control_dt)

    def choose(self, options: list[Any]) -> int:
        choice = self.recording.menu_choice
        if choice is None:
            raise AcordBenchError(f"recording {self.name!r} has no menu choice")
        if not 0 <= choice < len(options):
            raise AcordBenchError(
                f"recording {self.name!r} chose option {choice}, the menu has {len(options)}"
            )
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
    "LEGACY_ITEMS",
    "RECORDING_FORMAT",
    "RECORDING_VERSION",
    "InputUser",
    "ProtocolLike",
    "ProtocolLoader",
    "RecordedUser",
    "Recording",
    "RecordingFile",
    "RecordingSpec",
    "SurveyTable",
    "is_recording_file",
    "load_recording",
    "read_json",
    "replay_problem",
    "scenario_digest",
    "text_problem",
    "write_json_atomic",
]
