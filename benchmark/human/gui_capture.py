"""Pictures of the PyBullet GUI, in the GUI's process: the window as the person sees it,
grabbed from the X display (:func:`grab_window`; the window found with xdotool when it is
installed, else the screen's top left corner, where a window without a window manager sits),
or, where the display cannot be grabbed (Wayland, macOS), PyBullet's render of the GUI camera
(:func:`render_camera`, the scene only)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pybullet as p

from acord_bench.scenarios.render import save_png
from acord_bench.scenarios.world_build import GUI_WINDOW

#: The GUI window's title (PyBullet's), for finding it on the display.
WINDOW_TITLE = "Bullet Physics ExampleBrowser"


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
