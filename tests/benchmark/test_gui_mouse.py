"""A person's mouse in the PyBullet GUI: a real `acord-bench play --controller acord` session
on a virtual display (Xvfb), ACORD's k1 slider found on the display's pixels and dragged with
xdotool, and the drag found in the session's recording.

Set ``ACORD_GUI_GRAB=path.png`` to keep the grab of the window taken after the drag, and
``ACORD_GUI_MENU_GRAB=path.png`` the library's menu (that is how docs/images/play-acord.png
and docs/images/play-library-menu.png are made). The grabs are of the real display, through
Pillow's ImageGrab (X11), not PyBullet's offscreen render.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

#: The virtual screen: larger than the GUI's window, which sits at its top left corner.
SCREEN = "1600x1000x24"
#: A slider's track is drawn as two rows of this grey, this long at least (px).
TRACK_GREY = (165, 195)
TRACK_MIN_PX = 120


def _need(*tools: str) -> None:
    for tool in tools:
        if shutil.which(tool) is None:
            pytest.skip(
                f"{tool} is not installed (apt-get install xvfb xdotool): the mouse "
                "test needs a virtual display and a way to move its pointer"
            )


def _grab(display: str) -> np.ndarray:
    from PIL import ImageGrab

    return np.asarray(ImageGrab.grab(xdisplay=display).convert("RGB")).astype(int)


def _window(display: str) -> tuple[int, int, int, int] | None:
    """The PyBullet window's (left, top, width, height), by xdotool (None: not yet open)."""
    found = subprocess.run(
        ["xdotool", "search", "--name", "Bullet Physics", "getwindowgeometry", "--shell", "%@"],
        capture_output=True,
        text=True,
        env={**os.environ, "DISPLAY": display},
        timeout=30,
    )
    values = dict(line.split("=", 1) for line in found.stdout.split() if "=" in line)
    if found.returncode != 0 or "WIDTH" not in values:
        return None
    return (int(values["X"]), int(values["Y"]), int(values["WIDTH"]), int(values["HEIGHT"]))


def find_sliders(
    shot: np.ndarray, box: tuple[int, int, int, int]
) -> list[tuple[int, int, int, int]]:
    """The sliders in PyBullet's panel (the window's right quarter), top to bottom, as
    (track left x, track right x, track centre y, handle centre x) on the display.

    A track is two rows a few pixels apart with many pixels of one grey (the handle
    interrupts them); its handle is where the pixels just above the track stop being the
    panel's background."""
    left, top, width, height = box
    # the panel: the right quarter, below the menu bar and above the log window
    x0, y0 = left + int(0.75 * width), top + int(0.04 * height)
    panel = shot[y0 : top + int(0.8 * height), x0 : left + width]
    r, g, b = panel[..., 0], panel[..., 1], panel[..., 2]
    grey = (abs(r - g) < 6) & (abs(g - b) < 6) & (r >= TRACK_GREY[0]) & (r <= TRACK_GREY[1])
    rows = []
    for y in range(panel.shape[0]):
        on = np.flatnonzero(grey[y])  # the handle interrupts the track: count, do not run
        # a track ends inside the panel (a line across all of it is the panel's frame)
        if on.size >= TRACK_MIN_PX and on[0] > 5 and on[-1] < panel.shape[1] - 15:
            rows.append((y, int(on[0]), int(on[-1])))
    tracks: list[list[tuple[int, int, int]]] = []
    for row in rows:
        if tracks and row[0] - tracks[-1][-1][0] <= 6:
            tracks[-1].append(row)
        else:
            tracks.append([row])
    background = np.median(panel.reshape(-1, 3), axis=0)
    found = []
    for rows_of in tracks:
        yc = int(round(np.mean([y for y, _, _ in rows_of])))
        xa, xb = rows_of[0][1], rows_of[0][2]
        # at an end of its track the handle hides the track's end: look a little beyond
        lo, hi = max(xa - 15, 0), min(xb + 15, panel.shape[1] - 1)
        above = panel[max(yc - 8, 0), lo : hi + 1]
        handle = np.flatnonzero(np.abs(above - background).sum(axis=1) > 30)
        if handle.size == 0 or handle[-1] - handle[0] > 30:  # a handle is narrow
            continue
        found.append((x0 + xa, x0 + xb, y0 + yc, x0 + lo + int(round(handle.mean()))))
    return found


