"""``acord-bench train``: train ACORD, the style library or the walker ACORD on this CPU.

``add_parser(subparsers)`` adds the ``train`` command with sub-commands ``acord``,
``library`` and ``walker``. A painting run is a configuration file
(:mod:`acord_bench.policies.training_config`; the shipped ones in ``policies/configs/``),
changed with ``--set KEY=VALUE``. Every run shows a progress bar, writes TensorBoard logs and
resumable checkpoints under ``--out`` and ends with a weights-only policy and its manifest
(which holds the resolved configuration); ``--ship`` also copies the painting policies into
``policies/trained/`` (what the controllers load). ``docs/training.md`` is the reference.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from acord_bench.cli.common import add_out_option, command_line, int_at_least

__all__ = ["add_parser"]


def _common(p: argparse.ArgumentParser, steps: int | None, out: str) -> None:
    default = "the configuration's" if steps is None else str(steps)
    p.add_argument(
        "--steps",
        type=int_at_least(1, "--steps"),
        default=steps,
        help=f"total env steps, 1 or more (default {default})",
    )
    p.add_argument(
        "--seed",
        # numpy's and torch's generators take seeds below 2**32 (MAX_TRAINING_SEED)
        type=int_at_least(0, "--seed", 2**32 - 1),
        default=None if steps is None else 0,
        help="the seed (default " + ("the configuration's)" if steps is None else "0)"),
    )
    add_out_option(p, out, metavar="DIR", help="run directory")
    p.add_argument(
        "--resume", action="store_true", help="continue the checkpoint in DIR (interrupted runs)"
    )
    p.add_argument(
        "--checkpoint-every",
        type=int_at_least(1, "--checkpoint-every"),
        default=25_000,
        metavar="STEPS",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _painting(p: argparse.ArgumentParser, default: str, ships: str) -> None:
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help=f"the training configuration (default: the shipped {default}.toml; "
        "policies/configs/ holds one per shipped policy family)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="sets",
        help="change one setting of the configuration, a dotted key and a TOML "
        "value (--set sac.learning_rate=1e-4 --set head.corner_hold=true); "
        "repeatable",
    )
    _common(p, None, f"runs/{default.split('-')[0]}")
    p.add_argument(
        "--fine-tune",
        action="store_true",
        help="with --resume: train the remaining steps with another configuration "
        "than the run's (the manifest records both phases)",
    )
    p.add_argument(
        "--ship", action="store_true", help=f"also copy {ships}, if it passes the evaluation gate"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="with --ship: replace the shipped policy even if the new one "
        "fails the gate (the old files are kept as *.bak-<timestamp>)",
    )


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``train {acord,library,walker}`` to a CLI's sub-parsers; return its parser."""
    train = subparsers.add_parser(
        "train",
        help="train ACORD, the RL style library or the walker ACORD",
        description="Train a learned controller's policies on generated shapes (never the "
        "heart or the house). TensorBoard: tensorboard --logdir DIR/tensorboard",
    )
    which = train.add_subparsers(dest="train_what", metavar="{acord,library,walker}")
    which.required = True

    acord = which.add_parser(
        "acord",
        help="the painting ACORD (k1 press, k2 pitch)",
        description="Train the painting ACORD from a configuration file (docs/training.md).",
    )
    _painting(
        acord,
        "acord-paper",
        "the policy to policies/trained/acord-paper.{pt,json} (the open protocol: acord.{pt,json})",
    )
    acord.set_defaults(func=_cmd_acord)

    library = which.add_parser(
        "library",
        help="the six style-library SAC policies",
        description="Train the style library's policies from a configuration file "
        "(docs/training.md).",
    )
    _painting(
        library,
        "library-paper",
        "each policy to policies/trained/library-paper-<style>.* (open: library-<style>.*)",
    )
    library.add_argument(
        "--style",
        action="append",
        default=None,
        metavar="NAME",
        help="train only this preset (repeatable; default: the "
        "configuration's styles, else all six)",
    )
    library.set_defaults(func=_cmd_library)

    walker = which.add_parser(
        "walker",
        help="ACORD on BipedalWalker-v3 (k1 speed, k2 angle)",
        description="Needs Box2D: pip install 'acord-bench[walker]'",
    )
    _common(walker, 2_000_000, "runs/walker")
    walker.add_argument(
        "--throughput",
        type=int_at_least(1, "--throughput"),
        metavar="STEPS",
        help="instead of training, time STEPS learning steps of ACORD and of "
        "plain SAC (JSON on stdout)",
    )
    walker.add_argument(
        "--repeats", type=int_at_least(1, "--repeats"), default=1, help="with --throughput"
    )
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
    if args.resume and not any(p.is_file() for pattern in _CHECKPOINTS for p in out.glob(pattern)):
        raise CheckpointError(
            f"--resume: {out} holds no training checkpoint to resume; run "
            "without --resume to start the run there, or check --out"
        )
    claim_folder(out, ours_if=_RUN_FILES, can_force=False)  # its --force ships


