"""What the chatter metric scores for motions no arm would call chatter
(``results/acord-open/notes.md``).

Pure geometry, no robot: two brush paths along each shape at the protocol's 40 mm/s and the
env's 20 Hz, scored by the benchmark's own :func:`~acord_bench.metrics.path_scores`:

* ``chords``: the brush runs along the shape's polyline, turning at each waypoint, as the
  scripted tracer heads;
* ``curve``: the brush follows the smooth curve through the same waypoints (a centripetal
  Catmull-Rom spline, which passes through every waypoint), the way a smooth arm would.

Each is scored against the shape's own waypoints and against the same curve cut into
finer and coarser polylines (the curve resampled every ``SPACINGS_MM``), so the only
thing that changes between those rows is how finely the shape is cut. Beside the metric:
path crossings a second (``chatter_at_corners.py``'s weave measure: the brush's signed
distance to the path changing sign, offsets under 0.5 mm not counting) and turn reversals a
second (``chatter_at_switches.py``'s: sign flips of the brush's heading change, which use no
waypoints at all). Corners where the
shape's polyline turns by more than 25 deg (the tracer's corner rule) stay corners: the
spline is fit piece by piece between them.

    python docs/experiments/chatter_segmentation.py [SHAPE ...]

SHAPE: a scenario name or file, or one of the generated evaluation shapes
(``corners-1``, ``strokes-1``, ``spiral-1``, ...: ``shapes.unseen_scenarios()``);
default: heart house spiral-1.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from acord_bench.metrics import path_scores
from acord_bench.scenarios.env import PaintingEnv
from acord_bench.scenarios.shapes import unseen_scenarios

sys.path.insert(0, str(Path(__file__).parent))
from chatter_at_corners import CROSSING_DEADBAND_M, signed_offsets  # noqa: E402
from chatter_at_switches import flips  # noqa: E402

SPEED_M_S = 0.040
CONTROL_DT = 0.05
CORNER_DEG = 25.0
SPACINGS_MM = (2.5, 5.0, 10.0)


def _catmull_rom(points: np.ndarray, per_segment: int = 40) -> np.ndarray:
    """A centripetal Catmull-Rom curve through ``points`` (end tangents by reflection)."""
    if len(points) < 3:
        return np.linspace(points[0], points[-1], per_segment * (len(points) - 1) + 1)
    padded = np.vstack([2 * points[0] - points[1], points, 2 * points[-1] - points[-2]])
    out = [points[:1]]
    for i in range(1, len(padded) - 2):
        p0, p1, p2, p3 = padded[i - 1:i + 3]
        t0 = 0.0
        t1 = t0 + max(np.linalg.norm(p1 - p0), 1e-9) ** 0.5
        t2 = t1 + max(np.linalg.norm(p2 - p1), 1e-9) ** 0.5
        t3 = t2 + max(np.linalg.norm(p3 - p2), 1e-9) ** 0.5
        t = np.linspace(t1, t2, per_segment + 1)[1:, None]
        a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1
        a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
        a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
        b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2
        b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
        out.append((t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2)
    return np.vstack(out)


def _corners(points: np.ndarray) -> list[int]:
    d = np.diff(points, axis=0)
    heading = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    turn = np.abs((np.diff(heading) + 180.0) % 360.0 - 180.0)
    return [0, *[i + 1 for i in np.flatnonzero(turn > CORNER_DEG)], len(points) - 1]


def smooth_curve(points: np.ndarray) -> np.ndarray:
    """The shape as a dense curve: smooth between its sharp corners, kinked at them."""
    cut = _corners(points)
    pieces = [_catmull_rom(points[a:b + 1]) for a, b in zip(cut[:-1], cut[1:])]
    return np.vstack([pieces[0], *[p[1:] for p in pieces[1:]]])


def _arc(curve: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])


def _arc_of(curve: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Each point's arc length along ``curve``, searched forward from the previous point's
    (a closed shape ends where it starts)."""
    arc, out, start = _arc(curve), [], 0
    for p in points:
        i = start + int(np.argmin(np.linalg.norm(curve[start:] - p, axis=1)))
        out.append(arc[i])
        start = i
    return np.array(out)


def _at(curve: np.ndarray, s: np.ndarray) -> np.ndarray:
    arc = _arc(curve)
    return np.stack([np.interp(s, arc, curve[:, 0]), np.interp(s, arc, curve[:, 1])], axis=1)


def resample(curve: np.ndarray, spacing_m: float, keep: np.ndarray) -> np.ndarray:
    """Waypoints every ``spacing_m`` along ``curve``, keeping the points ``keep`` (corners)."""
    keep_s = _arc_of(curve, keep)
    marks = [keep_s[0]]
    for a, b in zip(keep_s[:-1], keep_s[1:]):
        n = max(1, int(round((b - a) / spacing_m)))
        marks.extend(np.linspace(a, b, n + 1)[1:])
    return _at(curve, np.array(marks))


def trace_along(path: np.ndarray, waypoints: np.ndarray) -> dict[str, np.ndarray]:
    """The brush moving along ``path`` at the protocol's speed; its waypoint index is the
    waypoint ahead of it (the one it is tracing toward), by arc length along ``path``."""
    arc = _arc(path)
    s = np.arange(0.0, arc[-1], SPEED_M_S * CONTROL_DT)
    xy = _at(path, s)
    wp_s = _arc_of(path, waypoints)
    index = np.clip(np.searchsorted(wp_s, s, side="right"), 1, len(waypoints) - 1)
    return {"tip_x": xy[:, 0], "tip_y": xy[:, 1], "waypoint_index": index.astype(float)}


def main(shapes: list[str]) -> None:
    print("| shape | waypoints scored against | waypoints | brush path | chatter (flips/s) "
          "| path crossings (/s) | turn reversals (/s) |")
    print("|---|---|---|---|---|---|---|")
    generated = {s.name: s for s in unseen_scenarios()}
    for name in shapes:
        env = PaintingEnv(generated.get(name, name), paint=False)
        try:
            env.reset(seed=0)
            own = np.asarray(env.waypoints, dtype=float)
        finally:
            env.close()
        curve = smooth_curve(own)
        corners = own[_corners(own)]
        spacing = float(np.median(np.linalg.norm(np.diff(own, axis=0), axis=1)))
        cuts = [(f"the shape's own (median {spacing * 1000:.1f} mm apart)", own)]
        cuts += [(f"the curve every {mm:g} mm", resample(curve, mm / 1000.0, corners))
                 for mm in SPACINGS_MM]
        for label, waypoints in cuts:
            for motion, path in (("chords", waypoints), ("curve", curve)):
                trace = trace_along(path, waypoints)
                scores = path_scores(trace, waypoints, CONTROL_DT)
                xy = np.stack([trace["tip_x"], trace["tip_y"]], axis=1)
                offset = signed_offsets(xy, waypoints, trace["waypoint_index"])
                side = np.sign(offset[np.abs(offset) > CROSSING_DEADBAND_M])
                crossings = np.count_nonzero(side[1:] != side[:-1]) / (len(xy) * CONTROL_DT)
                turns = flips({**trace, "waypoints": waypoints, "dt": CONTROL_DT})
                print(f"| {name} | {label} | {len(waypoints)} | {motion} | "
                      f"{scores['chatter']:.2f} | {crossings:.2f} | "
                      f"{turns['turn_reversals']:.2f} |")


if __name__ == "__main__":
    main(sys.argv[1:] or ["heart", "house", "spiral-1"])
