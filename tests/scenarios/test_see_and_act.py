"""A simulated user's one-call step (``SimulatedUser.see_and_act``) against the step by step
calls the rollout made before it (``intended``, ``Seen.from_info``, ``act``): the same
requests, inputs, counts and diagnostics, to the bit, on the views of a real painting env,
for every built-in user and every input kind, compiled or plain Python."""

from __future__ import annotations

import dataclasses
import struct
from typing import Any

import numpy as np
import pytest

from acord_bench.scenarios import simulated_user, user_state
from acord_bench.scenarios.intents import StepsIntent
from acord_bench.scenarios.perception import Seen
from acord_bench.scenarios.simulated_user import SimulatedUser
from acord_bench.scenarios.styles import load_styles
from acord_bench.scenarios.user_spec import UserSpec
from acord_bench.scenarios.users import builtin_users, load_persona, load_user

STYLES = load_styles()
KINDS = ("joystick", "sliders", "none", "menu")


def _spec(name: str) -> UserSpec:
    spec = load_user(name)
    assert isinstance(spec, UserSpec)
    return spec


def _bits(value: Any) -> Any:
    """Every float of ``value`` by its bits, the rest as is."""
    if isinstance(value, float):
        return struct.pack("<d", value)
    if isinstance(value, (list, tuple)):
        return [_bits(v) for v in value]
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, dict):
        return {k: _bits(v) for k, v in value.items()}
    return value


@pytest.fixture(scope="module")
def views() -> list[tuple[float, dict[str, Any]]]:
    """Each step's ``(t, info)`` of a real episode's first 90 steps: the tracer painting the
    heart, with a few steps seen lifted."""
    from acord_bench.controllers.base import TaskInfo
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv("heart")
    try:
        obs, info = env.reset(seed=0)
        controller = TracerController(press=0.006, pitch=0.0)
        controller.reset(TaskInfo.from_env(env), 0, None)
        dt, out = float(env.control_dt), []
        for i in range(90):
            # a few steps seen with the brush lifted 2 mm (what a lifted brush shows)
            out.append((i * dt, {**info, "lift": 0.002} if 40 <= i < 46 else info))
            obs, _, terminated, truncated, info = env.step(controller.act(obs, None))
            if terminated or truncated:
                break
    finally:
        env.close()
    assert all(info.get("view") is not None for _, info in out[1:])
    return out


def _step_by_step(user: SimulatedUser, t: float, info: dict[str, Any]) -> tuple[Any, Any]:
    """The rollout's calls before ``see_and_act``."""
    intended = user.intended(t, float(info["progress"]))
    return intended, user.act(Seen.from_info(t, info))


def _state(user: SimulatedUser) -> Any:
    """What a caller can read of ``user`` after a step (its diagnostics last: they run a
    hand-free user's waiting steps)."""
    return _bits(
        [
            user.effort,
            user.last_effort,
            user.moving_steps,
            user.corrections,
            user.last_moving,
            user.last_correction,
            user.last_corruption,
            user.last_input,
            user.diagnostics(),
            user.slopes(),
            dataclasses.astuple(user.last_measure),
        ]
    )


def _compare(
    make: Any, kind: str, seed: int, views: list[tuple[float, dict[str, Any]]], read_every: int
) -> None:
    """Two users from ``make()`` driven through ``views``, one step by step and one in one
    call a step: the same bits each step, and what they show every ``read_every`` steps."""
    one, two = make(), make()
    for u in (one, two):
        u.reset(seed, kind, 0.05)
    for i, (t, info) in enumerate(views):
        want_a, out_a = _step_by_step(one, t, info)
        want_b, out_b = two.see_and_act(t, info)
        assert _bits((want_a, out_a)) == _bits((want_b, out_b)), f"step {i}"
        assert type(want_b) is np.ndarray and want_b.shape == (2,)
        if i % read_every == read_every - 1:
            assert _state(one) == _state(two), f"step {i}"
    assert _state(one) == _state(two)


@pytest.mark.parametrize("name", sorted(builtin_users()))
@pytest.mark.parametrize("kind", KINDS)
def test_one_call_a_step_gives_the_step_by_step_bits(name: str, kind: str, views: Any) -> None:
    spec = _spec(name)
    _compare(lambda: SimulatedUser(spec.persona, spec.intent, STYLES), kind, 3, views, 7)


