"""Input sources: where a live session's input comes from.

The person's hand is one source (PyBullet debug sliders k1, k2 for sliders; a gamepad, or the
arrow keys, for a joystick; a preset slider and key 1-6 for a menu); a scripted source (a
function of time, or a file) stands in for the person in tests. Every source answers the
same questions: :meth:`InputSource.start` (the episode begins: the input kind, and the
view's input link, for the GUI's sources the :class:`~acord_bench.human.view.GuiLink` of the
GUI's process, or None), :meth:`InputSource.choose` (the menu pick) and
:meth:`InputSource.read` (this step's input). The GUI's sources never call the GUI
themselves: its process reads the panel and the keys and sends them over (a PyBullet call to
the GUI waits on its render loop; the session's step must not).

A script file (TOML or JSON) gives ``choice`` (a menu index, 0-5) and ``keyframes``: rows
``[t_s, a, b]`` (finite, times 0 or more and increasing, inputs in -1..1), interpolated
linearly in time (held after the last); :class:`ScriptFile` is its schema::

    choice = 2
    keyframes = [[0.0, 0.5, 0.5], [4.0, 0.9, 0.2], [8.0, 0.3, 0.7]]
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Annotated, Any, Protocol

import numpy as np
import pybullet as p
from pydantic import AfterValidator, Strict, model_validator

from acord_bench.errors import AcordBenchError, ConfigFileError
from acord_bench.scenarios.inputs import InputKind
from acord_bench.tomlfile import FileModel, Number, fail

SLIDER_START = 0.5
#: The GUI panel's labels. PyBullet's panel clips a label's first character, hence the space.
SLIDER_LABELS = (" k1 (press)", " k2 (pitch)")


class InputSource(Protocol):
    """Where a live session's input comes from (see the module's docstring)."""

    name: str

    #: ``cid``: the view's input link (the GUI's :class:`~acord_bench.human.view.GuiLink`),
    #: or None where the view has none (a script, the browser's own source)
    def start(self, kind: InputKind, cid: Any) -> None: ...
    def choose(self, options: Sequence[Any]) -> int: ...
    def read(self, t: float) -> Sequence[float] | None: ...


def _check_choice(value: int) -> int:
    if value < 0:
        raise fail(f"must be a menu index (0 or more), got {value}")
    return value


def _check_keyframe(row: list[float]) -> list[float]:
    if len(row) != 3:
        raise fail(f"must be [t_s, a, b], got {row!r}")
    if row[0] < 0:
        raise fail(f"its time must be 0 or more, got {row[0]!r}", 0)
    for j in (1, 2):
        if not -1.0 <= row[j] <= 1.0:
            raise fail(
                f"an input must be between -1 and 1 (a joystick; sliders take 0 to 1), "
                f"got {row[j]!r}",
                j,
            )
    return row


class ScriptFile(FileModel):
    """A script file: ``choice`` (a menu index) and ``keyframes`` (rows ``[t_s, a, b]``, in
    increasing time)."""

    choice: Annotated[int, Strict(), AfterValidator(_check_choice)] | None = None
    keyframes: list[Annotated[list[Number], AfterValidator(_check_keyframe)]] = []

    @model_validator(mode="after")
    def _increasing(self) -> ScriptFile:
        for i in range(1, len(self.keyframes)):
            if self.keyframes[i][0] <= self.keyframes[i - 1][0]:
                raise fail(
                    f"keyframe times must increase: {self.keyframes[i][0]!r} comes "
                    f"after {self.keyframes[i - 1][0]!r}",
                    "keyframes",
                    i,
                    0,
                )
        return self


class ScriptedSource:
    """A person stood in for by a function of time (``inputs(t)``) and a fixed menu pick."""

    name = "script"

    def __init__(
        self,
        inputs: Callable[[float], Sequence[float] | None],
        choice: int | None = None,
        name: str = "script",
        *,
        source: str | None = None,
        keyframes: np.ndarray | None = None,
    ) -> None:
        self.inputs, self.choice, self.name = inputs, choice, name
        #: the script file and its rows (from_file): what the controller's input kind and
        #: menu are checked against when the session starts, with the file and field
        self.source, self.keyframes = source, keyframes

    @classmethod
    def from_keyframes(
        cls,
        keyframes: Sequence[Sequence[float]],
        choice: int | None = None,
        name: str = "script",
        source: str | None = None,
    ) -> ScriptedSource:
        rows = np.asarray(keyframes, dtype=float).reshape(-1, 3)
        if len(rows) == 0:
            return cls(lambda t: None, choice, name, source=source, keyframes=rows)
        ts = rows[:, 0]

        def at(t: float) -> list[float]:
            return [float(np.interp(t, ts, rows[:, 1])), float(np.interp(t, ts, rows[:, 2]))]

        return cls(at, choice, name, source=source, keyframes=rows)

    @classmethod
    def from_file(cls, path: str | Path) -> ScriptedSource:
        """A script file (TOML, or JSON by its suffix) checked against :class:`ScriptFile`."""
        from acord_bench import tomlfile
        from acord_bench.scenarios.recorded_user import read_json

        path = Path(path)
        source = str(path)
        if path.suffix.lower() == ".json":
            raw = read_json(path, what="script")
        else:
            raw = tomlfile.parse(tomlfile.read_toml_text(path, what="script"), source)
        if not isinstance(raw, dict):
            raise ConfigFileError(source, None, "must be a table with `choice` and `keyframes`")
        script = tomlfile.validate(ScriptFile, raw, source)
        return cls.from_keyframes(
            script.keyframes, script.choice, name=f"script:{path.name}", source=source
        )

    def start(self, kind: InputKind, cid: Any) -> None:
        """A script file's inputs against the controller's kind: sliders take 0 to 1 (the
        file's -1..1 is a joystick's), said with the file and the keyframe."""
        rows = self.keyframes
        if self.source is None or rows is None or kind is not InputKind.SLIDERS:
            return
        for i, j in zip(*np.nonzero((rows[:, 1:] < 0.0) | (rows[:, 1:] > 1.0)), strict=True):
            raise ConfigFileError(
                self.source,
                f"keyframes[{i}][{j + 1}]",
                f"this controller takes sliders, 0 to 1, got {float(rows[i, j + 1])!r} (-1 to 1 is "
                "a joystick's)",
            )

    def choose(self, options: Sequence[Any]) -> int:
        where = self.source or self.name
        if self.choice is None:
            if self.source is not None:
                raise ConfigFileError(where, "choice", "missing: this controller offers a menu")
            raise AcordBenchError("the script gives no menu choice (add `choice = N`)")
        if self.source is not None and not 0 <= self.choice < len(options):
            raise ConfigFileError(
                where,
                "choice",
                f"{self.choice} is not one of this menu's {len(options)} presets "
                f"(0 to {len(options) - 1})",
            )
        return int(self.choice)

    def read(self, t: float) -> Sequence[float] | None:
        return self.inputs(t)


def _link(cid: Any, what: str) -> Any:
    """The GUI's input link a GUI source was started with (an error without one)."""
    if cid is None or not hasattr(cid, "poll"):
        raise AcordBenchError(
            f"{what} needs the PyBullet GUI (run without --direct, or give --script FILE)"
        )
    return cid


