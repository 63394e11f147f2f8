"""Two measurements the validity notes (``results/validity/notes.md``) rest on, which no report
command makes: formerly scripts in ``docs/experiments/``, here so that a test runs them.

* :func:`press_side`: press painted against press asked. Per controller, over the steps after
  the paper protocol's 1 s settle: the mean press while the brush touches the paper, the mean
  requested press, the share of steps with the brush lifted, the mean press rate and the mean
  number of corrections (heart, seed 0, every default user, ``paper``, in the notes).
* :func:`path_confound`: how much of an open consistency verdict is the controllers' x-y
  tracing. Under ``open`` each controller moves the brush itself, so "RL above ACORD" compares
  two paths as well as two ways of choosing the style. For each episode, a controller's path
  cost is its own tip path replayed with its mean style held still
  (:class:`~acord_bench.controllers.replay.PathReplayController`), less the scripted tracer
  painting the same shape at that style; the difference RL - ACORD then splits into the
  difference of those path costs and the rest (the style chosen, and how it moves).

Both print as Markdown tables (:func:`press_side_markdown`, :func:`path_confound_markdown`)::

    python -c "from acord_bench.evaluation.side_measurements import *; \\
               print(press_side_markdown(press_side()))"
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: The paper protocol's 1 s settle at 20 Hz, left out of the press measurement.
SETTLE_STEPS = 20
#: One control step at the protocols' 20 Hz (s).
STEP_S = 0.05
#: The steps left out of an open episode's mean style (the brush settling onto the paper).
WARMUP_STEPS = 20
#: The controllers of the press measurement, in the notes' order.
PRESS_CONTROLLERS = ("library", "shared_autonomy", "acord", "tracer")


@dataclass(frozen=True)
class PressSide:
    """One controller's press painted against press asked, averaged over its episodes."""

    controller: str
    episodes: int
    press_m: float  #: mean press while the brush touches the paper
    asked_m: float  #: mean requested press
    lifted: float  #: share of the steps with the brush off the paper
    rate_m_s: float  #: mean |d press / dt|
    corrections: float  #: mean corrections per episode


def press_side(
    controllers: Sequence[str] = PRESS_CONTROLLERS,
    shape: str = "heart",
    users: Sequence[str] | None = None,
    seed: int = 0,
    protocol: str = "paper",
) -> list[PressSide]:
    """Press painted against press asked, per controller (``users``: the default users)."""
    from acord_bench.rollout import run_episode
    from acord_bench.sweep.leaderboard_run import default_users

    chosen = list(default_users() if users is None else users)
    out = []
    for controller in controllers:
        press, asked, lifted, rate, corrections = [], [], [], [], []
        for user in chosen:
            record = run_episode(controller, shape, user, seed, protocol=protocol)
            trace = record.trace
            after = slice(SETTLE_STEPS, None)
            p = np.asarray(trace["press"][after], dtype=float)
            touching = np.asarray(trace["in_contact"][after]).astype(bool)
            press.append(p[touching].mean() if touching.any() else np.nan)
            asked.append(float(np.mean(trace["intended_press"][after])))
            lifted.append(1.0 - touching.mean())
            rate.append(np.mean(np.abs(np.diff(p))) / STEP_S if len(p) > 1 else np.nan)
            corrections.append(float(record.scores["corrections"]))
        out.append(
            PressSide(
                controller,
                len(chosen),
                float(np.mean(press)),
                float(np.mean(asked)),
                float(np.mean(lifted)),
                float(np.mean(rate)),
                float(np.mean(corrections)),
            )
        )
    return out


def press_side_markdown(rows: Sequence[PressSide]) -> str:
    """The notes' table of :func:`press_side`."""
    from acord_bench.outputs import md_text

    lines = [
        "| controller | mean press while painting | requested (mean) | share of the path "
        "with the brush lifted | mean press rate | corrections (mean) |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {md_text(r.controller)} | {1000 * r.press_m:.2f} mm | {1000 * r.asked_m:.2f} "
        f"mm | {r.lifted:.3f} | {1000 * r.rate_m_s:.1f} mm/s | {r.corrections:.1f} |"
        for r in rows
    ]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class PathCost:
    """One open episode's consistency and what its path alone costs (see the module doc)."""

    consistency: float
    path_cost: float


