"""Where the open-protocol chatter comes from: corners, and the action filter
(``results/acord-open/notes.md``).

For each controller, on heart and house with the random k schedules of
``results/acord-open.md``: the chatter metric (flips/s of the across-path speed); the share
of its flips that fall within ``NEAR_MM`` of a sharp corner (a waypoint where the path turns
by more than ``CORNER_DEG``, the scripted tracer's corner rule), beside the share of all its
counted steps that lie there; the flips per second away from sharp corners; and how often a
second the brush crosses from one side of the path to the other (its signed distance to the
nearest segment changing sign; offsets under ``CROSSING_DEADBAND_M`` do not count), a weave
measure that does not depend on how finely the shape is cut into segments.

Besides the policies it measures the scripted tracer twice: as it is, and with its command
sent through the policies' low-pass filter (beta ``BETA``, x-y only, as ``--action-filter
0.8 --xy-only-smoothing`` trains it). The filtered tracer heads as exactly as the tracer, so
what it adds is what the filter alone costs at the corners.

    python docs/experiments/chatter_at_corners.py [EPISODES_PER_SHAPE] [POLICY ...]

POLICY: an ACORD run directory or manifest (default: the shipped ``acord``); ``library``
(the shipped style library, one row per style) or ``library:RUN_DIR`` (the ``--out`` of
``acord-bench train library --protocol open``; a style it lacks: the shipped policy).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from acord_bench.controllers.base import Controller, TaskInfo, UserInput
from acord_bench.evaluation.learned import SHAPES, _random_schedule, drive
from acord_bench.metrics import CHATTER_DEADBAND, across_path_speed, path_scores
from acord_bench.policies.serving import low_pass
from acord_bench.scenarios.env import observation_layout

CORNER_DEG = 25.0
NEAR_MM = 15.0
#: Offsets from the path smaller than this (m) do not count as a side of it.
CROSSING_DEADBAND_M = 0.0005
BETA = 0.8


class FilteredTracer(Controller):
    """The scripted tracer with its x-y command low-passed as a filtered policy's is."""

    name = "tracer-filtered"

    def __init__(self, beta: float = BETA) -> None:
        from acord_bench.controllers.tracer import TracerController

        super().__init__()
        self.inner, self.beta = TracerController(), beta

    def reset(self, task: TaskInfo, seed: int, choice: int | None = None) -> None:
        super().reset(task, seed, choice)
        self.inner.reset(task, seed, choice)
        self._previous = observation_layout(task.lookahead)["previous_action"]

    def act(self, obs: np.ndarray, user_input: UserInput) -> np.ndarray:
        action = self.inner.act(obs, user_input)
        return low_pass(action, obs[self._previous], self.beta, axes=(0, 1))


