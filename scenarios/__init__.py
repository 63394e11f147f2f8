"""The painting world: the Gen3 arm, brush and paint, shapes, styles, input kinds, simulated
users, the env.

Importing this package registers ``acord_bench/Painting-v2`` with gymnasium (a name in its
registry, nothing more: PyBullet starts only when an environment is made), and
``acord_bench/Painting-v1`` and ``-v0``, the same env with the waypoint pass rules it had
before (``pass_rule="bisector"``, ``"next-segment"``), so results made with them can be
re-made.
"""

from __future__ import annotations

#: The gymnasium id of :class:`acord_bench.scenarios.env.PaintingEnv`.
ENV_ID = "acord_bench/Painting-v2"
#: The version before the capped bisector pass rule (the plain bisector).
ENV_ID_V1 = "acord_bench/Painting-v1"
#: The version before the bisector pass rule.
ENV_ID_V0 = "acord_bench/Painting-v0"


def _register() -> None:
    import gymnasium as gym

    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="acord_bench.scenarios.env:PaintingEnv")
    if ENV_ID_V1 not in gym.registry:
        gym.register(
            id=ENV_ID_V1,
            entry_point="acord_bench.scenarios.env:PaintingEnv",
            kwargs={"pass_rule": "bisector"},
        )
    if ENV_ID_V0 not in gym.registry:
        gym.register(
            id=ENV_ID_V0,
            entry_point="acord_bench.scenarios.env:PaintingEnv",
            kwargs={"pass_rule": "next-segment"},
        )


_register()
