"""``acord-bench play``: a person paints with a controller in the PyBullet GUI; the session
becomes a recording that replays as a user."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from acord_bench.cli.common import add_out_option, seed

NO_DISPLAY = (
    "acord-bench {cmd}: no display (DISPLAY is unset): run it under Xvfb "
    "(xvfb-run -a acord-bench {cmd} ...), pass --direct with --script, or use the "
    "simulated users (acord-bench episode / run)"
)


def display_missing(cmd: str, args: argparse.Namespace) -> bool:
    """Say so in one line when there is no display for the GUI (and --direct is not given)."""
    if getattr(args, "direct", False) or getattr(args, "web", False) or os.environ.get("DISPLAY"):
        return False
    print(NO_DISPLAY.format(cmd=cmd), file=sys.stderr)
    return True


def speed_arg(text: str) -> float:
    """``--speed``: a number above 0 (1 real time), or ``max`` (unpaced, as ``math.inf``)."""
    if text.strip().lower() == "max":
        return math.inf
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(
            f"--speed must be a number above 0 (1 is real time, 2 twice as fast) or 'max' (as "
            f"fast as it goes), got {text!r}"
        )
    return value


def participant_arg(text: str) -> str:
    """``--participant``: a safe id (it names a folder; see :data:`PARTICIPANT_RULE`)."""
    from acord_bench.errors import BadArgumentError
    from acord_bench.human.study_design import check_participant

    try:
        return check_participant(text)
    except BadArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def optional_participant_arg(text: str) -> str:
    """``play --participant``: a safe id, or empty (no one named)."""
    return participant_arg(text) if text else ""


def add_session_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--protocol", default="paper", help="paper (default), open, or a protocol .toml")
    p.add_argument(
        "--intent",
        default=None,
        help="an intent (name or .toml) to ask the person for; shown above the "
        "paper and stored with the recording",
    )
    p.add_argument(
        "--input",
        choices=["auto", "keys", "gamepad"],
        default="auto",
        help="joystick controllers: a gamepad if one is connected (auto), or the arrow keys",
    )
    p.add_argument(
        "--script",
        type=Path,
        default=None,
        metavar="FILE",
        help="a scripted input (TOML/JSON: choice, keyframes [[t, a, b], ...]) "
        "standing in for the person",
    )
    p.add_argument(
        "--speed",
        type=speed_arg,
        default=1.0,
        help="1: real time at the control rate (default), 2 twice as fast, any "
        "number above 0; max: as fast as it goes",
    )
    p.add_argument("--direct", action="store_true", help="no GUI (PyBullet DIRECT); needs --script")
    p.add_argument("--no-questions", action="store_true", help="skip the questionnaire")
    p.add_argument(
        "--questionnaire",
        default=None,
        metavar="NAME|FILE",
        help="the questionnaire (default paper: the paper's NASA-TLX, UTAUT, its "
        "own items and, in a study, the rankings), or a .toml of the same "
        "schema (docs/human_in_the_loop.md); play asks its after-condition "
        "sections after the session, on the terminal or, with --web, in the "
        "page",
    )
    p.add_argument(
        "--web",
        action="store_true",
        help="a web page instead of the PyBullet GUI: the physics runs here "
        "(DIRECT), the person uses a browser (pip install 'acord-bench[web]')",
    )
    p.add_argument(
        "--host",
        default=None,
        help="with --web: the address to serve on (default 127.0.0.1, this machine "
        "only; 0.0.0.0 serves remote participants through the printed link)",
    )
    p.add_argument(
        "--port",
        type=port_arg,
        default=None,
        help="with --web: the port (default 8765; 0: any free port)",
    )


def port_arg(text: str) -> int:
    """``--port``: a whole number from 0 (any free port) to 65535."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(
            f"--port must be a whole number from 0 (any free port) to 65535, got {text!r}"
        )
    return value


def check_web_arguments(args: argparse.Namespace) -> None:
    """--host and --port go with --web; --web takes the person's input from the page;
    --direct (no GUI) takes it from a --script. Checked before anything runs: a study used
    to register its participant (and use up their row of the counterbalancing) first."""
    from acord_bench.errors import BadArgumentError

    if not args.web:
        given = [f"--{k}" for k in ("host", "port") if getattr(args, k) is not None]
        if given:
            raise BadArgumentError(f"{' and '.join(given)} serve the web page: add --web")
        if args.direct and args.script is None:
            raise BadArgumentError(
                "--direct has no GUI to take a person's input: add --script FILE"
            )
        return
    for switch, given in (
        ("--script", args.script is not None),
        ("--direct", args.direct),
        ("--input", args.input != "auto"),
    ):
        if given:
            raise BadArgumentError(
                f"--web takes the person's input from the page (a gamepad "
                f"if one is connected, else the arrow keys): leave out "
                f"{switch}"
            )


