"""Which command trained which steps of a run: its *phases*, kept in ``<run_dir>/phases.json``.

A run resumed with the switches it started with is one phase. A run resumed with other
switches (fine-tuning: ``train ... --resume --fine-tune``) gets a second phase, so the
manifest never says a policy was trained all along with what only its last steps saw.
Resuming with other switches *without* ``--fine-tune`` is refused: a typo on a resume must
not quietly change the recipe.

Each phase is ``{"from_step", "to_step", "command", "training_options"}``; ``to_step`` is
``None`` while the phase runs. Runs started before phases were recorded have no
``phases.json``: their first phase is read from the run's ``policy.json`` when it was written
at the checkpoint's step, and is otherwise recorded with unknown command and switches (a
resume then cannot be checked, and starts a new phase).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

from acord_bench.errors import CheckpointError
from acord_bench.jsonable import to_jsonable
from acord_bench.outputs import write_text_atomic

__all__ = ["PHASES_FILE", "finish_phase", "run_phases", "start_phase"]

T = TypeVar("T")

PHASES_FILE = "phases.json"


def _write(run_dir: Path, phases: list[dict[str, Any]]) -> None:
    text = json.dumps(to_jsonable(phases), indent=1, allow_nan=False) + "\n"
    write_text_atomic(run_dir / PHASES_FILE, text)


def _legacy_phase(run_dir: Path, steps_done: int) -> dict[str, Any]:
    """The first phase of a run from before ``phases.json``, from its ``policy.json``."""
    unknown: dict[str, Any] = {
        "from_step": 0,
        "to_step": steps_done,
        "command": None,
        "training_options": None,
    }
    try:
        manifest = json.loads((run_dir / "policy.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return unknown
    training = manifest.get("training") or {}
    if training.get("steps") != steps_done:
        return unknown  # the manifest is of another point in the run
    options = (manifest.get("extra") or {}).get("training_options")
    return {**unknown, "command": training.get("command"), "training_options": options}


def _read(run_dir: Path, steps_done: int) -> list[dict[str, Any]]:
    if steps_done == 0:
        return []
    path = run_dir / PHASES_FILE
    if not path.is_file():
        return [_legacy_phase(run_dir, steps_done)]
    try:
        phases = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as error:
        raise CheckpointError(f"{path} is unreadable: {error}") from error
    if not isinstance(phases, list) or not all(isinstance(p, dict) for p in phases):
        raise CheckpointError(f"{path} is not a list of phases")
    for i, phase in enumerate(phases):
        start, end = phase.get("from_step"), phase.get("to_step")
        if not _whole(start) or not (end is None or _whole(end)):
            raise CheckpointError(
                f"{path} is not a list of phases: phase {i} needs from_step "
                "(a whole number, 0 or more) and to_step (one, or null); "
                "restore the file or train the run again"
            )
    # A phase killed before its first checkpoint trained nothing that was kept.
    return [p for p in phases if int(p["from_step"]) < steps_done]


def _whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _changed(before: dict[str, Any], now: dict[str, Any]) -> list[str]:
    keys = sorted(set(before) | set(now))
    return [
        f"{key}: {before.get(key)!r} -> {now.get(key)!r}"
        for key in keys
        if before.get(key) != now.get(key)
    ]


def start_phase(
    run_dir: str | Path,
    steps_done: int,
    *,
    command: str | None,
    training_options: dict[str, Any],
    fine_tune: bool = False,
    defaults: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Record that ``command`` trains ``run_dir`` from ``steps_done`` on; return the phases.

    :param steps_done: Env steps the run holds now (0 for a fresh run, the checkpoint's
        steps for a resumed one).
    :param training_options: The switches that shape training (compared across resumes).
    :param fine_tune: Allow switches other than the last phase's (a new phase).
    :param defaults: Each switch's default. A switch the last phase does not record was added
        after that phase ran, so the phase trained with its default: only another value
        counts as a change.
    :raises CheckpointError: other switches than the run was trained with, without
        ``fine_tune``; or ``fine_tune`` on a fresh run.
    """
    run_dir = Path(run_dir)
    phases = _read(run_dir, steps_done)
    if not phases and fine_tune:
        raise CheckpointError(
            f"--fine-tune continues a trained run, but {run_dir} holds no checkpoint: train "
            "it first (or copy the run to fine-tune into this directory) and pass --resume"
        )
    current = to_jsonable(dict(training_options))
    last = phases[-1] if phases else None
    before = last.get("training_options") if last is not None else None
    if before is not None and defaults:
        before = {
            **{k: v for k, v in to_jsonable(dict(defaults)).items() if k not in before},
            **before,
        }
    if last is not None and before == current:
        last["to_step"] = None  # the same recipe: one phase
    else:
        if last is not None:
            if before is not None and not fine_tune:
                changes = "; ".join(_changed(before, current))
                raise CheckpointError(
                    f"{run_dir} was trained to {steps_done} steps with other switches "
                    f"({changes}). Repeat the switches of its command to resume it, or pass "
                    "--fine-tune to train the remaining steps with the new ones (the manifest "
                    f"records both phases). Its command: {last.get('command')}"
                )
            last["to_step"] = steps_done
        phases.append(
            {
                "from_step": steps_done,
                "to_step": None,
                "command": command,
                "training_options": current,
            }
        )
    _write(run_dir, phases)
    return phases


def finish_phase(run_dir: str | Path, steps_done: int) -> list[dict[str, Any]]:
    """Close the running phase at ``steps_done``; return the phases (for the manifest)."""
    run_dir = Path(run_dir)
    phases = _read(run_dir, steps_done)
    if phases:
        phases[-1]["to_step"] = steps_done
        _write(run_dir, phases)
    return phases


def run_phases(
    plans: Sequence[Any],
    train: Callable[..., T],
    run_dir: str | Path,
    *,
    resume: bool,
    fine_tune: bool,
) -> T:
    """Train a configuration's phases (:func:`~acord_bench.policies.training_config.
    resolve_phases`) one after the other in ``run_dir``; return the last one's result.

    ``train(plan, resume=..., fine_tune=..., last=...)`` trains one phase to its
    ``to_step``. A resumed run skips the phases its checkpoint has already trained past; each
    later phase resumes the one before as a fine-tune (its own phase in the manifest)."""
    from acord_bench.policies.checkpoint_files import checkpoint_steps

    done = checkpoint_steps(run_dir) if resume else 0
    if plans and done > plans[-1].to_step:  # the policy written would not be of these steps
        raise CheckpointError(
            f"--resume: the checkpoint in {run_dir} has trained {done:,} steps, more than the "
            f"{plans[-1].to_step:,} asked for; ask for {done:,} or more (--steps), or train "
            "a new run in another --out"
        )
    todo = [plan for plan in plans if plan.to_step > done] or list(plans[-1:])
    if not todo:
        raise CheckpointError("the configuration has no phase to train (no steps)")
    result: T | None = None
    for i, plan in enumerate(todo):
        starts_phase = plan is not plans[0] and done == plan.from_step
        result = train(
            plan,
            resume=resume or i > 0,
            fine_tune=fine_tune or i > 0 or starts_phase,
            last=i == len(todo) - 1,
        )
    assert result is not None
    return result
