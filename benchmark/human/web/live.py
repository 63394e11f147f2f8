"""A live session in the browser: the physics here (PyBullet DIRECT, paced to the control
rate in wall-clock time), the person's hands and eyes in the page.

:class:`WebLink` pairs the two halves of one session that :func:`acord_bench.human.session.play`
runs through the one rollout:

* :class:`WebSource`, the input source: ACORD's two sliders (range inputs), the joystick
  (the Gamepad API's first pad, or the arrow keys) or the preset menu (each preset shown by
  the painting the scripted tracer makes at its style, :func:`preset_pictures`);
* :class:`WebView`, a gymnasium wrapper the rollout steps like any env: it passes every step
  through unchanged and streams the paper to the page (the whole painting once, then only
  the pixels painted since the last step, the brush and the style every step). The session
  is paced in wall-clock time outside it, as every session is
  (:class:`acord_bench.human.session.RealTime`), which also tells the page its clock and
  any real-time warning (:meth:`WebView.clock`, :meth:`WebView.warn`).

The page's input at a control step is whatever it last sent: the session never waits on the
network. A joystick the page has not reported for :data:`JOYSTICK_STALE_S` (the link is gone)
springs back to rest; sliders stay where they were.
"""

from __future__ import annotations

import base64
import functools
import hashlib
import io
import json
import math
import secrets
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from acord_bench.errors import AcordBenchError
from acord_bench.human.web.server import Reply, WebServer
from acord_bench.outputs import write_atomic
from acord_bench.scenarios.inputs import InputKind

if TYPE_CHECKING:
    from acord_bench.scenarios.env import PaintingEnv

#: The sliders' start, as in the GUI (``acord_bench.human.sources.SLIDER_START``).
SLIDER_START = 0.5
#: A joystick the page has not reported for this long is at rest (the link is gone).
JOYSTICK_STALE_S = 0.5
#: The preset pictures' side (px).
PICTURE_PX = 220

INSTRUCTIONS = {
    InputKind.SLIDERS: "Move the two sliders at any time: k1 sets how hard the brush "
    "presses, k2 how far it tilts. The robot follows the red line on "
    "its own.",
    InputKind.JOYSTICK: "Use a gamepad's left stick, or hold the arrow keys: up / down press "
    "the brush in / lift it, right / left tilt it more / less. The robot "
    "follows the red line on its own.",
    InputKind.MENU: "Pick the style you want; the robot paints the whole shape in it.",
    InputKind.NONE: "The robot paints on its own; watch.",
}


