"""Fixtures shared across the test tree."""

from __future__ import annotations

from typing import Any

import pytest


@pytest.fixture()
def tiny_sac() -> dict[str, Any]:
    """SAC settings of a smoke training (a few hundred steps, 16-unit nets)."""
    return {
        "learning_starts": 100,
        "batch_size": 32,
        "buffer_size": 2_000,
        "policy_kwargs": {"net_arch": [16, 16]},
    }


@pytest.fixture()
def tiny_eval() -> dict[str, Any]:
    """The behaviour evaluation of a smoke training: no periodic evaluation, 2 levels."""
    return {"eval_freq": 0, "levels": 2, "rollout_steps": 20, "warmup_steps": 5}


@pytest.fixture()
def one_torch_thread() -> None:
    """Small nets train fastest on one thread (and two would fight the other test workers)."""
    import torch

    torch.set_num_threads(1)
