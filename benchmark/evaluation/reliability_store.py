"""Reliability probes of the results store: damaged, foreign, locked and shared stores, a row
to retry, a scenario moved or changed, and sweeps interrupted (SIGKILL then the same command,
SIGTERM, Ctrl-C) or a manifest edited under a stored key.
"""

from __future__ import annotations

import os
from typing import Any

from acord_bench.evaluation.reliability import Probe, RightResult
from acord_bench.evaluation.reliability_checks import (
    all_of,
    file_holds,
    json_out,
    no_leftovers,
    one_line_error,
    stdout_says,
)
from acord_bench.evaluation.reliability_kit import (
    STORE,
    Q,
    Setup,
    _house,
    api_ok,
    argv,
    chain,
    cut,
    err,
    files,
    hold_lock,
    ok,
    run_first,
    scenario_file,
    sql,
    symlink,
    write,
)


def store_probes() -> list[Probe]:
    s = STORE
    run = ("run", *Q, "--out", "$S/out")
    made = run_first(*run)
    store = ("out/results.sqlite",)

    def damaged(name: str, setup: Setup, says: str) -> Probe:
        return err(
            s,
            name,
            run,
            says,
            setup=setup,
            mine=store,
            writes=("out/.acord-bench", "out/results.sqlite.lock"),
        )

    return [
        damaged(
            "store from a newer schema",
            chain(
                made, sql(store[0], "UPDATE meta SET value = '99' WHERE name = 'schema_version'")
            ),
            "newer acord-bench",
        ),
        damaged(
            "row with an unknown status",
            chain(made, sql(store[0], "UPDATE episodes SET status = 'maybe'")),
            "status 'maybe'",
        ),
        damaged(
            "row with scores that are not JSON",
            chain(made, sql(store[0], "UPDATE episodes SET scores = '{not json'")),
            "does not parse",
        ),
        damaged(
            "row with scores of the wrong type",
            chain(made, sql(store[0], "UPDATE episodes SET scores = '[1, 2]'")),
            "wrong type",
        ),
        damaged(
            "result row without one of its scores",
            chain(
                made,
                sql(store[0], "UPDATE episodes SET scores = json_remove(scores, '$.coverage')"),
            ),
            "has no coverage among its scores",
        ),
        damaged(
            "result row with a score of text",
            chain(
                made,
                sql(
                    store[0], "UPDATE episodes SET scores = json_set(scores, '$.coverage', 'high')"
                ),
            ),
            "DELETE FROM episodes WHERE key",
        ),
        damaged("empty store", files(out__results_dot_sqlite=b""), "move it aside"),
        damaged(
            "garbage store",
            files(out__results_dot_sqlite=os.urandom(5000)),
            "not an SQLite database",
        ),
        damaged("truncated store", chain(made, cut(store[0], 0.5)), "truncated"),
        damaged(
            "foreign SQLite file",
            sql(store[0], "CREATE TABLE t (x)"),
            "not an acord-bench results store",
        ),
        err(
            s,
            "store is a folder",
            run,
            "results.sqlite",
            setup=lambda sb: (sb.s / "out" / "results.sqlite").mkdir(parents=True) and None,
            writes=("out/.acord-bench", "out/results.sqlite.lock"),
        ),
        err(
            s,
            "second sweep on one store",
            run,
            "in use by another sweep",
            setup=chain(made, hold_lock("out/results.sqlite")),
            mine=store,
            writes=("out/results.sqlite.lock",),
        ),
        err(
            s,
            "symlinked --out shares the lock",
            ("run", *Q, "--out", "$S/alias"),
            "in use by another sweep",
            setup=chain(symlink("alias", "real"), hold_lock("real/results.sqlite")),
            writes=("real",),
        ),
        ok(
            s,
            "harness error row retried",
            run,
            "exit 0; 1 episodes run now, 0 already",
            stdout_says("1 episodes run now, 0 already"),
            setup=chain(
                made,
                sql(
                    store[0],
                    "UPDATE episodes SET status = 'error', "
                    "failure = 'OSError: simulated harness error'",
                ),
            ),
        ),
        ok(
            s,
            "same content, other path",
            ("run", *Q[:2], "--scenarios", "$S/house.toml", *Q[4:], "--out", "$S/out"),
            "exit 0; 0 episodes run now, 1 already",
            stdout_says("0 episodes run now, 1 already"),
            setup=chain(made, write({"house.toml": lambda sb: _house()})),
        ),
        ok(
            s,
            "changed content, same name",
            ("run", *Q[:2], "--scenarios", "house,$S/s.toml", *Q[4:], "--out", "$S/out"),
            "exit 0; 1 run, 1 already; two rows in results.csv",
            all_of(
                stdout_says("1 episodes run now, 1 already"),
                file_holds("out/results.csv", "house#"),
            ),
            setup=chain(made, scenario_file("scale = 1.0", "scale = 0.9")),
        ),
        Probe(
            "SIGKILL of the parent, then the same command",
            s,
            RightResult(
                f"the resume finishes: {_BIG_EPISODES} rows, {_BIG_EPISODES} keys, results.csv "
                "as a clean run's; no process left",
                all_of(json_out(_killed_and_resumed), no_leftovers),
            ),
            code=_KILL,
            timeout_s=400,
            writes=("out", "clean"),
            shown=f"acord-bench run ({_BIG_EPISODES} episodes, 2 workers), SIGKILL once 3 "
            "are done, the same command again, and a clean run",
        ),
        Probe(
            "SIGTERM during a sweep",
            s,
            RightResult(
                "exit 143, one line: interrupted, what finished is kept; no process left",
                all_of(one_line_error("interrupted (SIGTERM)", "kept in"), no_leftovers),
                code=143,
            ),
            code=_SIGNAL.format(signal="SIGTERM"),
            timeout_s=300,
            shown=f"acord-bench run ({_BIG_EPISODES} episodes, 2 workers), SIGTERM once 3 are done",
        ),
        Probe(
            "Ctrl-C during a sweep",
            s,
            RightResult(
                "exit 130, one line: interrupted, what finished is kept; no process left",
                all_of(one_line_error("interrupted (Ctrl-C)", "kept in"), no_leftovers),
                code=130,
            ),
            code=_SIGNAL.format(signal="SIGINT"),
            timeout_s=300,
            shown=f"acord-bench run ({_BIG_EPISODES} episodes, 2 workers), SIGINT to its "
            "process group once 3 are done",
        ),
        api_ok(
            s,
            "sweep script without the __main__ guard",
            "import json, sqlite3, subprocess, sys\n"
            "done = subprocess.run([sys.executable, 'sweep.py'], capture_output=True, text=True)\n"
            "rows = sqlite3.connect(done.stdout.split()[0]).execute("
            "'SELECT COUNT(*) FROM episodes').fetchone()[0]\n"
            "print(json.dumps({'rc': done.returncode, 'rows': rows, "
            "'said': done.stderr.strip().splitlines()[-1]}))",
            "it stops at once, says how to fix it; no episode stored as the controller's failure",
            json_out(
                lambda d: (
                    d["rc"] != 0 and d["rows"] == 0 and '__name__ == "__main__"' in d["said"],
                    f"exit {d['rc']}, {d['rows']} rows stored: {d['said'][:160]}...",
                )
            ),
            setup=files(sweep_dot_py=_UNGUARDED),
            writes=("out",),
            timeout_s=120,
            shown="python sweep.py: run_sweep (tracer, 3 episodes, 2 workers) at the top level "
            'of a script, no `if __name__ == "__main__":`',
        ),
        api_ok(
            s,
            "edited manifest setting is a new key",
            "import json, shutil\nfrom pathlib import Path\n"
            "from acord_bench.controllers.acord import AcordController\n"
            "from acord_bench.policies.serving import shipped_policy_path\n"
            "src = Path(shipped_policy_path('acord-paper'))\n"
            "[shutil.copy(src.with_suffix(x), Path('$S/out') / ('acord-paper' + x)) "
            "for x in ('.json', '.pt')]\n"
            "copy = Path('$S/out/acord-paper.json')\n"
            "before = AcordController.fingerprint(policy=copy)\n"
            "data = json.loads(copy.read_text())\n"
            "data.setdefault('extra', {})['action_filter'] = 0.123\n"
            "copy.write_text(json.dumps(data))\n"
            "after = AcordController.fingerprint(policy=copy)\n"
            "print(json.dumps({'before': before, 'after': after}))",
            "the fingerprint (in every row's key) changes",
            json_out(
                lambda d: (
                    d["before"] != d["after"],
                    f"{d['before'][:19]}... became {d['after'][:19]}...",
                )
            ),
            setup=lambda sb: (sb.s / "out").mkdir() and None,
            shown="python -c: AcordController.fingerprint(policy=COPY) of a copy of the "
            "shipped acord-paper policy, before and after setting extra.action_filter "
            "= 0.123 in its manifest",
        ),
    ]


