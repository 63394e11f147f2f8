"""Why the paper-protocol style library learnt slowly: SAC on a bare copy of the hold task.

The paper library's task is to hold one (press, pitch) set-point while the env moves x-y. Its
dynamics are two exact integrators (1 mm and 1.43 deg per step at full action) and its reward
is Eq. 2's match term, ``-log(e + 0.05)`` with ``e`` the mean normalised style error. This
script trains the same SAC (settings of ``PAINTING_SAC_KWARGS``) on that task with nothing
else, in four variants of the workspace limit (press past 12 mm or |pitch| past 0.8 rad):

* ``none``: no limit;
* ``terminate``: the limit ends the episode with -100 (what the scene does);
* ``terminate-10``: the same with -10;
* ``guard``: the tip is held at the limit, the step's reward is -5 and the episode goes on
  (as ``acord-bench train ... --workspace-guard`` does, which subtracts 5 from the step's
  reward instead).

and prints, every 2,500 steps, the deterministic policy's mean errors after the first second
and its share of steps within 0.5 mm and 2 deg (heavy-tilted: 8 mm, 30 deg), over 4 episodes.

    python docs/experiments/hold_task.py guard          # about 2.5 CPU minutes a variant

Results are in ``results/acord/notes.md``.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC

TARGET = np.array([0.008, math.radians(30.0)])  # heavy-tilted
AXES = np.array([0.010, math.radians(40.0)])  # style axis ranges (normalisation)
PER_STEP = np.array([0.001, 0.5 * 0.05])  # full action: 20 mm/s and 0.5 rad/s for 50 ms
LIMITS = np.array([0.012, 0.8])  # press limit (m), |pitch| limit (rad)
EPISODE = 190  # steps, a typical generated shape under the paper protocol


class HoldTask(gym.Env):
    observation_space = gym.spaces.Box(-10.0, 10.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def __init__(self, limit: str) -> None:
        self.limit = limit

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        # The training env's RandomStart: press -3..8 mm, pitch 0..40 deg.
        self.state = np.array([self.np_random.uniform(-0.003, 0.008),
                               self.np_random.uniform(0.0, 0.7)])
        self.t = 0
        return self._obs(), {}

    def _obs(self) -> np.ndarray:
        return np.array([self.state[0] * 100.0, self.state[1]], np.float32)

    def step(self, action: np.ndarray):
        self.state = self.state + PER_STEP * np.clip(action, -1.0, 1.0)
        self.t += 1
        error = float(np.mean(np.abs(self.state - TARGET) / AXES))
        reward = -math.log(error + 0.05) if self.state[0] > 0.00025 else -5.0
        past = self.state[0] > LIMITS[0] or abs(self.state[1]) > LIMITS[1]
        terminated = False
        if past and self.limit == "guard":
            self.state = np.array([min(self.state[0], LIMITS[0]),
                                   float(np.clip(self.state[1], -LIMITS[1], LIMITS[1]))])
            reward = -5.0
        elif past and self.limit.startswith("terminate"):
            reward, terminated = (-10.0 if self.limit == "terminate-10" else -100.0), True
        return self._obs(), reward, terminated, self.t >= EPISODE, {}


def held(model: SAC, env: HoldTask) -> str:
    errors = []
    for episode in range(4):
        obs, _ = env.reset(seed=100 + episode)
        for t in range(150):
            obs, _, terminated, _, _ = env.step(model.predict(obs, deterministic=True)[0])
            if terminated:
                break
            if t >= 20:
                errors.append(np.abs(env.state - TARGET))
    if not errors:
        return "every episode failed in its first second"
    e = np.array(errors)
    within = np.mean((e[:, 0] <= 0.0005) & (e[:, 1] <= math.radians(2.0)))
    return (f"press {1000 * e[:, 0].mean():.2f} mm, pitch {math.degrees(e[:, 1].mean()):.2f} "
            f"deg, within 0.5 mm / 2 deg {100 * within:.0f} %")


def main(limit: str) -> None:
    torch.set_num_threads(1)
    env = HoldTask(limit)
    model = SAC("MlpPolicy", env, seed=0, device="cpu", learning_rate=3e-4, batch_size=256,
                gamma=0.99, tau=0.02, learning_starts=2000, ent_coef="auto_0.05",
                policy_kwargs={"net_arch": [128, 128]})
    for k in range(1, 5):
        model.learn(2500, reset_num_timesteps=False)
        print(f"{limit}: {2500 * k} steps: {held(model, HoldTask(limit))}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "guard")
