"""The reports on the shipped learned policies, each measured and written under ``results/``:
``learned-report`` (the shipped ACORD and style-library policies), ``unseen-report`` (ACORD on
shapes it never trained on) and ``ablation-report`` (trained ACORD runs side by side)."""

from __future__ import annotations

import argparse
from pathlib import Path

from acord_bench.cli.common import (
    add_force_option,
    add_out_option,
    command_line,
    csv_list,
    int_at_least,
    set_claimed_report,
)


def add_parsers(sub: argparse._SubParsersAction) -> None:
    from acord_bench.evaluation.learned_report import SECTIONS

    p = sub.add_parser(
        "unseen-report",
        help="ACORD on shapes it never trained on, against the tracer at the style ACORD held",
        description="Write FILE (markdown), a PNG per protocol and figures.json "
        "in FILE's stem folder.",
    )
    add_out_option(p, "results/acord-unseen.md")
    p.add_argument(
        "--protocol",
        action="append",
        choices=("paper", "open"),
        default=None,
        help="repeatable (default: paper and open)",
    )
    p.add_argument(
        "--policy",
        type=Path,
        default=None,
        metavar="MANIFEST",
        help="ACORD serves this policy (trained for the one --protocol given) "
        "instead of the shipped one",
    )
    set_claimed_report(p, unseen_report, folder=True)

    p = sub.add_parser(
        "learned-report",
        help="evaluate the shipped ACORD and style-library "
        "policies: maps, step response, completion, cost",
        description="Write DIR/acord.md, DIR/acord/figures.json and plots.",
    )
    add_out_option(p, "results", metavar="DIR")
    p.add_argument(
        "--episodes",
        type=int_at_least(1, "--episodes"),
        default=50,
        help="random-schedule episodes per shape",
    )
    p.add_argument(
        "--library-episodes",
        type=int_at_least(1, "--library-episodes"),
        default=10,
        help="per shape and style",
    )
    p.add_argument(
        "--runner-seeds",
        type=int_at_least(1, "--runner-seeds"),
        default=2,
        help="seeds per controller, shape and user in the runner section",
    )
    p.add_argument("--no-throughput", action="store_true")
    p.add_argument(
        "--protocol",
        default="paper",
        choices=("paper", "open"),
        help="evaluate under this protocol, with its policies (paper: acord-paper "
        "and library-paper-*; open: acord and library-*)",
    )
    p.add_argument(
        "--sections",
        type=csv_list,
        default=None,
        help=f"comma-separated subset of {','.join(SECTIONS)} to measure; the "
        "rest come from the earlier figures.json",
    )
    add_force_option(p)
    p.set_defaults(func=learned_report)

    p = sub.add_parser(
        "ablation-report",
        help="trained ACORD runs side by side (the ablations): "
        "completion, maps, step response, smoothness, "
        "training cost",
        description="Measure each run's policy on the heart and the house with "
        "learned-report's measurements; write FILE.md and its "
        "figures in FILE/.",
    )
    p.add_argument(
        "runs",
        nargs="*",
        type=Path,
        metavar="RUN",
        help="a `train acord` run directory (its policy.json) or a policy manifest",
    )
    add_out_option(p, "results/acord-ablation.md", metavar="FILE.md")
    p.add_argument(
        "--episodes",
        type=int_at_least(1, "--episodes"),
        default=10,
        help="random-schedule episodes per shape and run (default 10)",
    )
    p.add_argument(
        "--levels",
        type=int_at_least(2, "--levels"),
        default=11,
        help="levels of each k in the maps (default 11, as learned-report)",
    )
    p.add_argument("--title", default=None, help="the page's heading (default: the ablations')")
    p.add_argument(
        "--render-only",
        action="store_true",
        help="measure nothing: write FILE.md again from FILE/figures.json (after "
        "editing FILE/notes.md)",
    )
    p.add_argument(
        "--fresh",
        action="store_true",
        help="measure every RUN again (by default a RUN that FILE/figures.json "
        "measured from the same manifest, with the same parameters, is "
        "reused); use it after changing the measuring code",
    )
    set_claimed_report(p, ablation_report, folder=True)


def learned_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from acord_bench.errors import BadArgumentError
    from acord_bench.evaluation.learned_report import SECTIONS, evaluate_all
    from acord_bench.outputs import claim_report

    unknown = sorted(set(args.sections or ()) - set(SECTIONS))
    if unknown:  # before anything is made
        raise BadArgumentError(f"--sections: unknown {unknown}; known: {', '.join(SECTIONS)}")
    # DIR/acord.md and its figures' folder DIR/acord: replaced only if this tool wrote them
    claim_report(Path(args.out) / "acord.md", force=args.force, folder=True)
    path = evaluate_all(
        args.out,
        args.episodes,
        args.library_episodes,
        runner_seeds=range(args.runner_seeds),
        throughput=not args.no_throughput,
        sections=args.sections,
        protocol=args.protocol,
    )
    print(f"wrote {path}")
    return 0


def ablation_report(args: argparse.Namespace) -> int:
    from acord_bench.errors import BadArgumentError
    from acord_bench.evaluation.ablation import render_ablation_report, write_ablation_report

    if args.render_only:
        if args.runs:
            raise BadArgumentError("--render-only takes no RUN (it reads FILE/figures.json)")
        print(f"wrote {render_ablation_report(args.out)}")
        return 0
    if not args.runs:
        raise BadArgumentError("give at least one RUN (a run directory or a policy manifest)")
    path = write_ablation_report(
        args.runs,
        args.out,
        episodes=args.episodes,
        levels=args.levels,
        command=command_line(args),
        title=args.title,
        fresh=args.fresh,
    )
    print(f"wrote {path}")
    return 0


def unseen_report(args: argparse.Namespace) -> int:
    from acord_bench.evaluation.unseen import compare, write_report
    from acord_bench.provenance import capture_provenance

    protocols = args.protocol or ["paper", "open"]
    if args.policy is not None and len(protocols) != 1:
        from acord_bench.errors import BadArgumentError

        raise BadArgumentError(
            "unseen-report --policy: name the one protocol the policy was "
            "trained for (--protocol paper or --protocol open)"
        )
    provenance = capture_provenance()  # the code the comparisons run: the code of the start
    results = [compare(protocol, policy=args.policy) for protocol in protocols]
    path = write_report(results, args.out, command_line(), provenance=provenance)
    print(path.read_text(encoding="utf-8"))
    return 0
