"""Re-make ``episode_digests.json``: ``python tests/data/make_episode_digests.py``.

It runs a set of full leaderboard episodes (every built-in controller, users of every input
path: steps, sweep, compensating, the noisy and laggy pilots and a few population
participants; the heart and the house; the ``paper`` and ``open`` protocols) and records, for
each, a digest of every trace entry (its dtype, shape and bytes), of the painting, of the
final info (less the canvas window) and the scores with every float as its hex. The test
``tests/benchmark/test_episode_equivalence.py`` runs them again and asks for the same bits.

It was first made before the simulated user, shared autonomy, the tracer and the rollout
loop were made cheaper (issue 38), so that work is held to the episodes of the code before
it; re-make it only after a change of behaviour on purpose (say why in the commit). The
digests are per trace entry so that a failure names what differs (the user's ``user_*``
entries, a controller's diagnostics, the env's ``tip_x``...).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

#: (controller, scenario, user, seed, protocol) of every recorded episode.
EPISODES: list[tuple[str, str, str, int, str]] = [
    *[
        (c, "heart", "steps", 0, p)
        for c in ("tracer", "shared_autonomy", "acord", "library")
        for p in ("paper", "open")
    ],
    *[
        (c, "house", "sweep", 1, p)
        for c in ("tracer", "shared_autonomy", "acord", "library")
        for p in ("paper", "open")
    ],
    *[
        (c, "heart", "compensating", 2, p)
        for c in ("tracer", "shared_autonomy", "acord", "library")
        for p in ("paper", "open")
    ],
    ("shared_autonomy", "heart", "noisy-sweep", 3, "paper"),
    ("acord", "house", "noisy-sweep", 3, "open"),
    ("shared_autonomy", "house", "laggy-return", 4, "open"),
    ("acord", "heart", "laggy-return", 4, "paper"),
    ("shared_autonomy", "heart", "population:paper:0:3", 5, "paper"),
    ("acord", "house", "population:paper:0:7", 5, "paper"),
    ("library", "heart", "population:paper:1:2", 6, "open"),
    ("tracer", "house", "population:paper:2:11", 6, "paper"),
]

#: Scores that are not a function of the episode (the machine's clock).
UNTIMED = frozenset({"wall_time_s"})


def canonical(value: Any) -> Any:
    """``value`` as JSON that compares exactly: every float as its hex (nan and the
    infinities included), arrays as nested lists, mappings with sorted string keys."""
    if isinstance(value, Mapping):
        return {str(k): canonical(value[k]) for k in sorted(value, key=str)}
    if isinstance(value, np.ndarray):
        return canonical(value.tolist())
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value).hex()
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"no canonical form for {type(value).__name__}: {value!r}")


def array_digest(value: Any) -> str:
    """sha256 of an array's dtype, shape and bytes (a trace entry, a painting)."""
    arr = np.ascontiguousarray(np.asarray(value))
    if arr.dtype == object:
        raise TypeError(f"an object array has no byte digest: {arr[:3]!r}")
    head = f"{arr.dtype.str}{arr.shape}".encode()
    return hashlib.sha256(head + arr.tobytes()).hexdigest()


def digest(record: Any) -> dict[str, Any]:
    """What is compared of one episode's record."""
    info = {k: v for k, v in record.final_info.items() if k != "view"}
    paint = None if record.paint is None else array_digest(np.packbits(record.paint))
    return {
        "steps": int(record.steps),
        "success": bool(record.success),
        "failure": record.failure,
        "total_reward": canonical(record.total_reward),
        "effort": canonical(record.effort),
        "trace": {k: array_digest(v) for k, v in sorted(record.trace.items())},
        "paint": paint,
        "final_info": canonical(info),
        "config": canonical(record.config),
        "scores": canonical({k: v for k, v in record.scores.items() if k not in UNTIMED}),
    }


def run(
    controller: str, scenario: str, user: str, seed: int, protocol: str, world: Any = None
) -> dict[str, Any]:
    """Run one recorded episode and return its digest."""
    from acord_bench.rollout import run_episode

    record = run_episode(controller, scenario, user, seed, protocol=protocol, world=world)
    return digest(record)


def main(out: Path | None = None) -> None:
    """Run :data:`EPISODES` and write the file (``out``: default the committed one); its
    ``made_by`` names the code of this run's start."""
    from acord_bench.provenance import capture_provenance
    from acord_bench.scenarios.world import PaintingWorld

    provenance = capture_provenance()  # the code of this run's start

    episodes = []
    with PaintingWorld() as world:
        for controller, scenario, user, seed, protocol in EPISODES:
            got = run(controller, scenario, user, seed, protocol, world)
            episodes.append(
                {
                    "controller": controller,
                    "scenario": scenario,
                    "user": user,
                    "seed": seed,
                    "protocol": protocol,
                    "digest": got,
                }
            )
            print(
                controller,
                scenario,
                user,
                seed,
                protocol,
                got["steps"],
                "success" if got["success"] else got["failure"],
            )
    out = Path(__file__).with_name("episode_digests.json") if out is None else out
    made_by = f"tests/data/make_episode_digests.py at git {provenance.git_commit}"
    out.write_text(
        json.dumps({"made_by": made_by, "episodes": episodes}, indent=1) + "\n", encoding="utf-8"
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
