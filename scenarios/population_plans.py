"""Drawing a participant's painting plan: the plan kind by weight, and the intent table it
makes (the kinds: :mod:`acord_bench.scenarios.population`; their fields:
:data:`~acord_bench.scenarios.population_file.PLAN_FIELDS`). A new plan kind is a branch of
:func:`draw_plan` and an entry of ``PLAN_FIELDS``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from acord_bench.errors import BadArgumentError
from acord_bench.scenarios.population_file import PlanTable, free_style_grid, preset_distances
from acord_bench.scenarios.styles import StyleSpace


def _free_style(plan: PlanTable, rng: np.random.Generator) -> dict[str, float]:
    return {
        "press_mm": round(plan.press_mm.draw(rng), 3),
        "pitch_deg": round(plan.pitch_deg.draw(rng), 3),
    }


def _far_enough(plan: PlanTable, styles: StyleSpace, last: dict[str, float]) -> dict[str, float]:
    """Where 100 draws all landed nearer a preset than ``min_preset_distance`` (a far region
    that small): the style of the ranges nearest the last draw that is far enough, so that a
    'between' participant never paints a preset (the last draw was kept whatever it was)."""
    mm_deg, physical = free_style_grid(plan)
    far = preset_distances(physical, styles) >= plan.min_preset_distance
    if not far.any():  # the file's check passed for the built-in styles, not these
        raise BadArgumentError(
            f"a 'between' plan's min_preset_distance {plan.min_preset_distance:g} cannot be met "
            "with these styles: no style of its press_mm and pitch_deg ranges is that far from "
            "every preset; lower it or widen the ranges"
        )
    scale = np.array([np.ptp(plan.press_mm.bounds) or 1.0, np.ptp(plan.pitch_deg.bounds) or 1.0])
    wanted = np.array([last["press_mm"], last["pitch_deg"]])
    pick = mm_deg[far][int(np.argmin(np.linalg.norm((mm_deg[far] - wanted) / scale, axis=1)))]
    return {"press_mm": round(float(pick[0]), 3), "pitch_deg": round(float(pick[1]), 3)}


def _style(plan: PlanTable, rng: np.random.Generator, styles: StyleSpace) -> dict[str, Any]:
    """A preset (with probability ``preset_share``) or a free style; two draws always."""
    u, pick = rng.random(), rng.random()
    free = _free_style(plan, rng)
    if u < plan.preset_share:
        return {
            "style": styles.names()[min(len(styles.names()) - 1, int(pick * len(styles.names())))]
        }
    return free


def _physical(entry: dict[str, Any], styles: StyleSpace) -> np.ndarray:
    if "style" in entry:
        return styles.normalise(styles.get(entry["style"]).as_array())
    return styles.normalise(
        np.array([entry["press_mm"] / 1000.0, math.radians(entry["pitch_deg"])])
    )


def draw_plan(
    plans: list[PlanTable], rng: np.random.Generator, styles: StyleSpace
) -> tuple[PlanTable, dict[str, Any]]:
    """The plan kind drawn by weight, and the intent table it makes."""
    weights = np.array([p.weight for p in plans], dtype=float)
    plan = plans[
        int(
            np.searchsorted(np.cumsum(weights) / weights.sum(), rng.random(), side="right").clip(
                0, len(plans) - 1
            )
        )
    ]
    names = styles.names()
    preset = names[min(len(names) - 1, int(rng.random() * len(names)))]
    kind = plan.kind
    if kind == "preset":
        return plan, {
            "kind": "steady",
            "style": preset,
            "description": f"the {preset} preset the whole way",
        }
    if kind == "between":
        presets = np.array([styles.normalise(styles.get(n).as_array()) for n in names])
        free = _free_style(plan, rng)  # up to 100 draws
        for _ in range(99):
            if (
                np.linalg.norm(presets - _physical(free, styles), axis=1).min()
                >= plan.min_preset_distance
            ):
                break
            free = _free_style(plan, rng)
        else:
            free = _far_enough(plan, styles, free)
        return plan, {"kind": "between", **free, "description": "a style none of the presets has"}
    if kind in ("steps", "sweep"):
        n = (plan.changes.draw(rng) + 1) if kind == "steps" else plan.keys.draw(rng)
        places = np.sort(rng.random(max(0, n - 1)))
        ats = [0.0, *[round(float(0.05 + 0.9 * x), 4) for x in places]]
        entries = []
        for at in ats:
            style = _style(plan, rng, styles) if kind == "steps" else _free_style(plan, rng)
            entries.append({"at": at, **style})
        if kind == "sweep":
            ats = [round(float(x), 4) for x in np.linspace(0.0, 1.0, n)]
            entries = [{**e, "at": a} for e, a in zip(entries, ats)]
        entries = _strictly_increasing(entries)
        key = "steps" if kind == "steps" else "keys"
        return plan, {
            "kind": kind,
            key: entries,
            "description": f"{len(entries) - 1} changes along the path"
            if kind == "steps"
            else f"a sweep through {len(entries)} styles",
        }
    if kind == "return":
        first, other = _style(plan, rng, styles), _style(plan, rng, styles)
        at = round(plan.at.draw(rng), 4)
        back = round(min(0.95, at + plan.away.draw(rng)), 4)
        return plan, {
            "kind": "steps",
            "steps": [{"at": 0.0, **first}, {"at": at, **other}, {"at": back, **first}],
            "description": "a style, another, and back to the first",
        }
    if kind == "wide-narrow":
        pitches: dict[float, list[str]] = {}
        for n_ in names:
            pitches.setdefault(round(styles.get(n_).pitch, 9), []).append(n_)
        groups = [
            sorted(g, key=lambda s: styles.get(s).press) for g in pitches.values() if len(g) >= 2
        ]
        group = groups[min(len(groups) - 1, int(rng.random() * len(groups)))]
        period = round(plan.period.draw(rng), 4)
        return plan, {
            "kind": "wide-narrow",
            "narrow": group[0],
            "wide": group[-1],
            "period": period,
            "description": "a stroke swelling and thinning",
        }
    if kind == "dots":
        return plan, {
            "kind": "dots",
            "style": preset,
            "period": round(plan.period.draw(rng), 4),
            "lift_fraction": round(plan.lift_fraction.draw(rng), 4),
            "lift_mm": round(plan.lift_mm.draw(rng), 3),
            "description": f"a dotted line at {preset}",
        }
    # compensating
    base = _style(plan, rng, styles)
    rule = {key: round(d.draw(rng), 4) for key, d in sorted(plan.rule.items())}
    return plan, {
        "kind": "compensating",
        **base,
        **rule,
        "description": "watches the stroke against the red line and keeps it covered",
    }


def _strictly_increasing(entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = [entries[0]]
    for e in entries[1:]:
        if e["at"] > out[-1]["at"]:
            out.append(e)
    return out


__all__ = ["draw_plan"]
