"""A sweep worker serves a verified policy from memory while its files are unchanged (issue
38): any change to either file has it read and checked again, so a tampered policy is refused
even after a good load was kept; and the forward pass on buffers of a controller's own is the
actor's ``act`` to the bit."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from acord_bench.controllers.library import StyleLibraryController
from acord_bench.errors import CheckpointError
from acord_bench.policies import actor as actor_module
from acord_bench.policies.serving import (
    ACORD_PAPER_POLICY_NAME,
    ACORD_POLICY_NAME,
    library_policy_name,
    load_policy,
    shipped_policy_path,
)
from acord_bench.scenarios.styles import load_styles

HOUR_NS = 3600 * 10**9


def _copy(tmp_path: Path, name: str = ACORD_PAPER_POLICY_NAME) -> Path:
    """A copy of a shipped policy whose files last changed an hour ago (as shipped ones)."""
    source = shipped_policy_path(name)
    for suffix in (".pt", ".json"):
        target = tmp_path / (name + suffix)
        shutil.copyfile(source.with_name(name + suffix), target)
        old = time.time_ns() - HOUR_NS
        os.utime(target, ns=(old, old))
    return tmp_path / name


@pytest.fixture
def reads(monkeypatch: pytest.MonkeyPatch) -> list[Path]:
    """Every manifest :func:`load_policy` reads and checks (sha256 of the weights)."""
    from acord_bench.policies.manifest import read_manifest as real

    seen: list[Path] = []

    def counting(path, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        seen.append(Path(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(actor_module, "read_manifest", counting)
    return seen


@pytest.fixture
def later(monkeypatch: pytest.MonkeyPatch) -> None:
    """Verification runs 10 s after now: a file changed by the test before it counts as
    settled (its change time is now), as a shipped file is."""
    monkeypatch.setattr(actor_module, "_clock", lambda: time.time_ns() + 10 * 10**9)


def _flip_last_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))  # in place: the same file, the same size


def test_a_settled_policy_is_served_from_memory_and_refused_once_tampered(
    tmp_path: Path, reads: list[Path], later: None
) -> None:
    copy = _copy(tmp_path)
    first = load_policy(copy)
    assert load_policy(copy) is first and load_policy(copy.with_suffix(".json")) is first
    assert len(reads) == 1  # read and hashed once, then kept
    weights = copy.with_name(copy.name + ".pt")
    good = weights.read_bytes()
    _flip_last_byte(weights)
    with pytest.raises(CheckpointError, match="does not match its manifest"):
        load_policy(copy)
    with pytest.raises(CheckpointError, match="does not match its manifest"):
        load_policy(copy)  # refused again: a refusal is never kept
    weights.write_bytes(good)
    assert load_policy(copy) is first  # the good weights, checked again
    assert len(reads) == 4


def test_a_replaced_weights_file_with_the_old_size_and_times_is_still_refused(
    tmp_path: Path, reads: list[Path], later: None
) -> None:
    copy = _copy(tmp_path)
    load_policy(copy)
    weights = copy.with_name(copy.name + ".pt")
    before = os.stat(weights)
    swap = tmp_path / "swap.pt"
    shutil.copyfile(weights, swap)
    _flip_last_byte(swap)
    os.utime(swap, ns=(before.st_atime_ns, before.st_mtime_ns))
    os.replace(swap, weights)  # another file: its size and modification time the old ones
    assert os.stat(weights).st_size == before.st_size
    assert os.stat(weights).st_mtime_ns == before.st_mtime_ns
    with pytest.raises(CheckpointError, match="does not match its manifest"):
        load_policy(copy)


def test_an_edited_manifest_is_read_again(tmp_path: Path, reads: list[Path], later: None) -> None:
    copy = _copy(tmp_path)
    assert "note" not in load_policy(copy).manifest["extra"]
    manifest = copy.with_name(copy.name + ".json")
    manifest.write_text(
        manifest.read_text(encoding="utf-8").replace('"extra": {', '"extra": {"note": "x", ', 1),
        encoding="utf-8",
    )
    assert load_policy(copy).manifest["extra"]["note"] == "x"
    manifest.write_text(
        '{"kind": "acord-bench/policy", "format_version": 1', encoding="utf-8"
    )  # truncated
    with pytest.raises(CheckpointError, match="unreadable"):
        load_policy(copy)
    assert len(reads) == 3


def test_a_policy_written_moments_ago_is_checked_at_every_load(
    tmp_path: Path, reads: list[Path]
) -> None:
    # With the real clock the copy's files changed just now (os.utime sets the change
    # time): within a file system's coarse time stamp a later change could look like none.
    copy = _copy(tmp_path)
    first = load_policy(copy)
    assert load_policy(copy) is first  # the weights are read once (by their sha256)
    assert len(reads) == 2
    _flip_last_byte(copy.with_name(copy.name + ".pt"))
    with pytest.raises(CheckpointError, match="does not match its manifest"):
        load_policy(copy)


def test_building_the_style_library_again_reads_no_policy(reads: list[Path]) -> None:
    StyleLibraryController()  # the shipped policies: settled long ago
    reads.clear()
    StyleLibraryController()
    assert reads == []


def test_a_style_library_built_again_refuses_a_policy_tampered_in_between(
    tmp_path: Path, reads: list[Path], later: None
) -> None:
    trained = tmp_path / "trained"
    shutil.copytree(shipped_policy_path(ACORD_POLICY_NAME).parent, trained)
    old = time.time_ns() - HOUR_NS
    for path in trained.iterdir():
        os.utime(path, ns=(old, old))
    StyleLibraryController(trained)
    StyleLibraryController(trained)
    assert len(reads) == 12  # the second one, as a worker's next episode, read none
    name = library_policy_name(load_styles().presets[0].name, "paper")
    _flip_last_byte(trained / f"{name}.pt")
    with pytest.raises(CheckpointError, match=f"{name}.pt does not match its manifest"):
        StyleLibraryController(trained)


def test_the_forward_pass_on_its_own_buffers_is_act_to_the_bit() -> None:
    names = [ACORD_POLICY_NAME, ACORD_PAPER_POLICY_NAME]
    for style in load_styles().presets:
        names += [library_policy_name(style.name, p) for p in ("open", "paper")]
    rng = np.random.default_rng(38)
    for name in names:
        actor = load_policy(shipped_policy_path(name))
        run = actor.run()
        size = rng.choice([1e-3, 1.0, 30.0], size=(600, 1))
        obs = (rng.normal(size=(600, actor.obs_dim)) * size).astype(np.float32)
        for o in obs:
            run.x[:] = o
            got = run()
            assert got.dtype == np.float32 and got.tobytes() == actor.act(o).tobytes(), name
        # entries not written again stay as they were (ACORD writes k only after the rest)
        run.x[:] = obs[0]
        run.x[:-1] = obs[1][:-1]
        mixed = np.concatenate((obs[1][:-1], obs[0][-1:]))
        assert run().tobytes() == actor.act(mixed).tobytes(), name


@pytest.mark.parametrize("activation", sorted(actor_module.ACTIVATIONS))
def test_the_forward_pass_on_buffers_keeps_every_activation(activation: str) -> None:
    import torch

    torch.manual_seed(0)
    actor = actor_module.DeterministicActor(5, 3, (16, 8), activation, [-1, 0, -2], [1, 2, 0.5])
    run = actor.run()
    obs = np.random.default_rng(1).normal(size=(200, 5)).astype(np.float32) * 3
    for o in obs:
        run.x[:] = o
        assert run().tobytes() == actor.act(o).tobytes()
    with torch.no_grad():
        assert run().tobytes() == actor(torch.as_tensor(obs[-1:])).numpy()[0].tobytes()
