"""The browser study's web server: one page, its static files and a WebSocket.

aiohttp (the optional extra ``web``: ``pip install 'acord-bench[web]'``) serves them on a
thread of its own, with its own event loop, while the session runs on the caller's thread:
the physics never waits on the network, and the network never waits on the physics.

The page and the session speak JSON over the WebSocket ``/ws``:

* server to page on connecting: ``{"type": "hello", "client": N, "input": [a, b] | null}``
  (the page's number, and the controls' state the session holds);
* server to page: ``{"type": "screen", "screen": {...}}`` (what the page shows now: a
  message, a form, the preset menu, the live session; sent again to a page that connects
  later), ``{"type": "frame", ...}`` (the whole painting) and ``{"type": "tick", ...}`` (one
  control step: the brush, the style, the paint laid since the last tick);
* page to server: ``{"type": "input", "values": [a, b], "device": "...", "moved": ...}``
  (the controls' state, sent on every change and 20 times a second; ``moved``: the person
  moved them: that page holds the controls, and another page's state is not taken until
  its own are moved, so two pages in use never alternate) and ``{"type": "reply", "screen": N,
  "action": "...", "data": ...}`` (a form sent, a preset chosen, "start", "continue").

Every link carries a random key (``/?key=...``): the page and the WebSocket refuse a request
without it, so serving on ``--host 0.0.0.0`` lets in only those given the link.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import json
import queue
import secrets
import socket
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from typing import Any

from acord_bench.errors import AcordBenchError, BadArgumentError
from acord_bench.tomlfile import finite_number

INSTALL_HINT = "pip install 'acord-bench[web]'"
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: A page's messages are small (an input, a form); anything bigger is not one of them.
MAX_MESSAGE_BYTES = 256 * 1024
#: Replies waiting to be read (a page that floods them has the rest dropped).
MAX_REPLIES = 256
#: A page this many messages behind (a slow link) is sent the screen and a frame afresh.
BACKLOG = 400
STATIC_FILES = {"app.js": "text/javascript", "style.css": "text/css"}


def require_aiohttp() -> Any:
    """``aiohttp.web``, or a clear error saying how to install it."""
    try:
        from aiohttp import web
    except ImportError:
        raise AcordBenchError(f"the browser study (--web) needs aiohttp: {INSTALL_HINT}") from None
    return web


@dataclass(frozen=True)
class Reply:
    """What the page answered to screen ``screen``: ``action`` and its ``data``."""

    screen: int
    action: str
    data: Any


@dataclass(frozen=True)
class PageInput:
    """The controls' latest state as the page sent it, and when it arrived (monotonic s)."""

    values: tuple[float, float]
    device: str
    at: float


def static_text(name: str) -> str:
    """A static file of the page (package data beside this module)."""
    return (
        resources.files("acord_bench.human.web")
        .joinpath("static", name)
        .read_text(encoding="utf-8")
    )


def _link_host(host: str) -> str:
    """The host a printed link names: for a server on every interface, the machine's name
    as other machines would reach it (its fully qualified name, else its host name, where
    the resolver answers only "localhost" for the first)."""
    if host in ("0.0.0.0", "::", ""):
        for name in (socket.getfqdn(), socket.gethostname()):
            if name and name != "localhost" and not name.startswith("localhost."):
                return name
        return "localhost"
    return f"[{host}]" if ":" in host else host


