"""``acord-bench run``: plan the sweep, run what is missing, write the leaderboard and report."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from acord_bench.errors import StoreError
from acord_bench.outputs import adopt_folder, claim_folder, md_code, safe_stem, write_text_atomic
from acord_bench.provenance import capture_provenance
from acord_bench.reports.leaderboard import console_summary, protocol_tables, write_leaderboard
from acord_bench.store import ResultsStore, lock_store
from acord_bench.sweep.engine import DEFAULT_EPISODE_TIMEOUT_S, Job, plan, run_sweep, select_rows


def default_controllers() -> list[str]:
    """Every registered controller that can be used: an installed plug-in's entry point that
    cannot (its module does not import, its class fails to load) is left out, said on
    stderr, rather than stopping the default leaderboard of every other controller (named
    with --controllers, it is an error)."""
    import sys

    from acord_bench.controllers.registry import BUILTIN, available, note_shadowed
    from acord_bench.errors import AcordBenchError
    from acord_bench.sweep.plugins import plugin_metadata

    note_shadowed(BUILTIN)
    usable = []
    for name in available():
        if name not in BUILTIN:
            try:
                plugin_metadata(name)
            except AcordBenchError as exc:
                print(
                    f"acord-bench: note: controller {name!r} (an installed entry point) is "
                    f"left out of the default controllers: {exc}; fix or uninstall its "
                    "package, or name the controllers with --controllers",
                    file=sys.stderr,
                )
                continue
        usable.append(name)
    return usable


def default_users() -> list[str]:
    from acord_bench.scenarios.users import builtin_users

    return builtin_users()


def run_leaderboard(
    *,
    out: Path,
    controllers: Sequence[str] | None = None,
    scenarios: Sequence[str] = ("heart", "house"),
    users: Sequence[str] | None = None,
    seeds: Sequence[int] = range(5),
    workers: int = 2,
    backend: str = "local",
    address: str | None = None,
    protocols: Sequence[str] = ("paper",),
    report: bool = True,
    command: str = "acord-bench run",
    progress: bool = True,
    quiet: bool = False,
    yes: bool = False,
    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT_S,
    force: bool = False,
) -> dict[str, Any]:
    if controllers:
        from acord_bench.controllers.registry import note_shadowed

        note_shadowed(controllers)
    controllers = list(controllers or default_controllers())
    users = list(users or default_users())
    jobs = plan(
        controllers, list(scenarios), users, list(seeds), protocols=list(protocols), yes=yes
    )
    prepare_out(out, force=force)
    lock = lock_store(out / "results.sqlite")
    try:
        return _run_locked(
            out,
            jobs,
            controllers,
            scenarios,
            users,
            seeds,
            workers,
            backend,
            address,
            protocols,
            report,
            command,
            progress,
            quiet,
            episode_timeout,
        )
    finally:
        lock.release()


def prepare_out(out: Path, *, force: bool = False) -> None:
    """Make ``--out`` (a folder) this run's, or say in one line why it cannot be used: a new
    or empty folder, or one an earlier ``run`` made (its marker, or its results store); a
    folder of someone else's files only with ``force``
    (:func:`acord_bench.outputs.claim_folder`)."""
    import os

    if out.is_dir() and not os.access(out, os.W_OK | os.X_OK):
        raise StoreError(
            f"--out {out} is not writable; choose another folder or fix its permissions"
        )
    claim_folder(out, force=force, ours_if=("results.sqlite", "results.sqlite.lock"), kind="run")


def _run_locked(
    out: Path,
    jobs: Sequence[Job],
    controllers: list[str],
    scenarios: Sequence[str],
    users: list[str],
    seeds: Sequence[int],
    workers: int,
    backend: str,
    address: str | None,
    protocols: Sequence[str],
    report: bool,
    command: str,
    progress: bool,
    quiet: bool,
    episode_timeout: float | None,
) -> dict[str, Any]:
    prov = capture_provenance()  # the run's: its files name the code of its start
    config = {
        "protocols": list(protocols),
        "controllers": controllers,
        "scenarios": list(scenarios),
        "users": users,
        "seeds": list(seeds),
        "workers": workers,
        "backend": backend,
        "address": address,
        "command": command,
        "versions": dict(prov.versions),
        "machine": prov.machine,
    }
    started = time.perf_counter()
    with ResultsStore(out / "results.sqlite") as store:
        adopt_folder(out, "run")  # an unmarked store's folder is a leaderboard's from now
        counts = run_sweep(
            jobs,
            store,
            workers=workers,
            backend=backend,
            address=address,
            progress=progress,
            episode_timeout=episode_timeout,
            provenance=prov,  # every row records the code of the run's start
        )
        rows = select_rows(store, jobs)
        templates = store.templates() if report else {}
    _write_config(out / "config.json", config, ran=counts["ran"])
    wall = time.perf_counter() - started
    provenance = [
        f"Command: `{command}`",
        "",
        f"Machine: {prov.machine}; {counts['ran']} episodes run now, {counts['skipped']} "
        f"already in the store; sweep wall time {wall:.1f} s with {workers} worker(s), "
        f"{backend} backend.",
        "",
        f"Protocols: {', '.join(protocols)}. "
        f"Controllers: {', '.join(controllers)}. Scenarios: {', '.join(scenarios)}. "
        f"Users: {', '.join(users)}. Seeds: {', '.join(map(str, seeds))}.",
        "",
        f"Versions: {prov.versions_line()}.",
    ]
    hashed = getattr(jobs, "hashed_labels", list)()
    if hashed:
        # two files of one name (or a name the tables keep, `all`): told apart by a content
        # hash, said here
        provenance += [
            "",
            "Named by their content (a name another file, a built-in or the tables' overall "
            "row `all` has): "
            + "; ".join(
                f"{axis} `{md_code(label)}` is `{md_code(spec)}`" for axis, label, spec in hashed
            )
            + ".",
        ]
    tables = protocol_tables(rows)
    write_leaderboard(
        rows, out, title="acord-bench leaderboard", provenance=provenance, tables=tables
    )
    if report:
        from acord_bench.reports.html import write_report
        from acord_bench.reports.leaderboard import by_protocol

        groups = by_protocol(rows)
        # A protocol's name is data (a protocol file's): its page's folder is a safe stem.
        folders = {
            p: "report" if i == 0 else f"report/{safe_stem(p)}" for i, p in enumerate(groups)
        }
        for protocol, members in groups.items():
            here = folders[protocol]
            links = [
                (f"protocol {other}", _relative(folders[other], here))
                for other in groups
                if other != protocol
            ]
            write_report(
                members,
                out,
                title=f"acord-bench leaderboard: protocol {protocol}",
                provenance=provenance,
                templates=templates,
                folder=here,
                paired=tables[protocol][1],
                links=links,
                table=tables[protocol][0],
            )
    errors = [r for r in rows if r.status != "ok"]
    if not quiet:
        # Short: the overall tables; per scenario, the paired comparisons and the pictures
        # are in the files.
        print(console_summary(rows, tables))
        for r in errors[:10]:
            verb = "could not run" if r.status == "error" else "failed"
            print(f"episode {r.key} {verb}: {_first_line(r.failure)}")
        if len(errors) > 10:
            print(
                f"... and {len(errors) - 10} more episodes that did not finish (listed in "
                f"{out / 'report' / 'index.html' if report else out / 'results.sqlite'})"
            )
        # what a resumed run did: a user (and the reliability probes) can tell "resumed,
        # nothing to do" from "ran it all again"
        print(
            f"{counts['ran']} episodes run now, {counts['skipped']} already in the store "
            f"({wall:.1f} s)"
        )
        print(
            f"per scenario and paired comparisons: {out / 'leaderboard.md'}; figures: "
            + ", ".join(str(out / f"pareto_{safe_stem(p)}.png") for p in tables)
            + f"; tables: {out / 'results.csv'}, {out / 'paired.csv'}"
            + (f"; report: {out / 'report' / 'index.html'}" if report else "")
            + f"; every episode: acord-bench export {out} --format csv --out FILE"
        )
    return {"counts": counts, "wall_time_s": wall, "rows": rows}


#: What a config.json says of the sweep itself (the rest says who ran it, where and how).
_MATRIX = ("protocols", "controllers", "scenarios", "users", "seeds")


def _write_config(path: Path, config: dict[str, Any], *, ran: int) -> None:
    """Write the run's resolved config, unless nothing ran and the file already describes the
    same matrix: a run that changed nothing leaves it as it was."""
    if ran == 0 and path.is_file():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = None
        if isinstance(old, dict) and all(old.get(k) == config[k] for k in _MATRIX):
            return
    write_text_atomic(path, json.dumps(config, indent=2) + "\n")


def _first_line(text: str | None) -> str:
    lines = (text or "").strip().splitlines()
    return lines[0][:200] if lines else ""


def _relative(target: str, here: str) -> str:
    """The URL of folder ``target``'s index.html from a page in folder ``here``."""
    import os

    return os.path.relpath(f"{target}/index.html", here)
