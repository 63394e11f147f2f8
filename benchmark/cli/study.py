"""``acord-bench study`` (one participant, counterbalanced) and ``acord-bench study-report``."""

from __future__ import annotations

import argparse
from pathlib import Path

from acord_bench.cli.common import csv_list, seed
from acord_bench.cli.play import (
    add_session_arguments,
    display_missing,
    make_source,
    participant_arg,
)


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="one participant through every condition, counterbalanced",
                       description="Run a participant through every controller (a balanced "
                                   "Latin square over participant numbers), a practice run "
                                   "per condition, one trial per scenario and the "
                                   "questionnaire; write DIR/<participant>/.")
    p.add_argument("--participant", required=True, type=participant_arg,
                   help="an id (letters, digits, '-', '_', '.'; it names the folder); its "
                        "number picks the order. A person's data is never replaced: an id "
                        "that has a folder already is refused (see --resume)")
    p.add_argument("--controllers", type=csv_list, default=["acord", "shared_autonomy",
                                                            "library"])
    p.add_argument("--scenarios", type=csv_list, default=["heart", "house"])
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--no-practice", action="store_true")
    p.add_argument("--resume", action="store_true",
                   help="go on with this participant's study: run only the trials not finished "
                        "(finished ones are kept as they are), with the switches it was "
                        "started with")
    add_session_arguments(p)
    p.set_defaults(intent="return")
    p.add_argument("--out", type=Path, default=Path("out/study"), metavar="DIR")
    p.set_defaults(func=run_study)

    r = sub.add_parser("study-report", help="a study folder's heatmaps, statistics, "
                                            "questionnaire and simulated-vs-human fit",
                       description="Write FILE.md (pictures in FILE_img/) from a study folder.")
    r.add_argument("study_dir", type=Path, metavar="DIR")
    r.add_argument("--fit", choices=["none", "quick", "full"], default="quick",
                   help="the persona grid fitted to each person (quick: 4 points, full: 18)")
    r.add_argument("--out", type=Path, default=Path("out/study/report.md"), metavar="FILE.md")
    r.add_argument("--force", action="store_true",
                   help="write over FILE.md and FILE_img/ even if this command did not make "
                        "them")
    r.set_defaults(func=run_report)


def run_study(args: argparse.Namespace) -> int:
    if display_missing("study", args):
        return 2
    from acord_bench.controllers.registry import make_controller
    from acord_bench.human.study import run_study as study
    from acord_bench.scenarios.inputs import InputKind

    def source(controller: str):  # noqa: ANN202
        return make_source(args, InputKind(make_controller(controller).input_kind))

    folder = study(args.participant, args.controllers, args.scenarios, out=args.out,
                   make_source=source, protocol=args.protocol, seed=args.seed,
                   intent=args.intent, gui=not args.direct, speed=args.speed,
                   questions=not args.no_questions, practice=not args.no_practice,
                   resume=args.resume)
    print(f"wrote {folder}/ (study.json, one folder per trial)")
    return 0


def run_report(args: argparse.Namespace) -> int:
    from acord_bench.human.study_report import study_report

    out = study_report(args.study_dir, args.out, fit=args.fit, force=args.force)
    print(f"wrote {out}")
    return 0