def test_finding_sliders_on_a_drawn_panel() -> None:
    """The finder on a synthetic panel: two tracks, handles at the start and the middle."""
    shot = np.full((800, 1280, 3), 120)
    shot[:, 960:] = 239
    for y, frac in ((105, 0.0), (149, 0.5)):
        shot[y - 1, 1046:1246] = shot[y + 2, 1046:1246] = 179
        shot[y : y + 2, 1046:1246] = 234
        hx = 1046 + int(frac * 200)
        shot[y - 10 : y + 11, hx - 5 : hx + 6] = 213
    shot[600:602, 960:] = 179  # a line across the whole panel is its frame, no slider
    found = find_sliders(shot, (0, 0, 1280, 800))
    assert [b for _, b, _, _ in found] == [1245, 1245]
    assert found[0][0] == 1052 and found[1][0] == 1046  # the first's start is under its handle
    assert [y for _, _, y, _ in found] == [106, 150]  # between the track's two rows
    assert [h for _, _, _, h in found] == [1046, 1146]


def find_button(
    shot: np.ndarray, box: tuple[int, int, int, int], below: int
) -> tuple[int, int] | None:
    """The centre of the first button in PyBullet's panel below display row ``below``: a box
    whose top and bottom borders are long rows of its dark grey."""
    left, top, width, height = box
    x0 = left + int(0.75 * width)
    region = shot[below + 4 : below + 80, x0 : left + width]
    r, g, b = region[..., 0], region[..., 1], region[..., 2]
    dark = (abs(r - g) < 6) & (abs(g - b) < 6) & (r >= 95) & (r <= 135)
    rows = [y for y in range(region.shape[0]) if dark[y].sum() >= TRACK_MIN_PX]
    edges = [y for i, y in enumerate(rows) if i == 0 or y - rows[i - 1] > 3]
    if len(edges) < 2:
        return None
    xs = np.flatnonzero(dark[edges[0]])
    return x0 + int(round(xs.mean())), below + 4 + (edges[0] + edges[1]) // 2


def _keep(shot: np.ndarray, box: tuple[int, int, int, int], variable: str) -> None:
    """Save the window's part of ``shot`` where the environment variable says (if set)."""
    path = os.environ.get(variable)
    if path:
        from PIL import Image

        left, top, width, height = box
        Image.fromarray(shot[top : top + height, left : left + width].astype(np.uint8)).save(path)


def _xdotool(display: str, *args: str) -> None:
    subprocess.run(
        ["xdotool", *args], check=True, timeout=60, env={**os.environ, "DISPLAY": display}
    )


@contextlib.contextmanager
def virtual_display() -> Iterator[str]:
    """A fresh Xvfb display (its number picked by Xvfb), stopped afterwards."""
    read_fd, write_fd = os.pipe()
    xvfb = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write_fd), "-screen", "0", SCREEN, "-nolisten", "tcp"],
        pass_fds=(write_fd,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write_fd)
    try:
        with os.fdopen(read_fd) as pipe:
            number = pipe.readline().strip()
        assert number.isdigit(), "Xvfb gave no display number"
        yield f":{number}"
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=30)


@contextlib.contextmanager
def play_session(display: str, log: Path, *args: str) -> Iterator[subprocess.Popen[bytes]]:
    """``acord-bench play ARGS`` on ``display`` (killed if the test leaves it running)."""
    with log.open("w", encoding="utf-8") as out:
        play = subprocess.Popen(
            [sys.executable, "-m", "acord_bench.cli", "play", *args],
            stdout=out,
            stderr=subprocess.STDOUT,
            env={**os.environ, "DISPLAY": display},
        )
        try:
            yield play
        finally:
            if play.poll() is None:
                play.kill()
                play.wait()


def wait_for_sliders(
    display: str, play: subprocess.Popen[bytes], log: Path, n: int
) -> tuple[tuple[int, int, int, int], list[tuple[int, int, int, int]]]:
    """The window and its first ``n`` sliders, once drawn (what a person waits for too)."""
    sliders: list[tuple[int, int, int, int]] = []
    box = None
    until = time.monotonic() + 300
    while len(sliders) < n and time.monotonic() < until and play.poll() is None:
        time.sleep(0.5)
        box = _window(display)
        if box is not None:
            sliders = find_sliders(_grab(display), box)
    assert play.poll() is None, log.read_text(encoding="utf-8")[-3000:]
    assert box is not None and len(sliders) >= n, "the sliders were never drawn"
    return box, sliders


