from __future__ import annotations

import re
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from acord_bench.controllers.base import Controller, InputKind, UserInput
from acord_bench.controllers.registry import controller_class, make_controller
from acord_bench.errors import AcordBenchError, UnknownNameError
from acord_bench.reports.episode_files import write_episode
from acord_bench.rollout import run_episode

SHORT = {"max_steps": 40}


class _Bad(Controller):
    name = "bad"
    input_kind = InputKind.NONE

    def __init__(self, output=None, raises=False):
        super().__init__()
        self.output, self.raises = output, raises
        self.calls = 0

    def act(self, obs: np.ndarray, user_input: UserInput) -> Any:  # any output, to be refused
        self.calls += 1
        if self.calls < 10:
            return np.array([0.5, 0.0, -0.5, 0.0])  # paint a little first
        if self.raises:
            raise RuntimeError("boom")
        return self.output


@pytest.mark.parametrize(
    ("controller", "reason"),
    [
        (_Bad(output=np.array([np.nan, 0, 0, 0])), "not finite"),
        (_Bad(output=np.zeros(3)), "shape (3,)"),
        (_Bad(output="left"), "not numeric"),
        (_Bad(raises=True), "act raised RuntimeError: boom"),
    ],
)
def test_bad_controller_ends_episode_as_failure_and_keeps_painting(controller, reason):
    result = run_episode(controller, "heart", "steady", seed=0, env_kwargs=SHORT)
    assert result.scores["success"] is False
    assert result.scores["failure"].startswith("controller_error")
    assert reason in result.scores["failure"]
    assert result.scores["steps"] == 9
    assert result.paint is not None and result.paint.any()


def test_same_seed_same_trace_and_painting():
    a = run_episode("shared_autonomy", "house", "noisy-sweep", seed=7, env_kwargs=SHORT)
    b = run_episode("shared_autonomy", "house", "noisy-sweep", seed=7, env_kwargs=SHORT)
    assert a.trace.keys() == b.trace.keys()
    for key in a.trace:
        np.testing.assert_array_equal(a.trace[key], b.trace[key])
    np.testing.assert_array_equal(a.paint, b.paint)
    c = run_episode("shared_autonomy", "house", "noisy-sweep", seed=8, env_kwargs=SHORT)
    assert not np.array_equal(a.trace["input"], c.trace["input"])


def test_full_episode_scores_and_files(tmp_path: Path):
    result = run_episode("shared_autonomy", "heart", "steps", seed=0)
    s = result.scores
    assert s["success"] and s["failure"] is None
    assert 0.5 < s["consistency"] <= 1.0 and s["coverage"] <= s["consistency"]
    assert 0 <= s["intent_error"] < 0.2 and s["effort"] > 0 and s["style_range"] > 0.2
    assert result.trace["belief"].shape == (s["steps"], 6)
    write_episode(result, tmp_path)
    for name in ("painting.png", "style.png", "scores.json", "trace.csv", "paint.npz"):
        assert (tmp_path / name).stat().st_size > 0


def test_persona_noise_and_lag_show_in_trace():
    laggy = run_episode("shared_autonomy", "heart", "laggy-return", seed=0, env_kwargs=SHORT)
    noisy = run_episode("shared_autonomy", "heart", "noisy-sweep", seed=0, env_kwargs=SHORT)
    careful = run_episode("shared_autonomy", "heart", "steps", seed=0, env_kwargs=SHORT)
    assert laggy.trace["user_repeat"].mean() > 0.5
    assert noisy.trace["user_noise"].mean() > 0.02
    assert careful.trace["user_repeat"].sum() == 0 and careful.trace["user_noise"].sum() == 0


def test_menu_controller_gets_the_users_pick():
    picks = []

    class Menu(Controller):
        name = "menu"
        input_kind = InputKind.MENU

        def reset(self, task, seed, choice=None):
            super().reset(task, seed, choice)
            assert choice is not None, "a menu controller is reset with the user's pick"
            picks.append(self.menu()[choice].name)

        def act(self, obs, user_input):
            assert user_input is None
            return np.zeros(4)

    run_episode(Menu(), "heart", "steady", seed=0, env_kwargs={"max_steps": 2})
    assert picks == ["medium-upright"]


def test_registry_unknown_name_and_module_class(tmp_path: Path, monkeypatch):
    with pytest.raises(UnknownNameError, match="shared_autonomy"):
        make_controller("shared_autonomi")
    (tmp_path / "my_ctrl_mod.py").write_text(
        textwrap.dedent("""
        import numpy as np
        from acord_bench.controllers.base import Controller
        class Still(Controller):
            name = "still"
            def act(self, obs, user_input):
                return np.zeros(4)
        class NotAController:
            pass
    """),
        encoding="utf-8",
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    assert controller_class("my_ctrl_mod:Still").name == "still"
    with pytest.raises(AcordBenchError, match="not a subclass"):
        controller_class("my_ctrl_mod:NotAController")
    with pytest.raises(AcordBenchError, match="no attribute"):
        controller_class("my_ctrl_mod:Missing")
    with pytest.raises(AcordBenchError, match="cannot import"):
        controller_class("no_such_module_xyz:Thing")


def test_controller_guide_example_runs(monkeypatch):
    guide = (Path(__file__).parents[2] / "docs" / "controllers.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", guide, flags=re.S)
    assert len(blocks) >= 3
    namespace: dict = {}
    monkeypatch.setattr(sys, "argv", ["guide"])
    for block in blocks:
        exec(compile(block, "docs/controllers.md", "exec"), namespace)
    result = namespace["result"]
    assert result.scores["success"]
    assert result.scores["intent_error"] < 0.2
