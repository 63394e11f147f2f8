"""The shipped learned controllers as the benchmark sees them: full episodes through the one
episode loop (:func:`~acord_bench.rollout.run_episode`: paint model, coverage, consistency,
intent error) with simulated slider and menu users, and what training each cost, from its
shipped manifest. Part of ``acord-bench learned-report`` (:mod:`.learned_report`); the
controllers' own measurements are :mod:`.learned`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from acord_bench.evaluation.learned import SHAPES
from acord_bench.scenarios.styles import load_styles


def runner_episodes(
    users_acord: Sequence[str],
    users_library: Sequence[str],
    seeds: Sequence[int],
    protocol: str = "paper",
) -> list[dict[str, Any]]:
    """Full benchmark episodes (paint model, scoring) through the one episode loop."""
    from acord_bench.rollout import run_episode

    rows = []
    for controller, users in (("acord", users_acord), ("library", users_library)):
        for shape in SHAPES:
            for user in users:
                for seed in seeds:
                    s = run_episode(controller, shape, user, seed, protocol=protocol).scores
                    rows.append(
                        {
                            "controller": controller,
                            "shape": shape,
                            "user": user,
                            "seed": seed,
                            "success": s["success"],
                            "failure": s["failure"],
                            "coverage": s["coverage"],
                            "consistency": s["consistency"],
                            "intent_error": s["intent_error"],
                            "style_range": s["style_range"],
                        }
                    )
    return rows


def training_costs(protocol: str = "paper") -> list[dict[str, Any]]:
    from acord_bench.policies.serving import (
        acord_policy_name,
        library_policy_name,
        read_manifest,
        shipped_policy_path,
    )

    names = [acord_policy_name(protocol)]
    for style in load_styles().names():
        # Where no paper-protocol library policy ships, the controller uses the open one.
        name = library_policy_name(style, protocol)
        if not shipped_policy_path(name + ".json").is_file():
            name = library_policy_name(style)
        names.append(name)
    rows = []
    for name in names:
        manifest, _ = read_manifest(shipped_policy_path(name))
        training = manifest["training"]
        wall = float(training["wall_time_s"] or float("nan"))
        rows.append(
            {
                "policy": name,
                "steps": training["steps"],
                "wall_time_s": wall,
                "cpu_minutes": wall / 60.0,
                "steps_per_s": training["steps"] / wall,
                "command": training["command"],
                "seed": training["seed"],
                "protocol": manifest.get("extra", {}).get("protocol", "open"),
            }
        )
    return rows
