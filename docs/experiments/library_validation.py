"""Open library policies on generated shapes that training never saw
(``results/acord-open/notes.md``).

For each policy manifest: completion, style error and the share of steps within 0.5 mm and
2 deg after the first second (or, from a start further away, after the fewest steps the
rate limits allow: ``style_library.hold_from_step``) on EPISODES generated shapes from SEED
on (default 48 from 70000: neither training nor its final evaluation, seeds 54321 on, uses
them), in training's own evaluation env (``style_library.evaluate_library_policy``, the
numbers the shipping rule compares). Then where the steps outside that band fall: in the
first 1.5 s, in a shape's last 6 steps, or elsewhere.

    python docs/experiments/library_validation.py [EPISODES] [SEED] MANIFEST ...
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.policies.painting_task import TrainingOptions
from acord_bench.policies.serving import load_policy
from acord_bench.policies.style_library import (
    HOLD_TOLERANCE,
    _library_env,
    _style_error,
    evaluate_library_policy,
    hold_from_step,
)
from acord_bench.rollout import EpisodeSeeds, PolicyController, rollout
from acord_bench.scenarios.styles import Style, load_styles

HOLD_AFTER = 20  # steps: the first second at 20 Hz
START_STEPS = 30  # "in the first 1.5 s"
END_STEPS = 6


def options_of(manifest: dict[str, Any]) -> TrainingOptions:
    names = {f.name for f in dataclasses.fields(TrainingOptions)}
    recorded = manifest["extra"]["training_options"]
    return TrainingOptions(**{k: tuple(v) if isinstance(v, list) else v
                              for k, v in recorded.items() if k in names})


def where_out(act: Any, style: Style, options: TrainingOptions, episodes: int,
              seed: int) -> dict[str, int]:
    env = _library_env(style, options, evaluation=True)
    counts = {"start": 0, "end": 0, "elsewhere": 0}
    try:
        for e in range(episodes):
            record = rollout(env, PolicyController(act), seeds=EpisodeSeeds(env=seed + e),
                             fields=_style_error, check_actions=False)
            press = record.trace["press"]
            pitch = record.trace["pitch"]
            out = (np.abs(press - style.press) > HOLD_TOLERANCE[0]) | \
                (np.abs(pitch - style.pitch) > HOLD_TOLERANCE[1])
            hold = hold_from_step(env, style, HOLD_AFTER)  # the held share's own window
            steps = np.flatnonzero(out[hold:]) + hold
            counts["start"] += int(np.sum(steps < START_STEPS))
            counts["end"] += int(np.sum(steps >= max(len(press) - END_STEPS, START_STEPS)))
            counts["elsewhere"] += int(np.sum((steps >= START_STEPS)
                                              & (steps < len(press) - END_STEPS)))
    finally:
        env.close()
    return counts


def main(episodes: int, seed: int, manifests: list[str]) -> None:
    print(f"| policy | steps | held (0.5 mm, 2 deg) | style error | completion | out in the "
          f"first 1.5 s | out in the last {END_STEPS} steps | out elsewhere |")
    print("|---|---|---|---|---|---|---|---|")
    for path in manifests:
        manifest = json.loads(Path(path).read_text())
        style = load_styles().get(manifest["extra"]["style"])
        options = options_of(manifest)
        actor = load_policy(path)
        scores = evaluate_library_policy(actor.act, style, episodes=episodes, seed=seed,
                                         options=options)
        counts = where_out(actor.act, style, options, episodes, seed)
        print(f"| {path} | {manifest['training']['steps']} | "
              f"{scores['within_0.5mm_2deg']:.2%} | {scores['style_error']:.4f} | "
              f"{scores['completion']:.0%} | {counts['start']} | {counts['end']} | "
              f"{counts['elsewhere']} |", flush=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    numbers = [a for a in args[:2] if a.isdigit()]
    main(int(numbers[0]) if numbers else 48, int(numbers[1]) if len(numbers) > 1 else 70_000,
         args[len(numbers):])
