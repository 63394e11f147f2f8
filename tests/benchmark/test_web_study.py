"""The browser study (``acord-bench study --web``, ``play --web``): a participant taken from
the consent form to the last ranking in headless Chromium (Playwright), ACORD's sliders
moved with the mouse, the joystick through the arrow keys and the Gamepad API, a preset
picked from the menu; then every recording replays to the scores the session reported.

Chromium is Debian's (``/usr/bin/chromium``); no browser is ever downloaded.
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

CHROMIUM = "/usr/bin/chromium"
_DATA = Path(__file__).parent / "data"
# A pad the page's Gamepad API finds: the left stick pushed up (press in) and a little right.
FAKE_PAD = """
window.__pad = null;
Object.defineProperty(navigator, "getGamepads", {
  value: () => (window.__pad ? [window.__pad] : []), configurable: true});
"""
PAD_AXES = (0.4, -0.8)  # axes[0] right, axes[1] up: the input is [-axes[1], axes[0]]


def _browser_or_skip() -> Any:
    pytest.importorskip(
        "aiohttp", reason="the web study needs aiohttp: pip install 'acord-bench[web]'"
    )
    sync_api = pytest.importorskip(
        "playwright.sync_api",
        reason="the browser test needs playwright: pip install 'acord-bench[heavy]'",
    )
    if not os.access(CHROMIUM, os.X_OK):
        pytest.skip(
            f"{CHROMIUM} is missing (apt-get install chromium): the browser test runs "
            "Debian's Chromium and never downloads one"
        )
    return sync_api


def _comparable(scores: dict) -> dict:
    return {k: v for k, v in scores.items() if k not in ("wall_time_s", "config", "user")}


class Command:
    """``acord-bench ...`` in a subprocess, its output read line by line as it comes."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "acord_bench.cli", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)
        self.lines.put("")

    def link(self, timeout: float = 120.0) -> str:
        """The link the command prints."""
        while True:
            try:
                line = self.lines.get(timeout=timeout)
            except queue.Empty:
                self.stop()
                raise AssertionError("no link printed; output:\n" + "".join(self.seen)) from None
            self.seen.append(line)
            if not line:
                raise AssertionError(
                    "the command ended before printing its link:\n" + "".join(self.seen)
                )
            words = [w for w in line.split() if w.startswith("http://")]
            if words:
                return words[0]

    def finish(self, timeout: float = 120.0) -> str:
        rc = self.proc.wait(timeout=timeout)
        while True:
            line = self.lines.get(timeout=10)
            if not line:
                break
            self.seen.append(line)
        out = "".join(self.seen)
        assert rc == 0, out[-4000:]
        return out

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=30)


def _wait_screen(page: Any, after: int, timeout_ms: float = 120_000) -> tuple[int, str, str]:
    """Wait for a screen newer than ``after``; returns its id, kind and state."""
    page.wait_for_function(
        "n => Number(document.body.dataset.screenId || 0) > n", arg=after, timeout=timeout_ms
    )
    data = page.evaluate("({...document.body.dataset})")
    return int(data["screenId"]), data["kind"], data.get("state", "")


def _drag_range(page: Any, selector: str, to: float, start: float = 0.5) -> None:
    """Drag a range input's thumb with the mouse from ``start`` to ``to`` of its width."""
    box = page.locator(selector).bounding_box()
    assert box is not None, selector
    y = box["y"] + box["height"] / 2
    # the thumb's centre runs over the track less half a thumb at either end
    pad = 8.0

    def x(f: float) -> float:
        return box["x"] + pad + f * (box["width"] - 2 * pad)

    page.mouse.move(x(start), y)
    page.mouse.down()
    page.mouse.move(x(to), y, steps=8)
    page.mouse.up()


def _wait_sent(page: Any, values: list[float]) -> None:
    """Wait until the page has sent ``values`` as the controls' state (so the session's
    first step reads them: the page's messages arrive in the order sent)."""
    page.wait_for_function(
        "v => document.body.dataset.input === JSON.stringify(v)", arg=values, timeout=30_000
    )


