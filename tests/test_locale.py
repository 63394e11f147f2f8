"""The locale does not change what acord-bench writes or whether it works.

Reports hold "±", "≥" and "µs", and scenario or user files may hold any name. On a machine
whose locale encoding is ASCII or Latin-1 (``LANG=C`` without C.UTF-8, a Windows code page),
a file opened without an encoding takes the locale's and a run ends in a UnicodeEncodeError.
Every file acord-bench reads or writes is UTF-8, and its console shows what it cannot encode
as escapes.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

_REPO = Path(__file__).resolve().parents[1]

# The command line in a fresh process; an EncodingWarning from acord-bench's own code (or
# from pathlib on its behalf) is an error there, not only the encodings that happen to fail.
_SCRIPT = """
import sys, warnings
warnings.filterwarnings("error", category=EncodingWarning, module=r"(acord_bench|pathlib)")
from acord_bench.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _cli(args: list[str], cwd: Path, *, ascii_locale: bool) -> subprocess.CompletedProcess[bytes]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("LC_", "PYTHONIO"))}
    env["PYTHONUNBUFFERED"] = "1"
    if ascii_locale:
        # The C locale without Python's coercion to UTF-8: the locale encoding is ASCII.
        env.update(LANG="C", LC_ALL="C", PYTHONCOERCECLOCALE="0", PYTHONUTF8="0")
        env["PYTHONWARNDEFAULTENCODING"] = "1"
    else:
        env.update(LANG="C.UTF-8", LC_ALL="C.UTF-8")
    return subprocess.run(
        [sys.executable, "-c", _SCRIPT, *args],
        capture_output=True,
        timeout=600,
        cwd=cwd,
        env=env,
        check=False,
    )


def _scenario_with_a_non_ascii_name(folder: Path) -> Path:
    source = (_REPO / "scenarios" / "data" / "scenarios" / "heart.toml").read_text(encoding="utf-8")
    path = folder / "coeur.toml"
    path.write_text("# le cœur, tracé à la main: ±1 mm\n" + source, encoding="utf-8")
    return path


def _same_but_the_machine_line(ours: Path, theirs: Path) -> bool:
    """Two leaderboard pages equal but for their wall time (the "Machine:" line)."""

    def kept(path: Path) -> list[bytes]:
        return [line for line in path.read_bytes().splitlines() if not line.startswith(b"Machine:")]

    return kept(ours) == kept(theirs)


def _rows_but_wall_time(path: Path) -> list[dict[str, str]]:
    """An export's rows, less the episodes' wall time."""
    with path.open(encoding="utf-8", newline="") as f:
        return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(f)]


@pytest.mark.parametrize("ascii_locale", [False, True], ids=["utf8-locale", "ascii-locale"])
def test_a_run_and_its_files_do_not_depend_on_the_locale(
    ascii_locale: bool, tmp_path: Path
) -> None:
    scenario = _scenario_with_a_non_ascii_name(tmp_path)
    outs = {}
    for name, ascii_here in (("reference", False), ("here", ascii_locale)):
        cwd = tmp_path / name  # the same command in each, "--out out" included
        cwd.mkdir()
        args = ["run", "--controllers", "tracer", "--scenarios", str(scenario)]
        args += ["--users", "steady", "--seeds", "1", "--workers", "1", "--out", "out"]
        done = _cli(args, cwd, ascii_locale=ascii_here)
        assert done.returncode == 0, done.stderr.decode("utf-8", "replace")
        exported = _cli(
            ["export", "out", "--format", "csv", "--out", "episodes.csv"],
            cwd,
            ascii_locale=ascii_here,
        )
        assert exported.returncode == 0, exported.stderr.decode("utf-8", "replace")
        outs[name] = cwd
    here, reference = outs["here"], outs["reference"]
    for file in ("results.csv", "paired.csv"):
        assert (here / "out" / file).read_bytes() == (reference / "out" / file).read_bytes()
    assert _same_but_the_machine_line(
        here / "out" / "leaderboard.md", reference / "out" / "leaderboard.md"
    )
    assert "±" in (here / "out" / "leaderboard.md").read_text(encoding="utf-8")
    assert _rows_but_wall_time(here / "episodes.csv") == _rows_but_wall_time(
        reference / "episodes.csv"
    )


def test_a_page_is_the_same_file_in_an_ascii_locale(tmp_path: Path) -> None:
    figures = _REPO / "results" / "performance.json"
    if not figures.exists():
        pytest.skip("results/performance.json is made by acord-bench perf")
    shutil.copy(figures, tmp_path / "performance.json")
    pages = {}
    for ascii_locale in (False, True):
        page = pages[ascii_locale] = tmp_path / f"page-{ascii_locale}.md"
        args = ["perf", "--from", str(tmp_path / "performance.json"), "--page", str(page)]
        done = _cli(args, tmp_path, ascii_locale=ascii_locale)
        assert done.returncode == 0, done.stderr.decode("utf-8", "replace")
    assert pages[True].read_bytes() == pages[False].read_bytes()


def test_the_console_shows_what_it_cannot_encode_as_escapes(tmp_path: Path) -> None:
    script = (
        "import sys\n"
        "from acord_bench.cli import _console_never_fails\n"
        "_console_never_fails()\n"
        "print('target \\u2265 0.9')\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith(("LC_", "PYTHONIO"))}
    env.update(LANG="C", LC_ALL="C", PYTHONCOERCECLOCALE="0", PYTHONUTF8="0")
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, env=env, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == rb"target \u2265 0.9"
