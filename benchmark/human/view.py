"""What the person sees in the PyBullet GUI (:class:`GuiView`), and where the GUI's input
comes from (:class:`GuiLink`).

The physics of a live session runs in the env's own DIRECT client, as every other episode's
does. The GUI is a **mirror** in a process of its own: a second world (the same table, paper,
arm and brush) that shows the arm where the env's arm stands and draws nothing else of the
physics. A PyBullet call to a GUI client waits on the GUI's render loop (on this project's
test machine, 10-80 ms a call under Xvfb's software OpenGL), so an env stepped in the GUI
cannot keep a 50 ms control period; the mirror's process takes the waiting, and the session
only hands it messages (the arm's joints every step, the painting as a PNG a few times a
second, the status lines when they change) and reads back what the person did (the
sliders' values, the keys, the menu's pick). See docs/human_in_the_loop.md, "Real time".

In the window:

* the sliders and buttons of the person's input in PyBullet's panel, on the right (drawn
  only with PyBullet's GUI panel on, which also shows its example browser on the left);
* the camera on the operator's side of the table, behind the robot, so the shape reads as
  its template image does (the heart's point toward the robot, at the bottom);
* the painting laid so far, twice: on the paper under the brush and, upright and never under
  the arm, as an inset beside the paper (one texture on both, refreshed a few times a second);
* the status lines at the top left of the scene (what to do, the style asked for, the style
  painted, the session clock and its real-time factor; a warning in red when the session
  falls behind real time), placed in screen space so they are never cut off;
* for the library, the preset board (one example painting per preset) where the inset is,
  until a preset is chosen.

:class:`GuiView` is a gymnasium wrapper: the one rollout steps it like any env; it passes
every step through unchanged and only sends the mirror what to draw. The session's pacing
and timing are not the view's (:class:`acord_bench.human.session.RealTime`). The mirror, in
the GUI's process, is :mod:`acord_bench.human.gui_mirror`; its screenshots are
:mod:`acord_bench.human.gui_capture` (their names importable from here too).
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from acord_bench.errors import AcordBenchError
from acord_bench.human.gui_capture import grab_window, render_camera, window_box
from acord_bench.human.gui_mirror import (
    INK_RGB,
    Hud,
    MirrorScene,
    MirrorSpec,
    gui_camera,
    textured_quad,
)
from acord_bench.outputs import write_atomic
from acord_bench.scenarios.render import painting_image

if TYPE_CHECKING:
    from acord_bench.scenarios.env import PaintingEnv

#: The painting's texture is the canvas downsampled by this factor (0.5 mm -> 1 mm pixels).
TEXTURE_STRIDE = 2
#: The painting texture is refreshed every this many control steps (5 Hz at 20 Hz control).
REFRESH_STEPS = 4
#: The status lines' rows.
HEADING, ASKED, PAINTED, CLOCK, WARNING = range(5)
#: The status lines' warning colour (the ordinary one is :data:`INK_RGB`).
WARN_RGB = (0.85, 0.0, 0.0)
#: How long the GUI process may take to open its window (it imports acord-bench first).
START_TIMEOUT_S = 120.0

StatusFn = Callable[[float, Mapping[str, Any]], Sequence[str]]


class GuiLink:
    """The session's end of the GUI's process: what to draw goes out as messages (never
    waiting on the GUI), what the person did comes back (:meth:`values`, :meth:`key_events`,
    :meth:`wait_choice`)."""

    def __init__(self, spec: MirrorSpec, folder: Path) -> None:
        from multiprocessing.connection import Connection

        # A process of its own, started afresh (not forked, and not through multiprocessing's
        # spawn, which would run the caller's main module again): python -m this module.
        down_r, down_w = os.pipe()
        up_r, up_w = os.pipe()
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "acord_bench.human.gui_mirror", str(down_r), str(up_w)],
            pass_fds=(down_r, up_w),
            stdin=subprocess.DEVNULL,
            stdout=sys.stderr.fileno() if _has_fileno(sys.stderr) else subprocess.DEVNULL,
        )
        os.close(down_r)
        os.close(up_w)
        self._out = Connection(down_w, readable=False)
        self._in = Connection(up_r, writable=False)
        self.folder = folder
        self._values: list[float] | None = None
        self.values_at = math.nan
        self._events: list[dict[int, int]] = []
        self._chosen: int | None = None
        self._started = False
        self._shots: dict[str, bool] = {}
        self.closed = False
        self.heading = ""  # the view's heading line (GuiView sets it)
        self._out.send((spec, str(folder)))
        if not self._in.poll(START_TIMEOUT_S):
            self.close()
            raise AcordBenchError(
                f"the PyBullet GUI did not open within {START_TIMEOUT_S:.0f} "
                "s (check the display, or run under xvfb-run)"
            )
        try:
            msg = self._in.recv()
        except EOFError:
            msg = ("error", "its process ended")
        if msg[0] != "ready":
            self.close()
            raise AcordBenchError(f"the PyBullet GUI could not open: {msg[1]}")

    def send(self, *msg: Any) -> None:
        if self.closed:
            return
        try:
            self._out.send(msg)
        except (BrokenPipeError, OSError):
            self._gone()

    def _gone(self) -> None:
        self.closed = True
        raise AcordBenchError(
            "the PyBullet GUI window was closed: the session stops (nothing of it is recorded)"
        )

    def poll(self) -> None:
        """Take in what the GUI sent (the person's input)."""
        if self.closed:
            return
        try:
            while self._in.poll():
                msg = self._in.recv()
                kind = msg[0]
                if kind == "values":
                    self._values, self.values_at = list(msg[1]), float(msg[2])
                elif kind == "keys":
                    self._events.append(msg[1])
                elif kind == "chosen":
                    self._chosen = int(msg[1])
                elif kind == "started":
                    self._started = True
                elif kind == "shot":
                    self._shots[msg[1]] = bool(msg[2])
                elif kind == "closed":
                    self._gone()
        except (EOFError, OSError):
            self._gone()

    # -- the person's input ----------------------------------------------------------------
    def sliders(self, labels: Sequence[str], lo: float, hi: float, start: float) -> None:
        self._values = [float(start)] * len(labels)
        self.send("sliders", list(labels), float(lo), float(hi), float(start))

    def values(self) -> list[float] | None:
        """The sliders' latest values."""
        self.poll()
        return None if self._values is None else list(self._values)

    def key_events(self) -> list[dict[int, int]]:
        """The keyboard events since the last call (PyBullet's key -> state dicts)."""
        self.poll()
        events, self._events = self._events, []
        return events

    def wait_choice(self, n: int, timeout_s: float) -> int:
        """Offer the menu's preset slider, start button and keys 1-n; the person's pick."""
        self._chosen = None
        self.send("menu", int(n))
        until = time.monotonic() + timeout_s
        while time.monotonic() < until:
            self.poll()
            if self._chosen is not None:
                return self._chosen
            time.sleep(0.02)
        raise AcordBenchError("no preset chosen in time")

    def wait_start(self, prompt: str, then: str, timeout_s: float = 600.0) -> None:
        """Offer the panel's "start painting" button (or Enter, or the space bar) with
        ``prompt`` on the heading line, and wait for it: the person sets their controls
        first, the clock runs from the press; then ``then`` on the heading line."""
        self._started = False
        self.send("start")
        self.send("text", HEADING, prompt, tuple(INK_RGB))
        until = time.monotonic() + timeout_s
        while not self._started:
            if time.monotonic() > until:
                raise AcordBenchError(
                    f"'start painting' was not pressed in {timeout_s:.0f} s: the session stops "
                    "(nothing of it is recorded)"
                )
            time.sleep(0.02)
            self.poll()
        self.send("text", HEADING, then, tuple(INK_RGB))

    def screenshot(self, path: Path, timeout_s: float = 30.0) -> Path | None:
        """The window as the person sees it (see :meth:`GuiView.screenshot`)."""
        key = str(path)
        self.send("shot", key)
        until = time.monotonic() + timeout_s
        while time.monotonic() < until and key not in self._shots:
            self.poll()
            time.sleep(0.02)
        return path if key in self._shots else None

    def close(self) -> None:
        if not self.closed:
            with contextlib.suppress(BrokenPipeError, OSError):
                self._out.send(("close",))
        self.closed = True
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._proc.terminate()
            self._proc.wait(timeout=5)
        self._out.close()
        self._in.close()


class GuiView(gym.Wrapper):
    """The PyBullet GUI of a live session (see the module's docstring).

    ``status(t, info)`` gives the status lines below the ``heading`` line (the style asked
    for and painted); :meth:`warn` shows a warning line in red and :meth:`clock` the session
    clock (the session's real-time pacing calls both). :attr:`cid` is the :class:`GuiLink`
    the input sources read.
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        status: StatusFn | None = None,
        heading: str = "",
        refresh_steps: int = REFRESH_STEPS,
    ) -> None:
        super().__init__(env)
        from acord_bench.scenarios.env import PaintingEnv

        painting = env.unwrapped
        if not isinstance(painting, PaintingEnv):
            raise TypeError(f"GuiView mirrors a PaintingEnv, got {type(painting).__name__}")
        #: the painting env under the wrappers: its arm, canvas and template are drawn
        self.painting: PaintingEnv = painting
        sim = painting.world
        self.status, self.heading = status, heading
        self.refresh_steps = max(1, int(refresh_steps))
        self._dir = Path(tempfile.mkdtemp(prefix="acord-play-"))
        try:
            self.link = GuiLink(
                MirrorSpec(sim.paper_center, sim.paper_size, sim.brush, sim.home_joints), self._dir
            )
        except BaseException:
            shutil.rmtree(self._dir, ignore_errors=True)
            raise
        self.cid = self.link
        self.link.heading = heading  # the line a source's start prompt gives way to
        self._steps = 0
        self._frame = 0
        self._menu = False

    def camera(self) -> tuple[float, float, float, list[float]]:
        return gui_camera(self.painting.world.paper_center)

    # -- what is drawn ------------------------------------------------------------------
    def _send_painting(self) -> None:
        from PIL import Image

        base = self.painting
        s = TEXTURE_STRIDE
        img = painting_image(base.canvas.paint[::s, ::s], base.template[::s, ::s])
        self._frame += 1
        path = self._dir / f"paint{self._frame % 3}.png"  # the GUI reads one, we write one
        picture = Image.fromarray(np.ascontiguousarray(img))
        write_atomic(path, functools.partial(picture.save, format="PNG"))  # never read half
        self.link.send("paint", str(path))

    def _send_arm(self) -> None:
        q = self.painting.world.joint_positions()
        self.link.send("arm", [float(v) for v in q])

    def show(self, row: int, text: str, rgb: Sequence[float] = INK_RGB) -> None:
        self.link.send("text", row, text, tuple(rgb))

    def warn(self, text: str) -> None:
        """A warning line in red (empty: none)."""
        self.show(WARNING, text, WARN_RGB)

    def clock(self, text: str) -> None:
        """The session clock's line (time and real-time factor)."""
        self.show(CLOCK, text)

    def show_menu(self, options: Sequence[Any], board_png: Path, instructions: str) -> None:
        """The preset board (example paintings) beside the paper and the presets listed in
        the status lines, two to a line, and how to choose, until the first step."""
        self._menu = True
        self.link.send("board", str(board_png))
        self.show(HEADING, instructions)
        names = [
            f"{i + 1} {getattr(o, 'name', o)}"
            + (f" ({o.press_mm:.0f} mm, {o.pitch_deg:.0f} deg)" if hasattr(o, "press_mm") else "")
            for i, o in enumerate(options)
        ]
        rows = ["     ".join(names[i : i + 2]) for i in range(0, len(names), 2)]
        for row, text in zip((ASKED, PAINTED, CLOCK, WARNING), rows + [""] * 4):
            self.show(row, text)

    def _status(self, t: float, info: Mapping[str, Any]) -> None:
        lines = list(self.status(t, info))[-2:] if self.status is not None else []
        lines = [""] * (2 - len(lines)) + lines  # one line: the style painted only
        self.show(ASKED, lines[0])
        self.show(PAINTED, lines[1])

    # -- the env ------------------------------------------------------------------------
    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._steps = 0
        self._send_arm()
        self._send_painting()
        self.show(HEADING, self.heading)
        self._status(0.0, info)
        return obs, info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._steps == 0 and self._menu:
            self._menu = False
            self.link.send("menu_done")
            self.show(HEADING, self.heading)
            for row in (ASKED, PAINTED, CLOCK, WARNING):
                self.show(row, "")
        self._steps += 1
        self._send_arm()
        phase = self._steps % self.refresh_steps
        ended = terminated or truncated
        if phase == 0 or ended:
            self._send_painting()
        if phase == self.refresh_steps // 2 or ended or self.refresh_steps == 1:
            self._status(self._steps * self.painting.control_dt, info)
        self.link.poll()  # a closed window stops the session here
        return obs, reward, terminated, truncated, info

    def screenshot(self, path: str | Path) -> Path:
        """The window as the person sees it, controls and text included: a grab of the real
        display (X11, through Pillow's ImageGrab; the window found with xdotool when it is
        installed, else the screen's top left corner, where a window without a window
        manager sits). Where the display cannot be grabbed (Wayland, macOS), PyBullet's
        render of the GUI camera instead (the scene only)."""
        path = Path(path)
        if self.link.screenshot(path) is None:
            raise AcordBenchError("the PyBullet GUI did not save its screenshot")
        return path

    def close(self) -> None:
        self.link.close()
        shutil.rmtree(self._dir, ignore_errors=True)
        super().close()


def _has_fileno(stream: Any) -> bool:
    try:
        stream.fileno()
    except (AttributeError, OSError, ValueError):
        return False
    return True


def clock_line(t: float, factor: float | None) -> str:
    """The session clock's status line."""
    rate = "" if factor is None or not math.isfinite(factor) else f"   real time {factor:.2f}x"
    return f"t = {t:4.1f} s{rate}"


__all__ = [
    "GuiLink",
    "GuiView",
    "Hud",
    "MirrorScene",
    "MirrorSpec",
    "clock_line",
    "grab_window",
    "gui_camera",
    "render_camera",
    "textured_quad",
    "window_box",
]
