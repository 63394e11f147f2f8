"""Reliability probes of where results go: names that would leave ``--out``, output folders and
report files that are someone else's, and damaged, foreign, locked or interrupted results
stores (a signal mid-sweep, a killed sweep resumed).
"""

from __future__ import annotations

import os
from typing import Any

from acord_bench.evaluation.reliability import Finished, Probe, RightResult
from acord_bench.evaluation.reliability_kit import (
    FOLDERS,
    PATHS,
    STORE,
    Q,
    Setup,
    _house,
    _inside_out,
    _named,
    _set,
    _toml,
    all_of,
    api_err,
    api_ok,
    argv,
    chain,
    cut,
    episode_of,
    err,
    exists,
    file_holds,
    files,
    foreign_folder,
    hold_lock,
    json_out,
    line,
    no_leftovers,
    ok,
    one_line_error,
    recording,
    run_first,
    scenario_file,
    sql,
    stdout_says,
    study,
    symlink,
    unchanged,
    write,
)
from acord_bench.evaluation.reliability_sources import SCRIPT


def path_probes() -> list[Probe]:
    s = PATHS
    report_run = argv(
        "run --controllers tracer --scenarios $S/s.toml --users steady",
        "--seeds 1 --workers 1 --out $S/out",
    )
    study_args = argv(
        "--direct --script $S/script.toml --controllers acord --scenarios $S/line.toml",
        "--no-questions --speed max --out $S/out",
    )
    study_files = chain(line, files(script_dot_toml=SCRIPT))

    def protocol(name: str) -> Setup:
        return write(
            {"p.toml": lambda sb: f'[protocol]\nname = {_toml(name, sb)}\nxy = "reference"\n'}
        )

    def user(name: str) -> Setup:
        return write(
            {
                "u.toml": lambda sb: (
                    f'[user]\nname = {_toml(name, sb)}\npersona = "careful"\nintent = "steady"\n'
                )
            }
        )

    def study_id(participant: str) -> Probe:
        return err(
            s,
            f"participant id {participant!r}",
            ["study", f"--participant={participant}", *study_args],
            "is not allowed",
            setup=study_files,
        )

    return [
        ok(
            s,
            "protocol named ../../victim",
            argv(
                "run --controllers tracer --scenarios $S/line.toml --users steady",
                "--seeds 1 --workers 1 --protocol paper,$S/p.toml --out $S/out",
            ),
            "exit 0; every file under --out",
            _inside_out,
            setup=chain(line, protocol("../../victim")),
        ),
        ok(
            s,
            "protocol named by an absolute path",
            argv(
                "run --controllers tracer --scenarios $S/line.toml --users steady",
                "--seeds 1 --workers 1 --protocol $S/p.toml --out $S/out",
            ),
            "exit 0; every file under --out",
            _inside_out,
            setup=chain(line, protocol("$V/x")),
        ),
        ok(
            s,
            "scenario named ../../victim/evil",
            report_run,
            "exit 0; every file under --out",
            _inside_out,
            setup=_named("../../victim/evil"),
        ),
        ok(
            s,
            "scenario named by an absolute path",
            report_run,
            "exit 0; every file under --out",
            _inside_out,
            setup=_named("$V/evil"),
        ),
        ok(
            s,
            "scenario named ..",
            report_run,
            "exit 0; every file under --out",
            _inside_out,
            setup=_named(".."),
        ),
        ok(
            s,
            "user named ../../victim/u",
            argv(
                "run --controllers tracer --scenarios $S/line.toml --users $S/u.toml",
                "--seeds 1 --workers 1 --out $S/out",
            ),
            "exit 0; every file under --out",
            _inside_out,
            setup=chain(line, user("../../victim/u")),
        ),
        ok(
            s,
            "episode of a scenario named ../../../victim/x",
            episode_of("$S/s.toml"),
            "exit 0; its files in --out",
            exists("out/painting.png", "out/scores.json"),
            setup=_named("../../../victim/x"),
        ),
        ok(
            s,
            "trace of a scenario named /abs",
            argv("trace --scenario $S/s.toml --out $S/out"),
            "exit 0; its files in --out",
            exists("out/painting.png"),
            setup=_named("$V/x"),
        ),
        ok(
            s,
            "recording named ../../victim/r",
            argv(
                "run --controllers acord --scenarios $S/line.toml --users $S/rec.json",
                "--seeds 1 --workers 1 --out $S/out",
            ),
            "exit 0; every file under --out",
            _inside_out,
            setup=recording(_set("name", value="../../victim/r")),
        ),
        study_id("../../x"),
        study_id("/tmp/abs"),
        study_id(".."),
        study_id("P1\u202e"),
        study_id("-P1"),
        err(
            s,
            "play participant ../x",
            argv(
                "play --controller acord --participant ../x --direct --script $S/script.toml",
                "--out $S/out",
            ),
            "is not allowed",
            setup=study_files,
        ),
        api_err(
            s,
            "participant id with NUL",
            "from acord_bench.human.study import check_participant\ncheck_participant('P1\\x00')",
            "is not allowed",
        ),
    ]


