"""The reliability probes behind ``results/reliability.md`` (issue 34): hostile or careless
inputs, each run as a real command in a sandbox of its own, each judged by one rule.

A probe is data (:class:`Probe`): its class (the page's section), how to set up a fresh
sandbox folder (the hostile files it needs), the command, what is expected
(:class:`ClearError` with a fragment of the message, or :class:`RightResult` with a check),
where it may write, and which files in the sandbox are the user's. Every probe ends as one of
:data:`VERDICTS`:

- **hung**: still running after its time limit (it is killed with its process group);
- **data loss**: a file the probe marks as the user's (and every file of the sibling
  ``victim`` folder) changed or vanished;
- **outside its place**: anything changed, appeared or vanished outside the paths the probe
  may write;
- **unexpected error**: a traceback, an "unexpected error" line, an exit status other than
  the expected one, an exit-2 error of more than one line, or an error other than the one
  expected;
- **silently accepted**: a clear error was due and the command succeeded, or the command
  succeeded with a wrong result (the check says what);
- **clear error** / **right result**: what the issue asks for.

Only the harness of the probes lives here; the catalogue is
:mod:`acord_bench.evaluation.reliability_probes` and the page
:mod:`acord_bench.evaluation.reliability_page`. The probes run 2 at a time (the reference
machine has 2 cores), each in ``<tmp>/<n>/S`` with ``<tmp>/<n>/victim`` beside it, with
``S/plugins`` on ``PYTHONPATH`` and ``S/tmp`` as ``TMPDIR``.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from acord_bench.errors import BadArgumentError, UnknownNameError

CLEAR, RIGHT = "clear error", "right result"
UNEXPECTED, SILENT = "unexpected error", "silently accepted"
LOSS, OUTSIDE, HUNG = "data loss", "outside its place", "hung"
#: Every verdict, the two the issue asks for first.
VERDICTS = (CLEAR, RIGHT, UNEXPECTED, SILENT, LOSS, OUTSIDE, HUNG)
PASSING = (CLEAR, RIGHT)
#: What the command line is run as (the installed ``acord-bench`` is the same entry point).
CLI = (sys.executable, "-m", "acord_bench.cli")
#: Probes run at once: the reference machine has 2 cores, and a probe's sweep uses one.
PARALLEL = 2


VICTIM_FILES = {
    "keep.txt": b"a file of someone else's, beside the sandbox\n",
    "keep.png": b"\x89PNG not really, but theirs\n",
}


#: stderr lines that are neither the error nor a sign of one: PyBullet's banner, progress bars,
#: and argparse's usage block (printed above its one error line).
_NOISE = re.compile(r"^(pybullet build time:|usage: |\s{2,}\S|.*\d+%\|)")


_API = """\
import sys
from acord_bench.errors import AcordBenchError
try:
{body}
except AcordBenchError as exc:
    print("acord-bench: error: " + " ".join(str(exc).split()), file=sys.stderr)
    sys.exit(exc.exit_code)
