"""The PyBullet GUI's process: a **mirror** of a live session's world (the same table,
paper, arm and brush) that shows the arm where the env's arm stands, the painting laid so far
(on the paper and as an inset beside it), the status lines and, for the library, the preset
board; it draws nothing else of the physics. The session's process
(:class:`acord_bench.human.view.GuiLink`) starts it as ``python -m
acord_bench.human.gui_mirror IN_FD OUT_FD``, sends it what to draw and reads back what the
person did (:func:`gui_process`). See :mod:`acord_bench.human.view` and
docs/human_in_the_loop.md, "Real time".
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p

from acord_bench.human.gui_capture import grab_window, render_camera
from acord_bench.scenarios.render import save_png
from acord_bench.scenarios.world_build import GUI_CAMERA, GUI_WINDOW, PAPER_TOP

#: The keys that press the panel's "start painting" (Enter, the space bar).
START_KEYS = frozenset((p.B3G_RETURN, ord(" ")))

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
#: The status lines' ordinary colour (a warning's is the view's).
INK_RGB = (0.05, 0.05, 0.05)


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
    starting: tuple[int, float] | None = None  # the start button, its presses when offered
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
                elif kind == "start":
                    button = p.addUserDebugParameter(
                        " start painting", 1, 0, 0, physicsClientId=cid
                    )
                    starting = (button, p.readUserDebugParameter(button, physicsClientId=cid))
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
            if starting is not None:
                button, presses = starting
                if any(k in START_KEYS and v & p.KEY_WAS_TRIGGERED for k, v in events.items()) or (
                    p.readUserDebugParameter(button, physicsClientId=cid) > presses
                ):
                    outbox.send(("started",))
                    starting = None
            if not got:
                time.sleep(0.01)
    except (EOFError, BrokenPipeError, OSError):
        return  # the session is gone
    finally:
        scene.close()


def _child_main(argv: Sequence[str]) -> None:
    """``python -m acord_bench.human.gui_mirror IN_FD OUT_FD``: the GUI's process."""
    from multiprocessing.connection import Connection

    inbox = Connection(int(argv[1]), writable=False)
    outbox = Connection(int(argv[2]), readable=False)
    gui_process(inbox, outbox)


__all__ = ["Hud", "MirrorScene", "MirrorSpec", "gui_camera", "gui_process", "textured_quad"]


if __name__ == "__main__":
    _child_main(sys.argv)
