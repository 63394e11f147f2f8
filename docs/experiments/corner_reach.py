"""How far into a sharp point each controller paints, under ``open``
(``results/acord-open/notes.md``).

On the unseen stars of ``acord-bench unseen-report`` (``unseen_scenarios()``'s ``corners``
shapes) with k held at (0.5, 0.5): for every waypoint where the path turns by more than
``SHARP_DEG``, the closest the brush tip comes to it, for the shipped ``acord`` and for the
scripted tracer at the style ACORD held. The env counts a waypoint reached within its reach
tolerance and then shows the next one; the policy's observation holds only the waypoints
ahead, while the tracer remembers a corner it was shown and goes all the way in
(``ScriptedTracer.xy_velocity``).

    python docs/experiments/corner_reach.py
"""

from __future__ import annotations

import numpy as np
from chatter_at_corners import sharp_corners

from acord_bench.controllers.acord import AcordController
from acord_bench.controllers.tracer import TracerController
from acord_bench.evaluation.unseen import _episode
from acord_bench.protocol import load_protocol
from acord_bench.scenarios.env import PaintingEnv
from acord_bench.scenarios.shapes import unseen_scenarios

SHARP_DEG = 90.0
K = np.array([0.5, 0.5], dtype=np.float32)
SEED = 5000  # the unseen report's


def closest_mm(xy: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Per point, the closest distance of the tip's path (its segments, not only its
    samples) to it, in mm."""
    a, b = xy[:-1], xy[1:]
    out = []
    for p in points:
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / (np.einsum("ij,ij->i", ab, ab) + 1e-18),
                    0.0, 1.0)
        out.append(1000 * float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1))))
    return np.array(out)


def main() -> None:
    acord = AcordController()
    print("| shape | sharp points | ACORD: closest to the point, median / max (mm) | "
          "tracer (mm) |")
    print("|---|---|---|---|")
    for shape in unseen_scenarios():
        if not shape.name.startswith("corners"):
            continue
        a = _episode(acord, shape, SEED, "open", K)
        tracer = TracerController(press=max(a["press"], 0.0005), pitch=a["pitch"])
        t = _episode(tracer, shape, SEED, "open", None)
        env = PaintingEnv(shape, **load_protocol("open").env_kwargs())
        env.reset(seed=SEED)
        points = sharp_corners(np.asarray(env.waypoints, dtype=float), SHARP_DEG)
        env.close()
        da, dt = closest_mm(a["xy"], points), closest_mm(t["xy"], points)
        print(f"| {shape.name} | {len(points)} | {np.median(da):.1f} / {da.max():.1f} | "
              f"{np.median(dt):.1f} / {dt.max():.1f} |", flush=True)


if __name__ == "__main__":
    main()
