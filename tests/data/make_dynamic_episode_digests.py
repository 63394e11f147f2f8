"""Re-make ``dynamic_episode_digests.json``: ``python tests/data/make_dynamic_episode_digests.py``.

The dynamic arm's counterpart of ``make_episode_digests.py`` (whose digest it uses): full
leaderboard episodes under ``paper-dynamic`` and ``open-dynamic``, every built-in controller,
the heart and the house, recorded before the env step and the dynamic arm's drive were made
cheaper (issue 38), so that work is held to the episodes of the code before it. The test
``tests/scenarios/test_arm_dynamics.py`` runs them again and asks for the same bits. Re-make
it only after a change of behaviour on purpose (say why in the commit).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import ModuleType

#: (controller, scenario, user, seed, protocol) of every recorded episode.
EPISODES: list[tuple[str, str, str, int, str]] = [
    ("tracer", "heart", "steps", 0, "paper-dynamic"),
    ("acord", "heart", "steps", 0, "paper-dynamic"),
    ("shared_autonomy", "house", "sweep", 1, "open-dynamic"),
    ("library", "heart", "compensating", 2, "open-dynamic"),
]


def episode_maker() -> ModuleType:
    """``make_episode_digests.py`` beside this file, as a module (its ``run`` and ``digest``)."""
    spec = importlib.util.spec_from_file_location(
        "make_episode_digests", Path(__file__).with_name("make_episode_digests.py")
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(out: Path | None = None) -> None:
    """Run :data:`EPISODES` and write the file (``out``: default the committed one); its
    ``made_by`` names the code of this run's start."""
    from acord_bench.provenance import capture_provenance
    from acord_bench.scenarios.world import PaintingWorld

    provenance = capture_provenance()  # the code of this run's start

    maker = episode_maker()
    episodes = []
    with PaintingWorld() as world:
        for controller, scenario, user, seed, protocol in EPISODES:
            got = maker.run(controller, scenario, user, seed, protocol, world)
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
            print(controller, scenario, user, seed, protocol, got["steps"], got["failure"])
    out = Path(__file__).with_name("dynamic_episode_digests.json") if out is None else out
    made_by = f"tests/data/make_dynamic_episode_digests.py at git {provenance.git_commit}"
    out.write_text(
        json.dumps({"made_by": made_by, "episodes": episodes}, indent=1) + "\n", encoding="utf-8"
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