def path_cost(controller: str, shape: str, user: str, seed: int) -> PathCost:
    """Run ``controller``'s open episode, its path replayed at its mean style, and the tracer
    at that style; the consistency and the path cost (replayed less tracer)."""
    from acord_bench.controllers.replay import PathReplayController
    from acord_bench.controllers.tracer import TracerController
    from acord_bench.rollout import run_episode

    record = run_episode(controller, shape, user, seed, protocol="open")
    trace = record.trace
    xy = np.stack([trace["tip_x"], trace["tip_y"]], axis=1)
    style = np.stack([trace["press"], trace["pitch"]], axis=1)
    keep = slice(WARMUP_STEPS, None) if len(style) > WARMUP_STEPS + 10 else slice(None)
    press, pitch = (float(v) for v in style[keep].mean(axis=0))
    held = np.repeat([[press, pitch]], len(style), axis=0)
    still = run_episode(PathReplayController(xy, held), shape, user, seed, protocol="open")
    tracer = run_episode(
        TracerController(press=max(press, 0.0005), pitch=pitch), shape, user, seed, protocol="open"
    )
    return PathCost(
        float(record.scores["consistency"]),
        float(still.scores["consistency"]) - float(tracer.scores["consistency"]),
    )


@dataclass(frozen=True)
class PathConfound:
    """On one shape, RL - ACORD consistency over paired episodes and its two parts."""

    shape: str
    pairs: int
    difference: float  #: mean RL - ACORD consistency
    difference_bf10: float
    paths: float  #: of which the difference of the path costs
    rest: float  #: the rest: the style chosen, and how it moves
    rest_bf10: float
    path_cost_rl: float
    path_cost_acord: float


def path_confound(
    shapes: Sequence[str] | None = None,
    users: Sequence[str] | None = None,
    seeds: Sequence[int] = (0, 1, 2),
) -> list[PathConfound]:
    """Split "RL above ACORD" under ``open`` into paths and the rest, per shape (``shapes``:
    the paper's; ``users``: every built-in user)."""
    from acord_bench.evaluation.validity import PAPER_SHAPES
    from acord_bench.scenarios.users import builtin_users
    from acord_bench.stats import paired_comparison

    out = []
    for shape in PAPER_SHAPES if shapes is None else shapes:
        rows = []
        for user in builtin_users() if users is None else users:
            for seed in seeds:
                rl, acord = (
                    path_cost("library", shape, user, seed),
                    path_cost("acord", shape, user, seed),
                )
                rows.append(
                    (
                        rl.consistency - acord.consistency,
                        rl.path_cost - acord.path_cost,
                        rl.path_cost,
                        acord.path_cost,
                    )
                )
        data = np.asarray(rows, dtype=float)
        m = data.mean(axis=0)
        whole = paired_comparison("library", "acord", "consistency", data[:, 0].tolist())
        rest = paired_comparison(
            "library", "acord", "consistency less the paths", (data[:, 0] - data[:, 1]).tolist()
        )
        out.append(
            PathConfound(
                shape,
                len(rows),
                float(m[0]),
                whole.bf10,
                float(m[1]),
                float(m[0] - m[1]),
                rest.bf10,
                float(m[2]),
                float(m[3]),
            )
        )
    return out


def path_confound_markdown(rows: Sequence[PathConfound]) -> str:
    """The notes' table of :func:`path_confound`."""
    from acord_bench.outputs import md_text

    lines = [
        "| shape | pairs | RL - ACORD consistency (BF10) | of which the paths | the rest "
        "(style; BF10) | path cost RL | path cost ACORD |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {md_text(r.shape)} | {r.pairs} | {r.difference:+.4f} ({r.difference_bf10:.3g}) "
        f"| {r.paths:+.4f} | {r.rest:+.4f} ({r.rest_bf10:.3g}) | {r.path_cost_rl:+.4f} | "
        f"{r.path_cost_acord:+.4f} |"
        for r in rows
    ]
    return "\n".join(lines) + "\n"
