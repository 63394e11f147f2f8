"""The dynamic arm's coupling, measured (``acord-bench dynamics-report``, ``results/dynamics.md``).

Every episode runs twice, once per arm, on the same scenario, user and seed: under ``paper``
and ``paper-dynamic`` (the paper's fixed painting policy) by default. Per control step it
reads where the commands put the tip (``info["commanded_xy"]``) and where the tip is, and
derives:

* ``tracking_mm``: the distance between the two (on the kinematic arm, the IK's residual);
* ``lag_mm``: its component behind the commanded motion (positive: the tip trails);
* ``inside_mm``: its component across the motion, toward the side the path turns to
  (positive: the tip cuts inside the curve);
* ``curvature``: how fast the commanded path turns (1/m, turn angle over arc length across
  five steps), and ``pitch_rate`` (deg/s, the tip's measured tilt rate).

Then: the tracer at fixed styles (error against press, pitch and curvature), every
controller with every built-in user (error against pitch-change rate; coverage and
consistency on both arms, paired), and the shipped learned policies' transfer (ACORD's maps,
step response and completion, the library's style hold, kinematic against dynamic).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from acord_bench.rollout_trace import painting_fields

KINEMATIC, DYNAMIC = "paper", "paper-dynamic"
CONTROLLERS = ("library", "shared_autonomy", "acord", "tracer")
SHAPES = ("heart", "house")
TRACER_PRESSES_MM = (1.0, 2.0, 4.0, 6.0, 8.0, 10.0)
TRACER_PITCHES_DEG = (0.0, 30.0)
_WINDOW = 2  # steps either side for the path's turn
_MOVING = 0.01  # m/s: slower than this the commanded path has no heading


def step_fields(info: Mapping[str, Any]) -> dict[str, Any]:
    """The painting trace plus where the commands put the tip."""
    cmd = info["commanded_xy"]
    return {**painting_fields(info), "cmd_x": float(cmd[0]), "cmd_y": float(cmd[1])}


def per_step(trace: Mapping[str, np.ndarray], dt: float) -> dict[str, np.ndarray]:
    """Tracking error and its parts, curvature and tilt rate at every step (see the module
    notes); ``moving`` marks the steps where the commanded path has a heading."""
    tip = np.stack([trace["tip_x"], trace["tip_y"]], axis=1)
    cmd = np.stack([trace["cmd_x"], trace["cmd_y"]], axis=1)
    err = tip - cmd
    vel = np.gradient(cmd, dt, axis=0) if len(cmd) > 1 else np.zeros_like(cmd)
    speed = np.linalg.norm(vel, axis=1)
    moving = speed > _MOVING
    # libm's atan2, cos and sin (math), not numpy's: on a CPU with AVX2 or AVX-512 those are
    # numpy's own SIMD code, and the page's figures would move in their last bits by machine
    heading_list = [math.atan2(vy, vx) for vx, vy in vel.tolist()]
    heading = np.array(heading_list)
    unit = np.array([[math.cos(h), math.sin(h)] for h in heading_list]).reshape(-1, 2)
    n = len(cmd)
    lo = np.clip(np.arange(n) - _WINDOW, 0, n - 1)
    hi = np.clip(np.arange(n) + _WINDOW, 0, n - 1)
    # the change of heading wrapped to (-pi, pi], as the angle of exp(i d)
    turn = np.array(
        [math.atan2(math.sin(d), math.cos(d)) for d in (heading[hi] - heading[lo]).tolist()]
    )
    arc = np.array([speed[a : b + 1].sum() * dt for a, b in zip(lo, hi, strict=True)])
    curvature = np.where(moving & (arc > 1e-6), np.abs(turn) / np.maximum(arc, 1e-6), 0.0)
    lateral = unit[:, 0] * err[:, 1] - unit[:, 1] * err[:, 0]  # + to the left of the motion
    pitch = np.asarray(trace["pitch"], dtype=float)
    rate = np.abs(np.gradient(pitch, dt)) if len(pitch) > 1 else np.zeros_like(pitch)
    return {
        "tracking_mm": 1000.0 * np.linalg.norm(err, axis=1),
        "lag_mm": np.where(moving, -1000.0 * np.einsum("ij,ij->i", err, unit), 0.0),
        "inside_mm": np.where(moving, 1000.0 * lateral * np.sign(turn), 0.0),
        "curvature": curvature,
        "pitch_rate": np.degrees(rate),
        "press_mm": 1000.0 * np.asarray(trace["press"], dtype=float),
        "moving": moving,
        "in_contact": np.asarray(trace["in_contact"], dtype=bool),
    }


def episode(
    controller: str,
    scenario: str,
    user: str,
    seed: int,
    protocol: Any,
    controller_kwargs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One scored episode with its per-step coupling measures."""
    from acord_bench.rollout import run_episode

    record = run_episode(
        controller,
        scenario,
        user,
        seed,
        protocol=protocol,
        controller_kwargs=controller_kwargs,
        fields=step_fields,
    )
    steps = per_step(record.trace, 0.05)
    touching = steps["in_contact"] & steps["moving"]
    track = steps["tracking_mm"][touching] if touching.any() else steps["tracking_mm"]
    return {
        "controller": controller,
        "scenario": scenario,
        "user": user,
        "seed": seed,
        "protocol": getattr(protocol, "name", protocol),
        "scores": dict(record.scores),
        "steps": steps,
        "paint": record.paint,
        "template": record.template,
        "tracking_mm": float(track.mean()),
        "tracking_p95_mm": float(np.percentile(track, 95)),
        "lag_mm": float(steps["lag_mm"][touching].mean()) if touching.any() else 0.0,
    }


