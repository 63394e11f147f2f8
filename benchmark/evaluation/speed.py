"""``acord-bench speed``: how fast the scene runs, measured, never asserted in tests.

The measurements are :mod:`acord_bench.evaluation.perf`'s (the env under the paper protocol
with and without paint, and the scores of one real painting); this is their short summary.
"""

from __future__ import annotations

from typing import Any

from acord_bench.provenance import describe_machine


def measure_scene_speed(
    scenario: str = "heart", *, steps: int = 2000, repeats: int = 3
) -> dict[str, Any]:
    from acord_bench.evaluation.perf import env_rate, scoring_ms

    report: dict[str, Any] = {"machine": describe_machine(), "scenario": scenario, "steps": steps}
    report["steps_per_s_painting"] = env_rate(
        paint=True, steps=steps, repeats=repeats, scenario=scenario
    )
    report["steps_per_s_no_paint"] = env_rate(
        paint=False, steps=steps, repeats=repeats, scenario=scenario
    )
    scores = scoring_ms()
    report["ms_per_consistency"] = scores["consistency_ms"]
    report["canvas_px"] = scores["canvas_px"]
    report["ms_per_step_painting"] = 1000 / report["steps_per_s_painting"]
    report["ms_per_step_no_paint"] = 1000 / report["steps_per_s_no_paint"]
    return report