def _fill_form(page: Any, shot: Any) -> dict[str, Any]:
    """Answer every item of the form shown, by its kind; returns what was given."""
    given: dict[str, Any] = {}
    items = page.locator("form .item")
    for i in range(items.count()):
        item = items.nth(i)
        item_id = (item.get_attribute("id") or "")[len("item-") :]
        kind = item.get_attribute("data-kind")
        if kind == "likert":
            radios = item.locator("input[type=radio]")
            pick = min(3, radios.count()) - 1  # the third point (or the last of fewer)
            radios.nth(pick).check()
            given[item_id] = pick + 1
        elif kind == "tlx":
            item.locator("input[type=range]").fill("35")
            given[item_id] = 35
        elif kind == "number":
            item.locator("input[type=number]").fill("4")
            given[item_id] = 4
        elif kind == "choice":
            labels = item.locator(".choices label")
            texts = [labels.nth(j).inner_text().strip() for j in range(labels.count())]
            pick = next((j for j, t in enumerate(texts) if t.startswith("I agree")), 0)
            labels.nth(pick).locator("input").check()
            given[item_id] = texts[pick]
        elif kind == "text":
            item.locator("textarea").fill("Clear enough.")
            given[item_id] = "Clear enough."
        elif kind == "ranking":
            rows = item.locator("tbody tr")
            ranks = {}
            for r in range(rows.count()):
                row = rows.nth(r)
                row.locator("input[type=radio]").nth(r).check()
                ranks[row.get_attribute("data-option")] = r + 1
            given[item_id] = ranks
        else:
            raise AssertionError(f"an item of unknown kind {kind!r} on the page")
    shot("form")
    page.click("#submit")
    return given