#: A sweep at a script's top level: each worker Python starts imports it again (into a store
#: of its own, so the import does not wait on the sweep's, held), whose sweep cannot start.
_UNGUARDED = """\
import tempfile
from pathlib import Path
from acord_bench.store import ResultsStore
from acord_bench.sweep.engine import plan, run_sweep
Path("out").mkdir(exist_ok=True)
db = Path(tempfile.mkdtemp(dir="out")) / "results.sqlite"
print(db, flush=True)
with ResultsStore(db) as store:
    run_sweep(plan(["tracer"], ["heart"], ["steady"], [0, 1, 2]), store, workers=2,
              progress=False)
"""


_BIG = list(
    argv(
        "run --controllers tracer,shared_autonomy --scenarios heart,house",
        "--users steady --seeds 10 --workers 2 --no-report",
    )
)


#: The episodes of :data:`_BIG` (long enough, about 15 s, for a signal to land mid-sweep).
_BIG_EPISODES = 40


#: Waits until the sweep's progress bar shows 3 episodes done (the store is held exclusively
#: while the workers live, so it cannot be read from outside until the sweep ends).
_WAIT = """\
import json, os, re, signal, sqlite3, subprocess, sys, time
# Ctrl-C as a terminal gives it: a report started in the background (nohup, `&`) has SIGINT
# ignored, and an ignored signal stays ignored across exec, so the sweep would never see it.
signal.signal(signal.SIGINT, signal.SIG_DFL)
def started(cmd):
    p = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                         start_new_session=True)
    seen, deadline = b"", time.monotonic() + 200
    while max(map(int, re.findall(rb"(\\d+)/@N@\\b", seen)), default=0) < 3:
        chunk = os.read(p.stderr.fileno(), 4096)
        if not chunk or time.monotonic() > deadline:  # say so: the probe itself failed
            sys.stderr.write("probe: no signal sent, the sweep's progress never showed 3 "
                             "episodes done: " + seen[-300:].decode(errors="replace"))
            os.killpg(p.pid, signal.SIGKILL)
            sys.exit(3)
        seen += chunk
    return p, seen
def run(out):
    return [sys.executable, "-m", "acord_bench.cli", *@BIG@, "--out", out]
"""


