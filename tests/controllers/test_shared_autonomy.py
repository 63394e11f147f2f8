"""Multi-goal shared autonomy: belief inference, the blend, the tracer's x-y, determinism.

The painting env is not needed: observations are built by hand from ``observation_layout``
and a tiny closed loop integrates the commanded style rates.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.controllers import shared_autonomy as sa_module
from acord_bench.controllers.base import InputKind, TaskInfo
from acord_bench.controllers.registry import make_controller
from acord_bench.controllers.shared_autonomy import SharedAutonomyController, huber
from acord_bench.controllers.tracer import ScriptedTracer
from acord_bench.kernel_loader import load_kernels
from acord_bench.scenarios.env import ActionScale, observation_layout
from acord_bench.scenarios.styles import load_styles

if TYPE_CHECKING:
    from acord_bench.controllers.shared_autonomy_kernels import CompiledStep

DT = 0.05
LOOKAHEAD = 2
STYLES = load_styles()
GOALS = STYLES.normalise(STYLES.preset_array())


def make_task(control_dt: float = DT) -> TaskInfo:
    waypoints = np.array([[0.6, 0.0], [0.65, 0.02], [0.7, 0.0]])
    return TaskInfo("toy", waypoints, ActionScale(), control_dt, LOOKAHEAD, STYLES)


def make_obs(style: np.ndarray, waypoint_rel: tuple[float, float] = (0.01, 0.004)) -> np.ndarray:
    """An observation with the brush at normalised ``style`` and the next waypoint at
    ``waypoint_rel`` (relative x-y), the following one further along."""
    layout = observation_layout(LOOKAHEAD)
    obs = np.zeros(layout["progress"].stop)
    press, pitch = STYLES.denormalise(style)
    obs[layout["tip_position"]] = [0.65, 0.0, -press]
    obs[layout["pitch"]] = pitch
    rel = np.asarray(waypoint_rel)
    obs[layout["waypoints"]] = np.concatenate([rel, rel + [0.02, 0.0]])
    return obs


def style_rates_per_unit() -> np.ndarray:
    """Normalised style units per second that an action of +1 moves (press, pitch)."""
    scale = ActionScale()
    spans = np.array(
        [
            STYLES.press_range[1] - STYLES.press_range[0],
            STYLES.pitch_range[1] - STYLES.pitch_range[0],
        ]
    )
    return np.array([scale.height_rate, scale.pitch_rate]) / spans


def closed_loop(
    controller: SharedAutonomyController,
    goal_at: Callable[[float], int],
    seconds: float,
    gain: float = 3.0,
    start: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Noise-free user: joystick = clip(gain * (goal - style)); the style integrates the
    action. ``goal_at(t)`` is the preset index wanted at time t. Returns times, beliefs,
    styles and actions."""
    controller.reset(make_task(), seed=0)
    rates = style_rates_per_unit()
    style = np.array(start, dtype=float)
    times, beliefs, styles, actions = [], [], [], []
    for i in range(round(seconds / DT)):
        t = i * DT
        joystick = np.clip(gain * (GOALS[goal_at(t)] - style), -1.0, 1.0)
        action = controller.act(make_obs(style), joystick)
        # Pressing in (joystick axis 0 +) is a falling tip height (action axis 2 -).
        style = style + np.array([-action[2], action[3]]) * rates * DT
        times.append(t)
        beliefs.append(np.array(controller.diagnostics()["belief"]))
        styles.append(style.copy())
        actions.append(action)
    return np.array(times), np.array(beliefs), np.array(styles), np.array(actions)


def first_time(times: np.ndarray, mask: np.ndarray) -> float:
    return float(times[np.argmax(mask)]) if mask.any() else np.inf


@pytest.mark.parametrize("goal", range(6))
def test_belief_converges_on_the_held_preset(goal: int) -> None:
    times, beliefs, styles, _ = closed_loop(SharedAutonomyController(), lambda t: goal, 6.0)
    # within 4 s at the fitted assist gain (1/s; the tilted presets, the farthest, are slowest)
    assert first_time(times, beliefs[:, goal] > 0.8) < 4.0
    # And it stays there while the user holds the preset (no input = no change wanted).
    assert np.all(beliefs[times > 4.0, goal] > 0.8)
    assert np.allclose(styles[-1], GOALS[goal], atol=0.02)


