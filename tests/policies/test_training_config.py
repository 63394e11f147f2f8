"""Training runs as data: the shipped configurations, the TOML reader's errors, ``--set``,
phases, and ``train``'s command line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench import tomlfile
from acord_bench.errors import ConfigFileError
from acord_bench.policies.config_files import (
    CONFIG_DIR,
    build_config,
    flat_recipe,
    legacy_config,
    load_config,
    manifest_recipe,
    parse_set,
    resolve_phases,
    shipped_config,
)
from acord_bench.policies.head import PolicyHead
from acord_bench.policies.serving import shipped_policy_path
from acord_bench.policies.training_config import TrainingConfig

TRAINED = shipped_policy_path("acord").parent
FAMILIES = ("acord-paper", "acord-open", "library-paper", "library-open")


def _family(name: str) -> tuple[str, str | None]:
    """The configuration that trained a shipped policy, and its style."""
    if name in ("acord-paper", "acord"):
        return ("acord-paper" if name == "acord-paper" else "acord-open"), None
    if name.startswith("library-paper-"):
        return "library-paper", name.removeprefix("library-paper-")
    return "library-open", name.removeprefix("library-")


def test_one_configuration_ships_per_policy_family() -> None:
    assert sorted(p.stem for p in CONFIG_DIR.glob("*.toml")) == sorted(FAMILIES)
    for name in FAMILIES:
        config = shipped_config(name)
        assert config.learner == name.split("-")[0]
        assert config.task.protocol == ("paper" if name.endswith("paper") else "open")


@pytest.mark.parametrize("manifest", sorted(TRAINED.glob("*.json")), ids=lambda p: p.stem)
def test_each_shipped_policy_is_its_familys_configuration(manifest: Path) -> None:
    # What every shipped manifest records of its training (its switches, its phases and
    # their steps, its head) is what `train --config` of its family's file trains: re-training
    # a shipped policy is that command.
    data = json.loads(manifest.read_text(encoding="utf-8"))
    family, style = _family(manifest.stem)
    config = shipped_config(family)
    plans = resolve_phases(config, style)
    assert plans[-1].to_step == data["training"]["steps"]
    assert manifest_recipe(data) == plans[-1].config.recipe()
    recorded = data["training"].get("phases") or [
        {
            "from_step": 0,
            "to_step": data["training"]["steps"],
            "training_options": data["extra"]["training_options"],
        }
    ]
    learner = config.learner
    assert [(p["from_step"], p["to_step"]) for p in recorded] == [
        (plan.from_step, plan.to_step) for plan in plans
    ]
    for phase, plan in zip(recorded, plans, strict=True):
        old = tomlfile.validate(
            TrainingConfig, legacy_config(phase["training_options"], learner), manifest.name
        )
        assert old.recipe() == plan.config.recipe()
    head = PolicyHead.from_manifest(data)
    assert head == plans[-1].config.policy_head()
    if style is not None:
        assert style in (config.library_settings.styles or [style])
    if learner == "library":
        assert data["evaluation"]["scores"]["episodes"] == config.library_settings.eval_episodes


def test_an_older_manifests_switches_read_as_a_configuration_and_diff_as_dotted_keys() -> None:
    shipped = json.loads(
        shipped_policy_path("acord").with_suffix(".json").read_text(encoding="utf-8")
    )
    flat = flat_recipe(manifest_recipe(shipped) or {})
    assert flat["head.corner_hold"] is True and flat["head.corner_turns"] == "path"
    assert flat["shaping.miss_penalty.penalty"] == 50.0 and flat["shaping.workspace_guard.penalty"]
    assert flat["reward.smooth_axes"] == "xy" and flat["acord.min_slope"] == 0.8
    # A switch no configuration has any more is kept apart, so a page can still name it.
    retired = legacy_config({"protocol": "open", "offset_penalty": 2.0}, "acord")
    assert retired["retired"] == {"offset_penalty": 2.0}
    assert manifest_recipe({"extra": {}}) is None


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "run.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("text", "field", "problem"),
    [
        (
            'learner = "acord"\nsteps = 10\n[sac]\nlearnin_rate = 1e-4\n',
            "sac.learnin_rate",
            "did you mean 'learning_rate'",
        ),
        ('learner = "acord"\nsteps = 10\n[rewards]\n', "rewards", "did you mean 'reward'"),
        (
            'learner = "acord"\nsteps = 10\n[[shaping]]\nkind = "workspace_gaurd"\n',
            "shaping[0].kind",
            "did you mean 'workspace_guard'",
        ),
        (
            'learner = "acord"\nsteps = 10\n[[shaping]]\nkind = "miss_penalty"\n',
            "shaping[0].kind",
            "controller moves x-y",
        ),
        ('learner = "acord"\nsteps = 10\n[task]\nprotocol = "opn"\n', "task.protocol", "'open'"),
        ('learner = "acord"\nsteps = 0\n', "steps", "positive"),
        ('learner = "acord"\nsteps = 10\nseed = 4294967296\n', "seed", "from 0 to 4294967295"),
        (
            'learner = "acord"\nsteps = 10\n[sac]\nlearning_rate = "1e-4"\n',
            "sac.learning_rate",
            "must be a number",
        ),
        ('learner = "library"\nsteps = 10\n[acord]\nmin_slope = 0.5\n', "acord", "for ACORD"),
        (
            'learner = "library"\nsteps = 10\n[library]\nstyles = ["heavy-tited"]\n',
            "library.styles[0]",
            "did you mean 'heavy-tilted'",
        ),
        (
            'learner = "acord"\nsteps = 10\n[[phases]]\nfrom_step = 5\nset = { heads = {} }\n',
            "phases[0].set.heads",
            "did you mean 'head'",
        ),
        (
            'learner = "acord"\nsteps = 10\n[[phases]]\nfrom_step = 5\n'
            "set = { head = { corner_hold = true } }\n",
            "phases[0].set.head.corner_hold",
            "controller moves x-y",
        ),
    ],
)
def test_a_bad_file_is_one_error_naming_the_file_and_the_dotted_field(
    tmp_path: Path, text: str, field: str, problem: str
) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ConfigFileError) as caught:
        load_config(path)
    message = str(caught.value)
    assert str(path) in message and f"'{field}'" in message and problem in message
    assert "\n" not in message


def test_set_changes_one_dotted_key_validated_like_the_file() -> None:
    path = CONFIG_DIR / "acord-open.toml"
    config = load_config(
        path,
        [
            "sac.learning_rate=1e-4",
            "head.corner_hold=true",
            "sac.net_arch=[64, 64]",
            'sac.ent_coef="auto_0.2"',
            "task.protocol=open",
        ],
    )
    assert config.sac.learning_rate == 1e-4 and config.head.corner_hold
    assert config.sac.net_arch == [64, 64] and config.sac.ent_coef == "auto_0.2"
    assert parse_set("task.protocol=open") == (["task", "protocol"], "open")
    with pytest.raises(ConfigFileError, match=r"--set sac\.learnin_rate=1.*did you mean"):
        load_config(path, ["sac.learnin_rate=1e-4"])
    with pytest.raises(ConfigFileError, match=r"--set head\.corner_turns=bend.*'tip' or 'path'"):
        load_config(path, ["head.corner_turns=bend"])
    with pytest.raises(ConfigFileError, match="KEY=VALUE"):
        load_config(path, ["sac.learning_rate"])
    # A shipped file whose settings no longer go together names the --set that broke them.
    with pytest.raises(ConfigFileError, match=r"--set task\.protocol=paper.*'task.strict_reach'"):
        load_config(CONFIG_DIR / "library-open.toml", ["task.protocol=paper"])


@settings(max_examples=30, deadline=None)
@given(rate=st.floats(min_value=1e-9, max_value=1.0, allow_nan=False))
def test_set_reads_any_learning_rate_as_the_number_it_writes(rate: float) -> None:
    config = load_config(CONFIG_DIR / "acord-paper.toml", [f"sac.learning_rate={rate!r}"])
    assert config.sac.learning_rate == rate and math.isfinite(config.sac.learning_rate)


def test_phases_merge_over_the_phase_before_and_a_style_has_its_own_plan() -> None:
    plans = resolve_phases(shipped_config("acord-open"))
    assert [(p.from_step, p.to_step) for p in plans] == [
        (0, 20_000),
        (20_000, 180_000),
        (180_000, 200_000),
    ]
    assert [(p.config.head.corner_hold, p.config.head.corner_turns) for p in plans] == [
        (False, "tip"),
        (True, "tip"),
        (True, "path"),
    ]
    assert all(p.config.head.action_frame == "waypoint" for p in plans)  # the base, kept
    # A style's own budget and phase starts; a phase of no length is left out.
    upright = resolve_phases(shipped_config("library-open"), "medium-upright")
    assert [(p.from_step, p.to_step) for p in upright] == [(0, 120_000), (120_000, 140_000)]
    assert upright[0].config.head.corner_hold
    # --steps shorter than the recipe: the phases past it are left out.
    assert [
        (p.from_step, p.to_step) for p in resolve_phases(shipped_config("acord-open"), steps=2000)
    ] == [(0, 2000)]
    with pytest.raises(ConfigFileError, match="increasing"):
        build_config(
            "acord", {"phases": [{"from_step": 9, "set": {}}, {"from_step": 5, "set": {}}]}
        )
    with pytest.raises(ConfigFileError, match="phase starts for 2 phases"):
        load_config(
            CONFIG_DIR / "library-open.toml", ["library.per_style.light-tilted.phase_starts=[5]"]
        )


def test_train_takes_a_configuration_and_about_ten_options(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    import argparse

    from acord_bench.cli import main
    from acord_bench.cli.train import add_parser

    for name, count in (("acord", 11), ("library", 12)):
        with pytest.raises(SystemExit):
            main(["train", name, "--help"])
        shown = [
            line.split()[0]
            for line in capsys.readouterr().out.splitlines()
            if line.startswith("  --") and not line.startswith("  --help")
        ]
        assert len(shown) == count and "--config" in shown and "--set" in shown
    parser = argparse.ArgumentParser(prog="acord-bench")
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(
        [
            "train",
            "acord",
            "--config",
            "x.toml",
            "--set",
            "a.b=1",
            "--set",
            "c.d=2",
            "--steps",
            "10",
            "--seed",
            "3",
            "--out",
            str(tmp_path),
            "--resume",
            "--ship",
        ]
    )
    assert (args.config, args.sets, args.steps, args.seed) == (
        Path("x.toml"),
        ["a.b=1", "c.d=2"],
        10,
        3,
    )
    args = parser.parse_args(
        ["train", "library", "--style", "light-upright", "--style", "heavy-tilted"]
    )
    assert args.style == ["light-upright", "heavy-tilted"] and args.config is None
    assert parser.parse_args(["train", "walker", "--steps", "5"]).steps == 5
    for args in (parser.parse_args(["train", w]) for w in ("acord", "library", "walker")):
        assert callable(args.func)
    # A configuration of the other learner is refused before anything is trained.
    code = main(
        [
            "train",
            "acord",
            "--config",
            str(CONFIG_DIR / "library-paper.toml"),
            "--out",
            str(tmp_path / "r"),
            "--no-progress",
        ]
    )
    err = [x for x in capsys.readouterr().err.splitlines() if not x.startswith("pybullet")]
    assert code == 2 and len(err) == 1 and "train library" in err[0]
    assert not (tmp_path / "r").exists()


def test_train_from_the_command_line_records_the_resolved_configuration(tmp_path: Path) -> None:
    # The manifest holds the configuration as resolved (the file, its --set, --steps and
    # --seed), which validates as a configuration again, and the command that trained it.
    from acord_bench.cli import main

    out = tmp_path / "r"
    assert (
        main(
            [
                "train",
                "acord",
                "--config",
                str(CONFIG_DIR / "acord-paper.toml"),
                "--set",
                "sac.learning_starts=50",
                "--set",
                "sac.net_arch=[8]",
                "--set",
                "sac.batch_size=16",
                "--steps",
                "120",
                "--seed",
                "4",
                "--no-progress",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    data = json.loads((out / "policy.json").read_text(encoding="utf-8"))
    config = tomlfile.validate(TrainingConfig, data["extra"]["config"], "manifest")
    assert (config.steps, config.seed, config.sac.net_arch) == (120, 4, [8])
    assert config.acord_settings.min_slope == 0.8  # the file's own settings, kept
    assert config.resolved() == data["extra"]["config"]
    assert "--set sac.learning_starts=50" in data["training"]["command"]
    assert data["training"]["seed"] == 4
