"""ACORD's controller: two sliders, k1 (press) and k2 (pitch), moved while the robot paints.

The shipped policy (``policies/trained/acord``) was trained so that "k up = more pressure,
more tilt" (monotone discriminators keep that direction). Each step it receives the scene's
observation, rescaled exactly as in training (the manifest records the scale), with the
slider positions appended.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from acord_bench.controllers.base import Controller, InputKind, TaskInfo, UserInput
from acord_bench.errors import CheckpointError
from acord_bench.policies.serving import (
    ACORD_POLICY_NAME,
    load_painting_policy,
    policy_fingerprint,
    policy_observation_scale,
)

__all__ = ["AcordController"]


class AcordController(Controller):
    """ACORD with two sliders (k1 press, k2 pitch), each in [0, 1].

    :param policy: A policy stem, ``.pt`` or ``.json`` (default: the shipped ACORD policy).
    :raises CheckpointError: if the policy is missing, truncated or tampered with.
    """

    name = "acord"
    input_kind = InputKind.SLIDERS
    version = "1"

    def __init__(self, policy: str | Path | None = None) -> None:
        super().__init__()
        self.actor = load_painting_policy(policy, ACORD_POLICY_NAME)
        k_slice = self.actor.manifest.get("behavior", {}).get("k_slice")
        if k_slice is None or k_slice[1] - k_slice[0] != 2:
            raise CheckpointError("the ACORD controller needs a policy with two behaviour k's")
        self._base_dim = int(k_slice[0])
        self._scale = policy_observation_scale(self.actor, self._base_dim)
        self.k = np.full(2, 0.5, np.float32)

    @classmethod
    def fingerprint(cls, policy: str | Path | None = None, **_: object) -> str:
        """The sha256 of the policy's weights (the shipped one by default)."""
        return "sha256:" + policy_fingerprint(policy, ACORD_POLICY_NAME)

    def reset(self, task: TaskInfo, seed: int, choice: int | None = None) -> None:
        super().reset(task, seed, choice)
        self.k = np.full(2, 0.5, np.float32)

    def set_k(self, user_input: UserInput) -> np.ndarray:
        """Take slider positions; out-of-range values are clipped to [0, 1] with a warning."""
        if user_input is None:
            return self.k  # no new slider reading: hold the last one
        sliders = np.asarray(user_input, dtype=np.float32).reshape(-1)
        if sliders.shape != (2,) or not np.all(np.isfinite(sliders)):
            raise ValueError(f"ACORD needs two finite slider values, got {user_input!r}")
        if sliders.min() < 0.0 or sliders.max() > 1.0:
            warnings.warn(
                f"ACORD slider values {sliders.tolist()} are outside [0, 1]; clipped",
                UserWarning,
                stacklevel=3,
            )
            sliders = np.clip(sliders, 0.0, 1.0)
        self.k = sliders
        return self.k

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        k = self.set_k(user_input)
        base = np.asarray(obs, dtype=np.float32).reshape(-1)
        if base.shape != (self._base_dim,):
            raise ValueError(f"observation has {base.shape[0]} entries, the policy expects "
                             f"{self._base_dim}")
        action = self.actor.act(np.concatenate([base * self._scale, k]))
        return np.clip(action, -1.0, 1.0)

    def diagnostics(self) -> dict[str, float | list[float]]:
        return {"k": self.k.astype(float).tolist()}
