"""A trained policy's manifest names the code its training started with: ``acord-bench train``
(acord, library, walker) and the training functions take the provenance when they start, so a
commit made (or a file edited) while a run trains is not the one its ``versions`` name. Here
the git reader answers another, dirty, commit as soon as SAC starts learning."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from stable_baselines3 import SAC

from acord_bench import provenance
from acord_bench.cli import main
from acord_bench.policies.config_files import config_path

pytestmark = pytest.mark.usefixtures("one_torch_thread")

EARLIER = "e" * 40
AT_START = "a" * 40
LATER = "b" * 40 + "-dirty"

#: Settings of a CLI smoke run: a few SAC updates on an 8-unit net.
TINY_SETS = ("sac.learning_starts=50", "sac.net_arch=[8]", "sac.batch_size=16")


@pytest.fixture
def git_at(monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[str], None]]:
    """The checkout's commit as the git reader answers it: :data:`EARLIER`, read and cached
    by the process (a notebook that ran before a commit), then :data:`AT_START` until SAC
    starts learning, then :data:`LATER` (a later, dirty checkout)."""
    now = [EARLIER]

    def set_commit(commit: str) -> None:
        now[0] = commit

    monkeypatch.setattr(provenance, "git_commit", lambda: now[0])
    provenance.code_versions.cache_clear()
    assert provenance.code_versions()["git_commit"] == EARLIER
    set_commit(AT_START)
    learn = SAC.learn

    def moved(self: SAC, *args: Any, **kwargs: Any) -> Any:
        set_commit(LATER)
        return learn(self, *args, **kwargs)

    monkeypatch.setattr(SAC, "learn", moved)
    yield set_commit
    provenance.code_versions.cache_clear()


def _versions(manifest: Path) -> dict[str, str]:
    assert provenance.read_versions()["git_commit"] == LATER  # git moved on while it trained
    versions = json.loads(manifest.read_text(encoding="utf-8"))["versions"]
    assert set(versions) == set(provenance.read_versions())  # the format the loader reads
    return versions


def _painting_args(learner: str, out: Path) -> list[str]:
    sets = [arg for key in TINY_SETS for arg in ("--set", key)]
    return [
        "train",
        learner,
        "--config",
        str(config_path(f"{learner}-paper")),
        *sets,
        "--steps",
        "120",
        "--no-progress",
        "--out",
        str(out),
    ]


def test_train_acord_names_the_commit_of_its_start(
    tmp_path: Path, git_at: Callable[[str], None]
) -> None:
    out = tmp_path / "acord"
    assert main(_painting_args("acord", out)) == 0
    assert _versions(out / "policy.json")["git_commit"] == AT_START
    # A resume is a run of its own: it names the code it was resumed with.
    git_at(EARLIER)
    args = _painting_args("acord", out)
    args[args.index("120")] = "150"
    assert main([*args, "--resume"]) == 0
    assert _versions(out / "policy.json")["git_commit"] == EARLIER


def test_train_library_names_the_commit_of_its_start_for_every_style(
    tmp_path: Path, git_at: Callable[[str], None]
) -> None:
    """The second style trains after git moved: its manifest still names the run's start."""
    out = tmp_path / "library"
    args = _painting_args("library", out)
    styles = ("--style", "heavy-tilted", "--style", "light-upright")
    assert main([*args, "--set", "library.eval_episodes=1", *styles]) == 0
    for style in ("heavy-tilted", "light-upright"):
        assert _versions(out / style / "policy.json")["git_commit"] == AT_START


def test_train_walker_names_the_commit_of_its_start(
    tmp_path: Path, git_at: Callable[[str], None], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Through the command (git moves once more between its start and the training
    function's), and through the function alone (its own start)."""
    pytest.importorskip("Box2D")
    from acord_bench.policies import walker

    tiny: dict[str, Any] = {
        "sac_kwargs": {"learning_starts": 50, "batch_size": 16, "policy_kwargs": {"net_arch": [8]}},
        "discriminator_kwargs": {"update_every": 50, "batch_size": 16},
        "eval_kwargs": {"eval_freq": 0, "levels": 2, "rollout_steps": 10, "warmup_steps": 2},
    }
    train = walker.train_walker

    def small(*args: Any, **kwargs: Any) -> Path:
        git_at(EARLIER)  # after the command started, before the function did
        return train(*args, **{**kwargs, **tiny})

    monkeypatch.setattr(walker, "train_walker", small)
    out = tmp_path / "walker"
    args = ["train", "walker", "--steps", "100", "--no-progress", "--out", str(out)]
    assert main(args) == 0
    assert _versions(out / "policy.json")["git_commit"] == AT_START

    git_at(AT_START)
    manifest = train(100, 0, tmp_path / "api", progress_bar=False, **tiny)
    assert _versions(manifest)["git_commit"] == AT_START
