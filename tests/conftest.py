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


@pytest.fixture(scope="session")
def numpy_adds_a_dot_plainly() -> None:
    """Skip a test whose reference is numpy's ``dot`` (or ``linalg.norm``) of short vectors
    where numpy's BLAS does not add their products plainly: OpenBLAS picks its kernel by the
    CPU, and its SkylakeX kernel (Intel CPUs with AVX-512) adds with fused multiply-adds.
    The package's own float code adds plainly on every machine (the episode digests, which
    such a machine still checks, hold its bits); only the numpy reference moves there."""
    import numpy as np

    rng = np.random.default_rng(0)
    for x, y in zip(rng.normal(size=(2000, 2)), rng.normal(size=(2000, 2)), strict=True):
        if float(np.dot(x, y)) != float(x[0]) * float(y[0]) + float(x[1]) * float(y[1]):
            pytest.skip("numpy's BLAS adds a 2-vector dot with fused multiply-adds here")
