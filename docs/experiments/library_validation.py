"""Open library policies on generated shapes that training never saw
(``results/acord-open/notes.md``).

For each policy manifest: completion, style error and the share of steps within 0.5 mm and
2 deg after the first second (or, from a start further away, after the fewest steps the
rate limits allow: ``style_library.hold_from_step``) on EPISODES generated shapes from SEED
on (default 48 from 70000: neither training nor its final evaluation, seeds 54321 on, uses
them), in training's own evaluation env (``style_library.evaluate_library_policy``, the
numbers the shipping rule compares). Then where the steps outside that band fall: in the
first 1.5 s, in a shape's last 6 steps, heading for a waypoint within 2 of a hairpin (a turn
of more than 90 deg), or elsewhere.

``tracer:STYLE`` in place of a manifest measures the scripted tracer holding STYLE in the
same env, without the policies' speed cap, filter or frame (it acts in world x-y): the
reference that shows what the arm and brush allow at the protocol's speed.

    python docs/experiments/library_validation.py [EPISODES] [SEED] MANIFEST|tracer:STYLE ...
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from chatter_at_corners import turn_degrees

from acord_bench.controllers.tracer import ScriptedTracer
from acord_bench.policies.painting_task import ScaledObservation, TrainingOptions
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
HAIRPIN_DEG = 90.0
HAIRPIN_REACH = 2  # waypoints either side


def options_of(manifest: dict[str, Any]) -> TrainingOptions:
    names = {f.name for f in dataclasses.fields(TrainingOptions)}
    recorded = manifest["extra"]["training_options"]
    return TrainingOptions(**{k: tuple(v) if isinstance(v, list) else v
                              for k, v in recorded.items() if k in names})


def _fields(info: Any) -> dict[str, Any]:
    return {**_style_error(info), "waypoint_index": info["waypoint_index"]}


def near_hairpin(waypoints: np.ndarray) -> np.ndarray:
    """Per waypoint: whether a waypoint within ``HAIRPIN_REACH`` of it turns the path by more
    than ``HAIRPIN_DEG``."""
    sharp = np.flatnonzero(turn_degrees(waypoints) > HAIRPIN_DEG)
    index = np.arange(len(waypoints))
    return np.any(np.abs(index[:, None] - sharp[None, :]) <= HAIRPIN_REACH, axis=1)


def where_out(act: Any, style: Style, env: Any, episodes: int, seed: int,
              make_controller: Any = None) -> dict[str, int]:
    """Where the steps outside the band fall, over ``episodes`` of ``env`` (closed here)."""
    counts = {"judged": 0, "start": 0, "end": 0, "hairpin": 0, "elsewhere": 0}
    try:
        for e in range(episodes):
            controller = make_controller() if make_controller else PolicyController(act)
            record = rollout(env, controller, seeds=EpisodeSeeds(env=seed + e),
                             fields=_fields, check_actions=False)
            hairpin = near_hairpin(np.asarray(env.unwrapped.waypoints))
            toward = np.clip(record.trace["waypoint_index"].astype(int), 0, len(hairpin) - 1)
            press = record.trace["press"]
            pitch = record.trace["pitch"]
            out = (np.abs(press - style.press) > HOLD_TOLERANCE[0]) | \
                (np.abs(pitch - style.pitch) > HOLD_TOLERANCE[1])
            hold = hold_from_step(env, style, HOLD_AFTER)  # the held share's own window
            steps = np.flatnonzero(out[hold:]) + hold
            counts["judged"] += max(len(press) - hold, 0)
            counts["start"] += int(np.sum(steps < START_STEPS))
            end = steps >= max(len(press) - END_STEPS, START_STEPS)
            middle = (steps >= START_STEPS) & ~end
            counts["end"] += int(np.sum(end))
            counts["hairpin"] += int(np.sum(middle & hairpin[toward[steps]]))
            counts["elsewhere"] += int(np.sum(middle & ~hairpin[toward[steps]]))
    finally:
        env.close()
    return counts


def tracer_factory(style: Style, env: Any) -> Any:
    """A fresh scripted tracer for each episode, reading ``env``'s scaled observation."""
    layer = env
    while not isinstance(layer, ScaledObservation):  # the style wrapper has a ``scale`` too
        layer = layer.env
    scale = np.asarray(layer.scale, dtype=float)
    action_scale = env.unwrapped.action_scale

    def make() -> PolicyController:
        tracer = ScriptedTracer(style.press, style.pitch, action_scale=action_scale)
        return PolicyController(lambda obs: tracer.act(np.asarray(obs, dtype=float) / scale))
    return make


def main(episodes: int, seed: int, manifests: list[str]) -> None:
    print(f"| policy | steps | held (0.5 mm, 2 deg) | style error | completion | out in the "
          f"first 1.5 s | out in the last {END_STEPS} steps | out near a hairpin | "
          f"out elsewhere |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path in manifests:
        if path.startswith("tracer:"):
            style = load_styles().get(path.split(":", 1)[1])
            env = _library_env(style, TrainingOptions(protocol="open"), evaluation=True)
            counts = where_out(None, style, env, episodes, seed, tracer_factory(style, env))
            held = 1.0 - sum(counts[k] for k in ("start", "end", "hairpin", "elsewhere")) \
                / max(counts["judged"], 1)
            print(f"| {path} | - | {held:.2%} | - | - | {counts['start']} | {counts['end']} | "
                  f"{counts['hairpin']} | {counts['elsewhere']} |", flush=True)
            continue
        manifest = json.loads(Path(path).read_text())
        style = load_styles().get(manifest["extra"]["style"])
        options = options_of(manifest)
        actor = load_policy(path)
        scores = evaluate_library_policy(actor.act, style, episodes=episodes, seed=seed,
                                         options=options)
        counts = where_out(actor.act, style, _library_env(style, options, evaluation=True),
                           episodes, seed)
        print(f"| {path} | {manifest['training']['steps']} | "
              f"{scores['within_0.5mm_2deg']:.2%} | {scores['style_error']:.4f} | "
              f"{scores['completion']:.0%} | {counts['start']} | {counts['end']} | "
              f"{counts['hairpin']} | {counts['elsewhere']} |", flush=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    numbers = [a for a in args[:2] if a.isdigit()]
    main(int(numbers[0]) if numbers else 48, int(numbers[1]) if len(numbers) > 1 else 70_000,
         args[len(numbers):])