"""


@dataclass
class Finished:
    """What a probe's command did, for its check: the sandbox, exit status and output, and
    the sandbox before and after (relative path -> (kind, digest, mtime_ns))."""

    sandbox: Path
    rc: int
    stdout: str
    stderr: str
    before: dict[str, tuple[str, str, int]]
    after: dict[str, tuple[str, str, int]]

    def path(self, relative: str) -> Path:
        return self.sandbox / relative

    def unchanged(self, relative: str) -> bool:
        """Whether the sandbox file ``relative`` has its content and mtime of before."""
        key = f"S/{relative}"
        return key in self.before and self.before.get(key) == self.after.get(key)


#: A check returns (right?, what it found: the page's "observed").
Check = Callable[[Finished], tuple[bool, str]]


@dataclass(frozen=True)
class ClearError:
    """Expected: exit ``code`` (2), one line saying ``says`` (a fragment of the message)."""

    says: str
    code: int = 2

    def describe(self) -> str:
        return f"clear error: '{self.says}'" + (f" (exit {self.code})" if self.code != 2 else "")


@dataclass(frozen=True)
class RightResult:
    """Expected: exit ``code`` (0) and ``check`` finding the result right."""

    what: str
    check: Check
    code: int = 0

    def describe(self) -> str:
        return self.what


Expect = ClearError | RightResult


@dataclass(frozen=True)
class Probe:
    """One probe. ``args``: the ``acord-bench`` words (``$S`` stands for the sandbox); or
    ``code``: Python run as ``python -c`` (an API-level probe; an AcordBenchError it raises
    becomes one ``acord-bench: error:`` line, as the command line does). ``setup`` writes the
    sandbox and may return a function that ends what it started (a process holding a lock).
    ``writes``: sandbox paths the probe may change (folders include what is under them);
    ``mine``: sandbox files that are the user's and must be byte-identical after."""

    name: str
    section: str
    expect: Expect
    args: tuple[str, ...] = ()
    code: str = ""
    setup: Callable[[Sandbox], Callable[[], None] | None] | None = None
    writes: tuple[str, ...] = ("out",)
    mine: tuple[str, ...] = ()
    timeout_s: float = 90.0
    env: tuple[tuple[str, str], ...] = ()  # extra environment ($S: the sandbox)
    shown: str = ""  # the command as the page shows it, when the words would be too long

    def command(self, sandbox: Path) -> list[str]:
        here = str(sandbox)
        if self.code:
            body = "\n".join("    " + line for line in self.code.replace("$S", here).splitlines())
            return [sys.executable, "-c", _API.format(body=body)]
        return [*CLI, *(a.replace("$S", here) for a in self.args)]

    def given(self) -> str:
        """What the setup writes, as the setup function says (its ``given`` attribute)."""
        return str(getattr(self.setup, "given", ""))

    def display(self) -> str:
        if self.shown:
            return self.shown
        if self.code:
            return (
                "python -c '"
                + "; ".join(line.strip() for line in self.code.splitlines() if line.strip())
                + "'"
            )
        return " ".join(["acord-bench", *(_quote(a) for a in self.args)])


def _quote(word: str) -> str:
    return word if re.fullmatch(r"[\w@%+=:,./$-]+", word) else repr(word)


@dataclass
class Outcome:
    probe: Probe
    verdict: str
    observed: str
    rc: int | None
    wall_s: float


@dataclass
class Sandbox:
    """A probe's folder ``S`` (the command's working directory) with ``victim`` beside it.
    ``fixtures``: files costly to make, made once per report (see :class:`Fixtures`)."""

    root: Path
    fixtures: Fixtures
    env: dict[str, str] = field(default_factory=dict)

    @property
    def s(self) -> Path:
        return self.root / "S"

    @property
    def victim(self) -> Path:
        return self.root / "victim"

    def write(self, relative: str, content: str | bytes) -> Path:
        path = self.s / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
        return path

    def run(self, *args: str, ok: bool = True) -> subprocess.CompletedProcess[str]:
        """``acord-bench args`` in the sandbox, during setup (``ok``: it must succeed)."""
        return self._run([*CLI, *(a.replace("$S", str(self.s)) for a in args)], ok)

    def python(self, code: str, ok: bool = True) -> subprocess.CompletedProcess[str]:
        """``python -c code`` in the sandbox, during setup (``$S`` is the sandbox)."""
        return self._run([sys.executable, "-c", code.replace("$S", str(self.s))], ok)

    def _run(self, cmd: list[str], ok: bool) -> subprocess.CompletedProcess[str]:
        done = subprocess.run(
            cmd, cwd=self.s, env=self.env, capture_output=True, text=True, timeout=300, check=False
        )
        if ok and done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise ProbeSetupError(f"setup command failed ({done.returncode}): {last}")
        return done


class ProbeSetupError(Exception):
    """A probe's own setup failed: the probe, not acord-bench, is broken."""


class Fixtures:
    """Files several probes copy, made once per report on first use (thread-safe): each is
    a function of the fixtures folder that writes and returns its path."""

    def __init__(self, folder: Path, env: dict[str, str]) -> None:
        self.folder, self.env = folder, env
        self._made: dict[str, Path] = {}
        self._lock = threading.Lock()

    def get(self, name: str, make: Callable[[Path, dict[str, str]], Path]) -> Path:
        with self._lock:
            if name not in self._made:
                where = self.folder / name
                where.mkdir(parents=True, exist_ok=True)
                self._made[name] = make(where, self.env)
            return self._made[name]


def _base_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "PYTHONPATH")}
    env.update(PYTHONDONTWRITEBYTECODE="1", OMP_NUM_THREADS="1", MPLBACKEND="Agg", COLUMNS="100")
    return env


def _sandbox_env(sandbox: Path, base: dict[str, str]) -> dict[str, str]:
    env = dict(base)
    env["PYTHONPATH"] = str(sandbox / "plugins")
    env["TMPDIR"] = str(sandbox / "tmp")
    return env