@pytest.mark.parametrize(("first", "second"), [(0, 3), (1, 2), (4, 0), (5, 2), (2, 0), (3, 5)])
def test_belief_follows_a_switch_of_preset(first: int, second: int) -> None:
    switch = 6.0
    times, beliefs, styles, _ = closed_loop(
        SharedAutonomyController(), lambda t: first if t < switch else second, 14.0
    )
    assert beliefs[times < switch][-1, first] > 0.8
    after = times >= switch
    # Javdani's published costs: within 5 s (a change of pitch, the slower axis, is the slowest)
    assert first_time(times[after], beliefs[after, second] > 0.6) - switch < 5.0
    assert np.allclose(styles[-1], GOALS[second], atol=0.02)


def test_the_user_model_is_not_shared_autonomys_likelihood() -> None:
    """The simulated users are McRuer intermittent operators on what a person sees; shared
    autonomy's likelihood is Javdani's MaxEnt cost. Different code, different parameters."""
    import ast
    import inspect

    import acord_bench.controllers.shared_autonomy as sa_module
    from acord_bench.scenarios.users import builtin_personas, load_persona

    tree = ast.parse(inspect.getsource(sa_module))
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    imported |= {
        a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names
    }
    assert not any(
        "simulated_user" in m or "personas" in m or "scenarios.users" in m for m in imported if m
    )
    sa = SharedAutonomyController()
    assert not hasattr(sa, "user_speed")  # the old constant tuned on the old user is gone
    assert (sa.cost_slope, sa.cost_switch, sa.cost_constant, sa.belief_cap) == (
        2.25,
        0.07,
        0.2,
        0.99,
    )  # Javdani's published defaults
    sa_constants = {sa.cost_slope, sa.cost_switch, sa.cost_constant, sa.switch_rate}
    for name in builtin_personas():
        p = load_persona(name)
        assert not {p.crossover, p.correction_gain, p.error_threshold} & sa_constants


def test_belief_follows_a_mcruer_intermittent_user_between_presets() -> None:
    """SA's belief on the simulated (McRuer, intermittent, seeing only the stroke) user: still
    follows a step from one preset to another within a few seconds."""
    from acord_bench.scenarios.intents import StepsIntent
    from acord_bench.scenarios.paint import BrushParams
    from acord_bench.scenarios.perception import Seen
    from acord_bench.scenarios.simulated_user import SimulatedUser
    from acord_bench.scenarios.users import load_persona

    brush = BrushParams()
    medium, heavy = STYLES.get("medium-upright"), STYLES.get("heavy-upright")
    intent = StepsIntent(
        "step",
        "",
        basis="time",
        points=(0.0, 6.0),
        styles=((medium.press, medium.pitch), (heavy.press, heavy.pitch)),
    )
    # an eye that sees every change of width (no JND): this is a test of SA's belief, and a
    # 10 % width JND hides 2 mm of press near heavy (the user stops short of it)
    import dataclasses

    eye = dataclasses.replace(load_persona("careful"), width_weber=0.0, tilt_jnd_deg=0.0)
    for seed in range(3):
        user = SimulatedUser(eye, intent, STYLES)
        user.reset(seed, "joystick", DT)
        controller = SharedAutonomyController()
        controller.reset(make_task(), seed=0)
        rates = style_rates_per_unit()
        style = GOALS[1].copy()
        times, beliefs = [], []
        for i in range(round(14.0 / DT)):
            t = i * DT
            press, pitch = STYLES.denormalise(style)
            seen = Seen(t, 0.0, brush.width(press) if press > 0 else 0.0, max(0.0, -press), pitch)
            action = controller.act(make_obs(style), user.act(seen))
            style = style + np.array([-action[2], action[3]]) * rates * DT
            times.append(t)
            beliefs.append(controller.belief)
        times_a, beliefs_a = np.array(times), np.array(beliefs)
        assert beliefs_a[times_a < 6.0][-1, 1] > 0.6, seed  # medium-upright held
        after = times_a >= 6.0
        assert first_time(times_a[after], beliefs_a[after, 2] > 0.6) - 6.0 < 5.0, seed
        assert abs(style[0] - GOALS[2][0]) < 0.05, seed