def _drag(display: str, x: int, y: int, to_x: int) -> None:
    """A person's drag: press on (x, y), move right or left in a few steps, let go."""
    mid = (x + to_x) // 2
    _xdotool(
        display,
        "mousemove",
        str(x),
        str(y),
        "sleep",
        "0.2",
        "mousedown",
        "1",
        "sleep",
        "0.2",
        "mousemove",
        str(mid),
        str(y),
        "sleep",
        "0.2",
        "mousemove",
        str(to_x),
        str(y),
        "sleep",
        "0.2",
        "mouseup",
        "1",
    )


def test_dragging_k1_with_the_mouse_is_recorded(tmp_path: Path) -> None:
    _need("Xvfb", "xdotool")
    out, log = tmp_path / "play", tmp_path / "play.log"
    with (
        virtual_display() as display,
        play_session(
            display,
            log,
            "--controller",
            "acord",
            "--scenario",
            "heart",
            "--intent",
            "return",
            "--no-questions",
            "--out",
            str(out),
        ) as play,
    ):
        box, sliders = wait_for_sliders(display, play, log, 2)
        (xa, xb, yc, hx) = sliders[0]
        assert xa < hx < xb
        # nothing paints until the person presses 'start painting' (under the sliders)
        time.sleep(3.0)
        assert play.poll() is None and not (out / "recording.json").exists()
        button = find_button(_grab(display), box, sliders[1][2])
        assert button is not None, "no 'start painting' button under the sliders"
        _xdotool(display, "mousemove", str(button[0]), str(button[1]), "sleep", "0.2", "click", "1")
        time.sleep(1.0)
        target = xa + int(0.9 * (xb - xa))
        _drag(display, hx, yc, target)
        time.sleep(4.0)  # some painting at the new press, for the grab
        after = _grab(display)
        _keep(after, box, "ACORD_GUI_GRAB")
        moved = find_sliders(after, box)
        assert moved and moved[0][3] > hx + 0.5 * (target - hx), "the handle did not move"
        assert play.wait(timeout=300) == 0, log.read_text(encoding="utf-8")[-3000:]
    rec = json.loads((out / "recording.json").read_text(encoding="utf-8"))
    assert rec["source"] == "gui-sliders"
    k1 = np.array([u[0] for u in rec["inputs"]])
    k2 = np.array([u[1] for u in rec["inputs"]])
    assert k1[0] == pytest.approx(0.5)  # where the slider starts
    assert k1.max() > 0.75  # dragged to about 0.9
    assert np.all(k2 == pytest.approx(0.5))  # the other slider was not touched
    # the drag is stamped in wall-clock time, and the session says how it kept real time
    moved_at = int(np.argmax(k1 > 0.6))
    assert 0 < rec["wall_t"][moved_at] <= rec["wall_t"][-1]
    assert rec["realtime"]["speed"] == 1.0 and rec["realtime"]["factor"] > 0


def test_choosing_a_preset_with_the_slider_and_start_button(tmp_path: Path) -> None:
    """The library's menu by mouse: the preset slider dragged to 3, then 'start' clicked."""
    _need("Xvfb", "xdotool")
    out, log = tmp_path / "play", tmp_path / "play.log"
    with (
        virtual_display() as display,
        play_session(
            display,
            log,
            "--controller",
            "library",
            "--scenario",
            "heart",
            "--no-questions",
            "--out",
            str(out),
        ) as play,
    ):
        box, sliders = wait_for_sliders(display, play, log, 1)
        time.sleep(1.0)  # the board is drawn with the slider
        _keep(_grab(display), box, "ACORD_GUI_MENU_GRAB")
        xa, xb, yc, hx = sliders[0]
        _drag(display, hx, yc, xa + int(2 / 5 * (xb - xa)))  # 1..6: 3 is 2/5 along
        time.sleep(0.5)
        button = find_button(_grab(display), box, yc)
        assert button is not None, "no start button under the preset slider"
        _xdotool(display, "mousemove", str(button[0]), str(button[1]), "sleep", "0.2", "click", "1")
        assert play.wait(timeout=300) == 0, log.read_text(encoding="utf-8")[-3000:]
    rec = json.loads((out / "recording.json").read_text(encoding="utf-8"))
    assert rec["source"] == "gui-menu" and rec["input_kind"] == "menu"
    assert rec["menu_choice"] == 2  # the third preset
    assert rec["menu_wall_t"] is not None and rec["menu_wall_t"] >= 0
