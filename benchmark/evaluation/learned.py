"""Evaluation of the shipped learned controllers on shapes they never saw (heart, house).

Writes ``results/acord.md``, ``results/acord/figures.json`` and the plots in
``results/acord/``::

    acord-bench learned-report --out results

What it measures (see ``results/acord.md`` for the numbers):

* ACORD completion without failure while k follows random piecewise-constant schedules;
* per k, the k -> feature map over a sweep with the other k fixed: signed Spearman rho and the
  achieved range as a share of the style axis (press 0-10 mm, pitch 0-40 deg);
* the step response of each feature to a slider step (time to 90 % of the change);
* the learned map, press against k1 for several k2 (and pitch against k2 for several k1);
* each library policy's style error and completion;
* episodes through :func:`~acord_bench.rollout.run_episode` with simulated slider and menu
  users (coverage, consistency, intent error);
* training cost from the shipped manifests, and ACORD's steps/s against plain SAC on the
  painting env, measured in one run.

The measurements are here, but for the full episodes and the training cost
(:mod:`acord_bench.evaluation.learned_benchmark`); the plots and the markdown are in
:mod:`acord_bench.evaluation.learned_report`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.controllers.base import Controller
from acord_bench.scenarios.styles import load_styles
from acord_bench.stats import spearman_rho

__all__ = ["drive", "smoothness"]

SHAPES = ("heart", "house")
#: Style tolerance for the library: |press error| <= 1 mm and |pitch error| <= 5 deg.
PRESS_TOLERANCE_M = 0.001
PITCH_TOLERANCE_RAD = math.radians(5.0)
WARMUP_STEPS = 40  # 2 s: the brush settles onto the paper before a style is judged
#: The library's hold target: within 0.5 mm and 2 deg of its preset after the first second.
HOLD_PRESS_M = 0.0005
HOLD_PITCH_RAD = math.radians(2.0)
HOLD_AFTER_STEPS = 20


def drive(
    controller: Controller,
    scenario: str,
    seed: int,
    inputs: Callable[[float], np.ndarray | None],
    choice: int | None = None,
    max_steps: int | None = None,
    protocol: str = "paper",
) -> dict[str, Any]:
    """One episode of ``controller`` with scripted input ``inputs(t)`` (no paint model),
    under ``protocol`` (``paper``: the env moves x-y; ``open``: the controller does)."""
    from acord_bench.protocol import load_protocol
    from acord_bench.rollout import EpisodeSeeds, ScriptedInput, rollout
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv(
        scenario, paint=False, max_steps=max_steps, **load_protocol(protocol).env_kwargs()
    )
    try:
        record = rollout(
            env,
            controller,
            ScriptedInput(inputs, choice),
            seeds=EpisodeSeeds(env=seed, controller=seed),
        )
    finally:
        env.close()
    return {
        "action": record.trace.get("action", np.zeros((0, 4))),
        "tip_x": record.trace.get("tip_x", np.zeros(0)),
        "tip_y": record.trace.get("tip_y", np.zeros(0)),
        "waypoint_index": record.trace.get("waypoint_index", np.zeros(0)),
        "waypoints": env.waypoints.copy(),
        "press": record.trace.get("press", np.zeros(0)),
        "pitch": record.trace.get("pitch", np.zeros(0)),
        "k": record.trace.get("input", np.zeros((0, 2))),
        "success": record.success,
        "failure": record.final_info.get("failure") if record.steps else record.failure,
        "steps": record.steps,
        "dt": env.control_dt,
    }


def _random_schedule(rng: np.random.Generator, hold: tuple[float, float] = (1.0, 3.0)):
    """Piecewise-constant k: a new uniform draw after a uniform hold time."""
    changes, values, t = [0.0], [rng.uniform(0, 1, 2)], 0.0
    while t < 200.0:
        t += float(rng.uniform(*hold))
        changes.append(t)
        values.append(rng.uniform(0, 1, 2))
    times = np.asarray(changes)

    def schedule(now: float) -> np.ndarray:
        return values[int(np.searchsorted(times, now, side="right")) - 1]

    return schedule


def smoothness(result: dict[str, Any]) -> dict[str, float]:
    """One episode's smoothness: the brush path's length over the shape's and its
    across-path chatter (:func:`~acord_bench.metrics.path_scores`), the style actions'
    sign flips per second (height and pitch rate, |a| > 0.05), their mean |a_t - a_{t-1}|,
    and the mean press rate (mm/s)."""
    from acord_bench.metrics import path_scores

    dt = result["dt"]
    out = {
        key: math.nan
        for key in (
            "path_ratio",
            "chatter",
            "press_flips_per_s",
            "pitch_flips_per_s",
            "style_action_rate",
            "press_rate_mm_s",
        )
    }
    if result["steps"] < 3:
        return out
    out.update(path_scores(result, result["waypoints"], dt))
    actions = np.asarray(result["action"], dtype=float)
    duration = len(actions) * dt
    for j, name in ((2, "press_flips_per_s"), (3, "pitch_flips_per_s")):
        a = actions[:, j]
        signs = np.sign(a[np.abs(a) > 0.05])
        out[name] = float(np.count_nonzero(signs[1:] != signs[:-1]) / duration)
    out["style_action_rate"] = float(np.mean(np.abs(np.diff(actions[:, 2:], axis=0))))
    out["press_rate_mm_s"] = float(np.mean(np.abs(np.diff(result["press"]))) / dt * 1000.0)
    return out


def acord_completion(
    controller: Controller, episodes: int, seed: int = 1000, protocol: str = "paper"
) -> dict[str, Any]:
    runs = []
    smooth: list[dict[str, float]] = []
    for shape in SHAPES:
        for e in range(episodes):
            rng = np.random.default_rng([seed, e, len(shape)])
            result = drive(controller, shape, seed + e, _random_schedule(rng), protocol=protocol)
            runs.append(
                {
                    "shape": shape,
                    "seed": seed + e,
                    "success": result["success"],
                    "failure": result["failure"],
                    "steps": result["steps"],
                }
            )
            smooth.append(smoothness(result))
    ok = [r["success"] and r["failure"] is None for r in runs]
    failures: dict[str, int] = {}
    for r in runs:
        if not r["success"]:
            key = r["failure"] or "timeout"
            failures[key] = failures.get(key, 0) + 1
    return {
        "episodes": len(runs),
        "completed": int(sum(ok)),
        "completion": float(np.mean(ok)),
        "not_completed_by_cause": failures,
        "mean_steps": float(np.mean([r["steps"] for r in runs])),
        # means over the same random-schedule episodes
        "smoothness": {key: float(np.nanmean([x[key] for x in smooth])) for key in smooth[0]}
        if smooth
        else {},
    }


def _held_feature(
    controller: Controller, shape: str, k: np.ndarray, seed: int, protocol: str = "paper"
) -> tuple[np.ndarray, bool]:
    result = drive(controller, shape, seed, lambda t: k, protocol=protocol)
    keep = slice(WARMUP_STEPS, None) if result["steps"] > WARMUP_STEPS + 10 else slice(None)
    completed = result["success"] and result["failure"] is None
    return np.array([result["press"][keep].mean(), result["pitch"][keep].mean()]), completed


def axis_share(values: np.ndarray, low: float, high: float) -> float:
    """The share of the axis [low, high] that ``values`` span (the part outside not counted)."""
    return float(np.ptp(np.clip(np.asarray(values, dtype=float), low, high)) / (high - low))


def acord_maps(
    controller: Controller,
    levels: int = 11,
    others: Sequence[float] = (0.0, 0.25, 0.5, 0.75, 1.0),
    seed: int = 2000,
    protocol: str = "paper",
) -> dict[str, Any]:
    """Feature means over a grid: ``grid[j][o][l]`` = feature j at k_j = level l, other k = o."""
    styles = load_styles()
    lo = np.array([styles.press_range[0], styles.pitch_range[0]])
    hi = np.array([styles.press_range[1], styles.pitch_range[1]])
    span = hi - lo
    from acord_bench.policies.painting_reward import PRESS_ANCHOR_LOW

    # The slider's usable axis: k1 = 0 should give the lightest touch that still paints, not
    # the 0 mm of the style axis (the brush in the air), so a perfect press map spans
    # 95 % of 0-10 mm and 100 % of this.
    usable_lo = np.array([PRESS_ANCHOR_LOW, lo[1]])
    grid = np.linspace(0.0, 1.0, levels)
    out: dict[str, Any] = {"levels": grid.tolist(), "others": list(others), "shapes": {}}
    for shape in SHAPES:
        means = np.zeros((2, len(others), levels))
        completed = []
        for j in range(2):
            for o, other in enumerate(others):
                for li, level in enumerate(grid):
                    k = np.array([other, other], dtype=np.float32)
                    k[j] = level
                    values, ok = _held_feature(controller, shape, k, seed, protocol)
                    means[j, o, li] = values[j]
                    completed.append(ok)
        mid = others.index(0.5) if 0.5 in others else len(others) // 2
        per_feature = []
        for j, name in enumerate(("press", "pitch")):
            rows = means[j]
            per_feature.append(
                {
                    "feature": name,
                    "rho_other_0.5": spearman_rho(grid, rows[mid]),
                    "rho_all_others": [spearman_rho(grid, r) for r in rows],
                    "range_other_0.5": float(np.ptp(rows[mid])),
                    "range_share_other_0.5": float(np.ptp(rows[mid]) / span[j]),
                    "min_range_share": float(min(np.ptp(r) for r in rows) / span[j]),
                    # The part of the span that lies on the style axis (a press below 0 mm is the
                    # brush in the air, a pitch below 0 deg leans the other way).
                    "in_axis_share_other_0.5": axis_share(rows[mid], lo[j], hi[j]),
                    "usable_axis_share_other_0.5": axis_share(rows[mid], usable_lo[j], hi[j]),
                    "lowest": float(rows.min()),
                    "highest": float(rows.max()),
                }
            )
        out["shapes"][shape] = {
            "means": means.tolist(),
            "features": per_feature,
            "held_k_completion": float(np.mean(completed)),
            "held_k_episodes": len(completed),
        }
    return out


def step_response(
    controller: Controller,
    seed: int = 3000,
    step_at: float = 3.0,
    low: float = 0.2,
    high: float = 0.8,
    protocol: str = "paper",
) -> dict[str, Any]:
    """Time from a slider step to 90 % of the feature's change (up and down, both k)."""
    results = []
    for shape in SHAPES:
        for j, name in enumerate(("press", "pitch")):
            for a, b in ((low, high), (high, low)):

                def inputs(t: float, j: int = j, a: float = a, b: float = b) -> np.ndarray:
                    k = np.full(2, 0.5)
                    k[j] = a if t < step_at else b
                    return k

                r = drive(controller, shape, seed, inputs, protocol=protocol)
                series = r[name]
                n0 = int(round(step_at / r["dt"]))
                settle = int(round(2.0 / r["dt"]))
                if len(series) < n0 + settle:
                    results.append(
                        {
                            "shape": shape,
                            "feature": name,
                            "from": a,
                            "to": b,
                            "t90_s": None,
                            "note": "episode ended before settling",
                        }
                    )
                    continue
                before = float(series[n0 - 10 : n0].mean())
                after = float(series[n0 + settle - 10 : n0 + settle].mean())
                change = after - before
                t90 = None
                if abs(change) > 1e-9:
                    progress = (series[n0:] - before) / change
                    reached = np.nonzero(progress >= 0.9)[0]
                    t90 = float((reached[0] + 1) * r["dt"]) if len(reached) else None
                results.append(
                    {
                        "shape": shape,
                        "feature": name,
                        "from": a,
                        "to": b,
                        "before": before,
                        "after": after,
                        "t90_s": t90,
                    }
                )
    times = [r["t90_s"] for r in results if r.get("t90_s") is not None]
    return {
        "steps": results,
        "median_t90_s": float(np.median(times)) if times else None,
        "max_t90_s": float(max(times)) if times else None,
    }


