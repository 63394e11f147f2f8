"""The ``acord-bench`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from acord_bench.errors import AcordBenchError


def _add_trace(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("trace", help="trace a shape with the scripted tracer at a fixed style",
                       description="Trace a scenario's shape at a fixed style and write "
                                   "DIR/painting.png and DIR/scores.json.")
    p.add_argument("--scenario", default="heart",
                   help="built-in scenario name (heart, house) or path to a scenario .toml")
    p.add_argument("--height", type=float, default=4.0, metavar="MM",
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
    p.set_defaults(func=_cmd_trace)


def _cmd_trace(args: argparse.Namespace) -> int:
    import math

    from acord_bench.cli.trace_cmd import trace

    result = trace(args.scenario, press=args.height / 1000.0, pitch=math.radians(args.pitch),
                   speed=args.speed / 1000.0, seed=args.seed, drag=not args.no_drag,
                   gui=args.gui, out=args.out)
    print(json.dumps({k: result[k] for k in ("scenario", "coverage", "consistency", "success",
                                             "failure", "steps")}, indent=2))
    print(f"wrote {args.out / 'painting.png'} and {args.out / 'scores.json'}")
    return 0


def _add_speed(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("speed", help="measure env steps/s (with and without paint) and "
                                     "milliseconds per consistency score")
    p.add_argument("--scenario", default="heart")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="also write the measurements as JSON here")
    p.set_defaults(func=_cmd_speed)


def _cmd_speed(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.speed import measure_scene_speed

    report = measure_scene_speed(args.scenario, steps=args.steps)
    print(json.dumps(report, indent=2))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2) + "\n")
    return 0


def _add_episode(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("episode", help="run one controller with one simulated user on a shape",
                       description="Run one episode and write DIR/painting.png, "
                                   "DIR/scores.json and DIR/trace.csv.")
    p.add_argument("--controller", required=True,
                   help="registered controller name (see `acord-bench list`) or module:Class")
    p.add_argument("--scenario", default="heart", help="scenario name or path to a .toml")
    p.add_argument("--user", default="steady", help="simulated user name or path to a .toml")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-drag", action="store_true", help="turn bristle drag off")
    p.add_argument("--out", type=Path, default=Path("out/episode"), metavar="DIR")
    p.set_defaults(func=_cmd_episode)


def _cmd_episode(args: argparse.Namespace) -> int:
    from acord_bench.rollout import run_episode

    env_kwargs = {"brush_kwargs": {"drag": False}} if args.no_drag else None
    result = run_episode(args.controller, args.scenario, args.user, args.seed,
                         env_kwargs=env_kwargs)
    result.save(args.out)
    shown = ("coverage", "consistency", "success", "failure", "steps", "intent_error",
             "effort", "style_range")
    print(json.dumps({k: result.scores[k] for k in shown}, indent=2))
    print(f"wrote {args.out}/painting.png, scores.json, trace.csv")
    return 0


def _add_list(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("list", help="list the known controllers, scenarios, users and styles")
    p.set_defaults(func=_cmd_list)


def _cmd_list(args: argparse.Namespace) -> int:
    from acord_bench.controllers.registry import available
    from acord_bench.scenarios.shapes import builtin_scenarios, load_scenario
    from acord_bench.scenarios.styles import load_styles
    from acord_bench.scenarios.users import builtin_users, load_user

    print("controllers:")
    for name, target in available().items():
        print(f"  {name:18s} {target}")
    print("scenarios:")
    for name in builtin_scenarios():
        print(f"  {name:18s} {load_scenario(name).description}")
    print("users:")
    for name in builtin_users():
        print(f"  {name:18s} {getattr(load_user(name), 'description', '')}")
    print("styles:")
    for s in load_styles().presets:
        print(f"  {s.name:18s} press {s.press_mm:.0f} mm, pitch {s.pitch_deg:.0f} deg")
    return 0


def _add_scene_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("scene-report", help="trace the showcase matrix (shapes x press x pitch "
                                            "x drag), measure speed, write a markdown report")
    p.add_argument("--out", type=Path, default=Path("results/scene.md"), metavar="FILE")
    p.add_argument("--no-speed", action="store_true", help="skip the speed measurement")
    p.set_defaults(func=_cmd_scene_report)


def _cmd_scene_report(args: argparse.Namespace) -> int:
    from acord_bench.reports.scene import main_report

    path = main_report(args.out, with_speed=not args.no_speed)
    print(f"wrote {path}")
    return 0


def _csv(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _seeds(text: str) -> list[int]:
    """``5`` means seeds 0..4; ``0,3,7`` or ``2-5`` name them."""
    try:
        if "," in text:
            return [int(t) for t in _csv(text)]
        if "-" in text[1:]:
            lo, hi = text.split("-", 1)
            return list(range(int(lo), int(hi) + 1))
        return list(range(int(text)))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--seeds takes a count (5), a list (0,3,7) or a range (2-5), got {text!r}"
        ) from None


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="the leaderboard: every controller x scenario x user x seed",
                       description="Run a sweep (resumable: episodes already in DIR's store "
                                   "are not run again) and write DIR/leaderboard.md, "
                                   "DIR/results.csv and DIR/report/index.html.")
    p.add_argument("--controllers", type=_csv, default=None,
                   help="comma-separated names or module:Class (default: every registered)")
    p.add_argument("--scenarios", type=_csv, default=["heart", "house"],
                   help="comma-separated scenario names or .toml paths (default: heart,house)")
    p.add_argument("--users", type=_csv, default=None,
                   help="comma-separated user names or .toml paths (default: every built-in)")
    p.add_argument("--seeds", type=_seeds, default=list(range(5)),
                   help="a count (5: seeds 0-4, the default), a list (0,3,7) or a range (2-5)")
    p.add_argument("--workers", type=int, default=None,
                   help="parallel episodes (default: the number of CPU cores)")
    p.add_argument("--backend", choices=["local", "ray"], default="local")
    p.add_argument("--address", default=None,
                   help="Ray cluster address (with --backend ray; default: a local Ray)")
    p.add_argument("--no-report", action="store_true", help="skip the HTML report")
    p.add_argument("--out", type=Path, default=Path("out/leaderboard"), metavar="DIR")
    p.set_defaults(func=_cmd_run)


def _cmd_run(args: argparse.Namespace) -> int:
    import os

    from acord_bench.sweep.leaderboard_run import run_leaderboard

    run_leaderboard(
        out=args.out, controllers=args.controllers, scenarios=args.scenarios,
        users=args.users, seeds=args.seeds, workers=args.workers or os.cpu_count() or 1,
        backend=args.backend, address=args.address, report=not args.no_report,
        command="acord-bench " + " ".join(sys.argv[1:]))
    return 0


def _add_regression(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("baseline", help="write the consistency baseline CI checks against")
    p.add_argument("--out", type=Path, default=Path("results/baseline.json"), metavar="FILE")
    p.add_argument("--controllers", type=_csv, default=None,
                   help="comma-separated (default: every built-in controller)")
    p.add_argument("--workers", type=int, default=None)
    p.set_defaults(func=_cmd_baseline)
    p = sub.add_parser("check", help="re-run the baseline's matrix; exit 1 where consistency "
                                     "or coverage got worse beyond its tolerance")
    p.add_argument("--baseline", type=Path, default=Path("results/baseline.json"),
                   metavar="FILE")
    p.add_argument("--substitute", action="append", default=[], metavar="NAME=SPEC",
                   help="check another controller against NAME's baseline "
                        "(e.g. acord=my_pkg:MyAcord); repeatable")
    p.add_argument("--workers", type=int, default=None)
    p.set_defaults(func=_cmd_check)


def _cmd_baseline(args: argparse.Namespace) -> int:
    import os

    from acord_bench.controllers.registry import BUILTIN
    from acord_bench.sweep.regression import make_baseline

    make_baseline(args.out, controllers=args.controllers or list(BUILTIN),
                  workers=args.workers or os.cpu_count() or 1)
    print(f"wrote {args.out}")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    import os

    from acord_bench.sweep.regression import check

    substitute = {}
    for item in args.substitute:
        name, sep, spec = item.partition("=")
        if not sep or not name or not spec:
            raise AcordBenchError(f"--substitute takes NAME=SPEC, got {item!r}")
        substitute[name] = spec
    passed, table = check(args.baseline, workers=args.workers or os.cpu_count() or 1,
                          substitute=substitute)
    print(table)
    return 0 if passed else 1


def _add_condition_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("condition-report", help="one controller on every scenario x user, "
                                                "with scores, paintings and style plots")
    p.add_argument("--controller", required=True)
    p.add_argument("--seeds", type=_seeds, default=list(range(5)))
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--out", type=Path, required=True, metavar="FILE.md")
    p.set_defaults(func=_cmd_condition_report)


def _cmd_condition_report(args: argparse.Namespace) -> int:
    import os

    from acord_bench.reports.condition import write_condition_report

    path = write_condition_report(args.controller, args.out, seeds=args.seeds,
                                  workers=args.workers or os.cpu_count() or 1,
                                  command="acord-bench " + " ".join(sys.argv[1:]))
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="acord-bench",
        description="Benchmark for online behavior modification: a simulated Kinova Gen3 "
                    "paints a shape while a simulated person changes its style.")
    from acord_bench import __version__

    parser.add_argument("--version", action="version", version=f"acord-bench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_trace(sub)
    _add_speed(sub)
    _add_episode(sub)
    _add_list(sub)
    _add_scene_report(sub)
    _add_run(sub)
    _add_regression(sub)
    _add_condition_report(sub)
    from acord_bench.cli.train import add_train_parser

    add_train_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except AcordBenchError as exc:
        print(f"acord-bench: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
