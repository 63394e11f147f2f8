"""Reliability probes of where results go: names that would leave ``--out``, and output
folders and report files that are someone else's. The results store is
:mod:`.reliability_store`.
"""

from __future__ import annotations

from typing import Any

from acord_bench.evaluation.reliability import Finished, Probe
from acord_bench.evaluation.reliability_checks import (
    exists,
    file_holds,
    inside_out,
    stdout_says,
    unchanged,
)
from acord_bench.evaluation.reliability_kit import (
    FOLDERS,
    PATHS,
    Q,
    Setup,
    _named,
    _set,
    _toml,
    api_err,
    argv,
    chain,
    episode_of,
    err,
    files,
    foreign_folder,
    line,
    ok,
    recording,
    run_first,
    study,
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
            inside_out,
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
            inside_out,
            setup=chain(line, protocol("$V/x")),
        ),
        ok(
            s,
            "scenario named ../../victim/evil",
            report_run,
            "exit 0; every file under --out",
            inside_out,
            setup=_named("../../victim/evil"),
        ),
        ok(
            s,
            "scenario named by an absolute path",
            report_run,
            "exit 0; every file under --out",
            inside_out,
            setup=_named("$V/evil"),
        ),
        ok(
            s,
            "scenario named ..",
            report_run,
            "exit 0; every file under --out",
            inside_out,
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
            inside_out,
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
            inside_out,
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
