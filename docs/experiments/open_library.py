"""The open-protocol style library on heart and house (``results/acord-open/notes.md``).

Measures six open-protocol library policies as ``results/acord.md``'s library section does
(``acord_bench.evaluation.learned.library_scores``, protocol ``open``): per style, completion,
the style held after the first second, the mean press and pitch errors, the brush's path over
the shape's, its across-path chatter and its speed, beside the scripted tracer's. Without a
run directory it measures the shipped ``policies/trained/library-<style>``; with one (the
``--out`` of ``acord-bench train library --protocol open``) the six ``<style>/policy.json``
in it (a style the run lacks: the shipped policy).

A second table says where each preset leaves its hold band (within 0.5 mm and 2 deg after the
first second), on the same episodes: which axis left it and by how much at most; the share of
those steps within ``NEAR_MM`` of a sharp corner (a turn of more than ``CORNER_DEG``, as in
``chatter_at_corners.py``) beside the share of all steps there; the share in the first three
seconds (the brush still settling); how many excursions a run has and the longest.

    python docs/experiments/open_library.py [RUN_DIR] [EPISODES_PER_SHAPE]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from chatter_at_corners import CORNER_DEG, NEAR_MM, near_corners, sharp_corners

from acord_bench.controllers.library import StyleLibraryController
from acord_bench.evaluation.formatting import percent
from acord_bench.evaluation.learned import (
    HOLD_AFTER_STEPS,
    HOLD_PITCH_RAD,
    HOLD_PRESS_M,
    SHAPES,
    drive,
    library_scores,
)
from acord_bench.policies.painting_task import library_from_run

SETTLING_STEPS = 60  # 3 s at 20 Hz


def excursions(out: np.ndarray) -> list[int]:
    """Lengths (steps) of the runs of True in ``out``."""
    edges = np.diff(np.concatenate([[0], out.astype(int), [0]]))
    return list(np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1))


def band(controller: StyleLibraryController, choice: int, episodes: int,
         seed: int = 4000) -> dict[str, float]:
    style = controller.menu()[choice]
    counts = {"steps": 0, "out": 0, "press": 0, "pitch": 0, "both": 0, "near": 0,
              "near_all": 0, "settling": 0}
    runs, longest, press_max, pitch_max, dt = 0, 0, 0.0, 0.0, 0.05
    for shape in SHAPES:
        for e in range(episodes):
            r = drive(controller, shape, seed + e, lambda t: None, choice=choice,
                      protocol="open")
            dt = r["dt"]
            hold = slice(HOLD_AFTER_STEPS, None)
            press_off = np.abs(r["press"][hold] - style.press) > HOLD_PRESS_M
            pitch_off = np.abs(r["pitch"][hold] - style.pitch) > HOLD_PITCH_RAD
            out = press_off | pitch_off
            xy = np.stack([r["tip_x"], r["tip_y"]], axis=1)[hold]
            near = near_corners(xy, sharp_corners(r["waypoints"]))
            step = np.arange(HOLD_AFTER_STEPS, HOLD_AFTER_STEPS + len(out))
            counts["steps"] += len(out)
            counts["out"] += int(out.sum())
            counts["press"] += int((press_off & ~pitch_off).sum())
            counts["pitch"] += int((pitch_off & ~press_off).sum())
            counts["both"] += int((press_off & pitch_off).sum())
            counts["near"] += int((out & near).sum())
            counts["near_all"] += int(near.sum())
            counts["settling"] += int((out & (step < SETTLING_STEPS)).sum())
            lengths = excursions(out)
            runs += len(lengths)
            longest = max([longest, *lengths])
            press_max = max(press_max, float(np.abs(r["press"][hold] - style.press).max()))
            pitch_max = max(pitch_max, float(np.abs(r["pitch"][hold] - style.pitch).max()))
    n_out = max(counts["out"], 1)
    return {"out": counts["out"] / counts["steps"],
            "press_only": counts["press"] / n_out, "pitch_only": counts["pitch"] / n_out,
            "both": counts["both"] / n_out,
            "near_corner": counts["near"] / n_out, "steps_near_corner":
                counts["near_all"] / counts["steps"],
            "settling": counts["settling"] / n_out,
            "excursions_per_run": runs / (len(SHAPES) * episodes), "longest_s": longest * dt,
            "press_max_mm": 1000.0 * press_max, "pitch_max_deg": float(np.degrees(pitch_max))}


def main(run_dir: Path | None, episodes: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        policy_dir = None
        if run_dir is not None:
            policy_dir = Path(tmp)
            for style in library_from_run(run_dir, policy_dir):
                print(f"{style}: not in {run_dir}, measuring the shipped policy")
        out = library_scores(episodes, protocol="open", policy_dir=policy_dir)
        controller = StyleLibraryController(policy_dir)
        bands = [band(controller, i, episodes) for i in range(len(controller.menu()))]
    t = out["tracer"]
    print("| policy | completion | held (0.5 mm, 2 deg) | press error (mm) | pitch error (deg) "
          "| path / shape | chatter (flips/s) | speed (mm/s) |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| scripted tracer | {percent(t['completion'])} % | | | | {t['path_ratio']:.2f} | "
          f"{t['chatter']:.1f} | {t['speed_mm_s']:.0f} |")
    for row in out["styles"]:
        print(f"| {row['style']} | {percent(row['completion'])} % | "
              f"{percent(row['held_share'])} % | {row['press_error_mm']:.1f} | "
              f"{row['pitch_error_deg']:.1f} | {row['path_ratio']:.2f} | {row['chatter']:.1f} | "
              f"{row['speed_mm_s']:.0f} |")
    print()
    print(f"| style | steps out of band | press only | pitch only | both "
          f"| within {NEAR_MM:g} mm of a corner > {CORNER_DEG:g} deg (all steps there) "
          f"| in the first 3 s | excursions a run | longest (s) | max press off (mm) "
          f"| max pitch off (deg) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for row, b in zip(out["styles"], bands):
        print(f"| {row['style']} | {100 * b['out']:.1f} % | {100 * b['press_only']:.0f} % "
              f"| {100 * b['pitch_only']:.0f} % | {100 * b['both']:.0f} % "
              f"| {100 * b['near_corner']:.0f} % ({100 * b['steps_near_corner']:.0f} %) "
              f"| {100 * b['settling']:.0f} % | {b['excursions_per_run']:.1f} "
              f"| {b['longest_s']:.2f} | {b['press_max_mm']:.2f} "
              f"| {b['pitch_max_deg']:.1f} |")


if __name__ == "__main__":
    if len(sys.argv) > 3:
        raise SystemExit(__doc__)
    main(Path(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1] else None,
         int(sys.argv[2]) if len(sys.argv) > 2 else 3)