def library_scores(
    episodes: int, seed: int = 4000, protocol: str = "paper", policy_dir: Path | None = None
) -> dict[str, Any]:
    """Each preset's hold on the heart and the house; ``policy_dir``: the library's
    policies from there instead of the shipped ones (``StyleLibraryController``)."""
    from acord_bench.controllers.library import StyleLibraryController

    controller = StyleLibraryController(policy_dir)
    rows = []
    for i, style in enumerate(controller.menu()):
        runs = []
        for shape in SHAPES:
            for e in range(episodes):
                r = drive(controller, shape, seed + e, lambda t: None, choice=i, protocol=protocol)
                motion = smoothness(r)
                keep = slice(WARMUP_STEPS, None)
                hold = slice(HOLD_AFTER_STEPS, None)
                press_dev = np.abs(r["press"][hold] - style.press)
                pitch_dev = np.abs(r["pitch"][hold] - style.pitch)
                runs.append(
                    {
                        "held": float(
                            np.mean((press_dev <= HOLD_PRESS_M) & (pitch_dev <= HOLD_PITCH_RAD))
                        ),
                        "max_press_dev": float(press_dev.max()),
                        "max_pitch_dev": float(pitch_dev.max()),
                        "ok": r["success"] and r["failure"] is None,
                        "press_err": float(np.mean(np.abs(r["press"][keep] - style.press))),
                        "pitch_err": float(np.mean(np.abs(r["pitch"][keep] - style.pitch))),
                        "press_mean": float(np.mean(r["press"][keep])),
                        "pitch_mean": float(np.mean(r["pitch"][keep])),
                        "failure": r["failure"],
                        # The x-y motion (under paper: the env's reference follower's).
                        "path_ratio": motion["path_ratio"],
                        "chatter": motion["chatter"],
                        "speed_mm_s": _speed_mm_s(r),
                    }
                )
        press_err = float(np.mean([x["press_err"] for x in runs]))
        pitch_err = float(np.mean([x["pitch_err"] for x in runs]))
        rows.append(
            {
                "style": style.name,
                "press_mm": style.press_mm,
                "pitch_deg": style.pitch_deg,
                "achieved_press_mm": 1000 * float(np.mean([x["press_mean"] for x in runs])),
                "achieved_pitch_deg": math.degrees(float(np.mean([x["pitch_mean"] for x in runs]))),
                "press_error_mm": 1000 * press_err,
                "pitch_error_deg": math.degrees(pitch_err),
                "within_tolerance": bool(
                    press_err <= PRESS_TOLERANCE_M and pitch_err <= PITCH_TOLERANCE_RAD
                ),
                "completion": float(np.mean([x["ok"] for x in runs])),
                "held_share": float(np.mean([x["held"] for x in runs])),
                "max_press_dev_mm": 1000 * max(x["max_press_dev"] for x in runs),
                "max_pitch_dev_deg": math.degrees(max(x["max_pitch_dev"] for x in runs)),
                "episodes": len(runs),
                "failures": sorted({str(x["failure"]) for x in runs if x["failure"]}),
                **{
                    key: float(np.nanmean([x[key] for x in runs]))
                    for key in ("path_ratio", "chatter", "speed_mm_s")
                },
            }
        )
    out: dict[str, Any] = {}
    if _who_moves_xy(protocol) == "controller":
        out["tracer"] = _tracer_motion(episodes, seed, protocol)
    return {
        **out,
        "tolerance": {
            "press_mm": 1000 * PRESS_TOLERANCE_M,
            "pitch_deg": math.degrees(PITCH_TOLERANCE_RAD),
        },
        "hold": {
            "press_mm": 1000 * HOLD_PRESS_M,
            "pitch_deg": math.degrees(HOLD_PITCH_RAD),
            "after_s": HOLD_AFTER_STEPS * 0.05,
        },
        "styles": rows,
    }


