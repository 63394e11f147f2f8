"""``acord-bench trace``: the scripted tracer at one fixed style."""

from __future__ import annotations

import argparse
import json

from acord_bench.cli.common import FORCE_FOLDER, add_force_option, add_out_option, number_in, seed

#: --press in mm: the style axes' press range (styles.toml, 1-8 mm) with margin for a lifted
#: brush (negative: held above the paper) and for pressing past the heaviest style.
PRESS_MM = (-10.0, 12.0)
#: --pitch in degrees: the style axes' pitch (0-30 deg) with margin either way.
PITCH_DEG = 45.0
#: --speed in mm/s: well above any tracing speed the task uses (40 mm/s by default).
MAX_SPEED_MM_S = 500.0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "trace",
        help="trace a shape with the scripted tracer at a fixed style",
        description="Trace a scenario's shape at a fixed style and write "
        "DIR/painting.png and DIR/scores.json.",
    )
    p.add_argument(
        "--scenario",
        default="heart",
        help="built-in scenario name (see `acord-bench list`) or path to a scenario .toml",
    )
    p.add_argument(
        "--press",
        type=number_in(*PRESS_MM, "--press"),
        default=4.0,
        metavar="MM",
        help="how far the bristle tuft is pressed into the paper, in mm "
        "(1 light, 8 heavy; negative holds the brush above the paper)",
    )
    p.add_argument(
        "--pitch",
        type=number_in(-PITCH_DEG, PITCH_DEG, "--pitch"),
        default=0.0,
        metavar="DEG",
        help="brush tilt about its tip, in degrees (positive: handle toward robot)",
    )
    p.add_argument(
        "--speed",
        type=number_in(0, MAX_SPEED_MM_S, "--speed", above=True),
        default=40.0,
        metavar="MM_PER_S",
        help=f"tracing speed in mm/s (above 0, at most {MAX_SPEED_MM_S:g})",
    )
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--no-drag", action="store_true", help="turn bristle drag off")
    p.add_argument("--gui", action="store_true", help="show the PyBullet GUI while tracing")
    add_out_option(p, "out/trace", metavar="DIR")
    add_force_option(p, help=FORCE_FOLDER)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import math

    from acord_bench.evaluation.trace import trace
    from acord_bench.outputs import claim_folder

    claim_folder(args.out, force=args.force)  # before the episode runs: fail fast

    result = trace(
        args.scenario,
        press=args.press / 1000.0,
        pitch=math.radians(args.pitch),
        speed=args.speed / 1000.0,
        seed=args.seed,
        drag=not args.no_drag,
        gui=args.gui,
        out=args.out,
    )
    print(
        json.dumps(
            {
                k: result[k]
                for k in (
                    "scenario",
                    "coverage",
                    "consistency",
                    "centreline_error_mm",
                    "success",
                    "failure",
                    "steps",
                )
            },
            indent=2,
        )
    )
    print(f"wrote {args.out / 'painting.png'} and {args.out / 'scores.json'}")
    return 0