_SIGNAL = (
    _WAIT
    + """\
p, seen = started(run("$S/out"))
if "{signal}" == "SIGINT":
    os.killpg(p.pid, signal.SIGINT)
else:
    p.send_signal(signal.{signal})
rest = p.communicate(timeout=120)[1]
sys.stderr.write((seen + rest).decode(errors="replace"))
sys.exit(p.returncode if p.returncode >= 0 else 128 - p.returncode)
"""
)


_KILL = (
    _WAIT
    + """\
def stored(path):
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        return db.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM episodes").fetchone()
p, _ = started(run("$S/out"))
p.kill()
p.wait()
time.sleep(3)
again = subprocess.run(run("$S/out"), capture_output=True, text=True)
clean = subprocess.run(run("$S/clean"), capture_output=True, text=True)
same = open("$S/out/results.csv").read() == open("$S/clean/results.csv").read()
n, keys = stored("$S/out/results.sqlite")
print(json.dumps({"resume": again.returncode, "clean": clean.returncode, "rows": n,
                  "keys": keys, "same_csv": same}))
"""
)


_WAIT, _SIGNAL, _KILL = (
    x.replace("@BIG@", repr(_BIG)).replace("@N@", str(_BIG_EPISODES))
    for x in (_WAIT, _SIGNAL, _KILL)
)


def _killed_and_resumed(d: dict[str, Any]) -> tuple[bool, str]:
    right = (
        d["resume"] == 0
        and d["clean"] == 0
        and d["rows"] == d["keys"] == _BIG_EPISODES
        and d["same_csv"]
    )
    return right, (
        f"resume exit {d['resume']}; {d['rows']} rows, {d['keys']} keys; "
        f"results.csv {'byte-identical to' if d['same_csv'] else 'differs from'} "
        "the clean run's"
    )
