"""Where an open-protocol ACORD or style-library policy misses waypoints
(``results/acord-open/notes.md``).

For each shape and each held k, one episode (seed 0) of ``AcordController`` under ``open``
(for a library policy, its manifest's style held instead of k):
whether it completed, and for every waypoint it missed, how close the tip came to it, the
turn of the path there, the two segments' lengths, and h of Eq. 2 (the policy's training
progress condition, from its manifest, on the command the env applied) on the step the env
moved past it: where h <= 0, Eq. 2 gave that step -c, not the miss penalty.

    python docs/experiments/open_misses.py runs/acord-open-k160/policy.json heart house
    python docs/experiments/open_misses.py runs/library-open-xs/light-upright/policy.json \
        heart random:54321

``random:SEED`` is the generated shape the env draws with that seed (training's evaluation
uses seeds 54321 on).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from acord_bench.controllers.acord import AcordController
from acord_bench.controllers.base import Controller, TaskInfo
from acord_bench.controllers.library import StyleLibraryController
from acord_bench.policies.painting_task import MissPenalty, TrainingOptions, copy_policy
from acord_bench.policies.serving import library_policy_name, shipped_policy_path
from acord_bench.scenarios.env import PaintingEnv
from acord_bench.scenarios.styles import load_styles

HELD_K = ((0.5, 0.5), (0.1, 0.9), (0.9, 0.1))


def turn_deg(before: np.ndarray, at: np.ndarray, after: np.ndarray) -> float:
    u, v = at - before, after - at
    cos = u @ v / max(float(np.linalg.norm(u) * np.linalg.norm(v)), 1e-12)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def training_options(policy: str) -> TrainingOptions:
    recorded = json.loads(Path(policy).read_text())["extra"]["training_options"]
    fields = {f.name for f in dataclasses.fields(TrainingOptions)}
    return TrainingOptions(**{k: v for k, v in recorded.items() if k in fields})


def library_controller(policy: str, tmp: Path) -> tuple[Controller, int]:
    """The shipped style library with ``policy`` in place of its style's, and that style's
    menu index."""
    style = json.loads(Path(policy).read_text())["extra"]["style"]
    names = [s.name for s in load_styles().presets]
    for name in names:
        stem = library_policy_name(name, "open")
        copy_policy(Path(policy) if name == style else shipped_policy_path(stem).with_suffix(
            ".json"), tmp / stem)
    return StyleLibraryController(tmp), names.index(style)


def main(policy: str, shapes: list[str]) -> None:
    progress = training_options(policy).progress()
    with tempfile.TemporaryDirectory() as tmp:
        if "style" in json.loads(Path(policy).read_text())["extra"]:
            controller, choice = library_controller(policy, Path(tmp))
            held: tuple[tuple[float, float] | None, ...] = (None,)
        else:
            controller, choice = AcordController(policy=policy, paper_policy=policy), None
            held = HELD_K
        for shape in shapes:
            name, _, seed = shape.partition(":")
            for k in held:
                episode(controller, choice, name, int(seed or 0), k, progress)


def episode(controller: Controller, choice: int | None, shape: str, seed: int,
            k: tuple[float, float] | None, progress) -> None:
    env = MissPenalty(PaintingEnv(shape, paint=False))  # for its info["missed_now"]
    base = env.unwrapped
    try:
        obs, info = env.reset(seed=seed)
        controller.reset(TaskInfo.from_env(base), seed=seed, choice=choice)
        tips, h_at_miss, miss_steps = [info["tip_xy"]], [], []
        while True:
            action = controller.act(obs, None if k is None else np.array(k))
            next_obs, _, terminated, truncated, info = env.step(action)
            tips.append(info["tip_xy"])
            if info["missed_now"]:
                h_at_miss.append(progress(obs, action, next_obs, info))
                miss_steps.append(base.steps)
            obs = next_obs
            if terminated or truncated:
                break
        wp = base.waypoints
        closest = np.linalg.norm(
            np.array(tips)[None, :, :] - wp[:, None, :], axis=2).min(axis=1)
        missed = np.flatnonzero(~base.reached)
        label = f"{shape}:{seed}" if shape == "random" else shape
        print(f"{label} k={k}: success {info['success']}, failure {info['failure']}, "
              f"{base.steps} of {base.max_steps} steps, missed {len(missed)} of {len(wp)} "
              f"(tolerance {base.scenario.reach_tolerance_mm:.1f} mm); h on the steps that "
              "moved past a waypoint unreached: "
              + ", ".join(f"{h:+.2f} (step {s})" for h, s in zip(h_at_miss, miss_steps,
                                                                   strict=True)))
        for i in missed:
            a, b = wp[max(i - 1, 0)], wp[min(i + 1, len(wp) - 1)]
            print(f"  waypoint {i}: closest {1000 * closest[i]:.1f} mm, turn "
                  f"{turn_deg(a, wp[i], b):.0f} deg, segments "
                  f"{1000 * np.linalg.norm(wp[i] - a):.1f} / "
                  f"{1000 * np.linalg.norm(b - wp[i]):.1f} mm")
    finally:
        env.close()


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2:] or ["heart", "house"])
