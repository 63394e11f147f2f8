"""Which command trained which steps of a run (``phases.json``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from acord_bench.errors import CheckpointError
from acord_bench.policies.training_phases import PHASES_FILE, finish_phase, start_phase

PLAIN = {"smoothness": 0.0, "lateral_penalty": 0.0}
PENALISED = {"smoothness": 0.0, "lateral_penalty": 20.0}


def test_a_fresh_run_is_one_phase_that_a_plain_resume_continues(tmp_path: Path) -> None:
    start_phase(tmp_path, 0, command="first", training_options=PLAIN)
    start_phase(tmp_path, 100, command="first --resume", training_options=PLAIN)
    [phase] = finish_phase(tmp_path, 250)
    assert phase == {"from_step": 0, "to_step": 250, "command": "first", "training_options": PLAIN}


def test_other_switches_are_refused_without_fine_tune(tmp_path: Path) -> None:
    start_phase(tmp_path, 0, command="first", training_options=PLAIN)
    finish_phase(tmp_path, 100)
    with pytest.raises(CheckpointError, match=r"lateral_penalty: 0\.0 -> 20\.0") as error:
        start_phase(tmp_path, 100, command="second", training_options=PENALISED)
    assert "--fine-tune" in str(error.value) and "first" in str(error.value)
    # Nothing was recorded by the refused command.
    assert len(json.loads((tmp_path / PHASES_FILE).read_text(encoding="utf-8"))) == 1


def test_a_switch_added_after_a_run_resumes_at_its_default_only(tmp_path: Path) -> None:
    # The run was recorded before "hold_penalty" existed: it trained with the default.
    defaults = {"smoothness": 0.0, "lateral_penalty": 0.0, "hold_penalty": 0.0}
    start_phase(tmp_path, 0, command="first", training_options=PLAIN)
    finish_phase(tmp_path, 100)
    [phase] = start_phase(
        tmp_path,
        100,
        command="first --resume",
        defaults=defaults,
        training_options={**PLAIN, "hold_penalty": 0.0},
    )
    assert phase["command"] == "first"
    finish_phase(tmp_path, 150)
    with pytest.raises(CheckpointError, match=r"hold_penalty: 0\.0 -> 1\.0"):
        start_phase(
            tmp_path,
            150,
            command="second",
            defaults=defaults,
            training_options={**PLAIN, "hold_penalty": 1.0},
        )


def test_fine_tune_starts_a_phase_and_its_own_resume_continues_it(tmp_path: Path) -> None:
    start_phase(tmp_path, 0, command="first", training_options=PLAIN)
    start_phase(tmp_path, 100, command="second", training_options=PENALISED, fine_tune=True)
    start_phase(tmp_path, 140, command="second again", training_options=PENALISED)
    first, second = finish_phase(tmp_path, 180)
    assert (first["from_step"], first["to_step"], first["training_options"]) == (0, 100, PLAIN)
    assert (second["from_step"], second["to_step"], second["command"]) == (100, 180, "second")


def test_a_phase_killed_before_its_first_checkpoint_is_forgotten(tmp_path: Path) -> None:
    start_phase(tmp_path, 0, command="first", training_options=PLAIN)
    start_phase(tmp_path, 100, command="second", training_options=PENALISED, fine_tune=True)
    # Killed before any checkpoint of the second phase: the run still holds 100 steps.
    [phase] = finish_phase(tmp_path, 100)
    assert phase["command"] == "first" and phase["to_step"] == 100


def test_fine_tune_needs_a_trained_run(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="no checkpoint"):
        start_phase(tmp_path, 0, command="x", training_options=PLAIN, fine_tune=True)


def test_a_run_from_before_phases_takes_its_first_phase_from_its_manifest(tmp_path: Path) -> None:
    (tmp_path / "policy.json").write_text(
        json.dumps(
            {"training": {"command": "old", "steps": 120}, "extra": {"training_options": PLAIN}}
        ),
        encoding="utf-8",
    )
    with pytest.raises(CheckpointError, match="--fine-tune"):
        start_phase(tmp_path, 120, command="new", training_options=PENALISED)
    start_phase(tmp_path, 120, command="new", training_options=PENALISED, fine_tune=True)
    first, second = finish_phase(tmp_path, 150)
    assert (first["command"], first["to_step"], first["training_options"]) == ("old", 120, PLAIN)
    assert (second["from_step"], second["to_step"]) == (120, 150)


def test_a_run_with_an_unknown_history_records_it_as_unknown(tmp_path: Path) -> None:
    # A manifest of another step of the run says nothing about what trained the checkpoint.
    (tmp_path / "policy.json").write_text(
        json.dumps(
            {"training": {"command": "old", "steps": 80}, "extra": {"training_options": PLAIN}}
        ),
        encoding="utf-8",
    )
    start_phase(tmp_path, 120, command="new", training_options=PENALISED)
    first, second = finish_phase(tmp_path, 150)
    assert (first["command"], first["training_options"], first["to_step"]) == (None, None, 120)
    assert second["command"] == "new"


def test_a_damaged_phases_file_is_named(tmp_path: Path) -> None:
    (tmp_path / PHASES_FILE).write_text("{not json", encoding="utf-8")
    with pytest.raises(CheckpointError, match=PHASES_FILE):
        start_phase(tmp_path, 10, command="x", training_options=PLAIN)


def test_a_resume_asking_for_fewer_steps_than_were_trained_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A checkpoint of 3 steps resumed with --steps 2 wrote a policy whose manifest said 3
    steps under a command that asked for 2; the same number again re-writes the policy."""
    from types import SimpleNamespace

    from acord_bench.policies import checkpoint_files
    from acord_bench.policies.training_phases import run_phases

    monkeypatch.setattr(checkpoint_files, "checkpoint_steps", lambda run_dir: 3)
    trained: list[int] = []

    def train(plan: SimpleNamespace, **_: object) -> int:
        trained.append(plan.to_step)
        return plan.to_step

    with pytest.raises(CheckpointError, match=r"has trained 3 steps, more than the 2 asked"):
        run_phases(
            [SimpleNamespace(from_step=0, to_step=2)], train, tmp_path, resume=True, fine_tune=False
        )
    assert trained == []
    assert (
        run_phases(
            [SimpleNamespace(from_step=0, to_step=3)], train, tmp_path, resume=True, fine_tune=False
        )
        == 3
    )
