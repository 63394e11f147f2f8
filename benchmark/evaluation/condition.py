"""``acord-bench condition-report``: one controller on every scenario x user, in detail.

Where the leaderboard compares controllers, this shows one of them per user: a scores table
(means with 95% CIs over seeds), and for a few showcase episodes the painting and the plot
of its style (and goal belief, where the controller has one) against the user's intent.
"""

from __future__ import annotations

import tempfile
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

from acord_bench.metrics import METRICS
from acord_bench.provenance import capture_provenance
from acord_bench.reports.leaderboard import mean_ci


def write_condition_report(
    controller: str,
    out_md: Path,
    *,
    scenarios: Sequence[str] = ("heart", "house"),
    users: Sequence[str] | None = None,
    seeds: Sequence[int] = range(5),
    showcase: Sequence[tuple[str, str]] = (("heart", "steps"), ("house", "dots")),
    workers: int = 2,
    command: str = "",
) -> Path:
    from acord_bench.reports.episode_files import write_episode
    from acord_bench.rollout import run_episode
    from acord_bench.scenarios.users import builtin_users
    from acord_bench.store import ResultsStore
    from acord_bench.sweep.engine import plan, run_sweep, select_rows

    users = list(users or builtin_users())
    provenance = capture_provenance()  # the code this report runs is the code of its start
    jobs = plan([controller], list(scenarios), users, list(seeds))
    with tempfile.TemporaryDirectory() as tmp, ResultsStore(Path(tmp) / "r.sqlite") as store:
        run_sweep(jobs, store, workers=workers)
        rows = select_rows(store, jobs)

    per_cell: dict[tuple[str, str], dict[str, dict[int, float]]] = defaultdict(
        lambda: defaultdict(dict)
    )
    failures: dict[tuple[str, str], list[str]] = defaultdict(list)
    for r in rows:
        for key in (m.name for m in METRICS):
            value = r.scores.get(key) if r.status == "ok" else (0.0 if key == "success" else None)
            if value is not None:
                per_cell[(r.scenario, r.user)][key][r.seed] = float(value)
        if r.status != "ok" or not r.scores.get("success"):
            failures[(r.scenario, r.user)].append(f"seed {r.seed}: {r.failure}")

    pictures = out_md.parent / out_md.stem
    shown = []
    for scenario, user in showcase:
        result = run_episode(controller, scenario, user, seed=0)
        folder = pictures / f"{scenario}_{user}"
        write_episode(result, folder)
        shown.append((scenario, user, folder))

    lines = [
        f"# {controller}: every user on every shape",
        "",
        f"Made by `{command or f'acord-bench condition-report --controller {controller}'}`"
        f" on {provenance.machine}.",
        "",
        f"Seeds {', '.join(map(str, seeds))}; means with 95% confidence intervals over "
        "seeds (± half-width). Versions: " + provenance.versions_line() + ".",
        "",
    ]
    for scenario in scenarios:
        lines += [
            f"## {scenario}",
            "",
            "| user | " + " | ".join(m.title for m in METRICS) + " |",
            "|---|" + "---|" * len(METRICS),
        ]
        for user in users:
            cells = per_cell[(scenario, user)]
            lines.append(
                f"| {user} | "
                + " | ".join(mean_ci(list(cells[m.name].values())).fmt() for m in METRICS)
                + " |"
            )
        bad = {u: failures[(scenario, u)] for u in users if failures[(scenario, u)]}
        if bad:
            lines += [""] + [f"- failed, {u}: {'; '.join(v)}" for u, v in bad.items()]
        lines.append("")
    lines += ["## Showcase episodes (seed 0)", ""]
    for scenario, user, folder in shown:
        rel = folder.relative_to(out_md.parent)
        lines += [
            f"### {scenario}, user {user}",
            "",
            f"![painting]({rel}/painting.png) ![style and belief]({rel}/style.png)",
            "",
            f"Trace: [{rel}/trace.csv]({rel}/trace.csv)",
            "",
        ]
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.write_text("\n".join(lines))
    return out_md
