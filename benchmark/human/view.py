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
and timing are not the view's (:class:`acord_bench.human.session.RealTime`).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as p

from acord_bench.errors import AcordBenchError
from acord_bench.scenarios.render import painting_image, save_png
from acord_bench.scenarios.world_build import GUI_CAMERA, GUI_WINDOW, PAPER_TOP

#: The painting's texture is the canvas downsampled by this factor (0.5 mm -> 1 mm pixels).
TEXTURE_STRIDE = 2
#: The painting texture is refreshed every this many control steps (5 Hz at 20 Hz control).
REFRESH_STEPS = 4
#: The inset's centre from the paper's, in world y (m): beside the paper, on the screen's
#: left, where the arm never reaches over it.
INSET_OFFSET = 0.305
#: The inset's side (m).
INSET_SIZE = 0.28
#: The preset board's width (m; along y, its height follows the image's aspect) and its
#: right edge's offset from the paper's centre (in y): left of the paper, over the inset.
BOARD_WIDTH = 0.45
BOARD_RIGHT = 0.145
#: The mirror's table and paper are raised this much (m) above the physics' z = 0, so the
#: GUI's grid and its red x-axis line (drawn at z = 0, the table top's height) stay under
#: the table instead of showing through as a second red line across the paper.
LIFT = 0.002
#: The status lines: the first one's left end and baseline in pixels from the window's top
#: left corner, the line spacing (px) and PyBullet's text size.
HUD_ORIGIN = (262, 56)
HUD_LINE_PX = 30
HUD_TEXT_SIZE = 1.6
#: The status lines' rows.
HEADING, ASKED, PAINTED, CLOCK, WARNING = range(5)
#: The status lines' colours: ordinary and warning.
INK_RGB = (0.05, 0.05, 0.05)
WARN_RGB = (0.85, 0.0, 0.0)
#: The GUI window's title (PyBullet's), for finding it on the display.
WINDOW_TITLE = "Bullet Physics ExampleBrowser"
#: How long the GUI process may take to open its window (it imports acord-bench first).
START_TIMEOUT_S = 120.0

StatusFn = Callable[[float, Mapping[str, Any]], Sequence[str]]


# ---- in the GUI's process ---------------------------------------------------------------------


def textured_quad(
    cid: int, center: tuple[float, float, float], size: tuple[float, float], texture: int
) -> int:
    """A thin quad facing up at ``center``, ``size`` (along x, along y) with ``texture`` on it,
    laid in the canvas's raster layout (row 0 at x_max, column 0 at y_max) so an image of
    the canvas lies on it the way it was painted and reads upright from the operator's side.
    Returns the body id."""
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    corners = [((hx, hy), (0, 0)), ((hx, -hy), (1, 0)), ((-hx, -hy), (1, 1)), ((-hx, hy), (0, 1))]
    vertices = [[x, y, 0.0] for (x, y), _ in corners]
    uvs = [[u, 1.0 - v] for _, (u, v) in corners]
    indices = [0, 2, 1, 0, 3, 2]
    visual = p.createVisualShape(
        p.GEOM_MESH,
        vertices=vertices,
        indices=indices,
        uvs=uvs,
        normals=[[0, 0, 1]] * 4,
        physicsClientId=cid,
    )
    body = p.createMultiBody(
        baseMass=0, baseVisualShapeIndex=visual, basePosition=list(center), physicsClientId=cid
    )
    p.changeVisualShape(
        body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=cid
    )
    return body


