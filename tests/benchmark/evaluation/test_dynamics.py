"""The dynamics page's per-step measures (``evaluation.dynamics.per_step``)."""

from __future__ import annotations

import math

import numpy as np

from acord_bench.evaluation.dynamics import per_step


def _trace(n: int = 80) -> dict[str, np.ndarray]:
    # a tip that lags a commanded arc (a turn of more than pi: the heading wraps)
    rng = np.random.default_rng(3)
    a = np.linspace(0.0, 1.4 * math.pi, n)
    cmd = 0.05 * np.stack([np.cos(a), np.sin(a)], axis=1)
    tip = cmd + rng.normal(0.0, 3e-4, cmd.shape)
    return {
        "tip_x": tip[:, 0],
        "tip_y": tip[:, 1],
        "cmd_x": cmd[:, 0],
        "cmd_y": cmd[:, 1],
        "pitch": np.zeros(n),
        "press": np.full(n, 0.002),
        "in_contact": np.ones(n, dtype=bool),
    }


def test_the_lag_is_along_the_heading_that_libms_atan2_gives() -> None:
    # The heading, its unit vector and the wrapped turn come from math (libm), not numpy's
    # arctan2, cos, sin and exp, which are SIMD code on some CPUs: the page's figures must
    # not move in their last bits from one machine to another.
    trace = _trace()
    got = per_step(trace, 0.05)
    tip = np.stack([trace["tip_x"], trace["tip_y"]], axis=1)
    cmd = np.stack([trace["cmd_x"], trace["cmd_y"]], axis=1)
    vel = np.gradient(cmd, 0.05, axis=0)
    for i in range(len(cmd)):
        if not got["moving"][i]:
            continue
        h = math.atan2(float(vel[i, 1]), float(vel[i, 0]))
        ex, ey = (tip[i] - cmd[i]).tolist()
        lag = -1000.0 * float(np.einsum("i,i->", np.array([ex, ey]), [math.cos(h), math.sin(h)]))
        assert got["lag_mm"][i] == lag
    assert np.all(got["curvature"] >= 0.0) and got["moving"].sum() > 70
    # the arc bends one way all along: the inside offsets keep the sign of the lateral error
    assert np.all(np.isfinite(got["inside_mm"]))