def test_web_study_from_consent_to_the_last_ranking_and_its_replays(tmp_path: Path) -> None:
    sync_api = _browser_or_skip()
    from acord_bench.rollout import run_episode

    # short strokes (about 1.3 s each at the control rate): the line's half, and a practice
    # shape of its own, the same turned
    short = (
        (_DATA / "line.toml")
        .read_text(encoding="utf-8")
        .replace("[[-30, 0], [30, 0]]", "[[-15, 0], [15, 0]]")
    )
    line = tmp_path / "line.toml"
    line.write_text(short, encoding="utf-8")
    practice = tmp_path / "practice.toml"
    practice.write_text(
        short.replace('name = "line"', 'name = "practice"').replace(
            "rotation_deg = 0.0", "rotation_deg = 90.0"
        ),
        encoding="utf-8",
    )
    out = tmp_path / "study"
    # ACORD_WEB_SHOTS=DIR keeps a screenshot of every step there (to look at the pages)
    shots = Path(os.environ["ACORD_WEB_SHOTS"]) if os.environ.get("ACORD_WEB_SHOTS") else None
    if shots is not None:
        shots.mkdir(parents=True, exist_ok=True)
    cmd = Command(
        "study",
        "--web",
        "--port",
        "0",
        "--participant",
        "P01",
        "--controllers",
        "acord,shared_autonomy,library",
        "--scenarios",
        str(line),
        "--practice-scenarios",
        str(practice),
        "--out",
        str(out),
    )
    answers: list[tuple[str, str, dict[str, Any]]] = []
    sessions: list[tuple[str, str]] = []
    try:
        link = cmd.link()
        assert link.startswith("http://127.0.0.1:") and "key=" in link
        # without the link's key the page is refused
        bare = link.split("?")[0]
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(bare, timeout=30)
        assert refused.value.code == 403
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True)
            page = browser.new_page(viewport={"width": 1200, "height": 860})
            page.add_init_script(FAKE_PAD)
            errors: list[str] = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            count = [0]

            def shot(name: str) -> None:
                count[0] += 1
                if shots is not None:
                    page.screenshot(path=str(shots / f"{count[0]:02d}-{name}.png"), full_page=True)

            page.goto(link)
            reloaded = False
            last, kind, state = _wait_screen(page, 0)
            # the consent form refuses to go on unanswered, and says which item
            assert kind == "form" and page.locator("#form-consent").count() == 1
            page.click("#submit")
            last, kind, state = _wait_screen(page, last)
            assert page.locator("#item-consent.bad .err").count() == 1
            shot("consent-unanswered")
            while True:
                heading = page.inner_text("#heading")
                if kind == "form":
                    form_id = (page.locator("form").get_attribute("id") or "")[len("form-") :]
                    title = page.inner_text("form h1")
                    if page.locator("form .about").count():
                        title += " " + page.inner_text("form .about")
                    answers.append((form_id, title, _fill_form(page, shot)))
                elif kind == "menu":
                    shot("menu")
                    page.click("#preset-3")
                    sessions.append((heading, "menu"))
                elif kind == "session" and state == "ready":
                    input_kind = page.evaluate(
                        "document.querySelector('#k1') ? 'sliders' : 'joystick'"
                    )
                    sessions.append((heading, input_kind))
                    if input_kind == "sliders":
                        # set the sliders before starting, then move k1 again while it paints
                        _drag_range(page, "#k1", 0.85)
                        _drag_range(page, "#k2", 0.2)
                        shot("sliders-set")
                        page.click("#start")
                        _drag_range(page, "#k1", 0.3, start=0.85)
                    elif "Practice" in heading:  # the arrow keys
                        page.keyboard.down("ArrowUp")
                        _wait_sent(page, [1, 0])
                        page.click("#start")
                    else:  # a gamepad, through the Gamepad API
                        page.evaluate(
                            "axes => { window.__pad = {id: 'test pad', "
                            "connected: true, axes, buttons: []}; }",
                            list(PAD_AXES),
                        )
                        _wait_sent(page, [-PAD_AXES[1], PAD_AXES[0]])
                        shot("gamepad")
                        page.click("#start")
                    page.wait_for_function(
                        "document.body.dataset.state === 'finished'", timeout=120_000
                    )
                    page.keyboard.up("ArrowUp")
                    page.evaluate("() => { window.__pad = null; }")
                    last, kind, state = (
                        int(page.evaluate("document.body.dataset.screenId")),
                        "session",
                        "finished",
                    )
                    continue
                elif kind == "session" and state == "finished":
                    shot("finished")
                    page.click("#next-box button")
                elif kind == "message" and page.locator("#continue").count():
                    shot("next")
                    if not reloaded:  # a page closed and opened again shows where it was
                        reloaded = True
                        page.reload()
                        page.wait_for_function(
                            "n => document.body.dataset.screenId == n",
                            arg=str(last),
                            timeout=60_000,
                        )
                        assert page.evaluate("document.body.dataset.kind") == "message"
                    page.click("#continue")
                elif kind == "message" and "Thank you" in page.inner_text("main h1"):
                    shot("thanks")
                    break
                # else: a menu session running, "one moment": wait for what comes next
                last, kind, state = _wait_screen(page, last)
            assert errors == [], errors
            browser.close()
        cmd.finish()
    finally:
        cmd.stop()

    # the person's plan: a practice run and a trial per condition, in their order
    person = json.loads((out / "P01" / "participant.json").read_text(encoding="utf-8"))
    assert person["finished"] and not person["withdrawn"]
    assert person["consent"]["given"]
    assert len(sessions) == 6, sessions
    assert {t["folder"] for t in person["trials"]} == {
        "practice-acord",
        "practice-shared_autonomy",
        "practice-library",
    } | {f"{i + 1:02d}-{c}-line" for i, c in enumerate(person["order"])}
    assert all(t["recorded"] for t in person["trials"])
    # every answer given on the page is in the record, the rankings included
    forms = [form for form, _, _ in answers]
    assert forms[:2] == ["consent", "background"] and forms[-2:] == ["rankings", "comments"]
    given = {form: answer for form, _, answer in answers}
    assert person["sections"]["background"]["answers"] == given["background"]
    assert person["sections"]["rankings"]["answers"] == given["rankings"]
    assert sorted(given["rankings"]["rank_preference"]) == ["acord", "library", "shared_autonomy"]
    # each condition's questionnaires, asked after its trials, about it by its input
    mechanism = {"acord": "sliders", "shared_autonomy": "joystick", "library": "style menu"}
    after = [(title, answer) for form, title, answer in answers if form == "tlx"]
    assert len(after) == 3
    for condition, (title, answer) in zip(person["order"], after):
        assert mechanism[condition] in title, title
        assert person["conditions"][condition]["tlx"]["answers"] == answer

    recordings = {
        t["folder"]: json.loads(
            (out / "P01" / t["folder"] / "recording.json").read_text(encoding="utf-8")
        )
        for t in person["trials"]
    }
    # the sliders moved with the mouse: set before the start (k1 high, k2 low) from step 0
    acord = next(r for f, r in recordings.items() if f.endswith("-acord-line"))
    k1, k2 = acord["inputs"][0]
    assert k1 > 0.7 and k2 < 0.35, acord["inputs"][:3]
    assert acord["source"] == "web-sliders"
    # the arrow keys in practice, the gamepad in the trial
    keys = recordings["practice-shared_autonomy"]["inputs"]
    assert keys[0] == [1.0, 0.0], keys[:3]
    pad = next(r for f, r in recordings.items() if f.endswith("-shared_autonomy-line"))
    assert pad["inputs"][0] == pytest.approx([-PAD_AXES[1], PAD_AXES[0]]), pad["inputs"][:3]
    library = next(r for f, r in recordings.items() if f.endswith("-library-line"))
    assert library["menu_choice"] == 2
    # every session measured its real-time pace and stamped its inputs
    for rec in recordings.values():
        assert rec["realtime"]["factor"] is not None and rec["realtime"]["factor"] > 0
        assert len(rec["wall_t"]) == len(rec["inputs"])

    # every recording replays, as a user, to the scores the session reported
    for folder, rec in recordings.items():
        where = out / "P01" / folder
        replay = run_episode(
            rec["controller"],
            rec["scenario"],
            str(where / "recording.json"),
            seed=rec["seed"],
            protocol=rec["protocol"],
        )
        assert _comparable(replay.scores) == _comparable(rec["scores"]), folder
        reported = json.loads((where / "scores.json").read_text(encoding="utf-8"))
        assert {k: replay.scores[k] for k in ("coverage", "consistency")} == {
            k: reported[k] for k in ("coverage", "consistency")
        }