def _who_moves_xy(protocol: str) -> str:
    """Who moves x-y under ``protocol``: ``"controller"`` or ``"reference"``."""
    from acord_bench.protocol import load_protocol

    return load_protocol(protocol).xy


def _tracer_motion(episodes: int, seed: int, protocol: str) -> dict[str, Any]:
    """The scripted tracer's completion and x-y motion on the library's episodes (the
    reference for the library's open-protocol tracing)."""
    from acord_bench.controllers.tracer import TracerController

    tracer, runs = TracerController(), []
    for shape in SHAPES:
        for e in range(episodes):
            r = drive(tracer, shape, seed + e, lambda t: None, protocol=protocol)
            runs.append(
                {
                    "ok": r["success"] and r["failure"] is None,
                    **smoothness(r),
                    "speed_mm_s": _speed_mm_s(r),
                }
            )
    return {
        "episodes": len(runs),
        "completion": float(np.mean([x["ok"] for x in runs])),
        **{
            key: float(np.nanmean([x[key] for x in runs]))
            for key in ("path_ratio", "chatter", "speed_mm_s")
        },
    }


def _speed_mm_s(result: dict[str, Any]) -> float:
    """The brush's mean x-y speed over an episode (mm/s)."""
    xy = np.stack([result["tip_x"], result["tip_y"]], axis=1)
    if len(xy) < 2:
        return math.nan
    length = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    return 1000.0 * length / ((len(xy) - 1) * result["dt"])


