"""``acord-bench train``: train ACORD, the style library or the walker ACORD on this CPU.

``add_parser(subparsers)`` adds the ``train`` command with sub-commands ``acord``,
``library`` and ``walker``. Every run shows a progress bar, writes TensorBoard logs and
resumable checkpoints under ``--out`` and ends with a weights-only policy and its manifest;
``--ship`` also copies the painting policies into ``policies/trained/`` (what the
controllers load).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from acord_bench.cli.common import command_line, int_at_least, seed

__all__ = ["add_parser"]


def _common(p: argparse.ArgumentParser, steps: int, out: str) -> None:
    p.add_argument("--steps", type=int_at_least(1, "--steps"), default=steps,
                   help=f"total env steps, 1 or more (default {steps})")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--out", type=Path, default=Path(out), metavar="DIR", help="run directory")
    p.add_argument("--resume", action="store_true",
                   help="continue the checkpoint in DIR (interrupted runs)")
    p.add_argument("--checkpoint-every", type=int_at_least(1, "--checkpoint-every"),
                   default=25_000, metavar="STEPS")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _ship_switches(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--ship", action="store_true", help=f"also copy {what}")
    parser.add_argument("--force", action="store_true",
                        help="with --ship: replace the shipped policy even if the new one "
                             "fails the gate (the old files are kept as *.bak-<timestamp>)")


def _painting_switches(p: argparse.ArgumentParser, acord: bool) -> None:
    p.add_argument("--fine-tune", action="store_true",
                   help="with --resume: train the remaining steps with switches other than "
                        "the run's (the manifest records both phases); without it a resume "
                        "with other switches is refused")
    p.add_argument("--protocol", default="paper", metavar="NAME",
                   help="paper (default: the env moves x-y, the policy learns press and pitch; "
                        "shipped as *-paper) or open (the policy commands all four axes)")
    if acord:
        p.add_argument("--anchor-weight", type=float, default=1.0, metavar="W",
                       help="weight of the discriminator anchor term (0: Eq. 1 alone)")
        p.add_argument("--min-slope", type=float, default=0.0, metavar="S",
                       help="floor on each discriminator's rise over every tenth of its axis, "
                            "as a share of the straight line's (0: off, default; 1: the "
                            "straight line between the anchors)")
        p.add_argument("--soft-clip", action=argparse.BooleanOptionalAction, default=True,
                       help="soft-clip the features to their axes (default on)")
        p.add_argument("--press-anchor", action=argparse.BooleanOptionalAction, default=True,
                       help="k1 = 0 at the lightest touch that paints (0.5 mm), not 0 mm")
        p.add_argument("--temporal-smoothness", type=float, default=0.0, metavar="W",
                       help="CAPS's temporal term on the actor's loss: W * mean squared change "
                            "of the policy's action from one state to the next, on the axes "
                            "the action-rate penalty covers (--smooth-xy, --xy-only-smoothing); "
                            "0: off (default)")
    if not acord:
        p.add_argument("--hold-penalty", type=float, default=0.0, metavar="W",
                       help="each training step costs W times how far press and pitch lie "
                            "beyond half the hold band (0.25 mm, 1 deg), per axis as a share "
                            "of the band's other half and at most 1, summed over the two "
                            "axes; 0: off (default)")
    p.add_argument("--progress-threshold", type=float, default=None, metavar="X",
                   help="h's threshold: under paper the press (m) that counts as painting "
                        "(default 0.00025), under open the share of full speed toward the "
                        "next waypoint (default 0.3)")
    p.add_argument("--smoothness", type=float, default=0.0, metavar="W",
                   help="action-rate penalty W * mean |a_t - a_{t-1}| on the style axes")
    p.add_argument("--smooth-xy", action=argparse.BooleanOptionalAction, default=False,
                   help="--protocol open: the penalty covers the x-y axes too (the brush's "
                        "across-path chatter); default off")
    p.add_argument("--xy-only-smoothing", action=argparse.BooleanOptionalAction,
                   default=False,
                   help="--protocol open: the smoothness penalty and the action filter cover "
                        "the x-y axes only (press and pitch corrections go through at once); "
                        "default off")
    p.add_argument("--action-filter", type=float, default=0.0, metavar="BETA",
                   help="low-pass filter on the policy's command, part of the policy (the "
                        "manifest records it, the controllers apply it): a = BETA * previous "
                        "+ (1 - BETA) * policy; 0: none (default)")
    p.add_argument("--action-repeat", type=int, default=1, metavar="N",
                   help="hold each policy decision for N control steps (frame skip), part "
                        "of the policy (the manifest records it, the controllers hold each "
                        "decision as long); 1: a decision every step (default)")
    p.add_argument("--action-frame", choices=("world", "waypoint"), default="world",
                   help="--protocol open: the frame the policy's x-y action is read in: "
                        "world (the env's x and y, default) or waypoint (along and across "
                        "the line from the brush to the next waypoint), part of the policy "
                        "(the manifest records it, the controllers turn the action the same "
                        "way)")
    p.add_argument("--strict-reach", action=argparse.BooleanOptionalAction, default=False,
                   help="--protocol open: in training the next waypoint moves on only when "
                        "the tip reaches it within the tolerance, never when it passes nearby")
    p.add_argument("--reach-margin", type=float, default=0.0, metavar="MM",
                   help="--protocol open: in training a waypoint counts as reached only this "
                        "many mm inside the shape's tolerance (evaluations keep the "
                        "tolerance); default 0")
    p.add_argument("--paint-progress", action=argparse.BooleanOptionalAction, default=False,
                   help="--protocol open: h of Eq. 2 also needs the brush to paint (press "
                        "above the paper protocol's 0.25 mm)")
    p.add_argument("--max-speed", type=float, default=None, metavar="SHARE",
                   help="--protocol open: h of Eq. 2 also needs the commanded x-y speed at "
                        "most SHARE of full speed (80 mm/s; the protocol's 40 mm/s is 0.5)")
    p.add_argument("--heading-cos", type=float, default=None, metavar="C",
                   help="--protocol open: h of Eq. 2 also needs the x-y command within "
                        "arccos(C) of the direction to the next waypoint (0.95: 18 deg)")
    p.add_argument("--miss-penalty", type=float, default=0.0, metavar="P",
                   help="--protocol open: in training each waypoint the env moves past "
                        "without the tip reaching it costs P (ten steps of no progress is "
                        "50; with --strict-reach: each waypoint the benchmark's rule would "
                        "have passed unreached); 0: nothing (default)")
    p.add_argument("--lateral-penalty", type=float, default=0.0, metavar="W",
                   help="--protocol open: in training each step costs W times the applied "
                        "x-y command's speed across the line to the next waypoint (a share "
                        "of full speed); 0: off (default)")
    p.add_argument("--offset-penalty", type=float, default=0.0, metavar="W",
                   help="--protocol open: in training each step costs W times the tip's "
                        "distance from the shape's line (a share of the reach tolerance); "
                        "0: off (default)")
    p.add_argument("--corner-hold", action=argparse.BooleanOptionalAction, default=False,
                   help="--protocol open: show the policy a sharp corner the env moved past "
                        "before the tip reached it until the tip reaches it (the scripted "
                        "tracer's corner rule), part of the policy (the manifest records it, "
                        "the controllers apply it); default off")
    p.add_argument("--corner-turns", choices=("tip", "path"), default="tip",
                   help="with --corner-hold: tell a sharp corner by the tip's heading against "
                        "the way on (tip, default: the tracer's rule) or by the path's own turn "
                        "there (path: a tip beside the line does not see a gentle bend as a "
                        "corner)")
    p.add_argument("--settle-first", action=argparse.BooleanOptionalAction, default=False,
                   help="--protocol open: hold the x-y command at zero until the brush first "
                        "touches the paper (the tracer's settle), part of the policy like "
                        "--corner-hold; default off")
    p.add_argument("--speed-cap", type=float, default=None, metavar="SHARE",
                   help="--protocol open: cap the policy's x-y speed at SHARE of full speed "
                        "(80 mm/s; the protocol's 40 mm/s is 0.5), part of the policy (the "
                        "manifest records it, the controllers apply it); default none")
    p.add_argument("--failure-scale", type=float, default=1.0, metavar="F",
                   help="multiply the scene's failure rewards (-100 / -60 / -20) in training; "
                        "from 25 every failure costs more than any run of -c steps (at a "
                        "discount of 0.99 they sum to at most -500); default 1 (the paper's)")
    p.add_argument("--workspace-guard", action=argparse.BooleanOptionalAction, default=False,
                   help="train behind a guard that clips a command past the workspace limits "
                        "and penalises it, instead of ending the episode (the shipped paper "
                        "policies use it; evaluation is never guarded); default off")
    p.add_argument("--path-end-truncates", action=argparse.BooleanOptionalAction,
                   default=False,
                   help="--protocol paper: the path's end truncates a training episode (a "
                        "time limit SAC bootstraps through) instead of terminating it; the "
                        "shipped paper policies use it; default off")
    if not acord:
        p.add_argument("--observation", choices=("full", "style"), default="full",
                       help="what the policy sees: full (default) or, under --protocol paper, "
                            "style (tip height and pitch only; recorded in the manifest, the "
                            "controller feeds the same entries)")
    p.add_argument("--ent-coef", default=None, metavar="SPEC",
                   help="SAC entropy coefficient, SB3 syntax (auto_0.05: tuned from 0.05; "
                        "default: SB3's auto, from 1.0)")


def _options(args: argparse.Namespace) -> object:
    from acord_bench.errors import AcordBenchError, BadArgumentError
    from acord_bench.policies.painting_task import TrainingOptions

    try:
        return TrainingOptions(
            protocol=args.protocol,
            anchor_weight=getattr(args, "anchor_weight", 1.0),
            soft_clip=getattr(args, "soft_clip", True),
            progress_threshold=args.progress_threshold,
            smoothness=args.smoothness,
            press_anchor=getattr(args, "press_anchor", True),
            ent_coef=args.ent_coef,
            smooth_xy=args.smooth_xy,
            workspace_guard=args.workspace_guard,
            path_end_truncates=args.path_end_truncates,
            observation=getattr(args, "observation", "full"),
            min_slope=getattr(args, "min_slope", 0.0),
            action_filter=args.action_filter,
            strict_reach=args.strict_reach,
            paint_progress=args.paint_progress,
            max_speed=args.max_speed,
            heading_cos=args.heading_cos,
            miss_penalty=args.miss_penalty,
            failure_scale=args.failure_scale,
            speed_cap=args.speed_cap,
            xy_only_smoothing=args.xy_only_smoothing,
            reach_margin=args.reach_margin,
            lateral_penalty=args.lateral_penalty,
            offset_penalty=args.offset_penalty,
            action_repeat=args.action_repeat,
            action_frame=args.action_frame,
            temporal_smoothness=getattr(args, "temporal_smoothness", 0.0),
            hold_penalty=getattr(args, "hold_penalty", 0.0),
            corner_hold=args.corner_hold,
            settle_first=args.settle_first,
            corner_turns=args.corner_turns,
        )
    except AcordBenchError:
        raise  # an unknown protocol or a malformed protocol file says so itself
    except ValueError as error:  # switches that do not go together, or a value out of range
        raise BadArgumentError(f"train: {error}") from error


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``train {acord,library,walker}`` to a CLI's sub-parsers; return its parser."""
    train = subparsers.add_parser(
        "train", help="train ACORD, the RL style library or the walker ACORD",
        description="Train a learned controller's policies on generated shapes (never the "
                    "heart or the house). TensorBoard: tensorboard --logdir DIR/tensorboard")
    which = train.add_subparsers(dest="train_what", metavar="{acord,library,walker}")
    which.required = True

    acord = which.add_parser("acord", help="the painting ACORD (k1 press, k2 pitch)")
    _common(acord, 130_000, "runs/acord")
    _ship_switches(acord, "the policy to policies/trained/acord-paper.{pt,json} (--protocol "
                          "open: acord.{pt,json}), if it passes the evaluation gate "
                          "(completion, map rho and range)")
    _painting_switches(acord, acord=True)
    acord.set_defaults(func=_cmd_acord)

    library = which.add_parser("library", help="the six style-library SAC policies")
    _common(library, 20_000, "runs/library")
    library.add_argument("--style", action="append", default=None, metavar="NAME",
                         help="train only this preset (repeatable; default: all six)")
    library.add_argument("--eval-episodes", type=int_at_least(1, "--eval-episodes"), default=4,
                         metavar="N",
                         help="shapes in the final evaluation the manifest records and the "
                              "ship gate reads (default 4; with --resume at the steps already "
                              "done, re-evaluates without training)")
    _ship_switches(library, "each policy to policies/trained/library-paper-<style>.* "
                            "(--protocol open: library-<style>.*), if it passes the evaluation "
                            "gate (completion, style tolerance)")
    _painting_switches(library, acord=False)
    library.set_defaults(func=_cmd_library)

    walker = which.add_parser("walker", help="ACORD on BipedalWalker-v3 (k1 speed, k2 angle)",
                              description="Needs Box2D: pip install 'acord-bench[walker]'")
    _common(walker, 2_000_000, "runs/walker")
    walker.add_argument("--throughput", type=int_at_least(1, "--throughput"), metavar="STEPS",
                        help="instead of training, time STEPS learning steps of ACORD and of "
                             "plain SAC (JSON on stdout)")
    walker.add_argument("--repeats", type=int_at_least(1, "--repeats"), default=1,
                        help="with --throughput")
    walker.set_defaults(func=_cmd_walker)
    return train


