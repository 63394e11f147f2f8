"""A simulated user's eye: what they read off the view, held between glances, and what a
compensating user allows themselves from it.

Every ``glance_interval`` seconds the user looks (:meth:`Eye.look`): they measure the stroke
just behind the brush on the raster (:func:`~acord_bench.scenarios.perception.glance`) and
read its width as a press through what they learnt from the presets' example strokes
(:class:`~acord_bench.scenarios.width_belief.WidthBelief`), the tilt from the handle, or a
lifted brush's press as minus the gap. Each percept (width, tilt) holds until the measurement
differs from it by more than its JND (``width_weber`` of the width, ``tilt_jnd_deg``).

A compensating user (:class:`~acord_bench.scenarios.intents.CompensatingIntent`) judges each
look's red line beside the stroke (:meth:`Eye.compensate`): more than ``uncovered_share`` of
it bare, and they press harder and tilt more, within the intent's limits and the style axes;
covered, and the extra decays with the time constant ``return_s``. The extra is
:attr:`Eye.extra`, which :class:`~acord_bench.scenarios.simulated_user.SimulatedUser` adds to
its request.
"""

from __future__ import annotations

import math

import numpy as np

from acord_bench.kernel_loader import load_kernels
from acord_bench.scenarios.brush_trail import BrushTrail
from acord_bench.scenarios.env_view import StepView
from acord_bench.scenarios.intents import CompensatingIntent
from acord_bench.scenarios.perception import (
    NOTHING_SEEN,
    WINDOW_RADIUS,
    CanvasWindow,
    Seen,
    StrokeMeasure,
)
from acord_bench.scenarios.personas import Persona
from acord_bench.scenarios.stroke_measure import MIN_READ_SECTIONS
from acord_bench.scenarios.user_learning import Pair
from acord_bench.scenarios.width_belief import WidthBelief
from acord_bench.stable_float import hypot

#: Brush positions a user remembers (the path the glance reads the stroke along).
TIP_MEMORY = 24


