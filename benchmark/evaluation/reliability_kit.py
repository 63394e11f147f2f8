"""The reliability probes' building blocks: the page's sections, command lines as text
(:func:`argv`), the sandbox set-ups (files, plug-ins, foreign folders, damaged stores, held
locks, links), the fixtures made once per report (a recording, a study), and the probe makers
(:func:`err`, :func:`ok`, :func:`api_err`, :func:`api_ok`). The checks a right result is judged
by are :mod:`.reliability_checks`; the probes themselves, by class, are in the
``reliability_*`` modules beside this one, and :mod:`.reliability_probes` lists them.
"""

from __future__ import annotations

import contextlib
import json
import shlex
import shutil
import sqlite3
import subprocess
import sys
from collections.abc import Callable, Iterable
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

from acord_bench.evaluation.reliability import CLI, Check, ClearError, Probe, RightResult, Sandbox
from acord_bench.evaluation.reliability_sources import (
    BADIMPORT,
    EXITIMPORT,
    LINE,
    MARKER_MODULE,
    RELPLUG,
    SCRIPT,
)

NUMBERS = "Bad numbers"


NAMES = "Unknown names"


FILES = "Malformed data files"


PLUGINS = "Plug-ins"


PATHS = "Names that would leave --out"


FOLDERS = "Output folders and report files"


STORE = "The results store"


CHECK = "Baselines and check"


POLICIES = "Policies and training checkpoints"


HUMAN = "Recordings and study data"


RAY = "Backends"


TEXT = "Names as text (injection)"


ENV = "The gymnasium env"


def argv(*parts: str) -> tuple[str, ...]:
    """The words of a command line written as text (the parts joined by spaces), split as a
    POSIX shell splits them (:func:`shlex.split`: quotes group, nothing is expanded, so ``$S``
    stays for the harness to fill in)."""
    return tuple(shlex.split(" ".join(parts)))


#: One tiny episode: the tracer on the house for the steady user, seed 0, one worker.
Q = argv(
    "--controllers tracer --scenarios house --users steady --seeds 1", "--workers 1 --no-report"
)


def _data(*parts: str) -> str:
    return (
        (resources.files("acord_bench.scenarios") / "data")
        .joinpath(*parts)
        .read_text(encoding="utf-8")
    )


def _house() -> str:
    return _data("scenarios", "house.toml")


Setup = Callable[[Sandbox], Callable[[], None] | None]
_F = TypeVar("_F", bound=Callable[..., Any])


def described(fn: _F, given: str) -> _F:
    """``fn`` (a setup, or an edit of a recording), saying what it writes: its ``given``
    attribute, shown beside the probe's command."""
    fn.__dict__["given"] = given  # a function's attributes live in its __dict__
    return fn


def _given(rel: str, content: object) -> str:
    if isinstance(content, str) and len(content) <= 100:
        return f"{rel}: {content!r}"
    if isinstance(content, bytes) and len(content) <= 40:
        return f"{rel}: {content!r}"
    return f"{rel}: {len(content)} bytes" if isinstance(content, bytes | str) else rel


def files(**named: str | bytes) -> Setup:
    """Write sandbox files (``__`` in a keyword is ``/``, ``_dot_`` is ``.``); see
    :func:`write`."""
    return write({k.replace("__", "/").replace("_dot_", "."): v for k, v in named.items()})


def write(named: dict[str, str | bytes | Callable[[Sandbox], str | bytes]]) -> Setup:
    """Write sandbox files, each a text, bytes, or a function of the sandbox."""

    def setup(sb: Sandbox) -> None:
        for rel, content in named.items():
            sb.write(rel, content(sb) if callable(content) else content)

    return described(
        setup, "; ".join(_given(rel, c) for rel, c in named.items() if not callable(c))
    )


def chain(*setups: Setup) -> Setup:
    def setup(sb: Sandbox) -> Callable[[], None] | None:
        stops = [s(sb) for s in setups]
        live = [s for s in stops if s is not None]

        def stop() -> None:
            for s in live:
                s()

        return stop if live else None

    return described(setup, "; ".join(g for g in (getattr(s, "given", "") for s in setups) if g))


def plugins(sb: Sandbox) -> None:
    sb.write("plugins/relplug.py", RELPLUG)
    sb.write("plugins/badimport.py", BADIMPORT)
    sb.write("plugins/exitimport.py", EXITIMPORT)
    sb.write("plugins/acord_marker.py", MARKER_MODULE)


def line(sb: Sandbox) -> None:
    sb.write("line.toml", LINE)


def run_first(*args: str) -> Setup:
    """Run ``acord-bench args`` during setup (it must succeed)."""

    def setup(sb: Sandbox) -> None:
        sb.run(*args)

    return setup


def foreign_folder(rel: str = "out", names: Iterable[str] = ("notes.txt",)) -> Setup:
    """A folder of the user's own files (a thesis, say), no marker."""

    def setup(sb: Sandbox) -> None:
        for name in names:
            sb.write(f"{rel}/{name}", f"the user's own {name}\n")

    return setup


def sql(rel: str, *statements: str) -> Setup:
    def setup(sb: Sandbox) -> None:
        (sb.s / rel).parent.mkdir(parents=True, exist_ok=True)
        with contextlib.closing(sqlite3.connect(sb.s / rel)) as db:
            for statement in statements:
                db.execute(statement)
            db.commit()

    return setup


def cut(rel: str, keep: float) -> Setup:
    def setup(sb: Sandbox) -> None:
        path = sb.s / rel
        data = path.read_bytes()
        path.write_bytes(data[: int(len(data) * keep)])

    return setup