def test_alpha_one_passes_the_user_command_exactly() -> None:
    rng = np.random.default_rng(3)
    controller = SharedAutonomyController(alpha=1.0)
    controller.reset(make_task(), seed=0)
    for _ in range(200):
        joystick = rng.uniform(-1.0, 1.0, 2)
        action = controller.act(make_obs(rng.uniform(0.0, 1.0, 2)), joystick)
        expected = np.array([-joystick[0], joystick[1]], dtype=np.float32)
        np.testing.assert_array_equal(action[2:], expected)


def test_alpha_zero_is_pure_assistance() -> None:
    # The user's command enters only through the belief; the action is the assistance alone.
    rng = np.random.default_rng(4)
    controller = SharedAutonomyController(alpha=0.0)
    controller.reset(make_task(), seed=0)
    rates = style_rates_per_unit()
    for _ in range(100):
        style = rng.uniform(0.0, 1.0, 2)
        action = controller.act(make_obs(style), rng.uniform(-1.0, 1.0, 2))
        belief = np.array(controller.diagnostics()["belief"])
        # The belief-weighted style velocity toward every preset, recomputed here.
        per_goal = np.clip(controller.assist_gain * (GOALS - style) / rates, -1.0, 1.0)
        assist = belief @ per_goal
        np.testing.assert_allclose(action[2:], [-assist[0], assist[1]], atol=1e-6)
        np.testing.assert_allclose(controller.diagnostics()["assist"], assist, atol=1e-12)


@pytest.mark.parametrize("alpha", [0.25, 0.5, 0.75])
def test_the_command_blends_user_and_assistance(alpha: float) -> None:
    rng = np.random.default_rng(6)
    controller = SharedAutonomyController(alpha=alpha)
    controller.reset(make_task(), seed=0)
    for _ in range(100):
        joystick = rng.uniform(-1.0, 1.0, 2)
        action = controller.act(make_obs(rng.uniform(0.0, 1.0, 2)), joystick)
        assist = np.array(controller.diagnostics()["assist"])
        command = alpha * joystick + (1.0 - alpha) * assist
        np.testing.assert_allclose(action[2:], [-command[0], command[1]], atol=1e-6)


def test_the_belief_does_not_depend_on_alpha() -> None:
    # Inference reads the user's own command, not the blend, so alpha only shapes the action.
    rng = np.random.default_rng(7)
    controllers = [SharedAutonomyController(alpha=a) for a in (0.0, 0.5, 1.0)]
    for c in controllers:
        c.reset(make_task(), seed=0)
    for _ in range(100):
        obs, joystick = make_obs(rng.uniform(0.0, 1.0, 2)), rng.uniform(-1.0, 1.0, 2)
        for c in controllers:
            c.act(obs, joystick)
        beliefs = [c.belief for c in controllers]
        np.testing.assert_array_equal(beliefs[0], beliefs[1])
        np.testing.assert_array_equal(beliefs[0], beliefs[2])


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_xy_is_the_tracers(alpha: float) -> None:
    rng = np.random.default_rng(5)
    controller = SharedAutonomyController(alpha=alpha, speed=0.03)
    controller.reset(make_task(), seed=0)
    tracer = ScriptedTracer(speed=0.03, action_scale=ActionScale(), lookahead=LOOKAHEAD)
    scale = ActionScale().as_array()
    for _ in range(50):
        obs = make_obs(rng.uniform(0.0, 1.0, 2), tuple(rng.uniform(-0.05, 0.05, 2)))
        action = controller.act(obs, rng.uniform(-1.0, 1.0, 2))
        expected = np.clip(tracer.xy_velocity(obs) / scale[:2], -1.0, 1.0).astype(np.float32)
        np.testing.assert_array_equal(action[:2], expected)


