"""A file acord-bench writes is whole or not there: :func:`acord_bench.outputs.write_atomic`
and :func:`~acord_bench.outputs.write_text_atomic`, the one way every module writes a file
another reader may open (a baseline, a report, a study's records, a policy, a recording).
A failed or killed write leaves the old file as it was and no temporary file where it
failed; the text is the text given, byte for byte; the mode is an ordinary file's, or its
owner's only for a person's data."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
from pathlib import Path
from typing import BinaryIO

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from acord_bench.outputs import write_atomic, write_text_atomic


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(text=st.text(max_size=200))
def test_a_text_lands_byte_for_byte_with_nothing_beside_it(tmp_path: Path, text: str) -> None:
    path = tmp_path / "page.md"
    assert write_text_atomic(path, text) == path
    assert path.read_bytes() == text.encode("utf-8")  # "\r\n" and "\n" as given, UTF-8
    assert _names(tmp_path) == ["page.md"]


def test_a_missing_folder_is_made(tmp_path: Path) -> None:
    path = tmp_path / "a" / "b" / "baseline.json"
    write_text_atomic(path, "{}\n")
    assert path.read_text(encoding="utf-8") == "{}\n"


@pytest.mark.parametrize("error", [OSError("No space left on device"), KeyboardInterrupt()])
def test_a_write_that_fails_midway_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, error: BaseException
) -> None:
    path = tmp_path / "registry.json"
    path.write_text('{"participants": ["P1"]}\n', encoding="utf-8")

    def half(fh: BinaryIO) -> None:
        fh.write(b'{"partic')
        raise error

    with pytest.raises(type(error)):
        write_atomic(path, half)
    assert path.read_text(encoding="utf-8") == '{"participants": ["P1"]}\n'
    assert _names(tmp_path) == ["registry.json"]


def test_a_rename_that_fails_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "index.html"
    path.write_text("old page", encoding="utf-8")

    def broken(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        raise PermissionError("read-only file system")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(PermissionError, match="read-only"):
        write_text_atomic(path, "new page")
    monkeypatch.undo()
    assert path.read_text(encoding="utf-8") == "old page" and _names(tmp_path) == ["index.html"]


@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL is POSIX")
def test_a_process_killed_mid_write_leaves_the_old_file_whole(tmp_path: Path) -> None:
    path = tmp_path / "baseline.json"
    path.write_text('{"old": true}\n', encoding="utf-8")
    code = (
        "import os, signal, sys\n"
        "from acord_bench.outputs import write_atomic\n"
        "def half(fh):\n"
        "    fh.write(b'{\"new\": tr')\n"
        "    fh.flush()\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
        "write_atomic(sys.argv[1], half)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(path)], check=False, timeout=120)
    assert proc.returncode == -signal.SIGKILL
    assert path.read_text(encoding="utf-8") == '{"old": true}\n'
    # What the killed write leaves is hidden, beside the file, and names it.
    left = [name for name in _names(tmp_path) if name != "baseline.json"]
    assert len(left) == 1 and left[0].startswith(".baseline.json.") and left[0].endswith(".tmp")


def test_the_mode_is_an_ordinary_files_or_the_owners_only(tmp_path: Path) -> None:
    (tmp_path / "plain").write_text("x", encoding="utf-8")
    ordinary = _mode(tmp_path / "plain")  # 0o666 less this process's umask
    write_text_atomic(tmp_path / "report.md", "x")
    assert _mode(tmp_path / "report.md") == ordinary
    shared = tmp_path / "participant.json"
    shared.write_text("{}", encoding="utf-8")
    shared.chmod(0o644)
    write_text_atomic(shared, "{}", private=True)  # a person's data: its owner's, rewritten too
    assert _mode(shared) == 0o600 & ordinary


@pytest.mark.parametrize("durable", [False, True])
def test_a_durable_write_reaches_the_disk_before_and_after_its_rename(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, durable: bool
) -> None:
    events: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd: int) -> None:
        events.append("folder" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file")
        real_fsync(fd)

    def replace(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        events.append("rename")
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    write_text_atomic(tmp_path / "registry.json", "{}\n", durable=durable)
    expected = ["file", "rename", "folder"] if sys.platform != "win32" else ["file", "rename"]
    assert events == (expected if durable else ["rename"])
    assert (tmp_path / "registry.json").read_text(encoding="utf-8") == "{}\n"


def test_two_writers_of_one_file_never_share_a_temporary(tmp_path: Path) -> None:
    path = tmp_path / "phases.json"

    def outer(fh: BinaryIO) -> None:
        fh.write(b"out")
        write_text_atomic(path, "inner")  # a second writer while the first is mid-write
        assert (
            path.read_text(encoding="utf-8") == "inner"
        )  # whole, and the first's file is its own still
        assert len(_names(tmp_path)) == 2
        fh.write(b"er")

    write_atomic(path, outer)
    assert path.read_text(encoding="utf-8") == "outer"  # the last rename wins, each file whole
    assert _names(tmp_path) == ["phases.json"]
