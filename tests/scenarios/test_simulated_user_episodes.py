"""Simulated users in whole episodes: a compensating user's coverage against a steady one's,
and the user model's version in the sweep's user digest."""

from __future__ import annotations

import numpy as np
import pytest

from acord_bench.scenarios.user_spec import UserSpec
from acord_bench.scenarios.users import load_user

# ---- compensating for the brush's drag ----------------------------------------------------


@pytest.mark.parametrize("controller", ["acord", "shared_autonomy"])
def test_a_compensating_user_covers_more_of_the_heart_than_a_steady_one(controller: str):
    """The paper's coverage finding: people used the added control "to compensate for
    execution-time limitations" (the brush's drag offset). Under `paper` on the heart, the
    same careful person wanting medium-upright covers more of the red line when they watch
    it and tilt where it shows (through ACORD's sliders, or shared autonomy's joystick) than
    when they hold medium-upright; and they do tilt, and come back towards upright."""
    from acord_bench.rollout import run_episode

    steady_spec, comp_spec = load_user("steady"), load_user("compensating")
    assert isinstance(steady_spec, UserSpec) and isinstance(comp_spec, UserSpec)
    assert comp_spec.persona == steady_spec.persona
    np.testing.assert_array_equal(comp_spec.intent.at(0.0, 0.5), steady_spec.intent.at(0.0, 0.5))
    gains = []
    for seed in (0, 1):
        steady = run_episode(controller, "heart", "steady", seed=seed, protocol="paper")
        comp = run_episode(controller, "heart", "compensating", seed=seed, protocol="paper")
        assert steady.success and comp.success
        gains.append(comp.scores["coverage"] - steady.scores["coverage"])
        extra = comp.trace["user_extra"][:, 1]
        top = int(np.argmax(extra))
        assert extra[top] > np.radians(3.0)  # they tilted
        assert extra[top:].min() < 0.5 * extra[top]  # and came back towards upright
        assert "user_extra" not in steady.trace
    assert min(gains) > 0.0 and np.mean(gains) > 0.005, gains


def test_the_user_model_version_is_in_the_sweeps_user_digest(monkeypatch: pytest.MonkeyPatch):
    """Results stored under another user model are not reused: the same user file under
    another USER_MODEL_VERSION gets another digest."""
    import acord_bench.scenarios.simulated_user as su
    from acord_bench.sweep import job

    assert su.USER_MODEL_VERSION == "3"
    spec = load_user("steady")
    now = job._user_digest(spec)
    assert now == job._user_digest(load_user("steady"))
    monkeypatch.setattr(su, "USER_MODEL_VERSION", "2")
    assert job._user_digest(spec) != now