class WebServer:
    """The page's server (see the module's docstring); :meth:`start` it, :meth:`close` it.

    The session's thread calls :meth:`show` / :meth:`ask` (a screen, and the page's reply),
    :meth:`send` (a tick or a frame) and :meth:`latest_input`; everything else runs on the
    server's own thread.
    """

    def __init__(
        self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, title: str = "acord-bench"
    ) -> None:
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise BadArgumentError(
                f"--port must be a whole number from 0 to 65535 (0: any free port), got {port!r}"
            )
        self.host, self.port, self.title = host, port, title
        self.key = secrets.token_urlsafe(12)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._clients: dict[Any, asyncio.Queue[str]] = {}
        self._lock = threading.Lock()
        self._screen_id = 0
        self._screen_text = json.dumps(
            {
                "type": "screen",
                "screen": {"id": 0, "kind": "message", "title": title, "text": "Starting..."},
            }
        )
        self._replies: queue.Queue[Reply] = queue.Queue(maxsize=MAX_REPLIES)
        self._input: PageInput | None = None
        #: the page whose controls were moved last (its number): only its state is taken
        self._holder: int | None = None
        self._pages = 0
        self._frame_wanted = threading.Event()
        self._closed = threading.Event()
        self.connections = 0

    # -- the session's side -------------------------------------------------------------
    @property
    def url(self) -> str:
        """The one link a participant opens."""
        return f"http://{_link_host(self.host)}:{self.port}/?key={self.key}"

    @property
    def started(self) -> bool:
        return self._thread is not None

    def start(self) -> str:
        """Bind ``host:port`` and serve (once; again it only returns the link); returns
        :attr:`url`. A port in use or a host that is not this machine's is a
        :class:`BadArgumentError`."""
        if self._thread is not None:
            return self.url
        web = require_aiohttp()
        sock = self._bind()
        self.port = int(sock.getsockname()[1])
        ready = threading.Event()
        failed: list[BaseException] = []
        self._thread = threading.Thread(
            target=self._serve, args=(web, sock, ready, failed), name="acord-web", daemon=True
        )
        self._thread.start()
        ready.wait(30.0)
        if failed:
            raise AcordBenchError(f"the web server did not start: {failed[0]}")
        return self.url

    def show(self, screen: Mapping[str, Any]) -> int:
        """Make ``screen`` what every page shows (now and on connecting); returns its id."""
        with self._lock:
            self._screen_id += 1
            sid = self._screen_id
            self._screen_text = json.dumps(
                {"type": "screen", "screen": {**screen, "id": sid}}, allow_nan=False
            )
            text = self._screen_text
        self._post(text, screen=True)
        return sid

    def ask(
        self,
        screen: Mapping[str, Any],
        actions: set[str] | frozenset[str],
        *,
        check: Callable[[Reply], Mapping[str, str] | None] | None = None,
        timeout_s: float | None = None,
    ) -> Reply:
        """Show ``screen`` and wait for the page's reply with one of ``actions``.

        ``check(reply)`` may return problems (field -> text): the screen is shown again
        with them (``errors``) until a reply passes. Replies to an older screen are
        dropped (a second click, a page that had not yet seen the new screen).
        """
        current = dict(screen)
        sid = self.show(current)
        until = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            if self._closed.is_set():
                raise AcordBenchError("the web server was closed while waiting for the page")
            if until is not None and time.monotonic() > until:
                raise AcordBenchError(f"no answer from the page in {timeout_s:g} s")
            try:
                reply = self._replies.get(timeout=0.2)
            except queue.Empty:
                continue
            if reply.screen != sid or reply.action not in actions:
                continue
            problems = check(reply) if check is not None else None
            if not problems:
                return reply
            current = {**screen, "errors": dict(problems), "data": reply.data}
            sid = self.show(current)

    def send(self, message: Mapping[str, Any]) -> None:
        """Send ``message`` (a tick, a frame) to every page; a tick says which page holds
        the controls (the others show their state and send none)."""
        if message.get("type") == "tick":
            message = {**message, "holder": self._holder}
        self._post(json.dumps(message, allow_nan=False))

    def latest_input(self) -> PageInput | None:
        """The controls' state as last sent by a page (None before any)."""
        return self._input

    def clear_input(self) -> None:
        self._input, self._holder = None, None

    def take_frame_request(self) -> bool:
        """Whether a page connected since the last call (and so needs the whole painting)."""
        wanted = self._frame_wanted.is_set()
        self._frame_wanted.clear()
        return wanted

    def close(self, *, grace_s: float = 1.0) -> None:
        """Let the pages take what was sent (up to ``grace_s``), then stop serving."""
        if self._closed.is_set():
            return
        loop, thread = self._loop, self._thread
        if loop is not None and thread is not None and thread.is_alive():
            until = time.monotonic() + grace_s
            while time.monotonic() < until and any(
                not q.empty() for q in list(self._clients.values())
            ):
                time.sleep(0.02)
            self._closed.set()
            with contextlib.suppress(RuntimeError):  # the loop ended on its own
                loop.call_soon_threadsafe(loop.stop)
            thread.join(10.0)
        self._closed.set()

    def __enter__(self) -> WebServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the server's thread ------------------------------------------------------------
    def _bind(self) -> socket.socket:
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        try:
            return socket.create_server((self.host, self.port), family=family)
        except OSError as exc:
            why = exc.strerror or str(exc)
            raise BadArgumentError(
                f"cannot serve on {self.host}:{self.port}: {why}; choose "
                "another --port (0: any free one) or --host"
            ) from None
        except (OverflowError, UnicodeError) as exc:
            raise BadArgumentError(f"cannot serve on {self.host!r}:{self.port}: {exc}") from None

    def _serve(
        self, web: Any, sock: socket.socket, ready: threading.Event, failed: list[BaseException]
    ) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        self._loop = loop
        _quiet_bad_requests()
        runner = web.AppRunner(self._app(web), handle_signals=False, access_log=None)
        try:
            loop.run_until_complete(runner.setup())
            loop.run_until_complete(web.SockSite(runner, sock).start())
        except Exception as exc:  # reported by start()
            failed.append(exc)
            ready.set()
            loop.close()
            return
        ready.set()
        try:
            loop.run_forever()
        finally:
            loop.run_until_complete(runner.cleanup())
            loop.close()

    def _app(self, web: Any) -> Any:
        app = web.Application(client_max_size=MAX_MESSAGE_BYTES)
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._websocket)
        app.router.add_get("/static/{name}", self._static)
        return app

    def _authorized(self, request: Any) -> bool:
        # as bytes: compare_digest refuses str with non-ASCII characters (a 500 and a
        # traceback for a link like ?key=%C3%A9)
        given = str(request.query.get("key", "")).encode("utf-8", "replace")
        return hmac.compare_digest(given, self.key.encode("ascii"))

    async def _index(self, request: Any) -> Any:
        from aiohttp import web

        if not self._authorized(request):
            return web.Response(
                status=403,
                text="This link is not complete: open the link acord-bench printed, key included.",
            )
        page = static_text("index.html").replace("{{title}}", _html(self.title))
        return web.Response(
            text=page, content_type="text/html", headers={"Cache-Control": "no-store"}
        )

    async def _static(self, request: Any) -> Any:
        from aiohttp import web

        name = request.match_info["name"]
        if name not in STATIC_FILES:
            raise web.HTTPNotFound()
        return web.Response(
            text=static_text(name),
            content_type=STATIC_FILES[name],
            headers={"Cache-Control": "no-store"},
        )

    async def _websocket(self, request: Any) -> Any:
        from aiohttp import WSMsgType, web

        if not self._authorized(request):
            return web.Response(status=403, text="no key")
        ws = web.WebSocketResponse(heartbeat=15.0, max_msg_size=MAX_MESSAGE_BYTES)
        await ws.prepare(request)
        outbox: asyncio.Queue[str] = asyncio.Queue()
        self._pages += 1
        page = self._pages
        held = self._input
        with self._lock:
            outbox.put_nowait(self._screen_text)
        # its number, and the controls' state the session holds (a page reloaded before the
        # start shows the sliders where they were set)
        hello = {"type": "hello", "client": page, "input": None if held is None else held.values}
        outbox.put_nowait(json.dumps(hello, allow_nan=False))
        self._clients[ws] = outbox
        self.connections += 1
        self._frame_wanted.set()
        sender = asyncio.ensure_future(self._sender(ws, outbox))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    self._receive(msg.data, page)
        finally:
            self._clients.pop(ws, None)
            if self._holder == page:  # gone: the next page moved holds the controls
                self._holder = None
            sender.cancel()
        return ws

    async def _sender(self, ws: Any, outbox: asyncio.Queue[str]) -> None:
        with contextlib.suppress(ConnectionError, RuntimeError):
            while True:
                text = await outbox.get()
                await ws.send_str(text)

    def _post(self, text: str, *, screen: bool = False) -> None:
        loop = self._loop
        if loop is None or self._closed.is_set():
            return
        with contextlib.suppress(RuntimeError):  # the loop is closing
            loop.call_soon_threadsafe(self._deliver, text, screen)

    def _deliver(self, text: str, screen: bool) -> None:
        for outbox in list(self._clients.values()):
            if outbox.qsize() > BACKLOG and not screen:
                # too far behind: start it afresh from the screen and a whole frame
                while not outbox.empty():
                    outbox.get_nowait()
                with self._lock:
                    outbox.put_nowait(self._screen_text)
                self._frame_wanted.set()
                continue
            outbox.put_nowait(text)

    def _receive(self, text: str, page: int | None = None) -> None:
        """A page's message (``page``: its number; None: a caller without a socket)."""
        try:  # NaN and Infinity are no JSON a browser sends, and nothing may echo them back
            msg = json.loads(text, parse_constant=_no_constant)
        except (ValueError, RecursionError):
            return
        if not isinstance(msg, dict):
            return
        if msg.get("type") == "input":
            values = msg.get("values")
            if (
                isinstance(values, list)
                and len(values) == 2
                and all(finite_number(v) for v in values)
            ):
                if msg.get("moved") is True and page is not None:
                    self._holder = page  # moved last: this page's controls are taken
                elif page is not None and self._holder not in (None, page):
                    return  # another page holds the controls: two pages never alternate
                device = msg.get("device")
                self._input = PageInput(
                    (float(values[0]), float(values[1])),
                    device if isinstance(device, str) else "",
                    time.monotonic(),
                )
        elif msg.get("type") == "reply":
            sid, action = msg.get("screen"), msg.get("action")
            if type(sid) is int and isinstance(action, str):  # true is no screen id
                with contextlib.suppress(queue.Full):
                    self._replies.put_nowait(Reply(sid, action, msg.get("data")))


