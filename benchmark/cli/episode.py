"""``acord-bench episode``: one controller with one simulated user on one shape."""

from __future__ import annotations

import argparse
import json

from acord_bench.cli.common import FORCE_FOLDER, add_force_option, add_out_option, seed


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "episode",
        help="run one controller with one simulated user on a shape",
        description="Run one episode and write DIR/painting.png, "
        "DIR/style.png, DIR/scores.json, DIR/trace.csv and DIR/paint.npz (the painting "
        "and its template as arrays).",
    )
    p.add_argument(
        "--controller",
        required=True,
        help="registered controller name (see `acord-bench list`) or module:Class",
    )
    p.add_argument("--scenario", default="heart", help="scenario name or path to a .toml")
    p.add_argument("--user", default="steady", help="simulated user name or path to a .toml")
    p.add_argument("--seed", type=seed, default=0, help="0 or more (default 0)")
    p.add_argument(
        "--protocol",
        default="paper",
        help="paper (default), open, paper-dynamic, open-dynamic, or a protocol "
        ".toml (see `acord-bench run`)",
    )
    p.add_argument("--no-drag", action="store_true", help="turn bristle drag off")
    add_out_option(p, "out/episode", metavar="DIR")
    add_force_option(p, help=FORCE_FOLDER)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from acord_bench.controllers.registry import note_shadowed
    from acord_bench.errors import PluginError
    from acord_bench.jsonable import to_jsonable
    from acord_bench.metrics import EPISODE_EXTRAS, METRICS
    from acord_bench.outputs import claim_folder
    from acord_bench.protocol import load_protocol
    from acord_bench.reports.episode_files import write_episode
    from acord_bench.rollout import run_episode
    from acord_bench.scenarios.shapes import load_scenario
    from acord_bench.scenarios.users import load_user

    note_shadowed([args.controller])
    # Names and files first, then the folder, then the episode: a bad input leaves nothing.
    load_protocol(args.protocol)
    load_scenario(args.scenario)
    spec = load_user(args.user)
    claim_folder(args.out, force=args.force)
    env_kwargs = {"brush_kwargs": {"drag": False}} if args.no_drag else None
    try:
        record = run_episode(
            args.controller,
            args.scenario,
            args.user,
            args.seed,
            protocol=args.protocol,
            env_kwargs=env_kwargs,
        )
    except SystemExit as stop:  # a plug-in's sys.exit would end the command without a word
        raise PluginError(
            f"controller {args.controller!r} called sys.exit({stop.code!r}) "
            "during the episode, so nothing was written (a bug in the plug-in; "
            "a sweep records it as a failed episode)"
        ) from None
    # said once it ran: a recording its controller cannot replay is an error, and only that
    _note_replay(spec, args.controller, args.seed)
    record.config["protocol"] = _protocol_label(args.protocol, record.config)
    written = write_episode(record, args.out)
    shown = [m.name for m in METRICS] + list(EPISODE_EXTRAS)
    print(json.dumps(to_jsonable({k: record.scores[k] for k in shown}), indent=2))
    print(f"wrote {args.out}/{written[0]}, {', '.join(written[1:])}")
    return 0


def _protocol_label(spec: str, config: dict[str, object]) -> str:
    """The protocol as a sweep's rows name it: ``paper#<hash>`` for a file named like a
    built-in with other content (:func:`acord_bench.sweep.labels.label_protocols`)."""
    from acord_bench.protocol import builtin_protocols, load_protocol
    from acord_bench.sweep.labels import label_protocols

    definition = config.get("protocol_definition")
    if not isinstance(definition, dict):
        return str(config.get("protocol", spec))
    ((_, _, label),) = label_protocols([(spec, definition)], builtin_protocols(), load_protocol)
    return label


def _note_replay(spec: object, controller: str, seed: int) -> None:
    """A recording replays open loop: under another controller or seed than its session's
    (another start, another arm) it is the same inputs in another episode, not the session
    again. Said on stderr, since it is a what-if a researcher may well want."""
    import sys

    recording = getattr(spec, "recording", None)
    if recording is None:
        return
    changed = [
        f"{what} {given!r} (the session's: {was!r})"
        for what, given, was in (
            ("controller", controller, recording.controller),
            ("seed", seed, recording.seed),
        )
        if given != was
    ]
    if changed:
        print(
            f"note: replaying the recording under {' and '.join(changed)}: the same inputs in "
            "another episode, so its scores are not the session's",
            file=sys.stderr,
        )
