"""The person at the controls of a live session (:class:`LiveUser`: their input through an
input source, kept as the recording's rows with each input's wall-clock stamp), and what the
view tells them: what to do (:data:`INSTRUCTIONS`, :data:`MENU_INSTRUCTIONS`) and the style
asked for and painted (:func:`style_lines`, :func:`style_line`)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from datetime import datetime, timezone
from typing import Any

import numpy as np

from acord_bench.errors import AcordBenchError
from acord_bench.human.sources import InputSource
from acord_bench.scenarios.inputs import InputKind
from acord_bench.scenarios.intents import Intent
from acord_bench.scenarios.perception import Seen
from acord_bench.scenarios.recorded_user import InputUser


class LiveUser(InputUser):
    """The person at the controls, through an input source; keeps the recording's rows."""

    def __init__(
        self,
        source: InputSource,
        intent: Intent | None = None,
        *,
        cid: int | None = None,
        on_menu: Callable[[Sequence[Any]], None] | None = None,
        name: str = "person",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(intent, name)
        self.source, self.cid, self.on_menu, self.clock = source, cid, on_menu, clock
        self.t: list[float] = []
        self.progress: list[float] = []
        self.inputs: list[list[float] | None] = []
        self.wall_t: list[float] = []
        self.menu_wall_t: float | None = None
        self.started = self.clock()
        self.started_at = _utc_now()

    def reset(self, seed: int, input_kind: InputKind | str, control_dt: float) -> None:
        super().reset(seed, input_kind, control_dt)
        self.t, self.progress, self.inputs, self.wall_t = [], [], [], []
        self.menu_wall_t = None
        self.started = self.clock()
        self.started_at = _utc_now()
        self.source.start(self.input_kind, self.cid)

    def choose(self, options: list[Any]) -> int:
        if self.on_menu is not None:
            self.on_menu(options)
        choice = int(self.source.choose(options))
        if not 0 <= choice < len(options):
            raise AcordBenchError(f"menu choice {choice} is not one of 0..{len(options) - 1}")
        self.menu_wall_t = self.clock() - self.started
        return self._chose(choice)

    def next_input(self, seen: Seen) -> Sequence[float] | None:
        raw = self.source.read(seen.t)
        if raw is not None:
            # A device or script giving NaN, inf or a wrong shape is broken: say so now, not
            # as a recording that cannot be written at the end of the person's session.
            u = np.asarray(raw, dtype=float)
            if u.shape != (2,) or not np.all(np.isfinite(u)):
                raise AcordBenchError(
                    f"the input source {self.source.name!r} gave "
                    f"{np.ravel(u).tolist()} at t = {seen.t:.2f} s; an input is "
                    "two finite numbers"
                )
        return raw

    def act(self, seen: Seen) -> np.ndarray | None:
        u = super().act(seen)
        # the wall clock when the input was read, from the session's start (reset)
        self.wall_t.append(self.clock() - self.started)
        self.t.append(float(seen.t))
        self.progress.append(float(seen.progress))
        self.inputs.append(None if u is None else [float(u[0]), float(u[1])])
        return u


def style_lines(intent: Intent | None) -> Callable[[float, Mapping[str, Any]], list[str]]:
    """The status lines: the style asked for (if any) and the style painted."""

    def lines(t: float, info: Mapping[str, Any]) -> list[str]:
        if info["press"] > 0:
            now = (
                f"painting:  press {1000 * info['press']:4.1f} mm   pitch "
                f"{math.degrees(info['pitch']):3.0f} deg"
            )
        else:
            now = "painting:  the brush is above the paper"
        if intent is None:
            return [now]
        want = intent.at(t, float(info["progress"]))
        return [
            f"asked:       press {1000 * want[0]:4.1f} mm   pitch {math.degrees(want[1]):3.0f} deg",
            now,
        ]

    return lines


def style_line(intent: Intent | None) -> Callable[[float, Mapping[str, Any]], str]:
    """The status as one line: the style asked for (if any) and the style painted."""
    lines = style_lines(intent)

    def line(t: float, info: Mapping[str, Any]) -> str:
        return "   |   ".join(" ".join(part.split()) for part in lines(t, info))

    return line


#: What to do during the run, by input kind: the GUI's heading line.
INSTRUCTIONS = {
    InputKind.SLIDERS: "Drag the sliders k1 (press) and k2 (pitch) on the right",
    InputKind.JOYSTICK: "Arrow keys (or the gamepad): up/down press in/lift, right/left tilt",
    InputKind.MENU: "The robot paints in the preset you chose",
    InputKind.NONE: "Watch the robot paint",
}
#: What to do at the menu (before the run).
MENU_INSTRUCTIONS = "Choose a preset: keys 1-6, or the preset slider and 'start' on the right"


def _utc_now() -> str:
    """Now, as an ISO 8601 UTC time to the second."""
    return datetime.now(timezone.utc).replace(microsecond=0).isoformat()


#: Why a session ended before the shape was painted, in a participant's words.
_ENDED = {
    "workspace": "the brush went past where the arm can hold it: pressed or tilted too far",
    "table_collision": "the arm touched the table",
    "self_collision": "the arm touched itself",
    "joint_limit": "an arm joint reached its limit",
    "ik": "the arm could not reach the brush's pose",
    "missed_waypoints": "the brush missed part of the shape",
    "timeout": "the time for the shape ran out",
}


def ended_early(failure: str | None) -> str:
    """A session's early end in plain words ("" when it painted the whole shape)."""
    if not failure:
        return ""
    reason = failure.split(":", 1)[0]
    return _ENDED.get(reason, f"it stopped ({failure})")


__all__ = [
    "ended_early",
    "INSTRUCTIONS",
    "MENU_INSTRUCTIONS",
    "LiveUser",
    "style_line",
    "style_lines",
]
