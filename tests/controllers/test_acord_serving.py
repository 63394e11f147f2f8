"""ACORD's step on its own buffers (issue 38): a slider reading written straight into the
network's input gives the array path's actions to the bit (the reading rounded to float32,
clipped with a warning, refused when not finite, held when absent), under both protocols;
``k`` and the diagnostics say the positions taken."""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from acord_bench.controllers.acord import AcordController
from acord_bench.controllers.base import TaskInfo
from acord_bench.scenarios.env import PaintingEnv

UserReading = np.ndarray | None


@pytest.fixture(scope="module")
def start() -> Iterator[tuple[TaskInfo, np.ndarray]]:
    env = PaintingEnv("heart", paint=False)
    try:
        obs, _ = env.reset(seed=0)
        yield TaskInfo.from_env(env), np.asarray(obs, dtype=np.float32)
    finally:
        env.close()


def _readings(rng: np.random.Generator, n: int) -> list[UserReading]:
    """Slider readings as users give them: float64 pairs in [0, 1] (and on its ends, and a
    hair past them that rounds back), out of range, float32, of another shape, none."""
    out: list[UserReading] = []
    for i in range(n):
        kind = i % 9
        if kind == 0:
            out.append(None)
        elif kind == 1:
            out.append(np.array([1.0 + 1e-9, -1e-12]))  # float32: 1.0 and -0.0, in range
        elif kind == 2:
            out.append(rng.uniform(-0.5, 1.5, 2))  # out of range: clipped
        elif kind == 3:
            out.append(rng.uniform(0.0, 1.0, 2).astype(np.float32))
        elif kind == 4:
            out.append(rng.uniform(0.0, 1.0, (1, 2)))
        elif kind == 5:
            out.append(np.array([0.0, 1.0]))
        else:
            out.append(rng.uniform(0.0, 1.0, 2))
    return out


class _ArrayAcord:
    """ACORD's step as the arrays took it (before issue 38): k the reading as float32,
    clipped; the network fed the head's scaled observation and k concatenated."""

    def __init__(self, controller: AcordController, controls_xy: bool) -> None:
        self.actor, self.base_dim, head = controller._actors[controls_xy]
        self.run = head.start()
        self.controls_xy = controls_xy
        self.k = np.full(2, 0.5, np.float32)

    def act(self, obs: np.ndarray, reading: UserReading) -> np.ndarray:
        if reading is not None:
            self.k = np.clip(np.asarray(reading, dtype=np.float32).reshape(-1), 0.0, 1.0)
        k = self.k
        action = self.run.act(obs, lambda x: self.actor.act(np.concatenate([x, k])))
        if not self.controls_xy:
            action[:2] = 0.0
        return action


@pytest.mark.parametrize("controls_xy", [False, True])
def test_acord_s_actions_are_the_array_path_s_to_the_bit(
    start: tuple[TaskInfo, np.ndarray], controls_xy: bool
) -> None:
    task, first = start
    task = dataclasses.replace(task, controls_xy=controls_xy)
    rng = np.random.default_rng(38)
    controller = AcordController()
    controller.reset(task, 0)
    reference = _ArrayAcord(controller, controls_xy)
    for reading in _readings(rng, 60):
        obs = (first + rng.normal(0.0, 0.004, first.shape)).astype(np.float32)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            got = controller.act(obs, reading)
        want = reference.act(obs, reading)
        assert got.dtype == np.float32 and got.tobytes() == want.tobytes()
        assert controller.k.tobytes() == reference.k.tobytes()
        assert controller.diagnostics() == {"k": reference.k.tolist()}


def test_a_reading_is_rounded_clipped_or_refused_as_before(
    start: tuple[TaskInfo, np.ndarray],
) -> None:
    task, obs = start
    controller = AcordController()
    controller.reset(task, 0)
    controller.act(obs, np.array([0.1, 0.7]))
    assert controller.k.dtype == np.float32
    assert controller.k.tolist() == np.array([0.1, 0.7], np.float32).tolist()
    with pytest.warns(UserWarning, match="outside"):
        controller.act(obs, np.array([1.2, 0.5]))
    assert controller.k.tolist() == [1.0, 0.5]
    # a hair past an end as float32 is past it; within half a float32 step of 1, it is 1
    for reading, k in (([0.5, 1.000001], [0.5, 1.0]), ([-1e-7, 0.5], [0.0, 0.5])):
        with pytest.warns(UserWarning, match="outside"):
            controller.act(obs, np.array(reading))
        assert controller.k.tolist() == k
    controller.act(obs, np.array([0.5, 1.0 + 2**-26]))
    assert controller.k.tolist() == [0.5, 1.0]
    for bad in (np.array([np.nan, 0.5]), np.array([0.5, np.inf]), np.array([0.1, 0.2, 0.3])):
        with pytest.raises(ValueError, match="two finite slider values"):
            controller.act(obs, bad)
    controller.act(obs, None)  # no reading: the last k is held
    assert controller.k.tolist() == [0.5, 1.0]
    controller.reset(task, 1)
    assert controller.k.tolist() == [0.5, 0.5]
    # set_k and an assigned k are what the next step feeds the network
    controller.k = np.array([0.25, 0.75], np.float32)
    held = controller.act(obs, None)
    assert controller.act(obs, np.array([0.25, 0.75])).tobytes() == held.tobytes()


@pytest.mark.parametrize("k_slice", ["x", [0, 2], [24], None, [24.0, 26.0]])
def test_acord_refuses_a_policy_whose_k_slice_is_not_its_last_two_inputs(
    tmp_path: Path, k_slice: object
) -> None:
    """The manifest's behavior.k_slice says where the sliders enter the network: anything
    but its last two inputs is refused by name (a string was an IndexError)."""
    import json
    import shutil

    from acord_bench.controllers.acord import AcordController
    from acord_bench.errors import CheckpointError
    from acord_bench.policies.serving import shipped_policy_path

    shipped = Path(shipped_policy_path("acord")).with_suffix(".json")
    for suffix in (".json", ".pt"):
        shutil.copy(shipped.with_suffix(suffix), tmp_path / f"acord{suffix}")
    manifest = json.loads((tmp_path / "acord.json").read_text(encoding="utf-8"))
    manifest["behavior"]["k_slice"] = k_slice
    (tmp_path / "acord.json").write_text(json.dumps(manifest), encoding="utf-8")
    with pytest.raises(CheckpointError, match="two behaviour k's"):
        AcordController._load(tmp_path / "acord.json", "acord")
