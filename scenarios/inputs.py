"""The kinds of input a person gives a controller: part of the task, shared by users and
controllers alike.

- ``NONE``: nothing, ever.
- ``MENU``: one choice before the run (an index into the controller's menu).
- ``JOYSTICK``: a 2-vector in [-1, 1] every step: axis 0 presses the brush in (+) or lifts
  it (-), axis 1 tilts it more (+) or less (-).
- ``SLIDERS``: a 2-vector in [0, 1] every step, slider positions (k1, k2).
"""

from __future__ import annotations

from enum import Enum


class InputKind(str, Enum):
    NONE = "none"
    MENU = "menu"
    JOYSTICK = "joystick"
    SLIDERS = "sliders"