def _config(args: argparse.Namespace, learner: str) -> object:
    """The run's configuration: ``--config`` (or the shipped default) with each ``--set``,
    and ``--seed`` when given."""
    from acord_bench.errors import BadArgumentError
    from acord_bench.policies.config_files import config_path, load_config

    path = args.config or config_path(f"{learner}-paper")
    config = load_config(path, args.sets)
    if config.learner != learner:
        raise BadArgumentError(
            f"train {learner}: {path} configures the {config.learner!r} "
            f"learner; run 'acord-bench train {config.learner}' with it"
        )
    if args.seed is not None:
        config = config.model_copy(update={"seed": args.seed})
    return config


def _cmd_acord(args: argparse.Namespace) -> int:
    from acord_bench.policies.painting_acord import train_painting_acord
    from acord_bench.policies.serving import acord_policy_name
    from acord_bench.policies.training_config import TrainingConfig
    from acord_bench.provenance import capture_provenance

    provenance = capture_provenance()  # the code this run trains with: the code of its start
    config = _config(args, "acord")
    assert isinstance(config, TrainingConfig)
    _prepare_out(args)
    ship = _trained_dir() / acord_policy_name(config.task.protocol) if args.ship else None
    manifest = train_painting_acord(
        config,
        args.out,
        steps=args.steps,
        resume=args.resume,
        fine_tune=args.fine_tune,
        checkpoint_every=args.checkpoint_every,
        progress_bar=not args.no_progress,
        ship_to=ship,
        force=args.force,
        verbose=1,
        command=command_line(args),
        provenance=provenance,
    )
    print(f"policy written: {manifest}")
    return 0


def _cmd_library(args: argparse.Namespace) -> int:
    from acord_bench.policies.style_library import train_library
    from acord_bench.policies.training_config import TrainingConfig
    from acord_bench.provenance import capture_provenance

    provenance = capture_provenance()  # every style's manifest: the code of the run's start
    config = _config(args, "library")
    assert isinstance(config, TrainingConfig)
    _prepare_out(args)
    manifests = train_library(
        config,
        args.out,
        styles=args.style,
        steps=args.steps,
        resume=args.resume,
        fine_tune=args.fine_tune,
        checkpoint_every=args.checkpoint_every,
        progress_bar=not args.no_progress,
        ship_to=_trained_dir() if args.ship else None,
        force=args.force,
        command=command_line(args),
        provenance=provenance,
    )
    for manifest in manifests:
        print(f"policy written: {manifest}")
    return 0


def _cmd_walker(args: argparse.Namespace) -> int:
    from acord_bench.policies import walker
    from acord_bench.provenance import capture_provenance

    if args.throughput:
        rates = walker.walker_throughput(args.throughput, seed=args.seed, repeats=args.repeats)
        print(json.dumps(rates, indent=2))
        return 0
    provenance = capture_provenance()  # the code this run trains with: the code of its start
    _prepare_out(args)
    manifest = walker.train_walker(
        args.steps,
        args.seed,
        args.out,
        resume=args.resume,
        checkpoint_every=args.checkpoint_every,
        progress_bar=not args.no_progress,
        command=command_line(args),
        provenance=provenance,
    )
    print(f"policy written: {manifest}")
    return 0