class Eye:
    """What one simulated user sees in one episode (made at the first reset, made new in
    place at each later one: :meth:`restart`)."""

    #: A compensating user tilts less (not more) when the bare red line lies at least this
    #: much (the cosine of its direction from the paint) towards the handle, -x.
    TILT_SIDE = 0.5

    def __init__(
        self,
        persona: Persona,
        belief: WidthBelief,
        compensating: CompensatingIntent | None,
        low: Pair,
        high: Pair,
    ) -> None:
        self.persona, self.belief, self.compensating = persona, belief, compensating
        self._low, self._high = low, high  # the style axes (physical)
        self._tilt_jnd = math.radians(persona.tilt_jnd_deg)
        self.trail = BrushTrail(TIP_MEMORY)  # where the brush has been, and the glance
        self._start()
        # where a glance is one compiled call: the width's JND and the press read in it too
        # (:func:`.eye_kernels.glance_read`), with the belief's tables as arrays
        self._reading: tuple[np.ndarray, ...] | None = None
        if self.trail.fused and type(belief) is WidthBelief:
            kernels = load_kernels("acord_bench.scenarios.eye_kernels")
            if kernels is not None:
                self._glance_read = kernels.glance_read
                self._glance_read_around = kernels.glance_read_around
                self._reading = tuple(
                    np.array(v, dtype=np.float64)
                    for v in (belief.presses, belief.pitches, belief.along, belief.across)
                )

    @classmethod
    def anew(
        cls,
        eye: Eye | None,
        persona: Persona,
        belief: WidthBelief,
        compensating: CompensatingIntent | None,
        low: Pair,
        high: Pair,
    ) -> Eye:
        """``eye`` made new in place (:meth:`restart`) where it is the eye these make
        (:meth:`sees_as`), else a new eye of these."""
        if eye is not None and eye.sees_as(persona, belief, compensating, low, high):
            eye.restart()
            return eye
        return cls(persona, belief, compensating, low, high)

    def sees_as(
        self,
        persona: Persona,
        belief: WidthBelief,
        compensating: CompensatingIntent | None,
        low: Pair,
        high: Pair,
    ) -> bool:
        """Whether this eye is the one :class:`Eye` makes of these (the same objects, the
        same axes): then :meth:`restart` makes it new for an episode."""
        return (
            persona is self.persona
            and belief is self.belief
            and compensating is self.compensating
            and low == self._low
            and high == self._high
        )

    def restart(self) -> None:
        """The eye as :class:`Eye` makes it, in place (its trail cleared), for a new
        episode; a new :attr:`extra` list."""
        self.trail.clear()
        self._start()

    def _start(self) -> None:
        """What the eye holds before its first glance."""
        self.next_glance = -math.inf
        self.last_glance = math.nan
        self.held_width = math.nan
        self.held_tilt = math.nan
        self.seen_style: Pair = (math.nan, math.nan)
        self.last_measure: StrokeMeasure = NOTHING_SEEN
        self.extra = [0.0, 0.0]  # a compensating user's extra (press m, pitch rad)

    def look(self, seen: Seen) -> Pair:
        """The (press, pitch) the user reads off the view (physical units; press nan while
        nothing is painted yet). Called once a step: a new look every ``glance_interval``
        seconds, the last percept between looks.

        A look measures the stroke just behind the brush in the window of the canvas (or
        takes the view's ``stroke_width`` when it brings no window), moves the held width and
        tilt to the measured ones where they differ by more than a JND, and reads the press
        off the held width through :attr:`belief`; a lifted brush shows its gap
        (press = -lift) and ends the stroke the width was held for.
        """
        t = float(seen.t)
        if seen.tip_xy is not None:
            self.trail.append(seen.tip_xy)
        if t < self.next_glance - 1e-9:
            return self.seen_style
        return self.glance(seen, t)

    def glance(self, seen: Seen, t: float) -> Pair:
        """:meth:`look` when a look is due at ``t`` (the brush's position already in the
        trail): the new percept."""
        return self.glance_at(t, seen.pitch, seen.lift, seen.window, seen.stroke_width)

    def glance_at(
        self, t: float, pitch: float, lift: float, window: CanvasWindow | None, stroke_width: float
    ) -> Pair:
        """:meth:`glance` at a view's fields (a :class:`Seen`'s ``pitch``, ``lift``,
        ``window`` and ``stroke_width``), none made."""
        p = self.persona
        since = t - self.last_glance if math.isfinite(self.last_glance) else 0.0
        self.next_glance, self.last_glance = t + p.glance_interval, t
        if not (abs(pitch - self.held_tilt) <= self._tilt_jnd):  # nan: the first look
            self.held_tilt = float(pitch)
        if lift > 0.0:
            self.held_width = math.nan
            self.last_measure = NOTHING_SEEN
            self.seen_style = (-float(lift), self.held_tilt)
            return self.seen_style
        reading = self._reading
        if window is not None and reading is not None:  # the reading in the compiled glance
            read = None
            # the env's view not cut yet: its window read in place on the canvas, no copies
            source = window.uncut() if type(window) is StepView else None
            template = None if source is None else source[1]
            if source is not None and template is not None:
                canvas, _, tip = source
                read = self.trail.read_around(
                    self._glance_read_around,
                    canvas.paint,
                    template,
                    canvas.x_max,
                    canvas.y_max,
                    canvas.resolution,
                    tip,
                    WINDOW_RADIUS,
                    self.held_width,
                    p.width_weber,
                    self.held_tilt,
                    *reading,
                )
            if read is None:
                read = self.trail.read_into(
                    self._glance_read,
                    window.paint,
                    window.template,
                    window.x_max,
                    window.y_max,
                    window.resolution,
                    self.held_width,
                    p.width_weber,
                    self.held_tilt,
                    *reading,
                )
            if read is not None:
                self.last_measure, (self.held_width, press) = read
                if self.compensating is not None:
                    self.compensate(self.compensating, self.last_measure, since)
                self.seen_style = (press, self.held_tilt)
                return self.seen_style
        if window is not None and self.trail:
            self.last_measure = self.trail.measure(
                window.paint, window.template, window.x_max, window.y_max, window.resolution
            )
            # too little stroke in view to judge its width by: the width held stays (with
            # none held yet, the first millimetres of a stroke are all there is to go by)
            readable = self.last_measure.sections >= MIN_READ_SECTIONS or not math.isfinite(
                self.held_width
            )
            width = self.last_measure.width if readable else math.nan
        else:
            self.last_measure = NOTHING_SEEN
            width = stroke_width if stroke_width > 0.0 else math.nan
        if math.isfinite(width) and not (
            abs(width - self.held_width) <= p.width_weber * self.held_width
        ):
            self.held_width = width
        if self.compensating is not None:
            self.compensate(self.compensating, self.last_measure, since)
        press = (
            self.belief.press(self.held_width, self.held_tilt, self.last_measure.heading)
            if math.isfinite(self.held_width)
            else math.nan
        )
        self.seen_style = (float(press), self.held_tilt)
        return self.seen_style

    def compensate(self, intent: CompensatingIntent, seen: StrokeMeasure, since: float) -> None:
        """Update the extra press and tilt a compensating user allows themselves, from what
        this look showed of the red line just behind the brush (``since``: s since the last
        look). Nothing changes while no red line is in view."""
        if seen.line_seen == 0 or since <= 0.0:
            return
        extra = self.extra
        if seen.uncovered > intent.uncovered_share:
            base = intent.pair(0.0)
            low, high = self._low, self._high
            # within the intent's limits and the style axes
            press_hi = min(intent.extra_press, high[0] - base[0])
            extra[0] = min(extra[0] + intent.widen_rate * since, max(press_hi, 0.0))
            gx, gy = seen.gap_xy
            if intent.extra_pitch > 0.0:
                # a tilted brush lays its belly down, away from the handle (towards +x at a
                # positive tilt): a broader mark. Tilt more, unless the bare line lies
                # clearly on the handle's side (-x), where less tilt brings the paint back
                lo = max(-intent.extra_pitch, low[1] - base[1])
                hi = min(intent.extra_pitch, high[1] - base[1])
                toward_handle = gx < -self.TILT_SIDE * hypot(gx, gy)
                step = -intent.tilt_rate * since if toward_handle else intent.tilt_rate * since
                extra[1] = min(max(extra[1] + step, min(lo, 0.0)), max(hi, 0.0))
        else:
            fade = math.exp(-since / intent.return_s)
            extra[0], extra[1] = extra[0] * fade, extra[1] * fade


__all__ = ["TIP_MEMORY", "Eye"]