def test_play_web_asks_the_questionnaire_in_the_page(tmp_path: Path) -> None:
    """``play --web``: the session, then the questionnaire's after-condition sections as the
    page's forms (an unanswered one refused, naming its items), every answer kept in
    recording.json, which replays to the session's scores."""
    sync_api = _browser_or_skip()
    from acord_bench.rollout import run_episode

    line = tmp_path / "line.toml"
    line.write_text(
        (_DATA / "line.toml")
        .read_text(encoding="utf-8")
        .replace("[[-30, 0], [30, 0]]", "[[-15, 0], [15, 0]]"),
        encoding="utf-8",
    )
    out = tmp_path / "play"
    cmd = Command(
        "play",
        "--web",
        "--port",
        "0",
        "--controller",
        "acord",
        "--scenario",
        str(line),
        "--seed",
        "2",
        "--out",
        str(out),
    )
    given: dict[str, dict[str, Any]] = {}
    titles: list[str] = []
    try:
        link = cmd.link()
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True)
            page = browser.new_page(viewport={"width": 1200, "height": 860})
            errors: list[str] = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.goto(link)
            last, kind, state = _wait_screen(page, 0)
            assert (kind, state) == ("session", "ready")
            _drag_range(page, "#k1", 0.8)
            page.click("#start")
            page.wait_for_function("document.body.dataset.state === 'finished'", timeout=120_000)
            last = int(page.evaluate("document.body.dataset.screenId"))
            page.click("#next-box button")
            last, kind, _ = _wait_screen(page, last)
            refused = False
            while kind == "form":
                form_id = (page.locator("form").get_attribute("id") or "")[len("form-") :]
                if not refused:  # sent unanswered: every required item marked
                    refused = True
                    page.click("#submit")
                    last, kind, _ = _wait_screen(page, last)
                    assert page.locator("form .item.bad").count() >= 6
                titles.append(page.inner_text("form .about"))
                given[form_id] = _fill_form(page, lambda name: None)
                last, kind, _ = _wait_screen(page, last)
            assert kind == "message" and "Thank you" in page.inner_text("main h1")
            assert errors == [], errors
            browser.close()
        cmd.finish()
    finally:
        cmd.stop()
    assert list(given) == ["tlx", "utaut", "paper_items"]
    assert all("sliders" in title for title in titles), titles
    rec = json.loads((out / "recording.json").read_text(encoding="utf-8"))
    assert rec["survey"]["complete"] is True and rec["survey"]["questionnaire"] == "paper"
    assert rec["survey"]["answers"] == given
    assert rec["inputs"][0][0] > 0.7  # k1, set with the mouse before the start
    replay = run_episode("acord", str(line), str(out / "recording.json"), seed=2)
    from acord_bench.jsonable import to_jsonable  # (the file's JSON: NaN as null)

    assert to_jsonable(_comparable(replay.scores)) == _comparable(rec["scores"])


