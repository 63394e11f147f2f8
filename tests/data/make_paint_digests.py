"""Re-make ``paint_digests.json``: ``python tests/data/make_paint_digests.py``.

It records, for a few full leaderboard episodes, the actions the controller sent and digests
of everything the env gave back (the painting, every observation, reward and info entry) and
the episode's scores. ``tests/scenarios/test_paint_speed_equivalence.py`` replays the actions
through the env and runs the episodes again, and asks for the same bits. It was first made
before the paint deposit and the env step were made faster (issue 38), so that work is held
to the paintings of the code before it; re-make it only after a change of behaviour on purpose
(say why in the commit).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: (controller, scenario, user, seed, protocol) of every recorded episode.
EPISODES: list[tuple[str, str, str, int, str]] = [
    ("tracer", "heart", "steps", 3, "paper"),
    ("acord", "heart", "steps", 3, "paper"),
    ("shared_autonomy", "house", "noisy-sweep", 1, "paper"),
    ("tracer", "star", "steps", 2, "open"),
    ("acord", "heart", "steps", 5, "paper-dynamic"),
]

#: The info entries the digest covers: those of the env before issue 38 that are still
#: there (the perception's entries changed with its own issue and are not compared here).
INFO_KEYS = (
    "missed_waypoints",
    "progress",
    "lift",
    "success",
    "failure",
    "waypoint_index",
    "n_waypoints",
    "tip_xy",
    "commanded_xy",
    "tip_z",
    "press",
    "pitch",
    "in_contact",
)

#: The scores compared (every float to the bit).
SCORE_KEYS = (
    "coverage",
    "consistency",
    "intent_error",
    "input_activity",
    "corrections",
    "effort",
    "style_range",
    "steps",
    "success",
    "failure",
)


def raster_digest(raster: np.ndarray) -> str:
    """sha256 of a boolean raster's shape and bits."""
    arr = np.ascontiguousarray(raster, dtype=bool)
    return hashlib.sha256(repr(arr.shape).encode() + np.packbits(arr).tobytes()).hexdigest()


class StepDigest:
    """A running sha256 over every step's observation, reward and info entries."""

    def __init__(self) -> None:
        self._h = hashlib.sha256()

    def add(
        self,
        obs: np.ndarray,
        reward: float,
        terminated: bool,
        truncated: bool,
        info: Mapping[str, Any],
    ) -> None:
        h = self._h
        h.update(np.asarray(obs, dtype=np.float32).tobytes())
        h.update(np.float64(reward).tobytes())
        h.update(bytes([terminated, truncated]))
        for key in INFO_KEYS:
            value = info[key]
            if isinstance(value, np.ndarray):
                h.update(np.asarray(value, dtype=np.float64).tobytes())
            else:
                h.update(repr(value).encode())

    def hexdigest(self) -> str:
        return self._h.hexdigest()


def replay(
    actions: Sequence[Sequence[float]], scenario: str, protocol: str, env_seed: int
) -> tuple[str, str, str]:
    """Replay ``actions`` through a fresh env: (painting, template, steps) digests."""
    from acord_bench.protocol import load_protocol
    from acord_bench.scenarios.env import PaintingEnv

    env = PaintingEnv(scenario, **load_protocol(protocol).env_kwargs())
    try:
        steps = StepDigest()
        obs, info = env.reset(seed=env_seed)
        steps.add(obs, 0.0, False, False, info)
        for action in actions:
            obs, reward, terminated, truncated, info = env.step(np.asarray(action))
            steps.add(obs, reward, terminated, truncated, info)
            if terminated or truncated:
                break
        return raster_digest(env.canvas.paint), raster_digest(env.template), steps.hexdigest()
    finally:
        env.close()


def main(out: Path | None = None) -> None:
    """Run :data:`EPISODES` and write the file (``out``: default the committed one); its
    ``made_by`` names the code of this run's start."""
    from acord_bench.provenance import capture_provenance
    from acord_bench.rollout import EpisodeSeeds, run_episode

    provenance = capture_provenance()  # the code of this run's start

    episodes = []
    for controller, scenario, user, seed, protocol in EPISODES:
        record = run_episode(controller, scenario, user, seed, protocol=protocol)
        assert record.paint is not None and record.template is not None
        actions = np.asarray(record.trace["action"], dtype=np.float64).tolist()
        env_seed = EpisodeSeeds.derive(seed).env
        painting, template, steps = replay(actions, scenario, protocol, env_seed)
        if painting != raster_digest(record.paint):
            raise SystemExit(f"{controller} on {scenario}: the replay paints differently")
        episodes.append(
            {
                "controller": controller,
                "scenario": scenario,
                "user": user,
                "seed": seed,
                "protocol": protocol,
                "env_seed": env_seed,
                "painted_px": int(np.count_nonzero(record.paint)),
                "painting": painting,
                "template": template,
                "steps_digest": steps,
                "scores": {k: record.scores[k] for k in SCORE_KEYS},
                "actions": actions,
            }
        )
    out = Path(__file__).with_name("paint_digests.json") if out is None else out
    made_by = f"tests/data/make_paint_digests.py at git {provenance.git_commit}"
    out.write_text(json.dumps({"made_by": made_by, "episodes": episodes}) + "\n", encoding="utf-8")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