def test_belief_never_exceeds_the_cap() -> None:
    # Without goal switches nothing else holds the belief back, so the cap must bind.
    controller = SharedAutonomyController(switch_rate=0.0, belief_cap=0.99)
    _, beliefs, _, _ = closed_loop(controller, lambda t: 2, 10.0)
    assert beliefs.max() <= 0.99 + 1e-12
    assert beliefs[-1, 2] == pytest.approx(0.99)
    np.testing.assert_allclose(beliefs.sum(axis=1), 1.0)
    _, beliefs, _, _ = closed_loop(
        SharedAutonomyController(belief_cap=0.9), lambda t: 0 if t < 5 else 5, 10.0
    )
    assert beliefs.max() <= 0.9 + 1e-12
    assert np.all(beliefs > 0.0)


def test_deterministic_and_reset_restores_the_prior() -> None:
    runs = [
        closed_loop(SharedAutonomyController(), lambda t: 1 if t < 3 else 4, 6.0) for _ in range(2)
    ]
    for x, y in zip(runs[0], runs[1], strict=True):
        np.testing.assert_array_equal(x, y)
    controller = SharedAutonomyController()
    closed_loop(controller, lambda t: 0, 2.0)
    controller.reset(make_task(), seed=1)
    np.testing.assert_array_equal(controller.belief, np.full(6, 1 / 6))


def test_diagnostics_and_interface() -> None:
    controller = make_controller("shared_autonomy", alpha=0.3)
    assert isinstance(controller, SharedAutonomyController)
    assert controller.name == "shared_autonomy"
    assert controller.input_kind is InputKind.JOYSTICK
    controller.reset(make_task(), seed=0)
    assert controller.goal_names == STYLES.names()
    action = controller.act(make_obs(np.array([0.4, 0.2])), None)
    assert action.shape == (4,) and action.dtype == np.float32
    assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0)
    diag = controller.diagnostics()
    assert diag["alpha"] == 0.3
    belief = diag["belief"]
    assert isinstance(belief, list)
    assert len(belief) == 6 and all(isinstance(b, float) for b in belief)
    assert sum(belief) == pytest.approx(1.0)


def test_no_input_favours_the_preset_at_hand() -> None:
    controller = SharedAutonomyController()
    controller.reset(make_task(), seed=0)
    for _ in range(40):
        controller.act(make_obs(GOALS[3]), np.zeros(2))
    assert int(np.argmax(controller.belief)) == 3


def test_likelihood_prefers_the_goal_the_user_pushes_toward() -> None:
    controller = SharedAutonomyController()
    controller.reset(make_task(), seed=0)
    # Halfway between light-upright and heavy-upright, pressing in: heavy, not light.
    style = (GOALS[0] + GOALS[2]) / 2
    log_lik = controller.log_likelihood(style, np.array([1.0, 0.0]))
    assert log_lik[2] > log_lik[1] > log_lik[0]


@settings(max_examples=200, deadline=None)
@given(
    style=st.tuples(st.floats(-0.5, 1.5), st.floats(-0.5, 1.5)),
    joystick=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
)
def test_the_step_likelihood_is_its_costs_to_the_bit(
    style: tuple[float, float], joystick: tuple[float, float]
) -> None:
    # The per-step likelihood (the costs inlined, issue 38) is -(dt c(s) + V(s + u dt) - V(s))
    # of the public cost and value, exactly, on any style and joystick.
    controller = SharedAutonomyController()
    controller.reset(make_task(), seed=0)
    here, push = np.array(style), np.array(joystick)
    moved = here + push * controller._unit_rate * DT
    want = -((DT * controller.state_cost(here) + controller.value(moved)) - controller.value(here))
    assert controller.log_likelihood(here, push).tobytes() == want.tobytes()