def test_web_switches_are_checked(tmp_path: Path) -> None:
    pytest.importorskip(
        "aiohttp", reason="the web study needs aiohttp: pip install 'acord-bench[web]'"
    )
    cli = [sys.executable, "-m", "acord_bench.cli"]

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([*cli, *args], capture_output=True, text=True, timeout=120)

    done = run("play", "--controller", "acord", "--port", "9", "--out", str(tmp_path / "a"))
    assert done.returncode == 2 and "--port serve the web page: add --web" in done.stderr
    done = run(
        "play", "--controller", "acord", "--web", "--script", "x.toml", "--out", str(tmp_path / "b")
    )
    assert done.returncode == 2 and "leave out --script" in done.stderr
    done = run("play", "--controller", "acord", "--web", "--port", "70000")
    assert done.returncode == 2 and "--port must be a whole number" in done.stderr


def test_a_port_in_use_is_a_clear_error() -> None:
    pytest.importorskip(
        "aiohttp", reason="the web study needs aiohttp: pip install 'acord-bench[web]'"
    )
    from acord_bench.errors import BadArgumentError
    from acord_bench.human.web.server import WebServer

    with WebServer(port=0) as first:
        first.start()
        with pytest.raises(BadArgumentError, match="choose another --port"):
            WebServer(port=first.port).start()


@settings(max_examples=200, deadline=None)
@given(
    st.recursive(
        st.none() | st.booleans() | st.integers() | st.floats() | st.text(),
        lambda inner: (
            st.lists(inner, max_size=4)
            | st.dictionaries(
                st.sampled_from(["type", "values", "device", "screen", "action", "data", "x"]),
                inner,
                max_size=5,
            )
            | st.fixed_dictionaries(
                {
                    "type": st.sampled_from(["input", "reply"]),
                    "values": inner,
                    "screen": inner,
                    "action": inner,
                }
            )
        ),
        max_leaves=12,
    )
)
@example({"type": "input", "values": [0.25, 0.75], "device": "sliders"})
@example({"type": "input", "values": [float("nan"), 0.5]})
@example({"type": "input", "values": [True, 0.5]})
def test_what_a_page_sends_is_taken_only_when_well_formed(message: Any) -> None:
    """Whatever a page sends over the WebSocket, the server never fails on it, and takes as
    the controls' state only two finite numbers (the session clips them to the device)."""
    import math

    from acord_bench.human.web.server import WebServer

    server = WebServer(port=0)
    text = json.dumps(message)  # Python's JSON: NaN and Infinity as a browser cannot send
    server._receive(text)  # the WebSocket handler's parse, without a socket
    got = server.latest_input()
    if got is not None:
        assert isinstance(message, dict) and message["type"] == "input"
        assert len(got.values) == 2 and all(math.isfinite(v) for v in got.values)
        assert list(got.values) == message["values"]
    if message == {"type": "input", "values": [0.25, 0.75], "device": "sliders"}:
        assert got is not None and got.device == "sliders"


@pytest.mark.parametrize(
    "text",
    [
        '{"type": "reply", "screen": 1, "action": "submit", "data": {"tlx_mental": NaN}}',
        '{"type": "reply", "screen": 1, "action": "choose", "data": Infinity}',
        '{"type": "input", "values": [1' + "0" * 400 + ", 0.5]}",
        '{"type": "reply", "screen": 1, "action": "x", "data": '
        + "[" * 100_000
        + "]" * 100_000
        + "}",
    ],
)
def test_a_page_message_a_browser_cannot_send_is_dropped(text: str) -> None:
    """NaN and Infinity (which Python's JSON reads, and a reply echoes back to the page, whose
    strict JSON then ended the session), a 400-digit number, JSON nested past the recursion
    limit: each is dropped as junk is, and the server goes on."""
    from acord_bench.human.web.server import WebServer

    server = WebServer(port=0)
    server._receive(text)
    assert server.latest_input() is None
    assert server._replies.empty()