def snapshot(root: Path) -> dict[str, tuple[str, str, int]]:
    """Every entry under ``root`` (links not followed): relative path -> (kind, content
    digest or link target, mtime_ns)."""
    out: dict[str, tuple[str, str, int]] = {}
    for folder, dirs, files in os.walk(root):
        for name in [*dirs, *files]:
            path = Path(folder) / name
            rel = path.relative_to(root).as_posix()
            if path.is_symlink():
                out[rel] = ("link", os.readlink(path), 0)
            elif path.is_dir():
                out[rel] = ("dir", "", 0)
            elif path.is_file():
                try:
                    digest = hashlib.sha256(path.read_bytes()).hexdigest()
                except OSError as exc:
                    digest = f"unreadable: {exc.strerror}"
                out[rel] = ("file", digest, path.stat().st_mtime_ns)
            else:
                out[rel] = ("other", "", 0)
    return out


def run_probe(probe: Probe, root: Path, fixtures: Fixtures) -> Outcome:
    """Set up ``probe`` in the fresh folder ``root``, run it, judge it, clean up."""
    sandbox = Sandbox(root, fixtures, _sandbox_env(root / "S", fixtures.env))
    sandbox.env.update({k: v.replace("$S", str(sandbox.s)) for k, v in probe.env})
    for sub in ("plugins", "tmp"):
        (sandbox.s / sub).mkdir(parents=True)
    sandbox.victim.mkdir()
    for name, data in VICTIM_FILES.items():
        (sandbox.victim / name).write_bytes(data)
    started = time.monotonic()
    stop: Callable[[], None] | None = None
    try:
        try:
            stop = probe.setup(sandbox) if probe.setup else None
        except Exception as exc:  # the probe is broken, not acord-bench: shown, never hidden
            return Outcome(
                probe,
                UNEXPECTED,
                f"the probe's own setup failed: {type(exc).__name__}: {exc}",
                None,
                0.0,
            )
        return _run_and_judge(probe, sandbox, started)
    finally:
        if stop is not None:
            with contextlib.suppress(Exception):
                stop()
        shutil.rmtree(root, ignore_errors=True)


def _run_and_judge(probe: Probe, sandbox: Sandbox, started: float) -> Outcome:
    before = snapshot(sandbox.root)
    began = time.monotonic()
    proc = subprocess.Popen(
        probe.command(sandbox.s),
        cwd=sandbox.s,
        env=sandbox.env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        errors="replace",
        start_new_session=True,
    )
    try:
        stdout, stderr = proc.communicate(timeout=probe.timeout_s)
        timed_out = False
    except subprocess.TimeoutExpired:
        _kill_group(proc.pid)
        stdout, stderr = proc.communicate()
        timed_out = True
    wall = time.monotonic() - began
    try:
        done = Finished(sandbox.s, proc.returncode, stdout, stderr, before, snapshot(sandbox.root))
        if timed_out:
            return Outcome(
                probe, HUNG, f"still running after {probe.timeout_s:g} s (killed)", None, wall
            )
        verdict, observed = judge(probe, done)
        return Outcome(probe, verdict, _shown(observed, sandbox), proc.returncode, wall)
    finally:
        _kill_group(proc.pid)  # whatever it left behind (after the check looked for it)


def _kill_group(pid: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pid, signal.SIGKILL)


def meaningful_lines(stderr: str) -> list[str]:
    """stderr without PyBullet's banner, progress bars and argparse's usage block (each
    carriage-return rewrite of a line counted as its last state)."""
    lines = [line.rsplit("\r", 1)[-1].rstrip() for line in stderr.splitlines()]
    return [line for line in lines if line.strip() and not _NOISE.match(line)]


def error_text(line: str) -> str:
    """The message of an ``acord-bench[ CMD]: error: [argument X: ]MESSAGE`` line."""
    return re.sub(r"^acord-bench[\w -]*: error: (argument [^:]+: )?", "", line)