class Hud:
    """Lines of text at fixed places on the screen (the scene's top left).

    PyBullet's debug text lives in the world; each line is anchored on the ray through its
    pixel, a little in front of the camera, so it stays where it is put whatever the scene
    and is never cut off by the window's edge. A line is redrawn only when its text or colour
    changes (each redraw is a round trip to the GUI's render loop)."""

    def __init__(
        self,
        cid: int,
        camera: tuple[float, float, float, Sequence[float]],
        *,
        origin: tuple[int, int] = HUD_ORIGIN,
        line_px: int = HUD_LINE_PX,
        size: float = HUD_TEXT_SIZE,
    ) -> None:
        self.cid, self.origin, self.line_px, self.size = cid, origin, line_px, size
        self._items: dict[int, int] = {}
        self._shown: dict[int, tuple[str, tuple[float, ...]]] = {}
        # The view matrix is computed (the GUI reports its camera only once it has drawn
        # with it); the projection is PyBullet's GUI frustum for the window's aspect.
        self.width, self.height = GUI_WINDOW
        dist, yaw, pitch, target = camera
        view = np.asarray(
            p.computeViewMatrixFromYawPitchRoll(
                list(target), dist, yaw, pitch, 0.0, 2, physicsClientId=cid
            ),
            dtype=float,
        ).reshape(4, 4, order="F")
        proj = np.array(
            [
                [self.height / self.width, 0, 0, 0],
                [0, 1, 0, 0],
                [0, 0, -1.00002, -0.0200002],
                [0, 0, -1, 0],
            ]
        )
        self._unproject = np.linalg.inv(proj @ view)
        self._eye = np.linalg.inv(view)[:3, 3]

    def point(self, px: float, py: float, depth: float = 0.25) -> list[float]:
        """The world point ``depth`` metres from the eye on the ray through pixel (px, py)."""
        ndc_x, ndc_y = 2.0 * px / self.width - 1.0, 1.0 - 2.0 * py / self.height
        far = self._unproject @ np.array([ndc_x, ndc_y, 1.0, 1.0])
        ray = far[:3] / far[3] - self._eye
        return (self._eye + depth * ray / np.linalg.norm(ray)).tolist()

    def show(self, row: int, text: str, rgb: Sequence[float] = INK_RGB) -> None:
        key = (text, tuple(rgb))
        if self._shown.get(row) == key:
            return
        self._shown[row] = key
        old = self._items.pop(row, None)
        if not text:
            if old is not None:
                p.removeUserDebugItem(old, physicsClientId=self.cid)
            return
        x, y = self.origin[0], self.origin[1] + row * self.line_px
        kwargs: dict[str, Any] = {
            "textColorRGB": list(rgb),
            "textSize": self.size,
            "physicsClientId": self.cid,
        }
        if old is not None:
            kwargs["replaceItemUniqueId"] = old
        self._items[row] = p.addUserDebugText(text, self.point(x, y), **kwargs)


@dataclass(frozen=True)
class MirrorSpec:
    """What the GUI's process builds: the env's world geometry."""

    paper_center: tuple[float, float]
    paper_size: tuple[float, float]
    brush: Any
    home_joints: tuple[float, ...]


def gui_camera(paper_center: Sequence[float]) -> tuple[float, float, float, list[float]]:
    """The GUI camera (distance, yaw, pitch in degrees, target), framing paper and inset."""
    cx, cy = paper_center
    distance, yaw, pitch = GUI_CAMERA
    return distance, yaw, pitch, [cx + 0.01, cy + 0.5 * INSET_OFFSET, 0.0]


class MirrorScene:
    """The GUI's scene, in the GUI's process: the mirror world and what is drawn over it."""

    def __init__(self, spec: MirrorSpec, folder: Path) -> None:
        from acord_bench.scenarios.world import PaintingWorld

        self.world = PaintingWorld(
            gui=True,
            paper_center=spec.paper_center,
            paper_size=spec.paper_size,
            brush=spec.brush,
            home_joints=spec.home_joints,
        )
        cid = self.cid = self.world.client
        self.folder = folder
        for body in (self.world.table, self.world.paper):
            pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
            p.resetBasePositionAndOrientation(
                body, [pos[0], pos[1], pos[2] + LIFT], orn, physicsClientId=cid
            )
        self.camera = gui_camera(spec.paper_center)
        dist, yaw, pitch, target = self.camera
        p.resetDebugVisualizerCamera(dist, yaw, pitch, target, physicsClientId=cid)
        self.hud = Hud(cid, self.camera)
        self.texture: int | None = None
        self.inset: int | None = None
        self.board: int | None = None
        self.caption: int | None = None

    def arm(self, q: Sequence[float]) -> None:
        p.resetJointStatesMultiDof(
            self.world.robot, list(range(7)), [[float(v)] for v in q], physicsClientId=self.cid
        )

    def paint(self, png: str) -> None:
        """The painting (a PNG of the canvas, TEXTURE_STRIDE-downsampled) on paper and inset."""
        cid = self.cid
        if self.texture is None:
            self.texture = int(p.loadTexture(png, physicsClientId=cid))
            cx, cy = self.world.paper_center
            # above the paper (the image has the red template line in it)
            textured_quad(
                cid, (cx, cy, PAPER_TOP + LIFT + 0.0006), self.world.paper_size, self.texture
            )
            if self.board is None:
                self._inset()
            return
        from PIL import Image

        with Image.open(png) as im:
            rgb = im.convert("RGB")
            p.changeTexture(self.texture, rgb.tobytes(), rgb.width, rgb.height, physicsClientId=cid)

    def _inset(self) -> None:
        if self.inset is None and self.texture is not None and self.board is None:
            cx, cy = self.world.paper_center
            self.inset = textured_quad(
                self.cid,
                (cx, cy + INSET_OFFSET, LIFT + 0.001),
                (INSET_SIZE, INSET_SIZE),
                self.texture,
            )
            if self.caption is None:
                # its left end above the inset's top left corner
                self.caption = p.addUserDebugText(
                    "your painting, seen from above",
                    [cx + 0.5 * INSET_SIZE + 0.012, cy + INSET_OFFSET + 0.5 * INSET_SIZE, 0.01],
                    textColorRGB=list(INK_RGB),
                    textSize=1.2,
                    physicsClientId=self.cid,
                )

    def menu(self, board_png: str) -> None:
        """The preset board, left of the paper (over the inset, which waits for the run)."""
        from PIL import Image

        with Image.open(board_png) as im:
            w, h = im.size
        tex = int(p.loadTexture(board_png, physicsClientId=self.cid))
        cx, cy = self.world.paper_center
        if self.inset is not None:
            p.removeBody(self.inset, physicsClientId=self.cid)
            self.inset = None
        if self.caption is not None:
            p.removeUserDebugItem(self.caption, physicsClientId=self.cid)
            self.caption = None
        self.board = textured_quad(
            self.cid,
            (cx, cy + BOARD_RIGHT + 0.5 * BOARD_WIDTH, LIFT + 0.001),
            (BOARD_WIDTH * h / w, BOARD_WIDTH),
            tex,
        )

    def menu_done(self) -> None:
        if self.board is not None:
            p.removeBody(self.board, physicsClientId=self.cid)
            self.board = None
        self._inset()

    def close(self) -> None:
        self.world.close()