def _trained_dir() -> Path:
    from acord_bench.policies.serving import shipped_policy_path

    return shipped_policy_path("x").parent


#: A training checkpoint of a run, or of one style's run in a library's folder.
_CHECKPOINTS = ("checkpoint*/state.json", "*/checkpoint*/state.json")
#: Files only a training run writes (a run folder from before the output marker existed).
_RUN_FILES = ("phases.json", "*/phases.json", *_CHECKPOINTS)


def _prepare_out(args: argparse.Namespace) -> None:
    """``--out`` must be a run folder of this tool's (or new, or empty): a folder of the
    user's files is never trained into; ``--resume`` needs a checkpoint there to resume."""
    from acord_bench.errors import CheckpointError
    from acord_bench.outputs import claim_folder

    out = Path(args.out)
    if args.resume and not any(p.is_file() for pattern in _CHECKPOINTS
                               for p in out.glob(pattern)):
        raise CheckpointError(f"--resume: {out} holds no training checkpoint to resume; run "
                              "without --resume to start the run there, or check --out")
    claim_folder(out, ours_if=_RUN_FILES)


def _cmd_acord(args: argparse.Namespace) -> int:
    from acord_bench.policies.painting_acord import train_painting_acord
    from acord_bench.policies.serving import acord_policy_name

    _prepare_out(args)
    options = _options(args)
    manifest = train_painting_acord(
        args.steps, args.seed, args.out, resume=args.resume, fine_tune=args.fine_tune,
        checkpoint_every=args.checkpoint_every, progress_bar=not args.no_progress,
        ship_to=_trained_dir() / acord_policy_name(args.protocol) if args.ship else None,
        force=args.force, verbose=1, command=command_line(args),
        options=options)  # type: ignore[arg-type]
    print(f"policy written: {manifest}")
    return 0


def _cmd_library(args: argparse.Namespace) -> int:
    from acord_bench.policies.style_library import train_library

    _prepare_out(args)
    manifests = train_library(
        args.steps, args.seed, args.out, styles=args.style, resume=args.resume,
        fine_tune=args.fine_tune,
        checkpoint_every=args.checkpoint_every, progress_bar=not args.no_progress,
        ship_to=_trained_dir() if args.ship else None, force=args.force, command=command_line(args),
        options=_options(args), eval_episodes=args.eval_episodes)
    for manifest in manifests:
        print(f"policy written: {manifest}")
    return 0


def _cmd_walker(args: argparse.Namespace) -> int:
    from acord_bench.policies import walker

    if args.throughput:
        rates = walker.walker_throughput(args.throughput, seed=args.seed, repeats=args.repeats)
        print(json.dumps(rates, indent=2))
        return 0
    _prepare_out(args)
    manifest = walker.train_walker(
        args.steps, args.seed, args.out, resume=args.resume,
        checkpoint_every=args.checkpoint_every, progress_bar=not args.no_progress,
        command=command_line(args))
    print(f"policy written: {manifest}")
    return 0
