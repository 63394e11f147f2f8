"""What a person watching the robot paint can see, and nothing more.

Simulated users act on a :class:`Seen` each step, never on the env's true state: the press
is not visible (the tuft is pushed into the paper), only the *stroke it leaves*, whose width
a person reads and turns back into "how hard it presses" (:meth:`BrushParams.press_from_width`
is the paint model's own width law, inverted); the tilt of the brush is visible; a brush
lifted off the paper shows the gap under it. Delay and noise are the persona's business.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Seen:
    """One step's view (world units)."""

    t: float  #: seconds since the start of the episode
    progress: float  #: fraction of the shape's length painted so far, 0..1
    stroke_width: float  #: width (m) of the stroke laid this step; 0 when not painting
    lift: float  #: gap (m) between the tuft and the paper when not touching it; 0 otherwise
    pitch: float  #: the brush's visible tilt (rad), positive: the handle leans to the robot

    @classmethod
    def from_info(cls, t: float, info: Mapping[str, Any]) -> Seen:
        """The view of the painting env's ``info`` at time ``t``."""
        return cls(float(t), float(info["progress"]), float(info["stroke_width"]),
                   float(info["lift"]), float(info["pitch"]))