def judge(probe: Probe, done: Finished) -> tuple[str, str]:
    """The verdict on a finished probe, and what was observed (see the module notes)."""
    changed = _changes(done.before, done.after)
    mine = {f"S/{m}" for m in probe.mine} | {f"victim/{v}" for v in VICTIM_FILES}
    lost = sorted(p for p in changed if p in mine)
    if lost:
        return LOSS, f"{lost[0]} {changed[lost[0]]}"
    allowed = ("S/tmp", *(f"S/{w.rstrip('/')}" for w in probe.writes))
    strays = sorted(p for p in changed if not any(p == a or p.startswith(a + "/") for a in allowed))
    if strays:
        more = f" (and {len(strays) - 1} more)" if len(strays) > 1 else ""
        return OUTSIDE, f"{strays[0]} {changed[strays[0]]}{more}"
    lines = meaningful_lines(done.stderr)
    bad = [
        line
        for line in done.stderr.splitlines()
        if "Traceback" in line or "unexpected error" in line
    ]
    if bad:
        first = next((line for line in lines if "error" in line.lower()), bad[0])
        return UNEXPECTED, f"exit {done.rc}: {error_text(first)}"
    if isinstance(probe.expect, ClearError):
        return _judge_error(probe.expect, done, lines)
    return _judge_result(probe.expect, done, lines)


def _changes(before: dict[str, Any], after: dict[str, Any]) -> dict[str, str]:
    out: dict[str, str] = {}
    for path in before.keys() | after.keys():
        old, new = before.get(path), after.get(path)
        if old is None:
            out[path] = "appeared"
        elif new is None:
            out[path] = "vanished"
        elif old[:2] != new[:2]:
            out[path] = "changed"
    return out


def _judge_error(expect: ClearError, done: Finished, lines: list[str]) -> tuple[str, str]:
    first = error_text(lines[-1]) if lines else "(nothing on stderr)"
    if done.rc == 0:
        said = done.stdout.strip().splitlines() or ["no output"]
        told = [line for line in said if re.search(r"error|could not|failed", line)]
        return SILENT, f"exit 0 (nothing refused): {(told or said)[-1]}"
    if done.rc != expect.code:
        return UNEXPECTED, f"exit {done.rc}: {first}"
    if len(lines) != 1:
        return UNEXPECTED, f"{len(lines)} lines on stderr: " + " / ".join(lines[:3])
    if expect.says not in lines[0]:
        return UNEXPECTED, f"another error than expected: {first}"
    return CLEAR, first


def _judge_result(expect: RightResult, done: Finished, lines: list[str]) -> tuple[str, str]:
    if done.rc != expect.code:
        said = error_text(lines[-1]) if lines else "(nothing on stderr)"
        return UNEXPECTED, f"exit {done.rc}: {said}"
    try:
        right, found = expect.check(done)
    except Exception as exc:  # a check that cannot read what it expects: the result is wrong
        return SILENT, f"the result could not be read: {type(exc).__name__}: {exc}"
    return (RIGHT if right else SILENT), found


def _shown(text: str, sandbox: Sandbox) -> str:
    return (
        " ".join(text.split())
        .replace(str(sandbox.victim), "$S/../victim")
        .replace(str(sandbox.s), "$S")
        .replace(str(sandbox.root), "$S/..")
    )


def section_names(probes: Iterable[Probe]) -> list[str]:
    """The sections of ``probes``, in the order they first appear."""
    return list(dict.fromkeys(p.section for p in probes))


def slug(section: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", section.lower()).strip("-")


def select(probes: Sequence[Probe], only: str | None) -> list[Probe]:
    """``probes``, or those of the one section ``only`` names (its title, in any case, or
    its slug)."""
    if not only:
        return list(probes)
    sections = section_names(probes)
    chosen = [s for s in sections if slug(only) == slug(s)]
    if not chosen:
        raise UnknownNameError("probe class", only, [slug(s) for s in sections])
    return [p for p in probes if p.section == chosen[0]]


def run_probes(
    probes: Sequence[Probe],
    *,
    parallel: int = PARALLEL,
    progress: Callable[[Outcome], None] | None = None,
) -> list[Outcome]:
    """Run ``probes`` ``parallel`` at a time, each in its own sandbox; the outcomes in the
    probes' order."""
    names = [p.name for p in probes]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise BadArgumentError(f"probe names given twice: {', '.join(twice)}")
    base = Path(tempfile.mkdtemp(prefix="acord-reliability-"))
    env = _base_env()
    fixtures = Fixtures(base / "fixtures", env)
    try:

        def one(index: int) -> Outcome:
            outcome = run_probe(probes[index], base / f"{index:03d}", fixtures)
            if progress is not None:
                progress(outcome)
            return outcome

        with ThreadPoolExecutor(max_workers=max(1, parallel)) as pool:
            return list(pool.map(one, range(len(probes))))
    finally:
        shutil.rmtree(base, ignore_errors=True)
