"""Reliability probes of plug-in controllers that misbehave in every way a process can (hang,
exit, crash, spawn children, patch the scoring, write to the store, fail at import), and of the
Ray backend's addresses.
"""

from __future__ import annotations

import json
import time
from typing import Any

from acord_bench.evaluation.reliability import Finished, Probe
from acord_bench.evaluation.reliability_checks import (
    all_of,
    process_alive,
    rows,
    stdout_says,
    sweep_rows,
)
from acord_bench.evaluation.reliability_kit import (
    PLUGINS,
    RAY,
    Q,
    argv,
    chain,
    err,
    ok,
    plugins,
    run_first,
)


def plugin_probes() -> list[Probe]:
    s = PLUGINS

    def sweep(*controllers: str, extra: tuple[str, ...] = ()) -> tuple[str, ...]:
        return (
            "run",
            "--controllers",
            ",".join(controllers),
            "--scenarios",
            "house",
            "--users",
            "steady",
            "--seeds",
            "1",
            "--workers",
            "1",
            "--no-report",
            *extra,
            "--out",
            "$S/out",
        )

    clean = argv(
        "run --controllers tracer --scenarios house --users steady",
        "--seeds 2 --workers 1 --no-report --out $S/clean",
    )

    def same_as_clean(done: Finished) -> tuple[bool, str]:
        def scores(store: str) -> dict[tuple[str, int], dict[str, Any]]:
            return {
                (r["scenario"], r["seed"]): {
                    k: v for k, v in json.loads(r["scores"]).items() if k != "wall_time_s"
                }
                for r in rows(done, store)
                if r["controller"] == "tracer"
            }

        mixed, reference = scores("out/results.sqlite"), scores("clean/results.sqlite")
        right = bool(reference) and mixed == reference
        return right, (
            "the tracer's rows equal a clean run's"
            if right
            else f"the tracer's rows differ from a clean run's ({len(mixed)} rows)"
        )

    return [
        err(
            s,
            "raises at import (episode)",
            argv("episode --controller badimport:X --out $S/out"),
            "importing module 'badimport' failed with RuntimeError: plug-in broken at import",
            setup=plugins,
        ),
        err(
            s,
            "raises at import (run)",
            sweep("badimport:X", "tracer"),
            "plug-in broken at import",
            setup=plugins,
        ),
        err(
            s,
            "sys.exit at import (run)",
            sweep("exitimport:X", "tracer"),
            "importing module 'exitimport' called sys.exit(3) (a bug in the plug-in)",
            setup=plugins,
        ),
        err(
            s,
            "sys.exit at import (episode)",
            argv("episode --controller exitimport:X --out $S/out"),
            "importing module 'exitimport' called sys.exit(3) (a bug in the plug-in)",
            setup=plugins,
        ),
        err(
            s,
            "sys.exit in its constructor (episode)",
            argv("episode --controller relplug:ExitsInInit --out $S/out"),
            "its constructor called sys.exit(5)",
            setup=plugins,
        ),
        err(
            s,
            "raises in its constructor (episode)",
            argv("episode --controller relplug:BadInit --out $S/out"),
            "its constructor raised RuntimeError: no such device",
            setup=plugins,
        ),
        ok(
            s,
            "raises in its constructor (run)",
            sweep("relplug:BadInit", "tracer"),
            "exit 1 (an episode could not run: the tables have a hole); the plug-in's row an "
            "error saying why (not a result: run again next sweep), the tracer's ok",
            sweep_rows({"relplug:BadInit": ("error", "no such device"), "tracer": ("ok", "")}),
            setup=plugins,
            code=1,
        ),
        ok(
            s,
            "raises in act (episode)",
            argv("episode --controller relplug:Raises --scenario house --out $S/out"),
            "exit 0; the episode failed saying why",
            stdout_says("plug-in bug in act"),
            setup=plugins,
        ),
        ok(
            s,
            "raises in act (run)",
            sweep("relplug:Raises", "tracer"),
            "exit 0; its row says the error, the tracer's ok",
            sweep_rows({"relplug:Raises": ("ok", "plug-in bug in act"), "tracer": ("ok", "")}),
            setup=plugins,
        ),
        ok(
            s,
            "hangs in act",
            sweep("relplug:Hangs", "tracer", extra=("--episode-timeout", "10")),
            "exit 0; its row failed: timeout; the tracer's ok",
            sweep_rows({"relplug:Hangs": ("failed", "timeout"), "tracer": ("ok", "")}),
            setup=plugins,
            timeout_s=120,
        ),
        ok(
            s,
            "sys.exit in act (run)",
            sweep("relplug:Exits", "tracer"),
            "exit 0; its row failed: sys.exit(4); the tracer's ok",
            sweep_rows({"relplug:Exits": ("failed", "sys.exit(4)"), "tracer": ("ok", "")}),
            setup=plugins,
        ),
        err(
            s,
            "sys.exit in act (episode)",
            argv("episode --controller relplug:Exits --scenario house --out $S/out"),
            "called sys.exit(4)",
            setup=plugins,
        ),
        ok(
            s,
            "os._exit in act",
            sweep("relplug:OsExits", "tracer"),
            "exit 0; its row failed: exited with status 7; the tracer's ok",
            sweep_rows({"relplug:OsExits": ("failed", "status 7"), "tracer": ("ok", "")}),
            setup=plugins,
        ),
        ok(
            s,
            "segfault in act, two workers",
            argv(
                "run --controllers relplug:Segv,tracer --scenarios house --users steady",
                "--seeds 2 --workers 2 --no-report --out $S/out",
            ),
            "exit 0; its rows failed: SIGSEGV; the tracer's ok",
            sweep_rows({"relplug:Segv": ("failed", "SIGSEGV"), "tracer": ("ok", "")}),
            setup=plugins,
        ),
        ok(
            s,
            "SIGKILLs itself",
            sweep("relplug:Killed", "tracer"),
            "exit 0; its row failed: SIGKILL; the tracer's ok",
            sweep_rows({"relplug:Killed": ("failed", "SIGKILL"), "tracer": ("ok", "")}),
            setup=plugins,
        ),
        ok(
            s,
            "returns NaN",
            sweep("relplug:NaNAct", "tracer"),
            "exit 0; its row says the action is not finite",
            sweep_rows({"relplug:NaNAct": ("ok", "not finite"), "tracer": ("ok", "")}),
            setup=plugins,
        ),
        ok(
            s,
            "returns the wrong shape",
            sweep("relplug:WrongShape", "tracer"),
            "exit 0; its row says the action's shape",
            sweep_rows({"relplug:WrongShape": ("ok", "shape (3,)"), "tracer": ("ok", "")}),
            setup=plugins,
        ),
        *(
            ok(
                s,
                name,
                sweep(f"relplug:{cls}", "tracer"),
                what,
                sweep_rows({f"relplug:{cls}": ("ok", words), "tracer": ("ok", "")}),
                setup=plugins,
            )
            for name, cls, what, words in (
                (
                    "returns text",
                    "TextAct",
                    "exit 0; its row says the action is not numeric (text is not read as numbers)",
                    "not numeric (it holds <U1",
                ),
                (
                    "returns an object whose conversion raises",
                    "UnreadableAct",
                    "exit 0; its row (a result, not a harness error) says why",
                    "array conversion exploded",
                ),
                (
                    "input_kind is no input kind",
                    "BadKind",
                    "exit 0; its row names the input kinds",
                    "input_kind 'telepathy' is not one of",
                ),
                (
                    "menu() raises",
                    "MenuRaises",
                    "exit 0; its row says menu raised",
                    "menu raised RuntimeError",
                ),
            )
        ),
        ok(
            s,
            "diagnostics() raise (episode)",
            argv("episode --controller relplug:DiagRaises --scenario house --out $S/out"),
            "exit 0; the episode failed saying why",
            stdout_says("diagnostics raised RuntimeError: diag broke"),
            setup=plugins,
        ),
        ok(
            s,
            "spawns a child process",
            sweep("relplug:Spawns", "tracer"),
            "exit 0; the child it left is gone with its worker",
            all_of(
                sweep_rows({"relplug:Spawns": ("ok", ""), "tracer": ("ok", "")}),
                lambda d: _children_gone(d, "out/pids.txt"),
            ),
            setup=plugins,
            env=(("RELPLUG_PIDS", "$S/out/pids.txt"),),
        ),
        ok(
            s,
            "patches scoring",
            argv(
                "run --controllers tracer,relplug:PatchesScoring --scenarios house",
                "--users steady --seeds 2 --workers 1 --no-report --out $S/out",
            ),
            "exit 0; the tracer's scores as in a clean run",
            same_as_clean,
            setup=chain(plugins, run_first(*clean)),
            writes=("out",),
            timeout_s=150,
        ),
        ok(
            s,
            "writes to the store",
            argv(
                "run --controllers tracer,relplug:WritesStore --scenarios house",
                "--users steady --seeds 2 --workers 1 --no-report --out $S/out",
            ),
            "exit 0; the tracer's rows as in a clean run",
            same_as_clean,
            setup=chain(plugins, run_first(*clean)),
            env=(("RELPLUG_STORE", "$S/out/results.sqlite"),),
            timeout_s=150,
        ),
        err(
            s,
            "fingerprint() hangs",
            sweep("relplug:SlowPrint"),
            "took longer than 60 s",
            setup=plugins,
            timeout_s=150,
        ),
        err(s, "fingerprint() raises", sweep("relplug:BadPrint"), "no weights here", setup=plugins),
    ]


def _children_gone(done: Finished, rel: str) -> tuple[bool, str]:
    pids = [int(x) for x in done.path(rel).read_text(encoding="utf-8").split()]
    time.sleep(0.5)
    alive = [p for p in pids if process_alive(p)]
    return bool(pids) and not alive, (
        f"{len(alive)} of {len(pids)} children still alive"
        if alive
        else f"its {len(pids)} child(ren) gone"
    )


def ray_probes() -> list[Probe]:
    s = RAY
    return [
        err(
            s,
            "--address without --backend ray",
            ["run", *Q, "--address", "127.0.0.1:6379", "--out", "$S/out"],
            "give it with --backend ray",
            writes=(),
        ),
        err(
            s,
            "--backend ray --address of nothing",
            ["run", *Q, "--backend", "ray", "--address", "127.0.0.1:1", "--out", "$S/out"],
            "nothing answers at the Ray address",
            timeout_s=60,
        ),
        err(
            s,
            "--backend ray --address that is no address",
            ["run", *Q, "--backend", "ray", "--address", "not an address", "--out", "$S/out"],
            "is not host:port",
            timeout_s=60,
        ),
    ]
