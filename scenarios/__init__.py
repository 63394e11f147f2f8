"""The painting world: the Gen3 arm, brush and paint, shapes, simulated users, the env.

Importing this package registers ``acord_bench/Painting-v0`` with gymnasium (a name in its
registry, nothing more: PyBullet starts only when an environment is made).
"""

from __future__ import annotations


def _register() -> None:
    import gymnasium as gym

    if "acord_bench/Painting-v0" not in gym.registry:
        gym.register(id="acord_bench/Painting-v0",
                     entry_point="acord_bench.scenarios.env:PaintingEnv")


_register()