class GuiSliders:
    """Two PyBullet debug sliders, k1 (press) and k2 (pitch), in [0, 1], in the GUI's panel."""

    name = "gui-sliders"

    def start(self, kind: InputKind, cid: Any) -> None:
        self.link = _link(cid, "the sliders")
        self.link.sliders(SLIDER_LABELS, 0.0, 1.0, SLIDER_START)
        wait_for_start(self.link, "Set k1 and k2 on the right, then press Enter or " + START)

    def choose(self, options: Sequence[Any]) -> int:
        raise AcordBenchError("sliders give no menu choice")

    def read(self, t: float) -> list[float]:
        values = self.link.values()
        return [SLIDER_START, SLIDER_START] if values is None else values


class Keyboard:
    """The arrow keys as a joystick (held: full deflection): up/down press the brush in /
    lift it, right/left tilt it more / less. In the PyBullet window."""

    name = "keyboard"

    def start(self, kind: InputKind, cid: Any) -> None:
        self.link = _link(cid, "the arrow keys")
        self.held: set[int] = set()
        wait_for_start(self.link, f"Press Enter or {START} to start, then steer with the arrows")

    def choose(self, options: Sequence[Any]) -> int:
        return gui_menu_choice(self.link, len(options))

    def read(self, t: float) -> list[float]:
        for events in self.link.key_events():
            for key, state in events.items():
                if state & p.KEY_IS_DOWN:
                    self.held.add(key)
                if state & p.KEY_WAS_RELEASED:
                    self.held.discard(key)
        press = float(p.B3G_UP_ARROW in self.held) - float(p.B3G_DOWN_ARROW in self.held)
        tilt = float(p.B3G_RIGHT_ARROW in self.held) - float(p.B3G_LEFT_ARROW in self.held)
        return [press, tilt]


