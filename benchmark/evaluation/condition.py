"""``acord-bench condition-report``: one controller on every scenario x user, in detail.

Where the leaderboard compares controllers, this shows one of them per user: a scores table
(means with 95% CIs over seeds), and for a few showcase episodes the painting and the plot
of its style (and goal belief, where the controller has one) against the user's intent.
"""

from __future__ import annotations

import math
import tempfile
from collections import defaultdict
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from acord_bench.metrics import METRICS
from acord_bench.outputs import md_text, safe_stem
from acord_bench.provenance import capture_provenance
from acord_bench.reports.leaderboard import mean_ci, metric_value

if TYPE_CHECKING:
    from acord_bench.sweep.job import Job


def _labels(jobs: Iterable[Job]) -> tuple[dict[str, str], dict[str, str]]:
    """Each scenario and user as given (a name, or a file's path) -> the name its rows carry:
    the scenario's own name (``line``, ``heart#1a2b3c4d`` where a file's heart is not the
    built-in one), the user as given unless its name is ambiguous."""
    scenarios: dict[str, str] = {}
    users: dict[str, str] = {}
    for job in jobs:
        scenarios.setdefault(job.scenario, job.scenario_label or job.scenario)
        users.setdefault(job.user, job.user_label or job.user)
    return scenarios, users


def _showcase_labels(
    controller: str, showcase: Sequence[tuple[str, str]], scenarios: dict[str, str]
) -> list[tuple[str, str, str, str]]:
    """Each showcase pair as given, with its names: a scenario of the tables keeps the name
    its table has; another one is named as a sweep of it alone would name it."""
    from acord_bench.sweep.engine import plan

    out = []
    for scenario, user in showcase:
        job = plan([controller], [scenario], [user], [0])[0]
        name = scenarios.get(scenario, job.scenario_label or job.scenario)
        out.append((scenario, user, name, job.user_label or job.user))
    return out


def _folder_name(scenario: str, user: str, taken: dict[str, tuple[str, str]]) -> str:
    """The showcase episode's folder under the report's: a file name from its two names (a
    scenario given by path is named, so its pictures stay beside the report), with ``-2``,
    ``-3``... where another pair's names gave the same one (``a_b`` x ``c``, ``a`` x ``b_c``).
    ``taken`` holds the folders named so far."""
    base = name = f"{safe_stem(scenario)}_{safe_stem(user)}"
    n = 1
    while taken.setdefault(name, (scenario, user)) != (scenario, user):
        n += 1
        name = f"{base}-{n}"
    return name


#: The showcase of the default run: the heart with stepped styles, the house with dots.
SHOWCASE: tuple[tuple[str, str], ...] = (("heart", "steps"), ("house", "dots"))


def default_showcase(scenarios: Sequence[str], users: Sequence[str]) -> list[tuple[str, str]]:
    """The episodes a report shows painted: :data:`SHOWCASE`'s pairs that the run holds,
    else its first two scenarios, each with the first user the run has (of ``steps``,
    ``dots``, then the run's own order)."""
    pairs = [(s, u) for s, u in SHOWCASE if s in scenarios and u in users]
    if pairs:
        return pairs
    preferred = [u for u in ("steps", "dots") if u in users] + list(users)
    return [(s, preferred[0]) for s in list(scenarios)[:2]] if preferred else []


def write_condition_report(
    controller: str,
    out_md: Path,
    *,
    scenarios: Sequence[str] = ("heart", "house"),
    users: Sequence[str] | None = None,
    seeds: Sequence[int] = range(5),
    showcase: Sequence[tuple[str, str]] | None = None,
    workers: int = 2,
    command: str = "",
) -> Path:
    """Run ``controller`` on every scenario x user x seed and the ``showcase`` (scenario,
    user) episodes at seed 0, and write the report to ``out_md``, its pictures in the folder
    beside it of the report's stem. A scenario (or user) is a built-in's name or a file's
    path: the report names it as the leaderboard does (the scenario's own name) and says
    which file a name came from. ``showcase`` defaults to :func:`default_showcase`."""
    from acord_bench.reports.episode_files import write_episode
    from acord_bench.rollout import run_episode
    from acord_bench.scenarios.users import builtin_users
    from acord_bench.store import ResultsStore
    from acord_bench.sweep.engine import plan, run_sweep, select_rows

    users = list(dict.fromkeys(users or builtin_users()))
    scenarios = list(dict.fromkeys(scenarios))
    if showcase is None:
        showcase = default_showcase(scenarios, users)
    provenance = capture_provenance()  # the code this report runs is the code of its start
    jobs = plan([controller], scenarios, users, list(seeds))
    scenario_names, user_names = _labels(jobs)
    shows = _showcase_labels(controller, list(dict.fromkeys(showcase)), scenario_names)
    with tempfile.TemporaryDirectory() as tmp, ResultsStore(Path(tmp) / "r.sqlite") as store:
        run_sweep(jobs, store, workers=workers, provenance=provenance)
        rows = select_rows(store, jobs)

    per_cell: dict[tuple[str, str], dict[str, dict[int, float]]] = defaultdict(
        lambda: defaultdict(dict)
    )
    failures: dict[tuple[str, str], list[str]] = defaultdict(list)
    for r in rows:
        for key in (m.name for m in METRICS):
            value = metric_value(r, key)  # a harness error is no result: left out
            if not math.isnan(value):
                per_cell[(r.scenario, r.user)][key][r.seed] = value
        if r.status != "ok" or not r.scores.get("success"):
            failures[(r.scenario, r.user)].append(f"seed {r.seed}: {r.failure}")

    pictures = out_md.parent / out_md.stem
    shown = []
    taken: dict[str, tuple[str, str]] = {}
    for scenario, user, scenario_name, user_name in shows:
        folder = pictures / _folder_name(scenario_name, user_name, taken)
        result = run_episode(controller, scenario, user, seed=0)
        write_episode(result, folder)
        shown.append((scenario, scenario_name, user_name, folder))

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
    files = {}  # name -> the files it came from, for the sections' notes
    for scenario, name in scenario_names.items():
        if name != scenario:
            files.setdefault(name, []).append(scenario)
    for name in dict.fromkeys(scenario_names.values()):
        lines += [f"## {md_text(name)}", ""]
        if name in files:
            lines += ["From " + ", ".join(md_text(f) for f in files[name]) + ".", ""]
        lines += [
            "| user | " + " | ".join(m.title for m in METRICS) + " |",
            "|---|" + "---|" * len(METRICS),
        ]
        for user in dict.fromkeys(user_names.values()):
            cells = per_cell[(name, user)]
            lines.append(
                f"| {md_text(user)} | "
                + " | ".join(mean_ci(list(cells[m.name].values())).fmt() for m in METRICS)
                + " |"
            )
        bad = {u: failures[(name, u)] for u in user_names.values() if failures[(name, u)]}
        if bad:
            lines += [""] + [f"- failed, {md_text(u)}: {'; '.join(v)}" for u, v in bad.items()]
        lines.append("")
    lines += ["## Showcase episodes (seed 0)", ""]
    for scenario, scenario_name, user_name, folder in shown:
        rel = folder.relative_to(out_md.parent).as_posix()
        source = f" (from {md_text(scenario)})" if scenario != scenario_name else ""
        lines += [
            f"### {md_text(scenario_name)}, user {md_text(user_name)}{source}",
            "",
            f"![painting]({rel}/painting.png) ![style and belief]({rel}/style.png)",
            "",
            f"Trace: [{rel}/trace.csv]({rel}/trace.csv)",
            "",
        ]
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.write_text("\n".join(lines), encoding="utf-8")
    return out_md
