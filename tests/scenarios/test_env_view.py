"""The env's ``info["view"]`` is cut where it is read (scenarios/env_view.py): a user, a test
or a recorder that keeps one sees its own step's canvas, whatever the env did since."""

from __future__ import annotations

import copy
import pickle
import weakref

import numpy as np
import pytest

from acord_bench.scenarios.env import PaintingEnv
from acord_bench.scenarios.env_view import StepView, settle
from acord_bench.scenarios.perception import CanvasWindow, canvas_window


def _pressing(k: int) -> np.ndarray:
    """The open protocol's action at step ``k``: along +y, pressed in, the pitch swinging."""
    return np.array([0.2, 0.6, -0.8 if k < 12 else 0.4, 0.5 * np.sin(k / 3.0)])


@pytest.fixture
def env():
    made = PaintingEnv("heart", start_jitter=0.0)
    yield made
    made.close()


def test_a_kept_view_shows_its_own_steps_canvas_after_later_steps_and_a_reset(
    env: PaintingEnv,
) -> None:
    env.reset(seed=3)
    kept: list[tuple[StepView, CanvasWindow]] = []
    for k in range(20):
        info = env.step(_pressing(k))[-1]
        view = info["view"]
        assert isinstance(view, StepView) and not view.cut  # nothing read it yet
        tip = info["tip_xy"]
        # what the step's window was, cut at once (copies of the canvas as it stands now)
        kept.append((view, canvas_window(env.canvas, env.template, (tip[0], tip[1]))))
    env.reset(seed=4)  # clears the canvas
    env.step(_pressing(0))
    assert env.canvas.paint.sum() < kept[-1][1].paint.sum()
    for view, at_once in kept:
        assert view.cut  # held at the next step: cut then
        assert view == at_once and (view.x_max, view.y_max) == (at_once.x_max, at_once.y_max)
        assert view.resolution == at_once.resolution
        assert view.paint.dtype == np.bool_ and view.paint.flags.c_contiguous
        assert not np.shares_memory(view.paint, env.canvas.paint)
    assert any(view.paint.any() for view, _ in kept)  # the brush painted in them


def test_a_view_read_at_once_is_the_window_then(env: PaintingEnv) -> None:
    env.reset(seed=1)
    for k in range(8):
        info = env.step(_pressing(k))[-1]
        tip = info["tip_xy"]
        want = canvas_window(env.canvas, env.template, (tip[0], tip[1]))
        view = info["view"]
        assert view.paint.shape == want.paint.shape and view == want
        assert view.cut


def test_a_view_nobody_holds_is_dropped_uncut(env: PaintingEnv) -> None:
    env.reset(seed=0)
    info = env.step(_pressing(0))[-1]
    gone = weakref.ref(info["view"])
    del info
    env.step(_pressing(1))  # the env's own reference settled and dropped
    assert gone() is None


def test_settle_cuts_a_view_only_where_something_else_holds_it(env: PaintingEnv) -> None:
    env.reset(seed=0)
    env.step(_pressing(0))
    lone = StepView(env.canvas, env.template, 0.55, 0.0)
    settle(lone)
    assert not lone.cut
    held = StepView(env.canvas, env.template, 0.55, 0.0)
    holder = [held]
    settle(held)
    assert held.cut and holder[0] is held
    assert held == canvas_window(env.canvas, env.template, (0.55, 0.0))


def test_a_copy_or_pickle_of_a_view_is_a_plain_window(env: PaintingEnv) -> None:
    env.reset(seed=0)
    view = env.step(_pressing(0))[-1]["view"]
    for made in (copy.copy(view), copy.deepcopy(view), pickle.loads(pickle.dumps(view))):
        assert type(made) is CanvasWindow and made == view
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        view.nothing  # noqa: B018


def test_the_reset_view_and_a_paint_free_env() -> None:
    with PaintingEnv("house", start_jitter=0.0) as painting:
        _, info = painting.reset(seed=0)
        view = info["view"]
        centre = (float(info["tip_xy"][0]), float(info["tip_xy"][1]))
        assert view == canvas_window(painting.canvas, painting.template, centre)
        assert view.template is not None and view.template.any()  # the red line is there
    with PaintingEnv("house", paint=False) as bare:
        _, info = bare.reset(seed=0)
        assert info["view"] is None
        assert bare.step(_pressing(0))[-1]["view"] is None