def test_a_bad_key_or_a_malformed_request_is_refused_in_one_line(caplog) -> None:  # noqa: ANN001
    """A key with a non-ASCII character was a 500 and a traceback (compare_digest takes no
    such str); a request no browser sends (a URL past aiohttp's limit) was a 400 logged with
    its traceback, which a scanner of a served port fills the console with."""
    import logging
    import socket
    import urllib.error
    import urllib.request

    from acord_bench.human.web.server import WebServer

    pytest.importorskip(
        "aiohttp", reason="the web study needs aiohttp: pip install 'acord-bench[web]'"
    )
    with WebServer(port=0) as server:
        server.start()
        base = f"http://127.0.0.1:{server.port}"
        for path in ("/?key=%C3%A9", "/ws?key=%ff", "/?key=%E2%82%AC"):
            with pytest.raises(urllib.error.HTTPError) as refused:
                urllib.request.urlopen(base + path, timeout=30)
            assert refused.value.code == 403, path
        caplog.set_level(logging.INFO, logger="aiohttp.server")
        with socket.create_connection(("127.0.0.1", server.port), timeout=30) as conn:
            conn.sendall(b"GET /" + b"a" * 9000 + b" HTTP/1.1\r\nHost: x\r\n\r\n")
            assert conn.recv(64).split(b" ")[1] == b"400"
        said = [r for r in caplog.records if r.name == "aiohttp.server"]
        assert said and all(r.exc_info is None and "\n" not in r.getMessage() for r in said)
        assert "refused a malformed request" in said[0].getMessage()
        server._receive('{"type": "reply", "screen": true, "action": "start"}')
        assert server._replies.empty()  # true is no screen's id


def test_two_pages_in_use_never_alternate_the_input() -> None:
    """Two pages a person had both used each sent their controls 20 times a second, and the
    recording flipped between them every 50 ms. The page moved last holds the controls: the
    other's state is not taken until its own are moved; ticks say who holds them."""
    from acord_bench.human.web.server import WebServer

    server = WebServer(port=0)

    def sent(page: int, values: list[float], moved: bool) -> None:
        text = json.dumps({"type": "input", "values": values, "moved": moved})
        server._receive(text, page)

    def taken() -> tuple[float, float]:
        got = server.latest_input()
        assert got is not None
        return got.values

    sent(1, [0.9, 0.5], True)
    sent(2, [0.5, 0.2], False)  # page 2's periodic state: page 1 holds the controls
    assert taken() == (0.9, 0.5)
    sent(2, [0.5, 0.2], True)  # moved on page 2: it takes them over
    sent(1, [0.9, 0.5], False)
    assert taken() == (0.5, 0.2)
    server.clear_input()  # a new session: whichever page moves first
    sent(1, [0.3, 0.3], False)
    assert taken() == (0.3, 0.3)


def test_a_link_to_a_server_on_every_interface_names_the_machine(monkeypatch) -> None:  # noqa: ANN001
    """Where the resolver gives "localhost" for the fully qualified name, the link names
    the host name, which another machine on the network can reach."""
    import socket

    from acord_bench.human.web import server

    monkeypatch.setattr(socket, "getfqdn", lambda *a: "localhost")
    monkeypatch.setattr(socket, "gethostname", lambda: "vm")
    assert server._link_host("0.0.0.0") == "vm"
    monkeypatch.setattr(socket, "getfqdn", lambda *a: "lab-7.example.org")
    assert server._link_host("::") == "lab-7.example.org"
    monkeypatch.setattr(socket, "getfqdn", lambda *a: "localhost")
    monkeypatch.setattr(socket, "gethostname", lambda: "localhost")
    assert server._link_host("0.0.0.0") == "localhost"
    assert server._link_host("127.0.0.1") == "127.0.0.1" and server._link_host("::1") == "[::1]"


def test_a_second_page_on_the_link_never_drives_the_robot(tmp_path: Path) -> None:
    """An experimenter watching the session on a second page used to send that page's idle
    sliders every 50 ms, over the participant's: the recording flipped between the two. A
    page sends its controls only once a person has used them."""
    sync_api = _browser_or_skip()
    line = tmp_path / "line.toml"
    line.write_text((_DATA / "line.toml").read_text(encoding="utf-8"), encoding="utf-8")
    out = tmp_path / "play"
    cmd = Command(
        "play", "--web", "--port", "0", "--controller", "acord", "--scenario", str(line),
        "--no-questions", "--out", str(out),
    )  # fmt: skip
    try:
        link = cmd.link()
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True)
            page = browser.new_page(viewport={"width": 1200, "height": 860})
            watcher = browser.new_page(viewport={"width": 1200, "height": 860})
            page.goto(link)
            watcher.goto(link)
            _wait_screen(page, 0)
            _wait_screen(watcher, 0)
            _drag_range(page, "#k1", 0.9)
            page.click("#start")
            page.wait_for_function("document.body.dataset.state === 'finished'", timeout=120_000)
            last = int(page.evaluate("document.body.dataset.screenId"))
            page.click("#next-box button")
            _wait_screen(page, last)
            browser.close()
        cmd.finish()
    finally:
        cmd.stop()
    rec = json.loads((out / "recording.json").read_text(encoding="utf-8"))
    k1 = [step[0] for step in rec["inputs"]]
    assert min(k1) > 0.8, sorted(set(round(v, 2) for v in k1))  # the participant's, every step