@settings(max_examples=200, deadline=None)
@given(
    style=st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),
    belief=st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6),
    gain=st.sampled_from([1.0, 4.0, 0.3]),
)
def test_the_assistance_on_floats_is_the_array_expression_to_the_bit(
    style: tuple[float, float], belief: list[float], gain: float
) -> None:
    # The step's assistance (its elementwise steps on floats, issue 38) is assistance() of
    # the array, on any style (far outside the goals too: the clip) and any belief.
    controller = SharedAutonomyController(assist_gain=gain)
    controller.reset(make_task(), seed=0)
    controller._belief = np.array(belief)
    want = controller.assistance(np.array(style))
    assert controller._assistance(style).tobytes() == want.tobytes()


def test_huber_is_quadratic_then_linear() -> None:
    d = np.array([0.0, 0.05, 0.14, 0.5])
    np.testing.assert_allclose(huber(d, 0.14), [0.0, 0.05**2 / 0.28, 0.07, 0.43])


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError):
        SharedAutonomyController(alpha=1.5)
    with pytest.raises(ValueError):
        SharedAutonomyController(belief_cap=0.0)
    with pytest.raises(ValueError):
        SharedAutonomyController(cost_switch=0.0)


def test_transition_matrix_rows_sum_to_one() -> None:
    t = SharedAutonomyController.transition_matrix(6, 0.1 * DT)
    np.testing.assert_allclose(t.sum(axis=1), 1.0)
    assert t[0, 0] == pytest.approx(1 - 0.1 * DT)
    assert t[0, 1] == pytest.approx(0.1 * DT / 5)


@settings(max_examples=200, deadline=None)
@given(
    style=st.tuples(st.floats(-0.5, 1.5), st.floats(-0.5, 1.5)),
    joystick=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
    belief=st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6).filter(lambda b: sum(b) > 0),
)
def test_the_belief_update_is_filterpys_to_the_bit(
    style: tuple[float, float], joystick: tuple[float, float], belief: list[float]
) -> None:
    # The filter's step on floats is filterpy's discrete_bayes.update (then the cap), to the
    # bit, from any belief (filterpy itself is imported only for a degenerate step, issue 38).
    from filterpy.discrete_bayes import update

    controller = SharedAutonomyController()
    controller.reset(make_task(), seed=0)
    start = np.array(belief) / sum(belief)
    controller._belief = start.copy()
    # the prediction's products added left to right (not numpy's @: OpenBLAS adds in the
    # order of the kernel it picks for the CPU)
    t = controller._transition
    prior = np.array(
        [sum(t[j, i] * start[j] for j in range(len(start))) for i in range(len(start))]
    )
    log_lik = np.array(controller.log_likelihood(np.array(style), np.array(joystick)))
    # libm's exponentials (math.exp), as the controller takes them: numpy's float64 exp is
    # SIMD code on some CPUs (test_episode_equivalence's numpy dispatch test)
    likelihood = np.array([math.exp(v) for v in (log_lik - log_lik.max()).tolist()])
    want = controller._cap(update(likelihood, prior))
    got = controller.update_belief(np.array(style), np.array(joystick))
    assert got.tobytes() == want.tobytes()


def test_a_degenerate_step_is_filterpys_too() -> None:
    # A belief with nothing left on any goal: the posterior sums to 0 (the float path would
    # divide by it) and the step is filterpy's (its 0/0, then the cap), as it always was.
    from filterpy.discrete_bayes import update

    controller = SharedAutonomyController()
    controller.reset(make_task(), seed=0)
    here, push = np.array([0.2, 0.1]), np.array([1.0, 0.0])
    log_lik = np.array(controller.log_likelihood(here, push))
    controller._belief = np.zeros(6)
    with np.errstate(invalid="ignore"):
        likelihood = np.array([math.exp(v) for v in (log_lik - log_lik.max()).tolist()])
        want = controller._cap(update(likelihood, np.zeros(6)))
        got = controller.update_belief(here, push)
    assert np.all(np.isfinite(got))
    assert got.tobytes() == want.tobytes()