def _progress(items: Sequence[Any], what: str, show: bool) -> Any:
    if not show:
        return items
    from tqdm import tqdm

    return tqdm(items, desc=what, unit="episode")


def tracer_styles(
    seeds: Sequence[int], protocols: Sequence[str], show: bool = True
) -> list[dict[str, Any]]:
    """The tracer at every fixed press x pitch, on both paper shapes, on both arms."""
    jobs = [
        (press, pitch, shape, seed, proto)
        for press in TRACER_PRESSES_MM
        for pitch in TRACER_PITCHES_DEG
        for shape in SHAPES
        for seed in seeds
        for proto in protocols
    ]
    out = []
    for press, pitch, shape, seed, proto in _progress(jobs, "tracer styles", show):
        row = episode(
            "tracer",
            shape,
            "steady",
            seed,
            proto,
            {"press": press / 1000.0, "pitch": math.radians(pitch)},
        )
        row.update(press_mm=press, pitch_deg=pitch)
        out.append(row)
    return out


def controllers_with_users(
    users: Sequence[str], seeds: Sequence[int], protocols: Sequence[str], show: bool = True
) -> list[dict[str, Any]]:
    """Every controller with every user on both paper shapes, on both arms."""
    jobs = [
        (c, shape, user, seed, proto)
        for c in CONTROLLERS
        for shape in SHAPES
        for user in users
        for seed in seeds
        for proto in protocols
    ]
    return [
        episode(c, shape, user, seed, proto)
        for c, shape, user, seed, proto in _progress(jobs, "controllers x users", show)
    ]


def pitch_step(
    presses_mm: Sequence[float] = (2.0, 8.0),
    tilt_rad: float = 0.4,
    rate_rad_s: float = 4.0,
    steps: int = 40,
) -> dict[str, Any]:
    """The tip's departure from the kinematic arm's (mm, per 50 ms step) when the brush,
    pressed in and still, tilts by ``tilt_rad`` about its tip as fast as the joints allow,
    starting at step 10; the same with a constant pitch, for reference."""
    from acord_bench.scenarios.world import PaintingWorld

    dt = 0.05
    moving = int(round(tilt_rad / rate_rad_s / dt))

    def tips(arm: str, press: float, step: bool) -> np.ndarray:
        with PaintingWorld(arm=arm) as world:
            world.reset(world.paper_center, -press / 1000.0, 0.0)
            out = []
            for i in range(steps):
                rate = rate_rad_s if step and 10 <= i < 10 + moving else 0.0
                world.apply((0.0, 0.0, 0.0, rate), dt)
                out.append(world.tip_state().position[:2].copy())
        return np.array(out)

    series = {}
    for press in presses_mm:
        for step in (True, False):
            gap = tips("dynamic", press, step) - tips("kinematic", press, step)
            label = f"{press:g} mm, {'tilt step' if step else 'constant pitch'}"
            series[label] = (1000.0 * np.linalg.norm(gap, axis=1)).tolist()
    return {"dt": dt, "start_step": 10, "tilt_rad": tilt_rad, "series": series}


#: the dynamic arm's constants the sensitivity table halves and doubles
SENSITIVITY = ("joint_bandwidth_hz", "tuft_stiffness", "friction_coefficient")


