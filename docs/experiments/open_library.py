"""The open-protocol style library on heart and house (``results/acord-open/notes.md``).

Measures six open-protocol library policies as ``results/acord.md``'s library section does
(``acord_bench.evaluation.learned.library_scores``, protocol ``open``): per style, completion,
the style held after the first second, the mean press and pitch errors, the brush's path over
the shape's, its across-path chatter and its speed, beside the scripted tracer's. Without a
run directory it measures the shipped ``policies/trained/library-<style>``; with one (the
``--out`` of ``acord-bench train library --protocol open``) the six ``<style>/policy.json``
in it (a style the run lacks: the shipped policy).

    python docs/experiments/open_library.py [RUN_DIR] [EPISODES_PER_SHAPE]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from acord_bench.evaluation.learned import library_scores
from acord_bench.policies.painting_task import library_from_run


def main(run_dir: Path | None, episodes: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        policy_dir = None
        if run_dir is not None:
            policy_dir = Path(tmp)
            for style in library_from_run(run_dir, policy_dir):
                print(f"{style}: not in {run_dir}, measuring the shipped policy")
        out = library_scores(episodes, protocol="open", policy_dir=policy_dir)
    t = out["tracer"]
    print("| policy | completion | held (0.5 mm, 2 deg) | press error (mm) | pitch error (deg) "
          "| path / shape | chatter (flips/s) | speed (mm/s) |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| scripted tracer | {100 * t['completion']:.0f} % | | | | {t['path_ratio']:.2f} | "
          f"{t['chatter']:.1f} | {t['speed_mm_s']:.0f} |")
    for row in out["styles"]:
        print(f"| {row['style']} | {100 * row['completion']:.0f} % | "
              f"{100 * row['held_share']:.0f} % | {row['press_error_mm']:.1f} | "
              f"{row['pitch_error_deg']:.1f} | {row['path_ratio']:.2f} | {row['chatter']:.1f} | "
              f"{row['speed_mm_s']:.0f} |")


if __name__ == "__main__":
    if len(sys.argv) > 3:
        raise SystemExit(__doc__)
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else None,
         int(sys.argv[2]) if len(sys.argv) > 2 else 3)