def web_server(args: argparse.Namespace, title: str):  # noqa: ANN201
    """The web server for ``--web`` (started by the session once it is set up)."""
    from acord_bench.human.web.server import DEFAULT_HOST, DEFAULT_PORT, WebServer

    return WebServer(
        args.host or DEFAULT_HOST, DEFAULT_PORT if args.port is None else args.port, title=title
    )


def print_link(url: str) -> None:
    print(f"open {url} in a browser (the participant's link; Ctrl-C stops)", flush=True)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "play",
        help="paint with a controller yourself, in the PyBullet GUI or a browser (--web)",
        description="Run one episode in real time with a person giving the "
        "controller its input (sliders k1/k2 for acord, a gamepad "
        "or the arrow keys for shared_autonomy, a preset menu for "
        "library); write DIR/painting.png, style.png, scores.json, "
        "trace.csv, screenshot.png and recording.json; then ask the "
        "questionnaire's after-condition items (--no-questions: "
        "none), kept in recording.json as they are given.",
    )
    p.add_argument("--controller", required=True)
    p.add_argument("--scenario", default="heart", help="scenario name or path to a .toml")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument(
        "--participant",
        type=optional_participant_arg,
        default="",
        help="the person's id, stored with the recording (letters, digits, '-', '_', '.')",
    )
    add_session_arguments(p)
    add_out_option(
        p,
        "out/play",
        metavar="DIR",
        help="a new folder (or one acord-bench made that holds no session yet)",
    )
    p.set_defaults(func=run)


def make_source(args: argparse.Namespace, kind):  # noqa: ANN001, ANN201
    from acord_bench.human.sources import Gamepad, Keyboard, ScriptedSource, gui_source

    if args.script is not None:
        return ScriptedSource.from_file(args.script)
    if kind.value == "joystick" and args.input != "auto":
        return Gamepad() if args.input == "gamepad" else Keyboard()
    return gui_source(kind)


def questionnaire_arg(args: argparse.Namespace) -> str | None:
    """``play``'s questionnaire: ``--questionnaire`` (default paper), None with
    ``--no-questions`` (the two together are refused: one says ask, the other do not)."""
    from acord_bench.errors import BadArgumentError

    if args.no_questions:
        if args.questionnaire is not None:
            raise BadArgumentError(
                "--questionnaire names what to ask and --no-questions asks nothing: leave one out"
            )
        return None
    return args.questionnaire or "paper"


def run(args: argparse.Namespace) -> int:
    check_web_arguments(args)
    questionnaire = questionnaire_arg(args)
    if args.web:
        return run_web(args)
    if display_missing("play", args):
        return 2
    from acord_bench.controllers.registry import make_controller
    from acord_bench.human.session import play
    from acord_bench.scenarios.inputs import InputKind

    kind = InputKind(make_controller(args.controller).input_kind)
    source = make_source(args, kind)
    session = play(
        args.controller,
        args.scenario,
        out=args.out,
        source=source,
        protocol=args.protocol,
        seed=args.seed,
        intent=args.intent,
        gui=not args.direct,
        speed=args.speed,
        questions=questionnaire is not None,
        questionnaire=questionnaire or "paper",
        participant=args.participant,
    )
    _print_scores(session)
    print(
        f"wrote {args.out}/painting.png, style.png, scores.json, trace.csv, recording.json"
        + ("" if args.direct else ", screenshot.png")
    )
    print(
        f"replay it: acord-bench episode --controller {args.controller} --scenario "
        f"{args.scenario} --seed {args.seed} --protocol {args.protocol} "
        f"--user {args.out}/recording.json --out DIR"
    )
    return 0


def run_web(args: argparse.Namespace) -> int:
    from acord_bench.human.web.flow import play_session

    server = web_server(args, "acord-bench play")
    try:
        session, _ = play_session(
            args.controller,
            args.scenario,
            out=args.out,
            server=server,
            protocol=args.protocol,
            seed=args.seed,
            intent=args.intent,
            speed=args.speed,
            participant=args.participant,
            questionnaire=questionnaire_arg(args),
            ready=print_link,
        )
    finally:
        server.close()
    _print_scores(session)
    print(f"wrote {args.out}/painting.png, style.png, scores.json, trace.csv, recording.json")
    print(
        f"replay it: acord-bench episode --controller {args.controller} --scenario "
        f"{args.scenario} --seed {args.seed} --protocol {args.protocol} "
        f"--user {args.out}/recording.json --out DIR"
    )
    return 0


def _print_scores(session: Any) -> None:
    """The session's scores; and, where it ended before the shape was painted, why."""

    from acord_bench.human.session import ended_early
    from acord_bench.jsonable import to_jsonable
    from acord_bench.metrics import METRICS

    scores = session.record.scores
    print(json.dumps(to_jsonable({m.name: scores[m.name] for m in METRICS}), indent=2))
    if not session.record.success:
        failure = session.record.failure
        print(f"the session ended early: {failure} ({ended_early(failure)})")