def sensitivity(
    seeds: Sequence[int], presses_mm: Sequence[float] = (2.0, 8.0), show: bool = True
) -> list[dict[str, Any]]:
    """The tracer at a light and a heavy press on the dynamic arm with each constant of
    :data:`SENSITIVITY` halved and doubled (the others as shipped)."""
    import dataclasses

    from acord_bench.protocol import load_protocol

    base = load_protocol(DYNAMIC)
    variants = [("as shipped", 1.0, base)]
    for name in SENSITIVITY:
        for factor in (0.5, 2.0):
            constants = {**base.dynamics, name: base.dynamics[name] * factor}
            variants.append((name, factor, dataclasses.replace(base, dynamics=constants)))
    jobs = [
        (v, press, shape, seed)
        for v in variants
        for press in presses_mm
        for shape in SHAPES
        for seed in seeds
    ]
    out = []
    for (name, factor, proto), press, shape, seed in _progress(jobs, "sensitivity", show):
        row = episode(
            "tracer", shape, "steady", seed, proto, {"press": press / 1000.0, "pitch": 0.0}
        )
        out.append(
            {
                "constant": name,
                "factor": factor,
                "press_mm": press,
                "scenario": shape,
                "seed": seed,
                "tracking_mm": row["tracking_mm"],
                "lag_mm": row["lag_mm"],
                "coverage": row["scores"]["coverage"],
                "consistency": row["scores"]["consistency"],
            }
        )
    return out


def binned(
    rows: Sequence[dict[str, Any]],
    x_key: str,
    y_key: str,
    edges: Sequence[float],
    keep: Callable[[dict[str, np.ndarray]], np.ndarray] | None = None,
) -> list[dict[str, float]]:
    """Mean (and 95 % CI half-width, over steps) of per-step ``y_key`` in bins of ``x_key``."""
    xs, ys = [], []
    for row in rows:
        steps = row["steps"]
        mask = steps["moving"] & steps["in_contact"]
        if keep is not None:
            mask = mask & keep(steps)
        xs.append(steps[x_key][mask])
        ys.append(steps[y_key][mask])
    x, y = np.concatenate(xs), np.concatenate(ys)
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        sel = (x >= a) & (x < b)
        n = int(sel.sum())
        if n < 5:
            continue
        values = y[sel]
        out.append(
            {
                "low": float(a),
                "high": float(b),
                "x": float(np.median(x[sel])),
                "mean": float(values.mean()),
                "ci95": float(1.96 * values.std(ddof=1) / math.sqrt(n)),
                "n": n,
            }
        )
    return out


def paired(
    rows: Sequence[dict[str, Any]], metric: str, kinematic: str, dynamic: str
) -> dict[str, dict[str, float]]:
    """Per controller: the metric's mean on each arm and the paired difference (dynamic -
    kinematic) with its 95 % CI and BF10, paired by scenario x user x seed."""
    from acord_bench.stats import paired_comparison

    def value(row: dict[str, Any]) -> float:
        return float(row[metric] if metric in row else row["scores"][metric])

    out = {}
    for c in CONTROLLERS:
        arm = {
            (r["scenario"], r["user"], r["seed"]): value(r)
            for r in rows
            if r["controller"] == c and r["protocol"] == kinematic
        }
        dyn = {
            (r["scenario"], r["user"], r["seed"]): value(r)
            for r in rows
            if r["controller"] == c and r["protocol"] == dynamic
        }
        keys = sorted(set(arm) & set(dyn))
        if not keys:
            continue
        diff = paired_comparison(dynamic, kinematic, metric, [dyn[k] - arm[k] for k in keys])
        out[c] = {
            "kinematic": float(np.mean([arm[k] for k in keys])),
            "dynamic": float(np.mean([dyn[k] for k in keys])),
            "difference": diff.mean_difference,
            "ci_low": diff.ci_low,
            "ci_high": diff.ci_high,
            "bf10": diff.bf10,
            "n": len(keys),
        }
    return out


def transfer(
    protocols: Sequence[tuple[str, str]],
    levels: int = 6,
    episodes: int = 3,
    library_episodes: int = 2,
) -> list[dict[str, Any]]:
    """The shipped learned policies, measured on the kinematic arm and on the dynamic arm
    (pairs of protocols): ACORD's completion, maps and step response, the library's hold."""
    from acord_bench.controllers.acord import AcordController
    from acord_bench.evaluation.learned import (
        acord_completion,
        acord_maps,
        library_scores,
        step_response,
    )

    out = []
    for pair in protocols:
        for proto in pair:
            acord = AcordController()
            maps = acord_maps(acord, levels=levels, others=(0.0, 0.5, 1.0), protocol=proto)
            out.append(
                {
                    "protocol": proto,
                    "arm": "dynamic" if proto == pair[1] else "kinematic",
                    "completion": acord_completion(acord, episodes, protocol=proto),
                    "maps": {
                        shape: {
                            f["feature"]: {
                                "rho": f["rho_other_0.5"],
                                "worst_rho": min(f["rho_all_others"]),
                                "range_share": f["range_share_other_0.5"],
                            }
                            for f in m["features"]
                        }
                        for shape, m in maps["shapes"].items()
                    },
                    "step_response": step_response(acord, protocol=proto),
                    "library": library_scores(library_episodes, protocol=proto),
                }
            )
    return out