def png_data_url(image: np.ndarray) -> str:
    """An RGB uint8 image as a ``data:image/png`` URL."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def file_data_url(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _crop_to(image: np.ndarray, mask: np.ndarray, margin: int = 24) -> np.ndarray:
    """``image`` cut to a square around ``mask`` (the template line) with a margin."""
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return image
    h, w = mask.shape
    r0, r1 = int(rows.min()), int(rows.max()) + 1
    c0, c1 = int(cols.min()), int(cols.max()) + 1
    side = min(max(r1 - r0, c1 - c0) + 2 * margin, h, w)
    rc, cc = (r0 + r1) // 2, (c0 + c1) // 2
    top = int(np.clip(rc - side // 2, 0, h - side))
    left = int(np.clip(cc - side // 2, 0, w - side))
    return image[top : top + side, left : left + side]


def preset_pictures(
    scenario: Any, options: Sequence[Any], folder: Path, *, seed: int = 0
) -> list[Path]:
    """One picture per preset: the painting the scripted tracer makes holding its style on
    ``scenario``, cut to the shape, as PNGs in ``folder``. A picture made before (the same
    shape, style and seed: its name holds their digest) is reused."""
    from PIL import Image

    from acord_bench.scenarios.recorded_user import scenario_digest
    from acord_bench.scenarios.shapes import load_scenario

    resolved = load_scenario(scenario) if isinstance(scenario, (str, Path)) else scenario
    shape = scenario_digest(resolved)
    paths: list[Path] = []
    missing: list[tuple[Any, Path]] = []
    for style in options:
        key = hashlib.sha256(
            json.dumps(
                [shape, style.name, float(style.press), float(style.pitch), seed, PICTURE_PX]
            ).encode()
        ).hexdigest()[:20]
        path = Path(folder) / f"preset-{key}.png"
        paths.append(path)
        if not path.is_file():
            missing.append((style, path))
    if not missing:
        return paths
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.rollout import EpisodeSeeds, rollout
    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scenarios.render import painting_image

    Path(folder).mkdir(parents=True, exist_ok=True)
    env = PaintingEnv(resolved)
    try:
        for style, path in missing:
            rec = rollout(
                env,
                TracerController(press=style.press, pitch=style.pitch),
                seeds=EpisodeSeeds(env=seed),
                record=False,
            )
            assert rec.paint is not None and rec.template is not None
            image = _crop_to(painting_image(rec.paint, rec.template), rec.template)
            picture = Image.fromarray(image).resize(
                (PICTURE_PX, PICTURE_PX), Image.Resampling.LANCZOS
            )
            # whole or not at all: a cache another session may be reading
            write_atomic(path, functools.partial(picture.save, format="PNG"))
    finally:
        env.close()
    return paths


class WebLink:
    """One live session's source and view, sharing the page (see the module's docstring).

    ``heading``: the line above the session (the study's "trial 2 of 6"); ``pictures``: the
    folder the preset pictures are kept in (made on the first menu that needs them).
    """

    def __init__(
        self,
        server: WebServer,
        kind: InputKind | str,
        scenario: Any,
        *,
        heading: str = "",
        pictures: Path | None = None,
        controller: str = "",
        title: str = "Paint with the robot",
    ) -> None:
        self.server, self.kind = server, InputKind(kind)
        self.scenario, self.heading, self.pictures = scenario, heading, pictures
        self.controller = controller
        self.title = title
        self.chosen = ""  # the preset picked, as the page shows it
        self.key = secrets.token_hex(6)  # tells this session's screens from the next one's
        self.source = WebSource(self)
        self.view: WebView | None = None

    def make_view(
        self, env: Any, status: Callable[[float, Mapping[str, Any]], str] | None = None
    ) -> WebView:
        """The view ``play`` wraps its env in (its ``make_view``)."""
        self.view = WebView(env, self, status=status)
        return self.view

    def session_screen(self, state: str) -> dict[str, Any]:
        assert self.view is not None, "the view is made before the session starts"
        return {
            "kind": "session",
            "session": self.key,
            "state": state,
            "title": self.title,
            "heading": self.heading,
            "controller": self.controller,
            "input_kind": self.kind.value,
            "instructions": INSTRUCTIONS[self.kind],
            "slider_start": SLIDER_START,
            "chosen": self.chosen,
            "canvas": self.view.canvas_spec(),
        }


class WebSource:
    """The person's input from the page (see the module's docstring)."""

    def __init__(self, link: WebLink) -> None:
        self.link = link
        self.name = f"web-{link.kind.value}"
        self.kind = link.kind
        self.last: list[float] | None = None

    def start(self, kind: InputKind, cid: int | None) -> None:
        if InputKind(kind) is not self.kind:
            raise AcordBenchError(
                f"this page was set up for {self.kind.value} input, the "
                f"controller takes {InputKind(kind).value}"
            )
        self.link.server.clear_input()
        if self.kind is not InputKind.MENU:
            view = self.link.view
            if view is None:
                raise AcordBenchError("a web session needs its view (play(make_view=...))")
            view.wait_for_start()

    def choose(self, options: Sequence[Any]) -> int:
        link = self.link
        server = link.server
        server.show(
            {
                "kind": "message",
                "heading": link.heading,
                "title": "One moment",
                "text": "Painting an example of each style...",
            }
        )
        folder = (
            link.pictures
            if link.pictures is not None
            else Path(tempfile.mkdtemp(prefix="acord-presets-"))
        )
        paths = preset_pictures(link.scenario, options, folder)
        screen = {
            "kind": "menu",
            "heading": link.heading,
            "instructions": INSTRUCTIONS[InputKind.MENU],
            "options": [
                {
                    "name": s.name,
                    "press_mm": round(float(s.press_mm), 2),
                    "pitch_deg": round(float(s.pitch_deg), 1),
                    "picture": file_data_url(path),
                }
                for s, path in zip(options, paths)
            ],
        }

        def check(reply: Reply) -> dict[str, str] | None:
            ok = (
                isinstance(reply.data, int)
                and not isinstance(reply.data, bool)
                and 0 <= reply.data < len(options)
            )
            return None if ok else {"choice": "choose one of the styles shown"}

        reply = server.ask(screen, {"choose"}, check=check)
        style = options[int(reply.data)]
        link.chosen = (
            f"{int(reply.data) + 1}. {style.name.replace('-', ' ')} (press "
            f"{style.press_mm:.1f} mm, pitch {style.pitch_deg:.0f} deg)"
        )
        if link.view is not None:
            link.view.begin()
        return int(reply.data)

    def read(self, t: float) -> list[float] | None:
        self.last = self._read()
        return self.last

    def _read(self) -> list[float] | None:
        got = self.link.server.latest_input()
        if self.kind is InputKind.SLIDERS:
            if got is None:
                return [SLIDER_START, SLIDER_START]
            return [float(np.clip(v, 0.0, 1.0)) for v in got.values]
        if self.kind is InputKind.JOYSTICK:
            if got is None or time.monotonic() - got.at > JOYSTICK_STALE_S:
                return [0.0, 0.0]
            return [float(np.clip(v, -1.0, 1.0)) for v in got.values]
        return None


class WebView(gym.Wrapper):
    """Stream the session to the page (see the module's docstring).

    ``status(t, info)`` may return a line shown above the paper (the style asked for and
    painted).
    """

    def __init__(
        self,
        env: gym.Env,
        link: WebLink,
        *,
        status: Callable[[float, Mapping[str, Any]], str] | None = None,
    ) -> None:
        super().__init__(env)
        from acord_bench.scenarios.env import PaintingEnv

        painting = env.unwrapped
        if not isinstance(painting, PaintingEnv):
            raise TypeError(f"WebView streams a PaintingEnv, got {type(painting).__name__}")
        #: the painting env under the wrappers: its canvas and template are streamed
        self.painting: PaintingEnv = painting
        self.link, self.status = link, status
        self._shown: np.ndarray | None = None
        self._begun = False
        self._info: Mapping[str, Any] | None = None  # the reset's (the style asked at 0)
        self._steps = 0

    # -- what the page draws ------------------------------------------------------------
    def _image(self) -> np.ndarray:
        from acord_bench.scenarios.render import painting_image

        base = self.painting
        return painting_image(base.canvas.paint, base.template)

    def canvas_spec(self) -> dict[str, Any]:
        from acord_bench.scenarios.render import INK, PAPER, TEMPLATE_RED

        base = self.painting
        rows, cols = base.canvas.paint.shape
        self._shown = base.canvas.paint.copy()
        return {
            "rows": int(rows),
            "cols": int(cols),
            "mm_per_px": float(base.canvas.resolution) * 1000.0,
            "png": png_data_url(self._image()),
            "colors": {
                "paper": PAPER.tolist(),
                "line": TEMPLATE_RED.tolist(),
                "ink": INK.tolist(),
                "ink_alpha": 0.8,
            },
        }

    def _frame(self) -> None:
        base = self.painting
        self._shown = base.canvas.paint.copy()
        self.link.server.send({"type": "frame", "png": png_data_url(self._image())})

    def _new_paint(self) -> str:
        paint = self.painting.canvas.paint
        if (
            self._shown is None
            or self._shown.shape != paint.shape
            or bool(np.any(self._shown & ~paint))
        ):
            self._frame()  # paint taken away (a reset): the whole painting again
            return ""
        new = np.flatnonzero(paint & ~self._shown)
        if len(new) == 0:
            return ""
        self._shown |= paint
        return base64.b64encode(new.astype("<u4").tobytes()).decode("ascii")

    def _tick(self, info: Mapping[str, Any]) -> dict[str, Any]:
        base = self.painting
        t = self._steps * float(base.control_dt)
        row, col = base.canvas.world_to_pixel(np.asarray(info["tip_xy"], dtype=float))
        line = self.status(t, info) if self.status is not None else ""
        return {
            "type": "tick",
            "step": self._steps,
            "t": round(t, 3),
            "brush": [round(float(row), 1), round(float(col), 1)],
            "touching": bool(info.get("in_contact", False)),
            "press_mm": round(1000.0 * float(info["press"]), 2),
            "pitch_deg": round(math.degrees(float(info["pitch"])), 1),
            "progress": round(float(info["progress"]), 4),
            "status": line,
            "input": self.link.source.last,
            "paint": self._new_paint(),
        }

    # -- the session's start ------------------------------------------------------------
    def wait_for_start(self) -> None:
        """Show the paper and the controls, and wait for the person's "start"."""
        screen = self.link.session_screen("ready")
        if self.status is not None and self._info is not None:
            # the style asked for at the start, before it: the controls can be set to it
            screen["status"] = self.status(0.0, self._info)
        self.link.server.ask(screen, {"start"})
        self.begin()

    def begin(self) -> None:
        """The clock starts: the session runs from here."""
        self.link.server.show(self.link.session_screen("running"))
        self._begun = True

    # -- the env ------------------------------------------------------------------------
    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._info = info
        self._shown = None
        self._begun = False
        self._steps = 0
        return obs, info

    def step(self, action: Any):
        if not self._begun:  # a controller with no input: nothing to wait for
            self.begin()
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._steps += 1
        server = self.link.server
        if server.take_frame_request():
            self._frame()
        server.send(self._tick(info))
        if terminated or truncated:
            server.send({"type": "ended"})  # the page says so while the files are written
        return obs, reward, terminated, truncated, info

    # -- what the session's pacing (acord_bench.human.session.RealTime) tells the person --
    def warn(self, text: str) -> None:
        """A real-time warning on the page ("" takes it away)."""
        self.link.server.send({"type": "warn", "text": text})

    def clock(self, text: str) -> None:
        """The session clock line (time, real-time factor) on the page."""
        self.link.server.send({"type": "clock", "text": text})


__all__ = ["INSTRUCTIONS", "WebLink", "WebSource", "WebView", "png_data_url", "preset_pictures"]
