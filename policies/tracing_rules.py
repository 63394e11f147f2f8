"""Two rules of the scripted tracer as part of an ``open`` painting policy's head:
:class:`TracingRules`.

Part of the policy head (:mod:`acord_bench.policies.head`). No torch and no training library
here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from acord_bench.policies.head_manifest import CORNER_TURNS, head_fields
from acord_bench.policies.head_observation import layout
from acord_bench.scenarios.corners import CornerMemory

__all__ = ["TracingRules"]


class TracingRules:
    """Two rules of the scripted tracer, as part of an ``open`` painting policy. Stateful:
    :meth:`reset` at every episode.

    * ``corner_hold``: :meth:`observe` shows the policy a sharp corner the env moved past
      before the tip reached it as its next waypoint (the env's next one after it) until
      the tip reaches it or goes past it (:class:`~acord_bench.scenarios.corners.
      CornerMemory`). Why: the env moves on 4 mm before a waypoint and a policy that sees only
      the waypoints ahead then cuts every sharp point by 3-4 mm; that was the open ACORD's
      whole consistency gap to the tracer on the unseen stars (``results/acord-open/
      notes.md``, session 14).
    * ``settle_first``: :meth:`command` holds the x-y command at zero until the brush tip
      first touches the paper, as the tracer settles before moving off. Why: a policy that
      moves while it lowers the brush leaves the first millimetres of the stroke unpainted.
    """

    def __init__(
        self, corner_hold: bool = False, settle_first: bool = False, corner_turns: str = "tip"
    ) -> None:
        if corner_turns not in CORNER_TURNS:
            raise ValueError(
                f"corner_turns must be one of {list(CORNER_TURNS)}, got {corner_turns!r}"
            )
        self.corner_hold, self.settle_first = bool(corner_hold), bool(settle_first)
        self.corner_turns = corner_turns
        self.corners = CornerMemory(release_on_pass=True, path_turns=corner_turns == "path")
        named = layout()
        self._tip = named["tip_position"].start
        self._waypoints = (named["waypoints"].start, named["waypoints"].stop)
        self.touched = False

    @classmethod
    def of(cls, actor: Any) -> TracingRules:
        """The rules an actor's manifest records."""
        head = head_fields(actor.manifest.get("extra", {}), None)
        return cls(head["corner_hold"], head["settle_first"], head["corner_turns"])

    @property
    def active(self) -> bool:
        return self.corner_hold or self.settle_first

    @property
    def holds_xy(self) -> bool:
        """Whether :meth:`command` holds the x-y command at zero now (``settle_first``, before
        the first touch)."""
        return self.settle_first and not self.touched

    def reset(self) -> None:
        self.corners.reset()
        self.touched = False

    def observe(self, observation: np.ndarray) -> np.ndarray:
        """The raw painting observation as the policy is shown it (a copy; unchanged
        without ``corner_hold`` or while no corner is held)."""
        return self._apply(np.array(observation, dtype=np.float32).reshape(-1), copy=False)

    def show(self, raw: np.ndarray) -> np.ndarray:
        """:meth:`observe` of a raw observation that is flat float32 already, without the
        copy where the rules change nothing: ``raw`` itself then (read it, never write it),
        else a changed copy. The same state and the same entries as :meth:`observe`."""
        return self._apply(raw, copy=True)

    def _apply(self, obs: np.ndarray, copy: bool) -> np.ndarray:
        # the entries read as Python floats (their float32 values exactly, as astype(float)
        # reads them), the corner's offset computed in float64 and rounded to float32 as
        # the array assignment rounds it
        t = self._tip
        if obs.item(t + 2) <= 0.0:
            self.touched = True
        if not self.corner_hold:
            return obs
        start, stop = self._waypoints
        tx, ty = obs.item(t), obs.item(t + 1)
        corners = self.corners
        if corners.steer(tx, ty, tx + obs.item(start), ty + obs.item(start + 1)):
            # The corner first, then the waypoints the env shows, the last one dropped.
            if copy:
                obs = obs.copy()
            obs[start + 2 : stop] = obs[start : stop - 2].copy()
            ax, ay = corners.aimed()
            obs[start] = ax - tx
            obs[start + 1] = ay - ty
        return obs

    def command(self, action: np.ndarray) -> np.ndarray:
        """The env's command (a copy): x-y held at zero before the first touch with
        ``settle_first``."""
        out = np.array(action, dtype=np.float32).reshape(-1)
        if self.holds_xy:
            out[:2] = 0.0
        return out
