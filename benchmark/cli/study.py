"""``acord-bench study`` (one participant, counterbalanced) and ``acord-bench study-report``."""

from __future__ import annotations

import argparse
from pathlib import Path

from acord_bench.cli.common import add_force_option, add_out_option, csv_list, seed
from acord_bench.cli.play import (
    add_session_arguments,
    check_web_arguments,
    display_missing,
    make_source,
    participant_arg,
    print_link,
    web_server,
)


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "study",
        help="one participant through every condition, counterbalanced",
        description="Run a participant through the consent form, the "
        "background questions, every controller (in the order of a "
        "balanced Latin square by registration count) with a "
        "practice run, one trial per scenario and the questionnaire "
        "after each, and the final rankings; the study folder's "
        "registry keeps who took part and every answer as it is "
        "given (DIR/registry.json, DIR/<participant>/).",
    )
    p.add_argument(
        "--participant",
        required=True,
        type=participant_arg,
        help="an id (letters, digits, '-', '_', '.'; it names the folder; any id, "
        "the order comes from the registration count). A person's data is "
        "never replaced: an id registered already is refused (see --resume)",
    )
    p.add_argument("--controllers", type=csv_list, default=["acord", "shared_autonomy", "library"])
    p.add_argument(
        "--scenarios",
        type=csv_list,
        default=["house", "heart"],
        help="the trials' shapes, painted in this order in every condition "
        "(default: the paper's, house then heart)",
    )
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--no-practice", action="store_true")
    p.add_argument(
        "--resume",
        action="store_true",
        help="go on with this registered participant's unfinished session: only "
        "the trials and questions not done yet (what they gave is kept), with "
        "the switches the study was set up with",
    )
    add_session_arguments(p)
    p.add_argument(
        "--practice-scenarios",
        type=csv_list,
        default=None,
        metavar="LIST",
        help="the shapes practice runs paint, never a trial's (default: the first "
        "of wave, zigzag, triangle not among --scenarios)",
    )
    p.set_defaults(intent="return")
    add_out_option(p, "out/study", metavar="DIR")
    p.set_defaults(func=run_study)

    r = sub.add_parser(
        "study-report",
        help="a study folder's heatmaps, statistics, questionnaire and simulated-vs-human fit",
        description="Write FILE.md (pictures in FILE_img/) from a study folder.",
    )
    r.add_argument("study_dir", type=Path, metavar="DIR")
    r.add_argument(
        "--fit",
        choices=["none", "quick", "full"],
        default="quick",
        help="the persona grid fitted to each person (quick: 4 points, full: 18)",
    )
    add_out_option(r, "out/study/report.md", metavar="FILE.md")
    add_force_option(
        r, help="write over FILE.md and FILE_img/ even if this command did not make them"
    )
    r.add_argument(
        "--export",
        type=Path,
        default=None,
        metavar="DIR",
        help="also write long-format CSVs for R and JASP to DIR (participants, "
        "trials, inputs, questionnaire, rankings, ranking_pairs)",
    )
    r.set_defaults(func=run_report)


def run_study(args: argparse.Namespace) -> int:
    check_web_arguments(args)
    if args.web:
        return run_web_study(args)
    if display_missing("study", args):
        return 2
    from acord_bench.controllers.registry import make_controller
    from acord_bench.human.study import run_study as study
    from acord_bench.scenarios.inputs import InputKind

    def source(controller: str):  # noqa: ANN202
        return make_source(args, InputKind(make_controller(controller).input_kind))

    folder = study(
        args.participant,
        args.controllers,
        args.scenarios,
        out=args.out,
        make_source=source,
        protocol=args.protocol,
        seed=args.seed,
        intent=args.intent,
        gui=not args.direct,
        speed=args.speed,
        questions=not args.no_questions,
        practice=not args.no_practice,
        practice_scenarios=args.practice_scenarios,
        questionnaire=args.questionnaire or "paper",
        resume=args.resume,
    )
    print(f"wrote {folder}/ (participant.json, one folder per session)")
    return 0


def run_web_study(args: argparse.Namespace) -> int:
    from acord_bench.human.questionnaire import load_questionnaire
    from acord_bench.human.study import study_design
    from acord_bench.human.web.flow import web_study

    design = study_design(
        args.controllers,
        args.scenarios,
        args.practice_scenarios,
        practice=not args.no_practice,
        protocol=args.protocol,
        seed=args.seed,
        intent=args.intent,
    )
    questionnaire = load_questionnaire(args.questionnaire or "paper")
    server = web_server(args, "acord-bench study")
    try:
        folder = web_study(
            args.participant,
            design,
            questionnaire,
            out=args.out,
            server=server,
            speed=args.speed,
            resume=args.resume,
            ready=print_link,
        )
    finally:
        server.close()
    print(f"wrote {folder}/ (participant.json, one folder per trial)")
    return 0


def run_report(args: argparse.Namespace) -> int:
    from acord_bench.human.study_report import study_report

    out = study_report(args.study_dir, args.out, fit=args.fit, force=args.force, export=args.export)
    print(f"wrote {out}")
    if args.export is not None:
        print(f"wrote {args.export}/ (long-format CSVs for R and JASP)")
    return 0
