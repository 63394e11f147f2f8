"""A controller's running head and forward pass are lent from one episode's controller to the
next (issue 38: a sweep worker builds its controllers afresh every episode): a step is never
lent to two living controllers, a lent one starts as a new one would (its head reset, its
network input zeroed), so an episode acts the same to the bit on a lent step as on a new one;
a step whose actor moved to new weights, or made under the other kernels switch, is not lent.
"""

from __future__ import annotations

import copy
import gc
from typing import TYPE_CHECKING

import numpy as np
import pytest
import torch

from acord_bench.controllers.acord import AcordController
from acord_bench.controllers.library import StyleLibraryController
from acord_bench.kernel_loader import NUMPY_KERNELS_ENV, numpy_kernels_asked
from acord_bench.policies import serving
from acord_bench.policies.serving import (
    ACORD_POLICY_NAME,
    PolicyStep,
    lend_step,
    load_painting_policy,
    painting_head,
)
from acord_bench.rollout import run_episode

if TYPE_CHECKING:
    from acord_bench.policies.serving import DeterministicActor, PolicyHead


class _Owner:
    """Anything a step can be lent to (a weak reference is kept to it)."""


def _acord_parts() -> tuple[DeterministicActor, PolicyHead]:
    actor = load_painting_policy(None, ACORD_POLICY_NAME)
    return actor, painting_head(actor, 24)


def test_a_living_owner_never_shares_its_step() -> None:
    actor, head = _acord_parts()
    owners = [_Owner() for _ in range(serving._LENT_PER_KEY + 2)]  # more than are kept
    steps = [lend_step(owner, actor, head) for owner in owners]
    assert len({id(step) for step in steps}) == len(steps)
    assert len({step.run.x.ctypes.data for step in steps}) == len(steps)
    assert len({id(step.head) for step in steps}) == len(steps)


def test_a_gone_owner_s_step_is_lent_again_as_a_new_one() -> None:
    actor, head = _acord_parts()
    owner = _Owner()
    step = lend_step(owner, actor, head)
    # what an episode leaves in it: a touch, a held corner's memory, k in the input
    step.head.rules.touched = True
    step.head.rules.corners.steer(0.0, 0.0, 0.1, 0.2)  # a waypoint headed for
    step.run.x[:] = 0.75
    del owner
    gc.collect()
    again = lend_step(_Owner(), actor, head)
    assert again is step
    new = PolicyStep(head.start(), actor.run())
    assert again.run.x.tobytes() == new.run.x.tobytes() == bytes(4 * len(new.run.x))
    assert again.head.rules.touched is new.head.rules.touched is False
    assert again.head.rules.corners.state.tobytes() == new.head.rules.corners.state.tobytes()
    assert (again._plain is None) == (new._plain is None)
    assert (again._ruled is None) == (new._ruled is None)


def test_a_step_of_an_actor_moved_to_new_weights_is_not_lent() -> None:
    actor, head = _acord_parts()
    actor = copy.deepcopy(actor)  # the shipped one is shared by every test
    owner = _Owner()
    step = lend_step(owner, actor, head)
    del owner
    gc.collect()
    mu = actor.mu
    mu.weight = torch.nn.Parameter(mu.weight.detach().clone())  # as a .to() makes new ones
    again = lend_step(_Owner(), actor, head)
    assert again is not step
    assert actor.serves(again.run) and not actor.serves(step.run)


def test_a_step_made_under_the_other_kernels_switch_is_not_lent(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    actor, head = _acord_parts()
    owner = _Owner()
    step = lend_step(owner, actor, head)
    del owner
    gc.collect()
    if numpy_kernels_asked():  # the other switch: off, then on
        monkeypatch.delenv(NUMPY_KERNELS_ENV)
        assert lend_step(_Owner(), actor, head) is not step
    else:
        monkeypatch.setenv(NUMPY_KERNELS_ENV, "1")
        torch_step = lend_step(_Owner(), actor, head)
        assert torch_step is not step
        assert torch_step.run._compiled is None and torch_step._plain is torch_step._ruled is None


def _actions(controller: object, user: str, seed: int, protocol: str) -> bytes:
    record = run_episode(controller, "heart", user, seed, protocol=protocol)
    return np.asarray(record.trace["action"], dtype=np.float64).tobytes()


@pytest.mark.parametrize("protocol", ["paper", "open"])
@pytest.mark.parametrize("kind", [AcordController, StyleLibraryController])
def test_an_episode_on_a_lent_step_acts_as_on_a_new_one(
    kind: type[AcordController | StyleLibraryController], protocol: str
) -> None:
    serving._LENT.clear()  # every step new
    want = _actions(kind(), "steps", 3, protocol)
    # another episode (another seed; for ACORD another user too: a menu user picks the
    # library's policy by its style) leaves its state in the steps, then its controller is
    # gone and the next one is lent them
    before = kind()
    _actions(before, "noisy-sweep" if kind is AcordController else "steps", 4, protocol)
    lent = {id(step) for step in before._serving.values()}
    del before
    gc.collect()
    after = kind()
    got = _actions(after, "steps", 3, protocol)
    assert {id(step) for step in after._serving.values()} == lent
    assert got == want
