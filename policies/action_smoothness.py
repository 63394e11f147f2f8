"""A smoothness term on the policy itself: CAPS's temporal term (Mysore et al., "Regularizing
Action Policies for Smooth Control with Reinforcement Learning", ICRA 2021).

Why beside the reward's action-rate penalty (``--smoothness``): that penalty reaches the policy
only through the critic, as one more noisy reward term that SAC's exploration swamps. Five
times the shipped weight halved the open ACORD's chatter, ten times stopped it learning
(``results/acord-open/notes.md``). CAPS adds ``weight * mean ||mu(s) - mu(s')||^2`` (``mu``:
the actor's deterministic action, ``s -> s'`` a stored transition) straight to the actor's
loss, so the gradient asks for a policy whose command changes little from one step to the
next without changing what the critic learns.

The term rides on SB3's own update through a step pre-hook on the actor's optimizer, run after
SB3's actor loss has been back-propagated: its gradient adds to the actor's before the step.

Measured on the open ACORD (``results/acord-open/notes.md``, session 10; the shipped recipe
plus the term, seed 0, 120k steps): on x-y alone W = 1 and 5 left the chatter at 0.99 and 1.02
flips/s (the shipped policy's 0.99) and both failed the ship gate on their maps; on all four
axes the maps ran backwards by 40k steps. No shipped policy uses it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from stable_baselines3 import SAC

from acord_bench.policies.acord_wrapper import AcordReplayBuffer


class TemporalSmoothness:
    """CAPS's temporal term on ``model``'s actor, on the batch SB3 just sampled.

    :param weight: ``lambda_T``; the term is ``weight`` times the batch mean of the squared
        change (summed over action entries) of the deterministic action from ``s`` to ``s'``.
    :param held_entries: The last ``held_entries`` observation entries are a command the
        policy must follow (ACORD's k): ``s'`` keeps ``s``'s, so a change of k between the two
        (a resample) is never smoothed away.
    :param axes: The action entries the change is summed over (``None``: all). Why: on all
        four axes of the open ACORD (weight 1) the pitch map went flat (its range under 1.5
        deg from 40k steps on), likely because every move to a new pitch is a change of the
        pitch rate command; the across-path chatter is in x-y.
    """

    def __init__(
        self, weight: float, held_entries: int = 0, axes: Sequence[int] | None = None
    ) -> None:
        if not weight > 0:
            raise ValueError(f"the temporal smoothness weight must be > 0, got {weight}")
        self.weight, self.held_entries = float(weight), int(held_entries)
        self.axes = None if axes is None else list(axes)
        self.last_value = 0.0
        self._model: SAC | None = None
        self._handle: Any = None

    def attach(self, model: SAC) -> None:
        """Act on ``model`` from its next update on (again after a checkpoint is loaded: a new
        model has a new optimizer)."""
        buffer = model.replay_buffer
        if not isinstance(buffer, AcordReplayBuffer):
            raise TypeError(
                "TemporalSmoothness needs an AcordReplayBuffer (it keeps the batch "
                f"it last sampled), not {type(buffer).__name__}"
            )
        if not hasattr(buffer, "last_samples"):  # unpickled from before the term existed
            buffer.last_samples = None
        if self._handle is not None:
            self._handle.remove()
        self._model = model
        self._handle = model.actor.optimizer.register_step_pre_hook(self._add_gradient)

    def loss(self, observations: torch.Tensor, next_observations: torch.Tensor) -> torch.Tensor:
        assert self._model is not None, "attach() first"
        nxt = next_observations.clone()
        if self.held_entries:
            nxt[:, -self.held_entries :] = observations[:, -self.held_entries :]
        actor = self._model.actor
        change = actor(observations, deterministic=True) - actor(nxt, deterministic=True)
        if self.axes is not None:
            change = change[:, self.axes]
        return self.weight * change.pow(2).sum(dim=1).mean()

    def _add_gradient(self, optimizer: torch.optim.Optimizer, args: Any, kwargs: Any) -> None:
        assert self._model is not None
        buffer = self._model.replay_buffer
        assert isinstance(buffer, AcordReplayBuffer)
        batch = buffer.last_samples
        if batch is None:
            return
        with torch.enable_grad():
            loss = self.loss(batch.observations, batch.next_observations)
            loss.backward()
        self.last_value = float(loss.detach())
