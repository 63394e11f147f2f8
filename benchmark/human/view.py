"""What the person sees in the PyBullet GUI: the painting laid down as it happens (a texture
on a quad just above the paper, refreshed a few times a second), the style asked for and
the style painted (debug text), and the preset menu's example paintings (a board beside the
paper). Also the episode's real-time pacing and a screenshot.

:class:`LiveView` is a gymnasium wrapper: the one rollout steps it like any env; it passes
every step through unchanged and only draws and waits.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as p

from acord_bench.scenarios.render import painting_image, save_png
from acord_bench.scenarios.world_build import PAPER_TOP

#: The overlay's texture is the canvas downsampled by this factor (0.5 mm -> 1 mm pixels).
TEXTURE_STRIDE = 2
#: The painting texture is refreshed every this many control steps.
REFRESH_STEPS = 4


def textured_quad(cid: int, center: tuple[float, float, float], size: tuple[float, float],
                  texture_png: str | Path, *, canvas_axes: bool = True) -> tuple[int, int]:
    """A thin quad facing up at ``center`` with ``texture_png`` on it; returns (body, texture).

    With ``canvas_axes`` the image's rows run along -x and its columns along -y (the
    canvas's raster layout: row 0 at x_max, column 0 at y_max), so a painting image lies
    on the paper the way it was painted.
    """
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    # corners: (x, y) and the image (u, v) there; v = 0 is the image's top row.
    if canvas_axes:
        corners = [((hx, hy), (0, 0)), ((hx, -hy), (1, 0)), ((-hx, -hy), (1, 1)),
                   ((-hx, hy), (0, 1))]
    else:  # a board seen from the robot's far side: rows along -x... image upright to a viewer
        corners = [((-hx, hy), (0, 0)), ((-hx, -hy), (1, 0)), ((hx, -hy), (1, 1)),
                   ((hx, hy), (0, 1))]
    vertices = [[x, y, 0.0] for (x, y), _ in corners]
    uvs = [[u, 1.0 - v] for _, (u, v) in corners]
    indices = [0, 2, 1, 0, 3, 2]
    visual = p.createVisualShape(p.GEOM_MESH, vertices=vertices, indices=indices, uvs=uvs,
                                 normals=[[0, 0, 1]] * 4, physicsClientId=cid)
    body = p.createMultiBody(baseMass=0, baseVisualShapeIndex=visual,
                             basePosition=list(center), physicsClientId=cid)
    tex = p.loadTexture(str(texture_png), physicsClientId=cid)
    p.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1],
                        physicsClientId=cid)
    return body, tex


class LiveView(gym.Wrapper):
    """Draw the painting as it is laid down, show the style, and pace the episode in real time.

    ``speed``: 1 runs at the control rate (0.05 s a step), 2 twice as fast, ``math.inf`` as
    fast as the machine goes (anything else is refused: NaN or a negative would silently mean
    "unpaced"). ``status(t, info)`` may return a line of text shown above the paper.
    """

    def __init__(self, env: gym.Env, *, speed: float = 1.0, status: Any = None,
                 refresh_steps: int = REFRESH_STEPS) -> None:
        from acord_bench.human.session import check_speed

        super().__init__(env)
        self.speed = check_speed(speed)
        self.status = status
        self.refresh_steps = max(1, int(refresh_steps))
        base = env.unwrapped
        self.cid = base.world.client
        self._dir = Path(tempfile.mkdtemp(prefix="acord-play-"))
        self._frame = 0
        self._overlay: int | None = None
        self._text: int | None = None
        self._t0 = 0.0
        self._steps = 0
        self._textures: list[int] = []

    # -- drawing ------------------------------------------------------------------------
    def _painting_png(self) -> Path:
        base = self.env.unwrapped
        img = painting_image(base.canvas.paint, base.template)
        img = img[::TEXTURE_STRIDE, ::TEXTURE_STRIDE]
        self._frame += 1
        # a new name each time: PyBullet keeps a texture per file name
        path = self._dir / f"paint{self._frame}.png"
        save_png(np.ascontiguousarray(img), path)
        if self._frame > 2:
            (self._dir / f"paint{self._frame - 2}.png").unlink(missing_ok=True)
        return path

    def refresh(self) -> None:
        """Put the painting so far on the paper."""
        base = self.env.unwrapped
        png = self._painting_png()
        if self._overlay is None:
            cx, cy = base.world.paper_center
            # above the paper and the red template boxes (the image has the template in it)
            self._overlay, tex = textured_quad(self.cid, (cx, cy, PAPER_TOP + 0.0006),
                                               base.world.paper_size, png)
        else:
            tex = p.loadTexture(str(png), physicsClientId=self.cid)
            p.changeVisualShape(self._overlay, -1, textureUniqueId=tex,
                                physicsClientId=self.cid)
        self._textures.append(tex)

    def show_text(self, text: str) -> None:
        base = self.env.unwrapped
        cx, cy = base.world.paper_center
        kwargs: dict[str, Any] = {"textColorRGB": [0.1, 0.1, 0.1], "textSize": 1.3,
                                  "physicsClientId": self.cid}
        if self._text is not None:
            kwargs["replaceItemUniqueId"] = self._text
        self._text = p.addUserDebugText(text, [cx + 0.17, cy + 0.12, 0.05], **kwargs)

    def camera(self) -> tuple[float, float, float, list[float]]:
        """The GUI camera: distance, yaw, pitch (deg) and target, facing the robot."""
        cx, cy = self.env.unwrapped.world.paper_center
        return 0.62, 90.0, -52.0, [cx - 0.02, cy, 0.08]

    def look_at_paper(self) -> None:
        dist, yaw, pitch, target = self.camera()
        p.resetDebugVisualizerCamera(dist, yaw, pitch, target, physicsClientId=self.cid)
        p.configureDebugVisualizer(p.COV_ENABLE_SHADOWS, 0, physicsClientId=self.cid)
        p.configureDebugVisualizer(p.COV_ENABLE_RGB_BUFFER_PREVIEW, 0, physicsClientId=self.cid)
        p.configureDebugVisualizer(p.COV_ENABLE_DEPTH_BUFFER_PREVIEW, 0,
                                   physicsClientId=self.cid)
        p.configureDebugVisualizer(p.COV_ENABLE_SEGMENTATION_MARK_PREVIEW, 0,
                                   physicsClientId=self.cid)

    # -- the env ------------------------------------------------------------------------
    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self.look_at_paper()
        self.refresh()
        self._steps = 0
        self._t0 = time.perf_counter()
        return obs, info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._steps += 1
        base = self.env.unwrapped
        if self._steps % self.refresh_steps == 0 or terminated or truncated:
            self.refresh()
        if self.status is not None:
            line = self.status(self._steps * base.control_dt, info)
            if line:
                self.show_text(line)
        if math.isfinite(self.speed):
            due = self._t0 + self._steps * base.control_dt / self.speed
            wait = due - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        import shutil

        shutil.rmtree(self._dir, ignore_errors=True)
        super().close()


def screenshot(view_env: LiveView, path: str | Path, *, width: int = 960,
               height: int = 720) -> Path:
    """The GUI's view (the camera :meth:`LiveView.camera` sets) rendered to a PNG with the
    OpenGL renderer of the GUI."""
    cid = view_env.cid
    dist, yaw, pitch, target = view_env.camera()
    view = p.computeViewMatrixFromYawPitchRoll(target, dist, yaw, pitch, 0.0, 2)
    proj = p.computeProjectionMatrixFOV(60.0, width / height, 0.01, 10.0)
    _, _, rgba, _, _ = p.getCameraImage(width, height, viewMatrix=view, projectionMatrix=proj,
                                        renderer=p.ER_BULLET_HARDWARE_OPENGL,
                                        physicsClientId=cid)
    img = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]
    return save_png(np.ascontiguousarray(img), path)