class Gamepad:
    """A gamepad's left stick through pygame (``pip install 'acord-bench[human]'``):
    up presses the brush in, right tilts it more."""

    name = "gamepad"

    def __init__(self, index: int = 0) -> None:
        self.index = index
        self.link: Any = None

    @staticmethod
    def available() -> bool:
        try:
            import pygame  # type: ignore[import-not-found]
        except ImportError:
            return False
        pygame.init()
        pygame.joystick.init()
        return pygame.joystick.get_count() > 0

    def start(self, kind: InputKind, cid: Any) -> None:
        try:
            import pygame  # type: ignore[import-not-found]
        except ImportError:
            raise AcordBenchError(
                "a gamepad needs pygame: pip install 'acord-bench[human]' "
                "(or use the arrow keys: --input keys)"
            ) from None
        pygame.init()
        pygame.joystick.init()
        if pygame.joystick.get_count() <= self.index:
            raise AcordBenchError("no gamepad connected (use the arrow keys: --input keys)")
        self._pg = pygame
        self.stick = pygame.joystick.Joystick(self.index)
        self.stick.init()
        self.link = cid
        if cid is not None and hasattr(cid, "wait_start"):
            wait_for_start(cid, f"Press Enter or {START} to start, then steer with the stick")

    def choose(self, options: Sequence[Any]) -> int:
        return gui_menu_choice(_link(self.link, "the menu"), len(options))

    def read(self, t: float) -> list[float]:
        self._pg.event.pump()
        return [-float(self.stick.get_axis(1)), float(self.stick.get_axis(0))]


#: The GUI panel's button that starts a person's session (gui_mirror's).
START = "'start painting'"


def wait_for_start(link: Any, prompt: str) -> None:
    """A person's GUI session starts when they press "start painting" or Enter (the
    browser's has its *Start painting* too): the controls set first, never painting as the
    window opens. ``prompt`` is on the heading line until then."""
    link.wait_start(prompt, getattr(link, "heading", ""))


def gui_menu_choice(link: Any, n: int, *, timeout_s: float = 600.0) -> int:
    """The person's pick in the GUI: a "preset" slider and a "start" button, or key 1-n."""
    return int(link.wait_choice(n, timeout_s))


class GuiMenu:
    """The library's menu in the GUI (slider + start button, or key 1-6); no per-step input."""

    name = "gui-menu"

    def start(self, kind: InputKind, cid: Any) -> None:
        self.link = _link(cid, "the menu")

    def choose(self, options: Sequence[Any]) -> int:
        return gui_menu_choice(self.link, len(options))

    def read(self, t: float) -> None:
        return None


def gui_source(kind: InputKind, device: str = "auto") -> InputSource:
    """The person's own input for ``kind``: sliders, a gamepad or keys, or the menu."""
    if kind is InputKind.SLIDERS:
        return GuiSliders()
    if kind is InputKind.JOYSTICK:
        if device == "gamepad" or (device == "auto" and Gamepad.available()):
            return Gamepad()
        return Keyboard()
    if kind is InputKind.MENU:
        return GuiMenu()
    return ScriptedSource(lambda t: None, name="none")


__all__ = [
    "GuiMenu",
    "GuiSliders",
    "Gamepad",
    "InputSource",
    "Keyboard",
    "ScriptFile",
    "ScriptedSource",
    "gui_menu_choice",
    "gui_source",
    "wait_for_start",
]