def test_a_page_left_open_through_a_stop_goes_on_after_resume(tmp_path: Path) -> None:
    """The study's process stopped (a crash, Ctrl-C) while a person was typing into a form:
    the page, left open, reconnects to ``--resume`` on the same port with what they typed
    still there, and their reply is taken (the key kept in their folder). A page whose link
    the server no longer knows (another participant's session now) says its link has ended
    instead of reconnecting forever."""
    sync_api = _browser_or_skip()
    line = tmp_path / "line.toml"
    line.write_text((_DATA / "line.toml").read_text(encoding="utf-8"), encoding="utf-8")
    out = tmp_path / "study"

    def study(participant: str, port: str, *extra: str) -> Command:
        return Command(
            "study", "--web", "--port", port, "--participant", participant, "--controllers",
            "acord,shared_autonomy,library", "--scenarios", str(line), "--no-practice",
            "--out", str(out), *extra,
        )  # fmt: skip

    first = study("P1", "0")
    commands = [first]
    try:
        link = first.link()
        port = link.split(":")[2].split("/")[0]
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True)
            page = browser.new_page(viewport={"width": 1200, "height": 860})
            page.goto(link)
            page.wait_for_selector("form#form-consent")
            agree = page.locator("form .choices label", has_text="I agree").locator("input")
            agree.check()
            first.stop()  # killed with the answer typed, not sent
            page.wait_for_function("document.getElementById('link').classList.contains('down')")
            again = study("P1", port, "--resume")
            commands.append(again)
            assert again.link() == link  # the same link: the page's own
            page.wait_for_function("document.getElementById('link').textContent === 'connected'")
            assert agree.is_checked()  # what the person gave is still on the page
            before = int(page.evaluate("document.body.dataset.screenId"))
            page.click("#submit")
            _wait_screen(page, before)
            assert page.locator("form#form-background").count() == 1
            again.stop()
            other = study("P2", port)
            commands.append(other)
            assert other.link() != link
            page.wait_for_function(
                "document.getElementById('link').textContent === 'this link has ended'",
                timeout=60_000,
            )
            assert "ask the researcher for the new link" in page.inner_text("main")
            browser.close()
    finally:
        for cmd in commands:
            cmd.stop()
    record = json.loads((out / "P1" / "participant.json").read_text(encoding="utf-8"))
    assert record["consent"]["given"] is True


def test_the_style_asked_for_is_shown_before_the_start(tmp_path: Path) -> None:
    """'Set the controls as you like, then press Start': with an intent, the page says what
    style is asked for at the start before the person starts (it showed only once running,
    too late to set the sliders to it)."""
    sync_api = _browser_or_skip()
    from acord_bench.scenarios.styles import load_styles
    from acord_bench.scenarios.users import load_intent

    press, _ = load_intent("return", load_styles()).at(0.0, 0.0)
    line = tmp_path / "line.toml"
    line.write_text((_DATA / "line.toml").read_text(encoding="utf-8"), encoding="utf-8")
    cmd = Command(
        "play", "--web", "--port", "0", "--controller", "acord", "--scenario", str(line),
        "--intent", "return", "--no-questions", "--out", str(tmp_path / "play"),
    )  # fmt: skip
    try:
        link = cmd.link()
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True)
            page = browser.new_page(viewport={"width": 1200, "height": 860})
            page.goto(link)
            page.wait_for_function("document.body.dataset.state === 'ready'", timeout=120_000)
            page.wait_for_selector("#status .asked")
            asked = " ".join(page.inner_text("#status .asked").split())
            assert asked.startswith(f"asked: press {1000 * press:.1f} mm pitch "), asked
            browser.close()
    finally:
        cmd.stop()