def folder_probes() -> list[Probe]:
    s = FOLDERS
    mine = ("out/notes.txt",)
    theirs = foreign_folder()

    def report_refused(name: str, args: tuple[str, ...], **kw: Any) -> Probe:
        return err(
            s,
            f"{name} over the user's file",
            [*args, "--out", "$S/mine.md"],
            "was not written by acord-bench",
            mine=("mine.md",),
            writes=(),
            setup=kw.pop("setup", files(mine_dot_md="# my notes\n")),
            **kw,
        )

    def resume_check(done: Finished) -> tuple[bool, str]:
        return stdout_says("0 episodes run now, 1 already")(done)

    return [
        err(
            s,
            "run into the user's folder",
            ["run", *Q, "--out", "$S/out"],
            "did not make",
            setup=foreign_folder(names=("notes.txt", "leaderboard.md", "config.json")),
            mine=("out/notes.txt", "out/leaderboard.md", "out/config.json"),
            writes=(),
        ),
        ok(
            s,
            "run --force into the user's folder",
            ["run", *Q, "--force", "--out", "$S/out"],
            "exit 0; the board written, the user's other files kept",
            exists("out/leaderboard.md", "out/results.csv"),
            setup=theirs,
            mine=mine,
        ),
        err(
            s,
            "episode into the user's folder",
            episode_of(),
            "did not make",
            setup=theirs,
            mine=mine,
            writes=(),
        ),
        ok(
            s,
            "episode --force into the user's folder",
            episode_of("house", "steady", "--force"),
            "exit 0; its files written, the user's kept",
            exists("out/painting.png"),
            setup=theirs,
            mine=mine,
        ),
        err(
            s,
            "trace into the user's folder",
            argv("trace --scenario house --out $S/out"),
            "did not make",
            setup=theirs,
            mine=mine,
            writes=(),
        ),
        ok(
            s,
            "trace --force into the user's folder",
            argv("trace --scenario house --force --out $S/out"),
            "exit 0; its files written, the user's kept",
            exists("out/painting.png"),
            setup=theirs,
            mine=mine,
        ),
        err(
            s,
            "--out is a file",
            ["run", *Q, "--out", "$S/afile"],
            "is an existing file",
            setup=files(afile="x"),
            mine=("afile",),
            writes=(),
        ),
        err(
            s,
            "--out under a file",
            ["run", *Q, "--out", "$S/afile/sub"],
            "cannot create",
            setup=files(afile="x"),
            mine=("afile",),
            writes=(),
        ),
        err(
            s,
            "--out cannot be made",
            ["run", *Q, "--out", "/proc/acord-out"],
            "cannot create",
            writes=(),
        ),
        err(
            s,
            "--out not permitted",
            ["run", *Q, "--out", "/sys/acord-out"],
            "cannot create",
            writes=(),
        ),
        ok(
            s,
            "a resumed run",
            ["run", *Q, "--out", "$S/out"],
            "exit 0; 0 episodes run now, 1 already",
            resume_check,
            setup=run_first("run", *Q, "--out", "$S/out"),
        ),
        ok(
            s,
            "config.json not rewritten by a run that changes nothing",
            ["run", *Q[:-3], "--workers", "2", "--no-report", "--out", "$S/out"],
            "exit 0; config.json untouched",
            unchanged("out/config.json"),
            setup=run_first("run", *Q, "--out", "$S/out"),
        ),
        ok(
            s,
            "a run over a pre-marker store folder",
            ["run", *Q, "--out", "$S/out"],
            "exit 0; its own store resumed",
            resume_check,
            setup=chain(
                run_first("run", *Q, "--out", "$S/out"),
                lambda sb: (sb.s / "out" / ".acord-bench").unlink(),
            ),
        ),
        report_refused("scene-report", ("scene-report", "--no-speed")),
        report_refused("condition-report", argv("condition-report --controller tracer")),
        report_refused("validity-report", ("validity-report",)),
        report_refused("sweep-report", ("sweep-report",)),
        report_refused("dynamics-report", ("dynamics-report",)),
        report_refused("unseen-report", ("unseen-report",)),
        report_refused("ablation-report", ("ablation-report", "--render-only")),
        report_refused("reliability-report", ("reliability-report",)),
        err(
            s,
            "study-report over the user's file",
            argv("study-report $S/study --fit none --out $S/mine.md"),
            "--force",
            setup=chain(study(), files(mine_dot_md="# my notes\n")),
            mine=("mine.md",),
            writes=(),
        ),
        ok(
            s,
            "study-report --force over the user's file",
            argv("study-report $S/study --fit none --force --out $S/mine.md"),
            "exit 0; the file replaced by the report",
            file_holds("mine.md", "# Study report"),
            setup=chain(study(), files(mine_dot_md="# my notes\n")),
            writes=("mine.md", "mine_img"),
        ),
        err(
            s,
            "a report's figures folder holds the user's files",
            argv("unseen-report --out $S/r.md"),
            "the report's folder",
            setup=foreign_folder("r"),
            mine=("r/notes.txt",),
            writes=(),
        ),
        err(
            s,
            "report --out is a folder",
            argv("scene-report --no-speed --out $S/dir"),
            "is a folder",
            setup=foreign_folder("dir"),
            mine=("dir/notes.txt",),
            writes=(),
        ),
        err(
            s,
            "baseline over the user's file",
            argv("baseline --out $S/mine.json"),
            "not a consistency baseline",
            setup=files(mine_dot_json='{"mine": 1}\n'),
            mine=("mine.json",),
            writes=(),
        ),
        err(
            s,
            "speed --out over the user's file",
            argv("speed --scenario house --steps 5 --out $S/mine.json"),
            "--force",
            setup=files(mine_dot_json='{"mine": 1}\n'),
            mine=("mine.json",),
            writes=(),
        ),
        err(
            s,
            "train into the user's folder",
            argv("train acord --steps 5 --no-progress --out $S/out"),
            "did not make",
            setup=foreign_folder(names=("notes.txt", "policy.json")),
            mine=("out/notes.txt", "out/policy.json"),
            writes=(),
            timeout_s=180,
        ),
        err(
            s,
            "play into the user's folder",
            argv(
                "play --controller acord --scenario $S/line.toml --direct",
                "--script $S/script.toml --no-questions --speed max --out $S/out",
            ),
            "did not make",
            setup=chain(line, files(script_dot_toml=SCRIPT), theirs),
            mine=mine,
            writes=(),
        ),
        err(
            s,
            "play over its own earlier session",
            argv(
                "play --controller acord --scenario $S/line.toml --direct",
                "--script $S/script.toml --no-questions --speed max --out $S/rec",
            ),
            "already holds a recorded session",
            setup=chain(
                line,
                files(script_dot_toml=SCRIPT),
                run_first(
                    *argv(
                        "play --controller acord --scenario $S/line.toml --direct",
                        "--script $S/script.toml --no-questions --speed max --out $S/rec",
                    )
                ),
            ),
            mine=("rec/recording.json", "rec/painting.png"),
            writes=(),
        ),
    ]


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
                "exit 130, one line: interrupted, what finished is kept; no process left",
                all_of(one_line_error("interrupted (SIGTERM)", "kept in"), no_leftovers),
                code=130,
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