def _quiet_bad_requests() -> None:
    """One line, not a traceback, for a request that is no HTTP a browser sends (a URL or a
    header over aiohttp's limits, a TLS hello, junk bytes): aiohttp answers it 400 and logs
    it with its traceback, which any scanner of a served port would fill the console with.
    Errors of the page's own handlers keep theirs."""
    import logging

    from aiohttp import http_exceptions

    class OneLine(logging.Filter):
        def filter(self, record: logging.LogRecord) -> bool:
            exc = record.exc_info[1] if record.exc_info else None
            if isinstance(exc, http_exceptions.HttpProcessingError):
                said = " ".join(str(exc.message).split())  # aiohttp's has a caret diagram
                said = said if len(said) <= 120 else said[:117] + "..."
                record.msg, record.args = "refused a malformed request: %s", (said,)
                record.exc_info = record.exc_text = None
            return True

    server_log = logging.getLogger("aiohttp.server")
    if not any(type(f).__name__ == "OneLine" for f in server_log.filters):
        server_log.addFilter(OneLine())


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not JSON")


def _html(text: str) -> str:
    import html

    return html.escape(text, quote=True)


__all__ = [
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "INSTALL_HINT",
    "PageInput",
    "Reply",
    "WebServer",
    "require_aiohttp",
    "static_text",
]