def gui_process(inbox: Any, outbox: Any) -> None:
    """The GUI's process: build the mirror (the first message is its :class:`MirrorSpec`),
    then apply the session's messages and report the person's input until told to close,
    the session is gone or the window is closed."""
    # The session's process keeps the control rate; where the two compete for a CPU, the
    # picture may lag, the session may not.
    with contextlib.suppress(OSError, AttributeError):
        os.nice(5)
    try:
        spec, folder = inbox.recv()
        scene = MirrorScene(spec, Path(folder))
    except Exception as exc:  # noqa: BLE001 - the parent says it, with the reason
        outbox.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    cid = scene.cid
    outbox.send(("ready",))
    sliders: list[int] = []
    last_values: list[float] | None = None
    menu: tuple[int, int, float, dict[int, int]] | None = None  # slider, button, presses, keys
    try:
        while True:
            got = False
            arm = paint = shot = None
            texts: dict[int, tuple[str, Sequence[float]]] = {}
            while inbox.poll():
                got = True
                msg = inbox.recv()
                kind = msg[0]
                if kind == "close":
                    return
                if kind == "arm":
                    arm = msg[1]
                elif kind == "paint":
                    paint = msg[1]
                elif kind == "text":
                    texts[msg[1]] = (msg[2], msg[3])
                elif kind == "sliders":
                    labels, lo, hi, start = msg[1:]
                    sliders = [
                        p.addUserDebugParameter(label, lo, hi, start, physicsClientId=cid)
                        for label in labels
                    ]
                elif kind == "board":
                    scene.menu(msg[1])
                elif kind == "menu":
                    n = int(msg[1])
                    slider = p.addUserDebugParameter(
                        f" preset (1-{n})", 1, n, 1, physicsClientId=cid
                    )
                    button = p.addUserDebugParameter(" start", 1, 0, 0, physicsClientId=cid)
                    presses = p.readUserDebugParameter(button, physicsClientId=cid)
                    menu = (slider, button, presses, {ord(str(k + 1)): k for k in range(min(n, 9))})
                elif kind == "menu_done":
                    if menu is not None:
                        p.removeAllUserParameters(physicsClientId=cid)
                        menu = None
                    scene.menu_done()
                elif kind == "shot":
                    shot = msg[1]
            if arm is not None:
                scene.arm(arm)
            if paint is not None:
                scene.paint(paint)
            for row, (text, rgb) in sorted(texts.items()):
                scene.hud.show(row, text, rgb)
            if shot is not None:
                time.sleep(0.3)  # a frame or two drawn with everything above
                grabbed = grab_window(cid)
                if grabbed is None:
                    render_camera(cid, scene.camera, shot)
                else:
                    save_png(grabbed, shot)
                outbox.send(("shot", shot, grabbed is not None))
            if not p.isConnected(physicsClientId=cid):
                outbox.send(("closed",))
                return
            events = p.getKeyboardEvents(physicsClientId=cid)
            if events:
                outbox.send(("keys", {int(k): int(v) for k, v in events.items()}))
            if sliders:
                values = [float(p.readUserDebugParameter(i, physicsClientId=cid)) for i in sliders]
                if values != last_values:
                    last_values = values
                    outbox.send(("values", values, time.monotonic()))
            if menu is not None:
                slider, button, presses, keys = menu
                pick = next(
                    (keys[k] for k, v in events.items() if k in keys and v & p.KEY_WAS_TRIGGERED),
                    None,
                )
                if pick is None and p.readUserDebugParameter(button, physicsClientId=cid) > presses:
                    pick = int(round(p.readUserDebugParameter(slider, physicsClientId=cid))) - 1
                if pick is not None:
                    outbox.send(("chosen", pick))
                    menu = (slider, button, math.inf, {})
            if not got:
                time.sleep(0.01)
    except (EOFError, BrokenPipeError, OSError):
        return  # the session is gone
    finally:
        scene.close()


