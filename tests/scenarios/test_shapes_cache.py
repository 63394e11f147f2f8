"""A scenario file's text is kept between loads (a sweep's worker builds an env from the same
file every episode) only while the file is the same: an edit, a new file in its place or a
removal is seen at the next load, and a file written just now is read every time."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench import tomlfile
from acord_bench.errors import ConfigFileError
from acord_bench.scenarios import file_checks, shapes
from acord_bench.scenarios.paper_checks import check_on_paper
from acord_bench.scenarios.shapes import load_scenario

SQUARE = """[scenario]
name = "square"
description = "a square"

[shape]
points_mm = [[-30.0, -30.0], [30.0, -30.0], [30.0, 30.0], [-30.0, 30.0]]
closed = true

[task]
max_steps = {steps}
"""


def _write(path: Path, steps: int) -> None:
    path.write_text(SQUARE.format(steps=steps), encoding="utf-8")


@pytest.fixture
def reads(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The files read from disk (``tomlfile.read_toml_text``) from here on; every file
    settled from its writing on (``SETTLED_NS = 0``: its text may be kept at once)."""
    read: list[str] = []
    original = tomlfile.read_toml_text

    def counted(path, **kwargs):  # noqa: ANN001, ANN202
        read.append(str(path))
        return original(path, **kwargs)

    monkeypatch.setattr(tomlfile, "read_toml_text", counted)
    monkeypatch.setattr(shapes, "_TEXTS", {})
    monkeypatch.setattr(file_checks, "SETTLED_NS", 0)
    return read


def test_a_settled_file_is_read_once_and_each_load_is_a_new_scenario(
    tmp_path: Path, reads: list[str]
) -> None:
    path = tmp_path / "square.toml"
    _write(path, 800)
    first, second = load_scenario(path), load_scenario(path)
    assert len(reads) == 1
    assert first.max_steps == second.max_steps == 800
    assert first.points_mm is not second.points_mm  # each its own array
    first.points_mm[0, 0] = 99.0
    assert load_scenario(path).points_mm[0, 0] == -30.0


def test_an_edit_of_the_same_size_and_mtime_is_read(tmp_path: Path, reads: list[str]) -> None:
    path = tmp_path / "square.toml"
    _write(path, 800)
    assert load_scenario(path).max_steps == 800
    before = os.stat(path)
    _write(path, 900)  # same size; its modification time set back as it was
    os.utime(path, ns=(before.st_atime_ns, before.st_mtime_ns))
    after = os.stat(path)
    assert (after.st_size, after.st_mtime_ns) == (before.st_size, before.st_mtime_ns)
    assert load_scenario(path).max_steps == 900
    assert len(reads) == 2


def test_a_new_file_in_the_old_ones_place_is_read(tmp_path: Path, reads: list[str]) -> None:
    path, other = tmp_path / "square.toml", tmp_path / "other.toml"
    _write(path, 800)
    assert load_scenario(path).max_steps == 800
    _write(other, 700)
    os.replace(other, path)
    assert load_scenario(path).max_steps == 700


def test_a_removed_file_is_an_error_naming_it(tmp_path: Path, reads: list[str]) -> None:
    path = tmp_path / "square.toml"
    _write(path, 800)
    load_scenario(path)
    path.unlink()
    with pytest.raises(ConfigFileError, match="no such scenario file"):
        load_scenario(path)


def test_a_file_written_just_now_is_read_every_time(
    tmp_path: Path, reads: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # Within its times' clock step, a rewrite of the same size could keep its stamp.
    monkeypatch.setattr(file_checks, "SETTLED_NS", 3_600_000_000_000)  # an hour
    path = tmp_path / "square.toml"
    _write(path, 800)
    load_scenario(path)
    load_scenario(path)
    assert len(reads) == 2 and shapes._TEXTS == {}


def test_the_kept_texts_are_bounded(tmp_path: Path, reads: list[str]) -> None:
    for k in range(shapes.TEXTS_KEPT + 5):
        path = tmp_path / f"square{k}.toml"
        _write(path, 800 + k)
        assert load_scenario(path).max_steps == 800 + k
    assert len(shapes._TEXTS) == shapes.TEXTS_KEPT
    first = tmp_path / "square0.toml"
    assert str(first) not in shapes._TEXTS  # the oldest went first
    assert load_scenario(first).max_steps == 800


def test_a_built_in_scenario_is_kept_too(reads: list[str]) -> None:
    heart = load_scenario("heart")
    again = load_scenario("heart")
    assert heart.name == again.name == "heart" and heart.source == again.source
    assert (heart.points_mm == again.points_mm).all()
    # kept where the package's files are files on disk (not inside an archive)
    assert len(reads) == (1 if isinstance(shapes._data(), Path) else 2)


@settings(max_examples=60, deadline=None)
@given(
    scale=st.floats(0.2, 3.0),
    center=st.tuples(st.floats(-120.0, 120.0), st.floats(-120.0, 120.0)),
    margin=st.sampled_from([0.0, 0.02, 0.05]),
)
def test_the_paper_check_says_what_it_always_said_every_time(
    scale: float, center: tuple[float, float], margin: float
) -> None:
    """Whether a placed shape fits on the paper, checked once per path and paper: the same
    verdict as the sums themselves, and a shape that does not fit refused every time, naming
    its file."""
    heart = dataclasses.replace(load_scenario("heart"), scale=scale, center_mm=center)
    paper_center, paper_size = (0.55, 0.0), (0.297, 0.21)
    path = heart.path_xy(paper_center)
    lo = np.asarray(paper_center) - np.asarray(paper_size) / 2 + margin
    hi = np.asarray(paper_center) + np.asarray(paper_size) / 2 - margin
    fits = not ((path < lo).any() or (path > hi).any())
    for given_path in (None, path, path):
        if fits:
            check_on_paper(heart, paper_center, paper_size, margin, path=given_path)
        else:
            with pytest.raises(ConfigFileError, match="does not fit") as raised:
                check_on_paper(heart, paper_center, paper_size, margin, path=given_path)
            assert heart.source in str(raised.value)
