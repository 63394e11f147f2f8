"""The simulated user's compiled step (user_kernels) against its plain-Python step: the same
inputs, percepts, requests, slopes, corruptions and effort, to the bit, for random personas,
intents and views, in closed loop with a fake plant."""

from __future__ import annotations

import dataclasses
import math
import struct
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.scenarios import simulated_user, user_state
from acord_bench.scenarios.intents import StepsIntent
from acord_bench.scenarios.perception import Seen
from acord_bench.scenarios.simulated_user import SimulatedUser
from acord_bench.scenarios.styles import load_styles
from acord_bench.scenarios.users import builtin_personas, load_persona

STYLES = load_styles()
DT = 0.05

pytestmark = pytest.mark.skipif(
    user_state.compiled_step() is None, reason="numba is not installed (or numpy asked for)"
)


def _bits(value: Any) -> Any:
    """Every float of ``value`` by its bits (nan's payload included), the rest as is."""
    if isinstance(value, float):
        return struct.pack("<d", value)
    if isinstance(value, (list, tuple)):
        return [_bits(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tobytes()
    return value


def _pair(persona: Any, intent: Any) -> tuple[Any, Any]:
    """The same user twice: the compiled step, and (made with numba hidden) the Python one."""
    compiled = SimulatedUser(persona, intent, STYLES)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(simulated_user, "compiled_step", lambda: None)
        plain = SimulatedUser(persona, intent, STYLES)
        plain.reset(0, "none", DT)  # the step is chosen at reset
    return compiled, plain


def _run(
    users: tuple[Any, Any],
    kind: str,
    seed: int,
    steps: int,
    widths: list[float],
    lift_every: int,
    repeat_t: bool,
    sign: tuple[float, float] = (1.0, 1.0),
    asked: str = "after",
) -> int:
    """Run both users side by side, asserting the same bits each step; the sliders' direction
    flips the compiled user made (``sign``: each slider's true direction, -1 against the
    user's first guess). ``asked``: when each step asks the user's request, ``"after"`` the
    act, ``"before"`` (as the rollout does: the compiled step takes the want asked), or
    ``"elsewhere"`` before it at another progress (the want asked is not the act's)."""
    compiled, plain = users
    compiled.reset(seed, kind, DT)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(simulated_user, "compiled_step", lambda: None)
        plain.reset(seed, kind, DT)
    assert compiled._state is not None and plain._state is None
    style = np.array([0.5, 0.5])  # a plant: the input moves the style seen
    flips, before = 0, compiled.slopes()
    for i in range(steps):
        t = (i // 3 if repeat_t else i) * DT
        progress = min(1.0, i / max(steps - 1, 1))
        lift = 0.002 if lift_every and i % lift_every == lift_every - 1 else 0.0
        width = widths[i % len(widths)] * (0.5 + style[0])
        seen = Seen(t, progress, width, lift, 0.3 * (style[1] - 0.5))
        outs = []
        for u in (compiled, plain):
            first = None
            if asked != "after":
                first = u.intended(t, progress if asked == "before" else 1.0 - progress)
            out = u.act(seen)
            outs.append(
                (
                    _bits(first),
                    _bits(out),
                    _bits(u.intended(t, progress)),
                    {k: _bits(v) for k, v in u.diagnostics().items()},
                    u.last_corruption,
                    _bits(u.effort),
                    u.moving_steps,
                    u.corrections,
                    u.steps,
                    _bits(u.last_input),
                    _bits(u.slopes()),
                )
            )
        assert outs[0] == outs[1], f"step {i}"
        if compiled.last_input is None:  # hands free: the style drifts on its own
            style = np.clip(style + np.array([0.01, -0.01]), 0.0, 1.0)
            continue
        u_in = np.asarray(compiled.last_input)
        if kind == "joystick":
            style = np.clip(style + 0.4 * DT * u_in, 0.0, 1.0)
        else:  # the sliders set the style through a lag, each up or down as ``sign`` says
            goal = 0.5 + np.array(sign) * 0.8 * (u_in - 0.5)
            style = np.clip(style + 0.3 * (goal - style), 0.0, 1.0)
        flips += int(np.any(np.sign(compiled.slopes()) != np.sign(before)))
        before = compiled.slopes()
    return flips


PERSONAS = builtin_personas()


@settings(max_examples=25, deadline=None)
@given(
    persona=st.sampled_from(PERSONAS),
    kind=st.sampled_from(["joystick", "sliders"]),
    seed=st.integers(0, 2**31 - 1),
    widths=st.lists(st.floats(0.0005, 0.02), min_size=1, max_size=6),
    lift_every=st.sampled_from([0, 5, 17]),
    repeat_p=st.floats(0.0, 0.6),
    noise_p=st.floats(0.0, 0.6),
    lapse_rate=st.floats(0.0, 2.0),
    sign=st.tuples(st.sampled_from([1.0, -1.0]), st.sampled_from([1.0, -1.0])),
)
def test_the_compiled_step_gives_the_python_steps_bits(
    persona: str,
    kind: str,
    seed: int,
    widths: list[float],
    lift_every: int,
    repeat_p: float,
    noise_p: float,
    lapse_rate: float,
    sign: tuple[float, float],
) -> None:
    p = dataclasses.replace(
        load_persona(persona), p_repeat=repeat_p, p_noise=noise_p, lapse_rate=lapse_rate
    )
    intent = StepsIntent(
        "s", "", points=(0.0, 0.3, 0.7), styles=((0.002, 0.0), (0.006, 0.3), (0.001, -0.2))
    )
    users = _pair(p, intent)
    _run(users, kind, seed, 160, widths, lift_every, False, sign)


@settings(max_examples=15, deadline=None)
@given(
    kind=st.sampled_from(["joystick", "sliders", "none"]),
    seed=st.integers(0, 2**31 - 1),
    asked=st.sampled_from(["before", "elsewhere"]),
    basis=st.sampled_from(["path", "time"]),
    reaction=st.sampled_from([0.0, 0.03, 0.4]),
)
def test_a_request_asked_before_the_act_gives_the_python_steps_bits(
    kind: str, seed: int, asked: str, basis: str, reaction: float
) -> None:
    # a path intent's want asked at the act's time and progress is the act's (the compiled
    # step keeps it); one asked elsewhere, or a time-based intent's, is made afresh
    points = (0.0, 0.3, 0.7) if basis == "path" else (0.0, 1.5, 4.0)
    intent = StepsIntent(
        "s", "", points=points, styles=((0.002, 0.0), (0.006, 0.3), (0.001, -0.2)), basis=basis
    )
    persona = dataclasses.replace(load_persona("careful"), reaction_time=reaction)
    _run(_pair(persona, intent), kind, seed, 130, [0.003, 0.006], 11, False, asked=asked)


def test_histories_that_outgrow_their_room_give_the_same_bits() -> None:
    # the same t again and again: nothing gets old, every history keeps growing
    intent = StepsIntent("s", "", points=(0.0, 0.5), styles=((0.002, 0.0), (0.006, 0.3)))
    users = _pair(load_persona("careful"), intent)
    _run(users, "sliders", 3, 3 * user_state.START_CAPACITY, [0.004], 0, True)
    assert users[0]._state.hist.shape[1] > user_state.START_CAPACITY


def test_a_slider_that_works_the_other_way_is_flipped_alike() -> None:
    # pushed to its end the wrong way, the user doubts the slider (SliderDoubt) on both paths
    intent = StepsIntent("s", "", points=(0.0,), styles=((0.006, 0.3),))
    users = _pair(load_persona("careful"), intent)
    assert _run(users, "sliders", 1, 200, [0.004], 0, False, (-1.0, -1.0)) >= 1


@pytest.mark.parametrize("kind", ["none", "menu"])
def test_a_hand_free_user_runs_the_compiled_step_to_the_python_steps_bits(kind: str) -> None:
    # what they perceive and the request they would act on, with no input
    intent = StepsIntent("s", "", points=(0.0, 0.5), styles=((0.002, 0.0), (0.006, 0.3)))
    users = _pair(load_persona("careful"), intent)
    _run(users, kind, 5, 120, [0.004, 0.006], 7, False)
    u = users[0]
    assert u._state is not None and u.act(Seen(9.0, 1.0, 0.004, 0.0, 0.0)) is None
    assert u.last_input is None and u.steps == 0 and u.effort == 0.0


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**63 - 1))
def test_drawing_into_the_users_arrays_gives_the_numbers_of_drawing_afresh(seed: int) -> None:
    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    normal, uniform = np.zeros(4), np.zeros(5)
    for _ in range(20):
        a.standard_normal(out=normal)
        a.random(out=uniform)
        assert normal.tobytes() == b.standard_normal(4).tobytes()
        assert uniform.tobytes() == b.random(5).tobytes()


def test_a_time_based_intent_is_asked_at_the_time_and_a_path_one_at_the_progress() -> None:
    # the user binds a built-in path intent's pair once an episode; a timed one keeps pair_at
    styles = ((0.002, 0.0), (0.006, 0.3))
    timed = StepsIntent("t", "", points=(0.0, 3.0), styles=styles, basis="time")
    path = StepsIntent("p", "", points=(0.0, 0.5), styles=styles)
    for intent, t, progress in ((timed, 4.0, 0.1), (path, 0.1, 0.7)):
        u = SimulatedUser(load_persona("careful"), intent, STYLES)
        u.reset(0, "sliders", DT)
        assert u.intended(t, progress).tolist() == list(intent.pair_at(t, progress))
        assert u.intended(t, progress).tolist() == [0.006, 0.3]


@pytest.mark.parametrize("kind", ["none", "menu"])
@pytest.mark.parametrize("every", [1, 4, 1000])
def test_a_hand_free_users_waiting_steps_give_the_python_steps_bits_when_read(
    kind: str, every: int
) -> None:
    # their steps wait until something reads what they perceived (a sweep never does); read
    # every few steps, or once at the end, they are the Python step's, even when the env has
    # reused the window's rasters since (a waiting glance keeps copies)
    from acord_bench.scenarios.canvas import Canvas
    from acord_bench.scenarios.perception import canvas_window
    from acord_bench.scenarios.raster import stroke_polyline

    cv = Canvas(center_xy=(0.0, 0.0), size_m=(0.08, 0.08))
    template = np.zeros(cv.shape, dtype=bool)
    line = np.array([[-0.035, -0.01], [0.035, 0.012]])
    stroke_polyline(template, cv.world_to_pixel(line), 0.00075 / cv.resolution)
    intent = StepsIntent("s", "", points=(0.0, 0.5), styles=((0.002, 0.0), (0.006, 0.3)))
    compiled, plain = _pair(load_persona("careful"), intent)
    compiled.reset(7, kind, DT)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(simulated_user, "compiled_step", lambda: None)
        plain.reset(7, kind, DT)
    assert compiled._state is not None and compiled._state.lazy
    for i in range(90):
        t, x = i * DT, -0.03 + 0.0007 * i
        tip = (x, -0.01 + 0.022 * (x + 0.035) / 0.07 + 0.0004 * math.sin(i))
        stroke_polyline(cv.paint, cv.world_to_pixel(np.array([tip, tip])), 0.002 / cv.resolution)
        outs = []
        for u in (compiled, plain):
            window = canvas_window(cv, template, tip)
            seen = Seen(t, i / 89, 0.0, 0.002 if i % 23 == 22 else 0.0, 0.1, tip, window)
            wanted = u.intended(t, i / 89)
            assert u.act(seen) is None
            # a look of its own between steps (its glance moves the next one on)
            looked = _bits(u.perceive(dataclasses.replace(seen, t=t + 0.31))) if i == 40 else None
            window.paint[:] = False  # the env's next step writing over it
            read = i % every == every - 1 or i == 89
            outs.append(
                (
                    _bits(wanted),
                    looked,
                    {k: _bits(v) for k, v in u.diagnostics().items()} if read else None,
                    _bits(u.slopes()) if read else None,
                    _bits(dataclasses.astuple(u.last_measure)) if read else None,
                )
            )
        assert outs[0] == outs[1], f"step {i}"
    assert compiled.last_measure.sections > 0  # the glances read the stroke
