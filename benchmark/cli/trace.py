"""``acord-bench trace``: the scripted tracer at one fixed style."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("trace", help="trace a shape with the scripted tracer at a fixed style",
                       description="Trace a scenario's shape at a fixed style and write "
                                   "DIR/painting.png and DIR/scores.json.")
    p.add_argument("--scenario", default="heart",
                   help="built-in scenario name (heart, house) or path to a scenario .toml")
    p.add_argument("--press", type=float, default=4.0, metavar="MM",
                   help="how far the bristle tuft is pressed into the paper, in mm "
                        "(1 light, 8 heavy; negative holds the brush above the paper)")
    p.add_argument("--pitch", type=float, default=0.0, metavar="DEG",
                   help="brush tilt about its tip, in degrees (positive: handle toward robot)")
    p.add_argument("--speed", type=float, default=40.0, metavar="MM_PER_S",
                   help="tracing speed in mm/s")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-drag", action="store_true", help="turn bristle drag off")
    p.add_argument("--gui", action="store_true", help="show the PyBullet GUI while tracing")
    p.add_argument("--out", type=Path, default=Path("out/trace"), metavar="DIR")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import math

    from acord_bench.evaluation.trace import trace

    result = trace(args.scenario, press=args.press / 1000.0, pitch=math.radians(args.pitch),
                   speed=args.speed / 1000.0, seed=args.seed, drag=not args.no_drag,
                   gui=args.gui, out=args.out)
    print(json.dumps({k: result[k] for k in ("scenario", "coverage", "consistency", "success",
                                             "failure", "steps")}, indent=2))
    print(f"wrote {args.out / 'painting.png'} and {args.out / 'scores.json'}")
    return 0