@pytest.mark.parametrize("kind", KINDS)
def test_a_time_based_intent_and_the_plain_python_step_give_the_same_bits(
    kind: str, views: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A time-based intent (the request read at ``t``), and the plain-Python step (numba
    hidden), take the step by step calls inside ``see_and_act``: the same bits."""
    timed = StepsIntent(
        "timed", "", basis="time", points=(0.0, 1.5), styles=((0.004, 0.0), (0.008, 0.3))
    )
    persona = load_persona("careful")
    _compare(lambda: SimulatedUser(persona, timed, STYLES), kind, 5, views, 11)
    monkeypatch.setattr(simulated_user, "compiled_step", lambda: None)
    spec = _spec("compensating")
    plain = SimulatedUser(spec.persona, spec.intent, STYLES)
    plain.reset(1, kind, 0.05)
    assert plain._state is None
    _compare(lambda: SimulatedUser(spec.persona, spec.intent, STYLES), kind, 1, views, 5)


def test_see_and_act_reads_only_the_info_a_person_sees(views: Any) -> None:
    """The one-call step reads the info's progress, brush position, tilt, gap and window, as
    ``Seen.from_info`` does: an info with only those gives the same bits."""
    spec = _spec("compensating")
    keep = ("progress", "tip_xy", "pitch", "lift", "view")
    trimmed = [(t, {k: info[k] for k in keep if k in info}) for t, info in views]
    a, b = (SimulatedUser(spec.persona, spec.intent, STYLES) for _ in range(2))
    for u in (a, b):
        u.reset(2, "sliders", 0.05)
    for (t, info), (_, small) in zip(views, trimmed, strict=True):
        assert _bits(a.see_and_act(t, info)) == _bits(b.see_and_act(t, small))
    assert _state(a) == _state(b)


def test_a_hand_free_users_waiting_glances_on_uncut_step_views_read_their_own_steps() -> None:
    """A hand-free user's waiting glance keeps the env's step view uncut (the env cuts it
    before it paints again): read many steps later, what the user perceived is what a user
    given each step's window cut at once perceived, to the bit."""
    from acord_bench.controllers.base import TaskInfo
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.scenarios.env import PaintingEnv
    from acord_bench.scenarios.perception import canvas_window

    spec = _spec("steps")
    lazy, cut = (SimulatedUser(spec.persona, spec.intent, STYLES) for _ in range(2))
    env = PaintingEnv("heart")
    try:
        obs, info = env.reset(seed=0)
        controller = TracerController(press=0.006, pitch=0.0)
        controller.reset(TaskInfo.from_env(env), 0, None)
        for u in (lazy, cut):
            u.reset(4, "none", float(env.control_dt))
        uncut = 0
        for i in range(80):
            t = i * float(env.control_dt)
            view = info.get("view")
            if view is not None and getattr(view, "cut", True) is False:
                uncut += 1
                window = canvas_window(env.canvas, env.template, info["tip_xy"])
                at_once = {**info, "view": window}
            else:
                at_once = info
            assert _bits(lazy.see_and_act(t, info)) == _bits(cut.see_and_act(t, at_once))
            del view, at_once
            info.pop("view", None)  # as the rollout drops it: the user alone may hold it
            obs, _, terminated, truncated, info = env.step(controller.act(obs, None))
            if i % 30 == 29:
                assert _state(lazy) == _state(cut), f"step {i}"
            if terminated or truncated:
                break
    finally:
        env.close()
    assert _state(lazy) == _state(cut)
    assert uncut > 0  # the env's views were uncut where the user saw them


@pytest.mark.parametrize("kind", ["none", "menu"])
def test_a_hand_free_user_whose_percepts_are_forgone_keeps_no_step_and_no_view(
    kind: str, views: Any
) -> None:
    """``forgo_percepts`` (a sweep's scored episode): a hand-free user shows what a user who
    keeps their steps shows, holds none of the env's step views (the env cut one a glance
    for no reader), and reading their percepts after all is an error, not a guess."""
    from acord_bench.errors import AcordBenchError

    spec = _spec("steps")
    kept_user, forgone = (SimulatedUser(spec.persona, spec.intent, STYLES) for _ in range(2))
    forgone.forgo_percepts()
    for u in (kept_user, forgone):
        u.reset(5, kind, 0.05)
    for t, info in views:
        assert _bits(forgone.see_and_act(t, info)) == _bits(kept_user.see_and_act(t, info))
        assert (forgone.effort, forgone.last_input) == (kept_user.effort, kept_user.last_input)
    assert forgone._state is not None and not forgone._state.waiting
    assert kept_user._state is not None and kept_user._state.waiting  # kept, with views
    assert any(
        look is not None and look.window is not None for *_, look in kept_user._state.waiting
    )
    for read in (forgone.diagnostics, forgone.slopes, lambda: forgone.last_measure):
        with pytest.raises(AcordBenchError, match="percepts were forgone"):
            read()
    kept_user.diagnostics()  # the kept steps run when read


@pytest.mark.parametrize("name", ["compensating", "noisy-sweep", "laggy-return"])
@pytest.mark.parametrize("kind", KINDS)
def test_a_user_reset_after_an_episode_gives_a_new_users_bits(
    name: str, kind: str, views: Any
) -> None:
    """A reset refills the eye, its trail and the step's arrays in place (a grown history
    kept): a user who ran an episode before, with another input kind and seed, then reset,
    gives a new user's bits step by step, in what they show and in a menu's pick."""
    from acord_bench.scenarios.styles import Style

    spec = _spec(name)
    used = SimulatedUser(spec.persona, spec.intent, STYLES)
    used.reset(9, "sliders" if kind == "joystick" else "joystick", 0.05)
    # long enough for the histories to grow; the views backwards and tilted further, so that
    # what this episode left (the trail, the held width and tilt) differs from the next's
    for i, (_, info) in enumerate(reversed(views)):
        used.see_and_act(0.05 * i, {**info, "pitch": float(info["pitch"]) + 0.2})
    fresh = SimulatedUser(spec.persona, spec.intent, STYLES)
    for u in (fresh, used):
        u.reset(3, kind, 0.05)
    assert _inside(used) == _inside(fresh)  # what the reset left, as a new user's
    if kind == "menu":
        options = [Style("a", 0.004, 0.0), Style("b", 0.006, 0.2), Style("c", 0.008, 0.1)]
        assert fresh.choose(options) == used.choose(options)
    for i, (t, info) in enumerate(views):
        assert _bits(fresh.see_and_act(t, info)) == _bits(used.see_and_act(t, info)), f"step {i}"
        if i % 13 == 12:
            assert _state(fresh) == _state(used), f"step {i}"
    assert _state(fresh) == _state(used)


def _inside(user: SimulatedUser) -> Any:
    """What a reset leaves in ``user``'s eye, its trail and its compiled step's arrays (the
    draws' rows aside: each is drawn before it is read), as bits."""
    from acord_bench.scenarios import user_kernels

    eye = user._eye
    seen = {k: v for k, v in vars(eye).items() if k not in ("trail", "persona", "belief")}
    trail = {k: v for k, v in vars(eye.trail).items() if k not in ("_kernels",)}
    state = user._state
    arrays = None
    if state is not None:
        used = [state.hist[k, : state.counts[k]] for k in range(len(state.counts))]
        arrays = [state.flat[: user_kernels.D_DRAWS], state.counts, *used, state.draws.next]
        arrays += [state.lazy, state.waiting, state._next_glance]
    return _bits([seen, trail, arrays, user._extra])


def test_a_steps_intents_request_is_made_once_a_want_and_cannot_be_written(views: Any) -> None:
    """The request array a steps intent's user returns while one want holds is one array,
    read-only (the steps that want it share it): writing it raises, its values hold."""
    if user_state.compiled_step() is None:
        pytest.skip("the one-call step is the compiled one's (numba); the plain one's is new")
    spec = _spec("steps")
    assert isinstance(spec.intent, StepsIntent)
    user = SimulatedUser(spec.persona, spec.intent, STYLES)
    user.reset(0, "sliders", 0.05)
    (t0, i0), (t1, i1) = views[1], views[2]
    first, _ = user.see_and_act(t0, i0)
    again, _ = user.see_and_act(t1, i1)
    assert again is first and not first.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        first[0] = 1.0
    assert _bits(first) == _bits(user.intended(t1, float(i1["progress"])))