def hold_lock(rel: str) -> Setup:
    """A process holding the store lock of ``rel`` (as a running sweep does) for the probe."""

    def setup(sb: Sandbox) -> Callable[[], None]:
        code = (
            "import sys, time\nfrom pathlib import Path\n"
            "from acord_bench.store import lock_store\n"
            f"lock = lock_store(Path({str(sb.s / rel)!r}))\n"
            "print('held', flush=True)\ntime.sleep(600)\n"
        )
        proc = subprocess.Popen(
            [sys.executable, "-c", code], cwd=sb.s, env=sb.env, stdout=subprocess.PIPE, text=True
        )
        assert proc.stdout is not None
        if proc.stdout.readline().strip() != "held":
            proc.kill()
            raise OSError("the lock holder did not start")

        def stop() -> None:
            proc.kill()
            proc.wait()

        return stop

    return setup


def symlink(rel: str, target: str) -> Setup:
    def setup(sb: Sandbox) -> None:
        (sb.s / target).mkdir(parents=True, exist_ok=True)
        (sb.s / rel).symlink_to(sb.s / target)

    return setup


def _recording(folder: Path, env: dict[str, str]) -> Path:
    """A recording made by ``play`` (scripted, no GUI) on the line, acord's sliders."""
    (folder / "line.toml").write_text(LINE, encoding="utf-8")
    (folder / "script.toml").write_text(SCRIPT, encoding="utf-8")
    subprocess.run(
        [
            *CLI,
            *argv(
                "play --controller acord --scenario line.toml --direct --script script.toml",
                "--no-questions --speed max --out rec",
            ),
        ],
        cwd=folder,
        env=env,
        check=True,
        capture_output=True,
        timeout=300,
    )
    return folder / "rec" / "recording.json"


def _study(folder: Path, env: dict[str, str]) -> Path:
    """A study of one participant (P1: a practice run and one trial, acord on the line)."""
    (folder / "line.toml").write_text(LINE, encoding="utf-8")
    (folder / "script.toml").write_text(SCRIPT, encoding="utf-8")
    subprocess.run(
        [
            *CLI,
            *argv(
                "study --participant P1 --controllers acord --scenarios line.toml --direct",
                "--script script.toml --no-questions --speed max --out study",
            ),
        ],
        cwd=folder,
        env=env,
        check=True,
        capture_output=True,
        timeout=300,
    )
    return folder / "study"


def recording(edit: Callable[[dict[str, Any]], Any] | None = None, rel: str = "rec.json") -> Setup:
    """The fixture recording (and the line it was made on) in the sandbox, ``edit``-ed."""

    def setup(sb: Sandbox) -> None:
        data = json.loads(sb.fixtures.get("recording", _recording).read_text(encoding="utf-8"))
        if edit is not None:
            edit(data)
        sb.write(rel, json.dumps(data, allow_nan=True))
        sb.write("line.toml", LINE)

    change = getattr(edit, "given", "") if edit is not None else ""
    return described(
        setup, f"{rel}: play's recording on line.toml" + (f", with {change}" if change else "")
    )


def study(rel: str = "study", then: Callable[[Path], None] | None = None) -> Setup:
    def setup(sb: Sandbox) -> None:
        shutil.copytree(sb.fixtures.get("study", _study), sb.s / rel)
        sb.write("line.toml", LINE)
        sb.write("script.toml", SCRIPT)
        if then is not None:
            then(sb.s / rel)

    return setup


def err(section: str, name: str, args: Iterable[str], says: str, **kw: Any) -> Probe:
    return Probe(name, section, ClearError(says, kw.pop("code", 2)), args=tuple(args), **kw)


def ok(section: str, name: str, args: Iterable[str], what: str, check: Check, **kw: Any) -> Probe:
    return Probe(name, section, RightResult(what, check, kw.pop("code", 0)), args=tuple(args), **kw)


def api_err(section: str, name: str, code: str, says: str, **kw: Any) -> Probe:
    return Probe(name, section, ClearError(says), code=code, **kw)


def api_ok(section: str, name: str, code: str, what: str, check: Check, **kw: Any) -> Probe:
    return Probe(name, section, RightResult(what, check), code=code, **kw)


def scenario_file(old: str, new: str, name: str = "s.toml", base: str | None = None) -> Setup:
    """The house's scenario file (or ``base``) with ``old`` replaced by ``new``."""

    def text(_: Sandbox) -> str:
        source = _house() if base is None else base
        assert old in source, f"{old!r} is not in the scenario text"
        return source.replace(old, new, 1)

    what = "the house" if base is None else "a scenario"
    return described(write({name: text}), f"{name}: {what} with {new!r}")


def episode_of(scenario: str = "house", user: str = "steady", *extra: str) -> tuple[str, ...]:
    return (
        *argv("episode --controller tracer --scenario"),
        scenario,
        "--user",
        user,
        *extra,
        *argv("--out $S/out"),
    )


def _named(name: str) -> Setup:
    """The line as a scenario file named ``name`` (``$V`` is the victim folder)."""
    return described(
        write({"s.toml": lambda sb: LINE.replace('name = "line"', f"name = {_toml(name, sb)}")}),
        f"s.toml: the line named {name!r}".replace("$V", "$S/../victim"),
    )


def _toml(name: str, sb: Sandbox) -> str:
    return json.dumps(name.replace("$V", str(sb.victim)))


def _set(*where: Any, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(d: dict[str, Any]) -> None:
        node = d
        for key in where[:-1]:
            node = node[key]
        node[where[-1]] = value

    path = "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in where).lstrip(".")
    return described(edit, f"{path} = {value!r}")
