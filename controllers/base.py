"""The one interface every controller implements, and the harness treats alike.

A controller declares the input a person gives it (:class:`InputKind`), is reset with the
task and a seed, and maps (observation, user input) to a brush-tip action in [-1, 1]^4
(x, y, height and pitch velocity, scaled by the task's :class:`ActionScale`).

User input by kind:

- ``NONE``: nothing, ever; ``user_input`` is ``None``.
- ``MENU``: one choice before the run: ``reset(..., choice=i)`` with ``i`` an index into
  :meth:`Controller.menu`; ``user_input`` is ``None`` afterwards.
- ``JOYSTICK``: a 2-vector in [-1, 1] every step: axis 0 presses the brush in (+) or lifts
  it (-), axis 1 tilts it more (+) or less (-).
- ``SLIDERS``: a 2-vector in [0, 1] every step, slider positions (k1, k2).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar

import numpy as np

from acord_bench.scenarios.env import ActionScale, observation_layout
from acord_bench.scenarios.inputs import InputKind
from acord_bench.scenarios.styles import Style, StyleSpace, load_styles

__all__ = ["Controller", "InputKind", "TaskInfo", "UserInput"]


@dataclass(frozen=True)
class TaskInfo:
    """What a controller may know of the task before it starts."""

    scenario_name: str
    waypoints: np.ndarray = field(repr=False)
    action_scale: ActionScale
    control_dt: float
    lookahead: int
    styles: StyleSpace
    #: False under the ``paper`` protocol: the env's painting policy moves x-y and the
    #: action's x and y are ignored; the controller commands press and pitch only.
    controls_xy: bool = True

    @cached_property
    def layout(self) -> dict[str, slice]:
        return observation_layout(self.lookahead)

    @classmethod
    def from_env(cls, env) -> TaskInfo:  # noqa: ANN001 - any PaintingEnv (possibly wrapped)
        base = env.unwrapped
        return cls(
            base.scenario.name,
            base.waypoints.copy(),
            base.action_scale,
            base.control_dt,
            base.lookahead,
            load_styles(),
            controls_xy=base.reference_speed is None,
        )


UserInput = np.ndarray | None


class Controller(ABC):
    """Base class for controllers. Subclasses set ``name`` and ``input_kind``.

    Override :meth:`reset` (call ``super().reset``) and :meth:`act`. Optional:
    :meth:`menu` for ``MENU`` controllers, ``version`` (recorded with every result).
    """

    name: ClassVar[str] = ""
    input_kind: ClassVar[InputKind] = InputKind.NONE
    version: ClassVar[str] = "1"

    def __init__(self) -> None:
        self.task: TaskInfo | None = None
        self._rng: np.random.Generator | None = None
        self._rng_seed: int | None = None

    @property
    def rng(self) -> np.random.Generator:
        """This episode's random stream: ``np.random.default_rng(seed)`` of the last
        :meth:`reset` (unseeded before the first), made when first asked for (most
        controllers never draw, and making one costs more than a control step)."""
        rng = getattr(self, "_rng", None)
        if rng is None:
            rng = self._rng = np.random.default_rng(getattr(self, "_rng_seed", None))
        return rng

    @rng.setter
    def rng(self, value: np.random.Generator) -> None:
        self._rng = value

    @classmethod
    def fingerprint(cls, **kwargs: Any) -> str:
        """What decides this controller's actions beyond its code and ``version``: for a learned
        controller, the sha256 of the weights its constructor (with ``kwargs``) would load.

        The sweep puts it in every episode's key, so changed weights re-run the episodes.
        Default ``""`` (a scripted controller's behaviour is its code and ``version``).
        """
        return ""

    def menu(self) -> list[Style]:
        """The options a ``MENU`` user picks from before the run (the shared presets)."""
        return list(load_styles().presets)

    def reset(self, task: TaskInfo, seed: int, choice: int | None = None) -> None:
        """Start a new episode of ``task``; ``choice`` is the user's menu pick, if any."""
        self.task = task
        self._rng, self._rng_seed = None, seed  # self.rng: default_rng(seed), when first used

    @abstractmethod
    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        """The action for this step: shape (4,), finite, in [-1, 1]."""

    def diagnostics(self) -> dict[str, float | list[float]]:
        """Per-step internals worth recording in the trace (e.g. a goal belief)."""
        return {}