def turn_degrees(waypoints: np.ndarray) -> np.ndarray:
    """How far the path turns at each waypoint (deg; 0 at both ends)."""
    d = np.diff(waypoints, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    turn = np.zeros(len(waypoints))
    turn[1:-1] = np.degrees(np.arccos(np.clip(np.sum(d[:-1] * d[1:], axis=1), -1.0, 1.0)))
    return turn


def sharp_corners(waypoints: np.ndarray, min_deg: float = CORNER_DEG) -> np.ndarray:
    """The waypoints where the path turns by more than ``min_deg``."""
    return waypoints[turn_degrees(waypoints) > min_deg]


def near_corners(xy: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """For each tip position (m), whether it lies within ``NEAR_MM`` of one of ``corners``."""
    if not len(corners):
        return np.zeros(len(xy), dtype=bool)
    gap = np.linalg.norm(xy[:, None, :] - corners[None], axis=2).min(axis=1)
    return gap * 1000.0 <= NEAR_MM


def signed_offsets(xy: np.ndarray, wps: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Each tip position's signed distance (m; + left of the path) to the nearest of the
    segments around the waypoint being traced."""
    out = np.zeros(len(xy))
    for i, (p, k) in enumerate(zip(xy, index)):
        best = np.inf
        for j in range(max(1, int(k) - 2), min(len(wps), int(k) + 3)):
            a, b = wps[j - 1], wps[j]
            ab = b - a
            u = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-18), 0.0, 1.0))
            gap = p - (a + u * ab)
            dist = float(np.linalg.norm(gap))
            if dist < abs(best):
                side = float(np.sign(ab[0] * gap[1] - ab[1] * gap[0]))
                best = dist if side >= 0 else -dist
        out[i] = best
    return out


def where_flips(result: dict) -> dict[str, float]:
    xy = np.stack([result["tip_x"], result["tip_y"]], axis=1)
    wps, dt = result["waypoints"], result["dt"]
    lateral = across_path_speed(result, wps, dt)
    kept = np.flatnonzero(np.abs(lateral) > CHATTER_DEADBAND)
    signs = np.sign(lateral[kept])
    at = kept[1:][signs[1:] != signs[:-1]]
    corners = sharp_corners(wps)
    def near(steps: np.ndarray) -> np.ndarray:
        return near_corners(xy[steps + 1], corners)
    duration = len(xy) * dt
    chatter = path_scores({"tip_x": result["tip_x"], "tip_y": result["tip_y"],
                           "waypoint_index": result["waypoint_index"]}, wps, dt)["chatter"]
    flips_near = near(at)
    offset = signed_offsets(xy, wps, result["waypoint_index"])
    side = np.sign(offset[np.abs(offset) > CROSSING_DEADBAND_M])
    crossings = float(np.count_nonzero(side[1:] != side[:-1])) / duration
    return {"chatter": chatter, "crossings": crossings,
            "near_corner": float(flips_near.mean()) if len(at) else 0.0,
            "steps_near_corner": float(near(kept).mean()) if len(kept) else 0.0,
            "away": float(np.count_nonzero(~flips_near)) / duration,
            "success": float(bool(result["success"]))}


def measure(controller: Controller, episodes: int, seed: int = 1000,
            choice: int | None = None) -> dict[str, float]:
    """``choice``: a library style's menu index (the library takes no k schedule)."""
    rows = []
    for shape in SHAPES:
        for e in range(episodes):
            rng = np.random.default_rng([seed, e, len(shape)])
            inputs = _random_schedule(rng) if choice is None else (lambda t: None)
            rows.append(where_flips(drive(controller, shape, seed + e, inputs, choice=choice,
                                          protocol="open")))
    return {key: float(np.mean([r[key] for r in rows])) for key in rows[0]}


def _library(spec: str, into: Path) -> list[tuple[str, Controller, int]]:
    """``library`` (the shipped six) or ``library:RUN_DIR`` (a training run's ``<style>``
    directories; a style it lacks: the shipped policy), one entry per style."""
    from acord_bench.controllers.library import StyleLibraryController
    from acord_bench.policies.painting_task import library_from_run

    policy_dir = None
    if ":" in spec:
        policy_dir = into
        library_from_run(Path(spec.split(":", 1)[1]), policy_dir)
    controller = StyleLibraryController(policy_dir)
    return [(f"{spec} {style.name}", controller, i)
            for i, style in enumerate(controller.menu())]


def main(episodes: int, policies: list[str]) -> None:
    import tempfile

    from acord_bench.controllers.acord import AcordController
    from acord_bench.controllers.tracer import TracerController

    named: list[tuple[str, Controller, int | None]] = [
        ("scripted tracer", TracerController(), None),
        (f"tracer, filtered (beta {BETA:g}, x-y)", FilteredTracer(), None)]
    tmp = tempfile.TemporaryDirectory()
    for policy in policies or [None]:
        if policy is not None and policy.split(":", 1)[0] == "library":
            named += _library(policy, Path(tmp.name) / policy.replace("/", "_"))
            continue
        path = None if policy is None else Path(policy)
        if path is not None and path.is_dir():
            path = path / "policy.json"
        named.append((policy or "acord (shipped)", AcordController(policy=path), None))
    print(f"| controller | chatter (flips/s) | flips within {NEAR_MM:g} mm of a sharp corner "
          f"| counted steps there | flips/s away from sharp corners "
          f"| path crossings (/s) | success |")
    print("|---|---|---|---|---|---|---|")
    for name, controller, choice in named:
        m = measure(controller, episodes, choice=choice)
        print(f"| {name} | {m['chatter']:.2f} | {100 * m['near_corner']:.0f} % "
              f"| {100 * m['steps_near_corner']:.0f} % | {m['away']:.2f} "
              f"| {m['crossings']:.2f} | {100 * m['success']:.0f} % |")


if __name__ == "__main__":
    if len(sys.argv) > 1 and not sys.argv[1].isdigit():
        raise SystemExit(__doc__)
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3, sys.argv[2:])