def painting_throughput(
    measured_steps: int = 1500, learning_starts: int = 500, repeats: int = 2
) -> dict[str, Any]:
    """ACORD vs plain SAC (same nets, batch, env) in env steps/s with learning, alternating."""
    import torch

    from acord_bench.policies.acord_algorithm import DEFAULT_SAC_KWARGS
    from acord_bench.policies.painting_acord import make_painting_acord
    from acord_bench.policies.painting_task import make_painting_env
    from acord_bench.policies.training_config import SacSection
    from acord_bench.policies.training_tools import learning_throughput

    torch.set_num_threads(1)
    sac = {
        **SacSection().kwargs(),
        "learning_starts": learning_starts,
        "buffer_size": learning_starts + measured_steps,
    }
    acord_rates, sac_rates = learning_throughput(
        lambda: make_painting_acord(seed=0, sac_kwargs=sac, eval_kwargs={"eval_freq": 0}),
        make_painting_env,
        {**DEFAULT_SAC_KWARGS, **sac},
        measured_steps=measured_steps,
        learning_starts=learning_starts,
        repeats=repeats,
        seed=0,
    )
    return {
        "measured_steps": measured_steps,
        "net_arch": sac["policy_kwargs"]["net_arch"],
        "acord_steps_per_s": acord_rates,
        "sac_steps_per_s": sac_rates,
        "acord_over_sac": float(np.mean(acord_rates) / np.mean(sac_rates)),
    }