# ---- in the session's process -----------------------------------------------------------------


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
            [sys.executable, "-m", "acord_bench.human.view", str(down_r), str(up_w)],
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
        self._shots: dict[str, bool] = {}
        self.closed = False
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
        sim = env.unwrapped.world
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
        self._steps = 0
        self._frame = 0
        self._menu = False

    def camera(self) -> tuple[float, float, float, list[float]]:
        return gui_camera(self.env.unwrapped.world.paper_center)

    # -- what is drawn ------------------------------------------------------------------
    def _send_painting(self) -> None:
        base = self.env.unwrapped
        s = TEXTURE_STRIDE
        img = painting_image(base.canvas.paint[::s, ::s], base.template[::s, ::s])
        self._frame += 1
        path = self._dir / f"paint{self._frame % 3}.png"  # the GUI reads one, we write one
        tmp = self._dir / "paint.tmp.png"
        save_png(np.ascontiguousarray(img), tmp)
        os.replace(tmp, path)
        self.link.send("paint", str(path))

    def _send_arm(self) -> None:
        q = self.env.unwrapped.world.joint_positions()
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
            self._status(self._steps * self.env.unwrapped.control_dt, info)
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


def window_box(cid: int) -> tuple[int, int, int, int]:
    """The GUI window's (left, top, width, height) on the display: found with xdotool when
    it is installed, else the screen's top left corner (a window without a manager)."""
    width, height = GUI_WINDOW
    if shutil.which("xdotool"):
        try:
            found = subprocess.run(
                ["xdotool", "search", "--name", WINDOW_TITLE, "getwindowgeometry", "--shell", "%@"],
                capture_output=True,
                text=True,
                timeout=10,
            )
        except (OSError, subprocess.SubprocessError):
            found = None
        if found is not None and found.returncode == 0:
            values = dict(line.split("=", 1) for line in found.stdout.split() if "=" in line)
            try:
                return (
                    int(values["X"]),
                    int(values["Y"]),
                    int(values["WIDTH"]),
                    int(values["HEIGHT"]),
                )
            except (KeyError, ValueError):
                pass
    return 0, 0, width, height


def grab_window(cid: int) -> np.ndarray | None:
    """The GUI window's pixels from the X display (None where it cannot be grabbed)."""
    display = os.environ.get("DISPLAY")
    if not display:
        return None
    from PIL import ImageGrab

    try:
        screen = ImageGrab.grab(xdisplay=display)
    except OSError:
        return None
    left, top, width, height = window_box(cid)
    box = (
        max(left, 0),
        max(top, 0),
        min(left + width, screen.width),
        min(top + height, screen.height),
    )
    if box[2] - box[0] < 16 or box[3] - box[1] < 16:
        return None
    return np.ascontiguousarray(np.asarray(screen.convert("RGB").crop(box)))


def render_camera(
    cid: int,
    camera: tuple[float, float, float, list[float]],
    path: str | Path,
    *,
    width: int = 960,
    height: int = 720,
) -> Path:
    """``camera`` (distance, yaw, pitch, target) rendered offscreen to a PNG."""
    dist, yaw, pitch, target = camera
    view = p.computeViewMatrixFromYawPitchRoll(
        target, dist, yaw, pitch, 0.0, 2, physicsClientId=cid
    )
    proj = p.computeProjectionMatrixFOV(60.0, width / height, 0.01, 10.0, physicsClientId=cid)
    _, _, rgba, _, _ = p.getCameraImage(
        width,
        height,
        viewMatrix=view,
        projectionMatrix=proj,
        renderer=p.ER_BULLET_HARDWARE_OPENGL,
        physicsClientId=cid,
    )
    img = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]
    return save_png(np.ascontiguousarray(img), path)


def _has_fileno(stream: Any) -> bool:
    try:
        stream.fileno()
    except (AttributeError, OSError, ValueError):
        return False
    return True


def _child_main(argv: Sequence[str]) -> None:
    """``python -m acord_bench.human.view IN_FD OUT_FD``: the GUI's process."""
    from multiprocessing.connection import Connection

    inbox = Connection(int(argv[1]), writable=False)
    outbox = Connection(int(argv[2]), readable=False)
    gui_process(inbox, outbox)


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


if __name__ == "__main__":
    _child_main(sys.argv)
