"""``acord-bench run``: plan the sweep, run what is missing, write the leaderboard and report."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from acord_bench.errors import StoreError
from acord_bench.provenance import code_versions, describe_machine
from acord_bench.reports.leaderboard import protocol_tables, write_leaderboard
from acord_bench.sweep.engine import (
    DEFAULT_EPISODE_TIMEOUT_S,
    Job,
    plan,
    run_sweep,
    select_rows,
)
from acord_bench.sweep.store import ResultsStore, lock_store


def default_controllers() -> list[str]:
    from acord_bench.controllers.registry import available

    return list(available())


def default_users() -> list[str]:
    from acord_bench.scenarios.users import builtin_users

    return builtin_users()


def run_leaderboard(*, out: Path, controllers: Sequence[str] | None = None,
                    scenarios: Sequence[str] = ("heart", "house"),
                    users: Sequence[str] | None = None, seeds: Sequence[int] = range(5),
                    workers: int = 2, backend: str = "local", address: str | None = None,
                    protocols: Sequence[str] = ("paper",),
                    report: bool = True, command: str = "acord-bench run",
                    progress: bool = True, quiet: bool = False, yes: bool = False,
                    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT_S,
                    ) -> dict[str, Any]:
    controllers = list(controllers or default_controllers())
    users = list(users or default_users())
    jobs = plan(controllers, list(scenarios), users, list(seeds), protocols=list(protocols),
                yes=yes)
    prepare_out(out)
    lock = lock_store(out / "results.sqlite")
    try:
        return _run_locked(out, jobs, controllers, scenarios, users, seeds, workers, backend,
                           address, protocols, report, command, progress, quiet,
                           episode_timeout)
    finally:
        lock.release()


def prepare_out(out: Path) -> None:
    """Make ``--out`` (a folder), or say in one line why it cannot be used."""
    import os

    if out.exists() and not out.is_dir():
        raise StoreError(f"--out {out} is an existing file, not a folder; choose a folder "
                         "(it is created if missing)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError(f"cannot create --out {out}: {exc.strerror or exc}; choose another "
                         "folder") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise StoreError(f"--out {out} is not writable; choose another folder or fix its "
                         "permissions")


def _run_locked(out: Path, jobs: Sequence[Job], controllers: list[str],
                scenarios: Sequence[str], users: list[str], seeds: Sequence[int],
                workers: int, backend: str, address: str | None, protocols: Sequence[str],
                report: bool, command: str, progress: bool, quiet: bool,
                episode_timeout: float | None) -> dict[str, Any]:
    config = {"protocols": list(protocols), "controllers": controllers,
              "scenarios": list(scenarios), "users": users,
              "seeds": list(seeds), "workers": workers, "backend": backend,
              "address": address, "command": command, "versions": code_versions(),
              "machine": describe_machine()}
    (out / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    started = time.perf_counter()
    with ResultsStore(out / "results.sqlite") as store:
        counts = run_sweep(jobs, store, workers=workers, backend=backend, address=address,
                           progress=progress, episode_timeout=episode_timeout)
        rows = select_rows(store, jobs)
        templates = store.templates() if report else {}
    wall = time.perf_counter() - started
    provenance = [
        f"Command: `{command}`",
        "",
        f"Machine: {describe_machine()}; {counts['ran']} episodes run now, {counts['skipped']} "
        f"already in the store; sweep wall time {wall:.1f} s with {workers} worker(s), "
        f"{backend} backend.",
        "",
        f"Protocols: {', '.join(protocols)}. "
        f"Controllers: {', '.join(controllers)}. Scenarios: {', '.join(scenarios)}. "
        f"Users: {', '.join(users)}. Seeds: {', '.join(map(str, seeds))}.",
        "",
        "Versions: " + ", ".join(f"{k} {v}" for k, v in code_versions().items()) + ".",
    ]
    tables = protocol_tables(rows)
    text = write_leaderboard(rows, out, title="acord-bench leaderboard", provenance=provenance,
                             tables=tables)
    if report:
        from acord_bench.reports.html import write_report
        from acord_bench.reports.leaderboard import by_protocol

        groups = by_protocol(rows)
        folders = {p: "report" if i == 0 else f"report/{p}" for i, p in enumerate(groups)}
        for protocol, members in groups.items():
            here = folders[protocol]
            links = [(f"protocol {other}", _relative(folders[other], here))
                     for other in groups if other != protocol]
            write_report(members, out, title=f"acord-bench leaderboard: protocol {protocol}",
                         provenance=provenance, templates=templates, folder=here,
                         paired=tables[protocol][1], links=links,
                         table=tables[protocol][0])
    errors = [r for r in rows if r.status != "ok"]
    if not quiet:
        print(text)
        for r in errors:
            verb = "could not run" if r.status == "error" else "failed"
            print(f"episode {r.key} {verb}: {r.failure}")
        print(f"wrote {out / 'leaderboard.md'}, {out / 'results.csv'}"
              + (f", {out / 'report' / 'index.html'}" if report else ""))
    return {"counts": counts, "wall_time_s": wall, "rows": rows}


def _relative(target: str, here: str) -> str:
    """The URL of folder ``target``'s index.html from a page in folder ``here``."""
    import os

    return os.path.relpath(f"{target}/index.html", here)
