"""Command-line faults the reliability probes found: ``speed --out`` replaced a file of the
user's, and a plug-in's ``sys.exit`` (in ``act``, at import, in its constructor) ended the
command with the plug-in's exit status and no word."""

from __future__ import annotations

import json
import os
import textwrap
from pathlib import Path

import pytest

from acord_bench.cli import main

EXITS = textwrap.dedent("""
    import sys
    from acord_bench.controllers.tracer import TracerController

    class Exits(TracerController):
        name = "exits"
        def act(self, obs, user_input):
            sys.exit(4)

    class ExitsInInit(TracerController):
        name = "exits_in_init"
        def __init__(self, **kwargs):
            sys.exit(5)

    class Base(TracerController):
        name = "base"
        def act(self, obs, user_input):
            raise BaseException("not an Exception")

    class Lists(TracerController):
        name = "lists"
        def act(self, obs, user_input):
            return [0.0, 0.0, 0.005, 0.0]
""")


def _errors(capsys) -> list[str]:  # noqa: ANN001
    return [
        x
        for x in capsys.readouterr().err.splitlines()
        if x.strip() and not x.startswith("pybullet build time")
    ]


def test_speed_never_replaces_a_file_it_did_not_write(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    mine = tmp_path / "mine.json"
    mine.write_text('{"mine": 1}\n', encoding="utf-8")
    assert main(["speed", "--scenario", "house", "--steps", "5", "--out", str(mine)]) == 2
    (line,) = _errors(capsys)
    assert "was not written by acord-bench" in line and "--force" in line
    assert mine.read_text(encoding="utf-8") == '{"mine": 1}\n'
    ours = tmp_path / "speed.json"
    for _ in range(2):  # its own file is written again
        assert main(["speed", "--scenario", "house", "--steps", "5", "--out", str(ours)]) == 0
    assert '"steps_per_s_painting"' in ours.read_text(encoding="utf-8")
    assert (
        main(["speed", "--scenario", "house", "--steps", "5", "--force", "--out", str(mine)]) == 0
    )
    assert '"steps_per_s_painting"' in mine.read_text(encoding="utf-8")


@pytest.fixture()
def exits_plugin(tmp_path: Path, monkeypatch) -> str:  # noqa: ANN001
    (tmp_path / "exits_plugin.py").write_text(EXITS, encoding="utf-8")
    (tmp_path / "exits_at_import.py").write_text("import sys\nsys.exit(3)\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return "exits_plugin:Exits"


def test_a_plugins_sys_exit_in_episode_is_one_clear_line(
    tmp_path: Path, exits_plugin: str, capsys
) -> None:  # noqa: ANN001
    out = tmp_path / "out"
    code = main(["episode", "--controller", exits_plugin, "--scenario", "house", "--out", str(out)])
    (line,) = _errors(capsys)
    assert code == 2 and f"controller '{exits_plugin}' called sys.exit(4)" in line
    assert not (out / "scores.json").exists()


@pytest.mark.parametrize(
    "spec, says",
    [
        ("exits_at_import:X", "importing module 'exits_at_import' called sys.exit(3)"),
        ("exits_plugin:ExitsInInit", "its constructor called sys.exit(5)"),
    ],
)
def test_a_plugins_sys_exit_at_import_or_in_its_constructor_is_one_line(
    tmp_path: Path, exits_plugin: str, spec: str, says: str, capsys
) -> None:  # noqa: ANN001
    code = main(
        ["episode", "--controller", spec, "--scenario", "house", "--out", str(tmp_path / "out")]
    )
    (line,) = _errors(capsys)
    assert code == 2 and says in line and "a bug in the plug-in" in line


def test_train_never_trains_into_a_folder_of_the_users_files(tmp_path, capsys) -> None:  # noqa: ANN001
    from acord_bench.cli import main

    out = tmp_path / "mine"
    out.mkdir()
    (out / "policy.json").write_text("my own notes", encoding="utf-8")
    code = main(["train", "acord", "--steps", "5", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "did not make" in err
    assert "--force" not in err  # train's --force ships a policy: no way into the folder
    assert (out / "policy.json").read_text(encoding="utf-8") == "my own notes"
    assert sorted(p.name for p in out.iterdir()) == ["policy.json"]
    code = main(["train", "acord", "--steps", "5", "--resume", "--out", str(tmp_path / "new")])
    assert code == 2 and "holds no training checkpoint" in capsys.readouterr().err


@pytest.mark.parametrize("learner", ["acord", "library"])
def test_a_training_seed_past_what_the_generators_take_is_refused_by_name(
    learner: str, tmp_path: Path, capsys
) -> None:  # noqa: ANN001
    """numpy's and torch's generators take seeds below 2**32: a larger one is refused as the
    argument, before anything trains (it was a ValueError from torch mid-set-up)."""
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exited:
        main(["train", learner, "--steps", "5", "--seed", str(2**32), "--out", str(out)])
    assert exited.value.code == 2
    err = capsys.readouterr().err
    assert "--seed" in err and "from 0 to 4294967295" in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    "spec, says",
    [
        (
            "exits_plugin:Exit",
            "module 'exits_plugin' has no attribute 'Exit'. Did you mean 'Exits'",
        ),
        ("exits_plugin:Exits.nope", "'exits_plugin:Exits' has no attribute 'nope'."),
        ("exits_plugin.py:Exits", "name the module as Python imports it, not its file"),
        ("raising_getattr:X", "looking up 'X' in module 'raising_getattr' raised RuntimeError"),
    ],
)
def test_a_plugin_spec_that_names_nothing_says_what_to_write(
    tmp_path: Path, exits_plugin: str, spec: str, says: str, capsys
) -> None:  # noqa: ANN001
    raising = "def __getattr__(name):\n    raise RuntimeError('module getattr exploded')\n"
    (tmp_path / "raising_getattr.py").write_text(raising, encoding="utf-8")
    code = main(
        ["episode", "--controller", spec, "--scenario", "house", "--out", str(tmp_path / "out")]
    )
    (line,) = _errors(capsys)
    assert code == 2 and says in line, line


def test_learned_report_never_replaces_a_report_of_the_users(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """learned-report wrote DIR/acord.md over a file of the user's, with no --force."""
    (tmp_path / "acord.md").write_text("# my notes\n", encoding="utf-8")
    code = main(
        ["learned-report", "--out", str(tmp_path), "--sections", "training", "--no-throughput"]
    )
    assert code == 2 and "was not written by acord-bench" in capsys.readouterr().err
    assert (tmp_path / "acord.md").read_text(encoding="utf-8") == "# my notes\n"
    code = main(["learned-report", "--out", str(tmp_path / "new"), "--sections", "nosuch"])
    assert code == 2 and "--sections: unknown ['nosuch']" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


def test_perf_claims_its_json_before_measuring_and_reads_only_a_whole_report(
    tmp_path: Path,
    capsys,  # noqa: ANN001
) -> None:
    mine = tmp_path / "mine.json"
    mine.write_text("my numbers\n", encoding="utf-8")
    code = main(["perf", "--json", str(mine), "--quick", "--no-ray", "--no-training"])
    assert code == 2 and "is not a perf report acord-bench wrote" in capsys.readouterr().err
    assert mine.read_text(encoding="utf-8") == "my numbers\n"
    partial = tmp_path / "partial.json"
    partial.write_text('{"machine": "x"}', encoding="utf-8")
    code = main(["perf", "--from", str(partial), "--page", str(tmp_path / "p.md")])
    assert code == 2 and "is not a complete perf report" in capsys.readouterr().err
    assert not (tmp_path / "p.md").exists()


def test_dynamics_report_names_an_unknown_user_before_any_episode(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    out = tmp_path / "d.md"
    argv = [
        "dynamics-report",
        "--users",
        "nosuch",
        "--seeds",
        "1",
        "--no-transfer",
        "--out",
        str(out),
    ]
    assert main([*argv, "--no-progress"]) == 2
    assert "unknown user 'nosuch'" in capsys.readouterr().err
    assert not out.exists()


def test_a_failed_command_leaves_no_folder_it_made_for_nothing(
    tmp_path: Path, exits_plugin: str, capsys
) -> None:  # noqa: ANN001
    """The --out folders a refused command made (and their new parents) go again when they
    hold nothing but the marker; a folder that was there before, or holds anything else,
    stays."""
    new = tmp_path / "new" / "deeper"
    args = ["episode", "--controller", "exits_at_import:X", "--scenario", "house"]
    assert main([*args, "--out", str(new)]) == 2
    assert not (tmp_path / "new").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    assert main([*args, "--out", str(kept)]) == 2
    assert kept.is_dir()  # not made by the command: left (with its marker) as it was
    (tmp_path / "mine").mkdir()
    assert main([*args, "--out", str(tmp_path / "mine" / "run")]) == 2
    assert (tmp_path / "mine").is_dir() and not (tmp_path / "mine" / "run").exists()
    capsys.readouterr()


def test_a_store_without_a_marker_becomes_the_folder_of_the_first_command_that_opens_it(
    tmp_path: Path, capsys
) -> None:  # noqa: ANN001
    """A store from before markers is taken as ours, and the first command that opens it
    marks the folder as its kind's: a study resumed into a leaderboard's unmarked store used
    to mix its rows into it."""
    import shutil

    made = tmp_path / "made"
    run = ["run", "--controllers", "tracer", "--scenarios", "house", "--users", "steady"]
    run += ["--seeds", "1", "--workers", "1", "--no-report"]
    assert main([*run, "--out", str(made)]) == 0
    old = tmp_path / "old"
    old.mkdir()
    shutil.copy(made / "results.sqlite", old / "results.sqlite")  # no marker
    assert main([*run, "--out", str(old)]) == 0  # resumed, and now the folder is a run's
    capsys.readouterr()
    study = ["simulate-study", "--participants", "3", "--replications", "1", "--quiet"]
    assert main([*study, "--out", str(old)]) == 2
    assert "is the output folder of `acord-bench run`" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["study", "play"])
def test_direct_without_a_script_is_refused_before_anyone_is_registered(
    tmp_path: Path, command: str, capsys
) -> None:  # noqa: ANN001
    """``study --direct`` used to run the practice, register the participant and use up
    their row of the Latin square before it said --direct needs --script."""
    out = tmp_path / "study"
    who = ["--participant", "Q1"] if command == "study" else ["--controller", "acord"]
    assert main([command, *who, "--direct", "--no-questions", "--out", str(out)]) == 2
    assert "--direct has no GUI to take a person's input: add --script" in capsys.readouterr().err
    assert not out.exists()


def test_a_resume_under_another_seed_is_refused(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """A resume goes on with its run's own seed: one asking for another was trained on the
    run's and its manifest said the one asked for."""
    out = tmp_path / "run"
    base = ["train", "acord", "--set", "sac.learning_starts=50", "--no-progress", "--out", str(out)]
    assert main([*base, "--steps", "100", "--checkpoint-every", "100"]) == 0
    capsys.readouterr()
    assert main([*base, "--steps", "150", "--resume", "--seed", "5"]) == 2
    err = capsys.readouterr().err
    assert "trained with seed 0" in err and "seed 5" in err and "--seed 0" in err
    assert main([*base, "--steps", "150", "--resume"]) == 0  # its own seed: resumed


def test_a_session_that_ends_early_says_why(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """A trial that ended in the workspace limit used to read as a plain finish, on the
    console and on the page; only scores.json held the reason."""
    from acord_bench.human.session import ended_early

    script = tmp_path / "hard.toml"
    script.write_text("keyframes = [[0.0, 1.0, 1.0], [20.0, 1.0, 1.0]]\n", encoding="utf-8")
    args = ["play", "--controller", "shared_autonomy", "--scenario", "house", "--direct"]
    args += ["--script", str(script), "--no-questions", "--speed", "max"]
    assert main([*args, "--out", str(tmp_path / "s")]) == 0
    out = capsys.readouterr().out
    assert "the session ended early: workspace (the brush went past where the arm" in out
    assert ended_early(None) == "" and "it stopped (nope)" in ended_early("nope")


def test_a_users_folder_with_no_user_files_is_refused_not_read_as_the_built_ins(
    tmp_path: Path,
    capsys,  # noqa: ANN001
) -> None:
    """``--users FOLDER`` of no user files stood for an empty list, which ran the 10 built-in
    users as though none had been given; a folder whose files are one level down says so."""
    (tmp_path / "empty").mkdir()
    nested = tmp_path / "nested" / "sub"
    nested.mkdir(parents=True)
    (nested / "mine.toml").write_text(
        (Path(__file__).parents[2] / "scenarios/data/users/steady.toml").read_text("utf-8"),
        encoding="utf-8",
    )
    for folder, says in (("empty", "holds no user files"), ("nested", "give that subfolder")):
        out = tmp_path / f"out_{folder}"
        args = ["run", "--users", str(tmp_path / folder), "--scenarios", "heart"]
        with pytest.raises(SystemExit) as code:
            main([*args, "--controllers", "tracer", "--seeds", "1", "--out", str(out)])
        assert code.value.code == 2 and says in _errors(capsys)[-1]
        assert not out.exists()


def test_a_plugins_base_exception_ends_its_episode_and_the_files_are_this_episodes(
    tmp_path: Path, exits_plugin: str, capsys
) -> None:  # noqa: ANN001
    """A plug-in raising a BaseException that is no Exception printed a raw traceback; an
    episode that failed at step 0 listed a style.png it did not write, and left the one an
    earlier episode wrote into the same --out beside its own scores."""
    out = tmp_path / "out"
    argv = ["episode", "--scenario", "house", "--out", str(out), "--controller"]
    assert main([*argv, "exits_plugin:Lists"]) == 0
    assert (out / "style.png").is_file()
    capsys.readouterr()
    assert main([*argv, "exits_plugin:Base"]) == 0
    printed = capsys.readouterr().out
    scores = json.loads((out / "scores.json").read_text(encoding="utf-8"))
    assert scores["failure"].startswith("controller_error: act raised BaseException")
    assert not (out / "style.png").exists() and "style.png" not in printed
    assert f"wrote {out}/painting.png, scores.json, trace.csv, paint.npz" in printed
