"""Shared autonomy's constants: a fit on the calibration persona, and the verdicts' sensitivity."""

from __future__ import annotations

from pathlib import Path

import pytest

import acord_bench.evaluation.sa_constants as sa
from acord_bench.scenarios.population import load_population
from acord_bench.scenarios.user_spec import UserSpec
from acord_bench.scenarios.users import load_user


def _user_file(name: str | Path) -> UserSpec:
    """A user file's user (the built-in and calibration users are files, no recordings)."""
    user = load_user(name)
    assert isinstance(user, UserSpec), f"{name} is a recording, not a user file"
    return user


def test_the_calibration_persona_is_no_participant_and_no_built_in_user(tmp_path: Path) -> None:
    from acord_bench.scenarios.users import builtin_users

    assert all(_user_file(u).persona.name != sa.CALIBRATION_PERSONA for u in builtin_users())
    calibration = [_user_file(u) for u in sa.calibration_users(tmp_path)]
    assert {u.persona.name for u in calibration} == {sa.CALIBRATION_PERSONA}
    pop = load_population("paper")
    people = [pop.participant(0, i).spec.persona for i in range(50)]
    assert all(p != calibration[0].persona for p in people)
    assert not set(sa.CALIBRATION_SHAPES) & {"heart", "house"}


def test_variants_halve_and_double_each_constant_alone() -> None:
    got = sa.variants()
    assert len(got) == 2 * len(sa.CONSTANTS)
    for name, factor, kwargs in got:
        assert kwargs == {name: sa.CONSTANTS[name] * factor}


def test_the_report_fits_ranks_and_shows_which_verdicts_move(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # one constant, two grid points, one intent and shape: the whole pipeline, small
    monkeypatch.setattr(sa, "CONSTANTS", {"assist_gain": 4.0})
    monkeypatch.setattr(sa, "GRID", {"assist_gain": (1.0, 4.0)})
    monkeypatch.setattr(sa, "CALIBRATION_INTENTS", ("steps",))
    monkeypatch.setattr(sa, "CALIBRATION_SHAPES", ("triangle",))
    out = sa.write_sa_constants(
        tmp_path / "sa.md", store=tmp_path / "store", replications=1, participants=3, progress=False
    )
    text = out.read_text(encoding="utf-8")
    assert "| 4 |" in text and "(defaults)" in text
    assert "assist_gain x0.5" in text and "assist_gain x2" in text
    assert "Coverage: SA above RL" in text and "Coverage: ACORD above RL" not in text
    points = sa.fit(
        tmp_path / "store" / "calibration.sqlite",
        sa.calibration_users(tmp_path / "u"),
        progress=False,
    )
    assert [p.episodes for p in points] == [1, 1]
    assert points[0].intent_error <= points[1].intent_error


def test_the_reported_defaults_are_the_controllers() -> None:
    from acord_bench.controllers.shared_autonomy import SharedAutonomyController

    sa_ctrl = SharedAutonomyController()
    assert {k: getattr(sa_ctrl, k) for k in sa.CONSTANTS} == sa.CONSTANTS
    for name, values in sa.GRID.items():
        assert sa.CONSTANTS[name] in values  # the defaults are a point of the fit's grid