def test_a_shared_autonomy_episode_never_imports_filterpy() -> None:
    # filterpy's package import brings in most of SciPy (0.7 s of CPU in every sweep worker);
    # only a degenerate step needs it (the tests above), so building and stepping the
    # controller leaves it unimported (a fresh process: this one has imported it).
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "sys.path.insert(0, sys.argv[1])\n"
        "from test_shared_autonomy import SharedAutonomyController, closed_loop\n"
        "closed_loop(SharedAutonomyController(), lambda t: 1 if t < 1 else 4, 2.0)\n"
        "assert 'filterpy' not in sys.modules, 'filterpy was imported'\n"
        "print('ok')\n"
    )
    from pathlib import Path

    done = subprocess.run(
        [sys.executable, "-c", code, str(Path(__file__).parent)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


# -- the per-goal loops compiled (issue 38): the Python loops' bits ------------------------


def _sa_kernels() -> ModuleType:
    """The compiled loops' module, or the test skipped where numba is missing."""
    return pytest.importorskip("acord_bench.controllers.shared_autonomy_kernels")


def _finite(low: float, high: float) -> st.SearchStrategy[float]:
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


def _compiled(controller: SharedAutonomyController) -> CompiledStep:
    """``controller`` with its compiled step made (the test skipped where the step does not
    give the Python path's bits here: then it is not used)."""
    _sa_kernels()
    controller._make_step()
    if controller._step is None:
        pytest.skip("no compiled step here (it gives other bits on this machine)")
    return controller._step


@settings(max_examples=400, deadline=None)
@given(
    style=st.tuples(_finite(-3.0, 3.0), _finite(-3.0, 3.0)),
    joystick=st.tuples(_finite(-1.0, 1.0), _finite(-1.0, 1.0)),
    belief=st.lists(_finite(0.0, 1.0), min_size=6, max_size=6).filter(lambda b: sum(b) > 0),
    alpha=st.sampled_from([0.0, 0.3, 0.5, 1.0]),
    cap=st.sampled_from([0.99, 0.5, 0.2, 1.0]),
    switch=st.sampled_from([0.1, 0.0, 3.0]),
)
def test_a_compiled_step_is_the_python_path_to_the_bit(
    style: tuple[float, float],
    joystick: tuple[float, float],
    belief: list[float],
    alpha: float,
    cap: float,
    switch: float,
) -> None:
    # Any belief (near one goal too, where the cap acts), style and joystick: the compiled
    # step's belief and assistance (products added left to right, libm's exp) are the Python
    # path's.
    controller = SharedAutonomyController(alpha=alpha, belief_cap=cap, switch_rate=switch)
    controller.reset(make_task(), seed=0)
    step = _compiled(controller)
    start = np.array(belief) / sum(belief)
    want_belief, want_assist = controller._python_update(start, style, joystick)
    step.belief[:] = start
    assert step.update(style, joystick) == _sa_kernels().DONE
    assert step.belief.tobytes() == want_belief.tobytes()
    assert step.assist.tobytes() == want_assist.tobytes()


_ANY_AXIS = st.one_of(_finite(-3.0, 3.0), st.just(float("nan")))


@settings(max_examples=300, deadline=None)
@given(
    styles=st.lists(st.tuples(_finite(-1.0, 2.0), _finite(-1.0, 2.0)), min_size=1, max_size=6),
    joysticks=st.lists(st.none() | st.tuples(_ANY_AXIS, _ANY_AXIS), min_size=6, max_size=6),
    belief=st.none() | st.lists(_finite(0.0, 1.0), min_size=6, max_size=6),
    controls_xy=st.booleans(),
    float32=st.booleans(),
    given_as=st.sampled_from(["float64", "float32", "row", "strided"]),
)
def test_compiled_actions_are_the_python_paths_to_the_bit(
    styles: list[tuple[float, float]],
    joysticks: list[tuple[float, float] | None],
    belief: list[float] | None,
    controls_xy: bool,
    float32: bool,
    given_as: str,
) -> None:
    # Whole acts (the style read from obs, a missing or wild joystick in any array form, a
    # belief set from outside, a zero belief's degenerate step, both protocols, float32 and
    # float64 obs): the compiled step's actions, beliefs and assistance are the Python path's.
    task = make_task()
    if not controls_xy:
        task = TaskInfo(
            "toy", task.waypoints, ActionScale(), DT, LOOKAHEAD, STYLES, controls_xy=False
        )
    dtype = np.float32 if float32 else np.float64
    forms: dict[str, Callable[[tuple[float, float]], np.ndarray]] = {
        "float64": np.array,
        "float32": lambda j: np.array(j, dtype=np.float32),
        "row": lambda j: np.array([j]),
        "strided": lambda j: np.array([[j[0], 9.0], [j[1], 9.0]])[:, 0],
    }
    inputs = [
        (make_obs(np.array(style)).astype(dtype), None if j is None else forms[given_as](j))
        for style, j in zip(styles * 6, joysticks, strict=False)
    ]

    def run(compiled: bool) -> list[bytes]:
        controller = SharedAutonomyController()
        controller.reset(task, seed=0)
        if compiled:
            _compiled(controller)
        else:
            controller._step_made = True
        if belief is not None:
            controller._belief = np.array(belief)
        out = []
        with np.errstate(invalid="ignore", divide="ignore"):
            for obs, joystick in inputs:
                action = controller.act(obs, joystick)
                out += [action.tobytes(), controller.belief.tobytes()]
                out.append(np.array(controller.diagnostics()["assist"]).tobytes())
        return out

    assert run(True) == run(False)


def test_a_compiled_degenerate_step_is_filterpys() -> None:
    # A zero belief: the compiled step hands the posterior to the Python path (filterpy's
    # 0/0, then the cap) and acts as it does.
    def act(compiled: bool) -> tuple[bytes, bytes]:
        controller = SharedAutonomyController()
        controller.reset(make_task(), seed=0)
        if compiled:
            _compiled(controller)
        else:
            controller._step_made = True
        controller._belief = np.zeros(6)
        with np.errstate(invalid="ignore"):
            action = controller.act(make_obs(np.array([0.2, 0.1])), np.array([1.0, 0.0]))
        return action.tobytes(), controller.belief.tobytes()

    assert act(True) == act(False)
    assert np.all(np.isfinite(np.frombuffer(act(True)[1])))


def test_a_step_that_disagrees_with_numpy_is_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    # Where the probe finds other bits (another CPU or numba), the Python path runs.
    kernels = _sa_kernels()
    monkeypatch.setattr(kernels, "_PROBED", {})
    monkeypatch.setattr(kernels, "_agrees", lambda compiled, python: False)
    controller = SharedAutonomyController()
    controller.reset(make_task(), seed=0)
    controller.act(make_obs(np.array([0.2, 0.1])), np.array([1.0, 0.0]))
    assert controller._step is None and controller._step_made


def test_the_probe_catches_other_bits() -> None:
    # The probe compares the bits: a Python path one ulp off is refused.
    kernels = _sa_kernels()
    controller = SharedAutonomyController()
    controller.reset(make_task(), seed=0)
    step = _compiled(controller)

    def off(
        belief: np.ndarray, style: tuple[float, float], joystick: tuple[float, float]
    ) -> tuple[np.ndarray, np.ndarray]:
        got, assist = controller._python_update(belief, style, joystick)
        return np.nextafter(got, 2.0), assist

    assert kernels._agrees(step, controller._python_update)
    assert not kernels._agrees(step, off)


def test_a_closed_loop_run_acts_the_same_with_and_without_kernels(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def run() -> tuple[np.ndarray, np.ndarray]:
        _, beliefs, _, actions = closed_loop(
            SharedAutonomyController(), lambda t: 1 if t < 1.5 else 4, 3.0
        )
        return beliefs, actions

    with_kernels = run()
    monkeypatch.setattr(sa_module, "_kernels", lambda: None)
    without = run()
    assert with_kernels[0].tobytes() == without[0].tobytes()
    assert with_kernels[1].tobytes() == without[1].tobytes()


def test_the_kernels_switch_leaves_the_python_loops(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ACORD_BENCH_NUMPY_KERNELS", "1")
    load_kernels.cache_clear()
    try:
        assert sa_module._kernels() is None
    finally:
        load_kernels.cache_clear()
    monkeypatch.delenv("ACORD_BENCH_NUMPY_KERNELS")
    assert sa_module._kernels() is _sa_kernels()
