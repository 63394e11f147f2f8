"""Where acord-bench writes, and what it writes names as: the one place that turns a name into
a file name, keeps a write inside its folder, claims an output folder, and escapes a name for
Markdown, CSV and plots.

- :func:`safe_stem`: any name (a scenario's, a user's, a protocol's, a controller's
  ``module:Class``) as a file-name component that cannot leave its folder: ASCII letters,
  digits, ``.``, ``_`` and ``-`` only, never ``.`` or ``..`` or hidden, at most 80
  characters; a name that had to change, has upper-case letters or is a Windows device
  name gets a short hash of itself, so two names never share a file (on a file system
  that ignores case too).
- :func:`inside`: ``root / relative`` after checking that it stays under ``root``.
- :func:`claim_folder`: an output folder this tool may write into: one it made (it holds the
  marker file :data:`MARKER`), an empty one, or a new one. A folder with someone else's
  files is refused unless ``force``. Its steps :func:`make_folder` (a folder, created if
  missing, or one line why not) and :func:`mark_folder` (the marker written) serve a folder
  with rules of its own too (a study's).
- :func:`write_atomic`, :func:`write_text_atomic`: a file written whole or not at all.
- :func:`md_text`, :func:`csv_text`, :func:`plot_text`: a name as text in a Markdown table or
  heading (no raw HTML, no broken table), a CSV cell (no spreadsheet formula), a plot label
  (no mathtext).

A base module: it imports nothing else of acord-bench but :mod:`acord_bench.errors`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from acord_bench.errors import BadArgumentError

#: The file that marks a folder as made by acord-bench (so it may write there again).
MARKER = ".acord-bench"
_STEM_MAX = 80
_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]+")
#: Windows' device names, which no file there may be called, with any extension.
_RESERVED = frozenset(
    ["CON", "PRN", "AUX", "NUL", *(f"COM{i}" for i in range(1, 10))]
    + [f"LPT{i}" for i in range(1, 10)]
)


def safe_stem(name: str) -> str:
    """``name`` as a file-name component (see the module notes); the same name always gives
    the same stem, and two different names never do."""
    text = str(name)
    stem = _UNSAFE.sub("-", text).strip("-.")[:_STEM_MAX] or "x"
    if stem.split(".")[0].upper() in _RESERVED:  # "con", "NUL.csv": a device on Windows
        stem = f"_{stem}"
    # On a file system that ignores case (macOS's and Windows' by default) "X_Y" and "x_y"
    # are one file: a name with upper-case letters gets the hash too.
    if stem != text or stem != stem.lower():
        stem = f"{stem}-{hashlib.sha256(text.encode('utf-8', 'surrogatepass')).hexdigest()[:10]}"
    return stem


def inside(root: Path, relative: str | Path) -> Path:
    """``root / relative``, refused unless it resolves inside ``root``."""
    base = Path(root).resolve()
    target = (base / relative).resolve()
    if target != base and base not in target.parents:
        raise BadArgumentError(
            f"{relative!s} would be written outside {root}; names that become "
            "paths may not hold '..' or start with '/'"
        )
    return target


def is_claimed(folder: Path) -> bool:
    """Whether ``folder`` carries acord-bench's marker."""
    return (Path(folder) / MARKER).is_file()


def claim_folder(
    folder: Path,
    *,
    force: bool = False,
    what: str = "--out",
    ours_if: tuple[str, ...] = (),
    kind: str | None = None,
    can_force: bool = True,
) -> Path:
    """Make ``folder`` an output folder of this tool, or say in one line why it is not.

    A missing or empty folder is created and marked; a marked one is ours. A folder that
    holds other files is someone else's: refused (``force`` takes it over, marking it). A
    folder that holds any of ``ours_if`` (files only this tool writes, such as a results
    store, from before the marker existed; glob patterns relative to the folder) counts as
    ours, and is left unmarked: nothing is written there before the command's own checks.
    ``kind`` (a command's name: ``run``, ``simulate-study``) is kept in the marker, and a
    folder another kind of command made is refused (without ``force``): a study written
    into a leaderboard's folder replaced its config.json and mixed their rows.
    ``can_force=False``: the command has no ``--force`` for its folder, and its refusals do
    not offer one.
    """
    folder = make_folder(folder, what=what)
    if kind is not None and is_claimed(folder):
        made = _marker_kind(folder)
        if made is not None and made != kind and not force:
            raise BadArgumentError(
                f"{what} {folder} is the output folder of `acord-bench {made}`, not of "
                f"{kind}; choose another folder"
                + (", or pass --force to write there anyway" if can_force else "")
            )
        if made != kind:
            mark_folder(folder, what=what, kind=kind)
    if not is_claimed(folder):
        entries = [p.name for p in folder.iterdir()]
        legacy = any(p.is_file() for pattern in ours_if for p in folder.glob(pattern))
        if entries and legacy:
            return folder  # ours by its files; nothing is written before the command's checks
        if entries and not force:
            shown = ", ".join(sorted(entries)[:4]) + (", ..." if len(entries) > 4 else "")
            raise BadArgumentError(
                f"{what} {folder} already holds files acord-bench did not make ({shown}); "
                "choose an empty or new folder"
                + (
                    ", or pass --force to write there anyway (files of the same names are "
                    "then replaced)"
                    if can_force
                    else ""
                )
            )
        mark_folder(folder, what=what, kind=kind)
    return folder


def adopt_folder(folder: Path, kind: str) -> None:
    """Mark a folder :func:`claim_folder` took as ours by its files alone (a store from
    before markers), once the command's store has opened there: the folder is then
    ``kind``'s, and a command of another kind refuses it (a study resumed into a
    leaderboard's unmarked store mixed their rows). A marked folder is left as it is."""
    if not is_claimed(folder):
        mark_folder(folder, kind=kind)


def _marker_kind(folder: Path) -> str | None:
    """The command a folder's marker names (None: a marker from before markers named one)."""
    try:
        kind = json.loads((Path(folder) / MARKER).read_text(encoding="utf-8")).get("kind")
    except (OSError, ValueError, AttributeError):
        return None
    return kind if isinstance(kind, str) else None


def make_folder(folder: Path, *, what: str = "--out") -> Path:
    """``folder``, created if missing, or a :class:`BadArgumentError` in one line: an
    existing file of that name, or a folder that cannot be created (``what`` names the
    option it came from)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise BadArgumentError(
            f"{what} {folder} is an existing file, not a folder; choose a "
            "folder (it is created if missing)"
        )
    missing = [f for f in (folder, *folder.parents) if not f.exists()]
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadArgumentError(
            f"cannot create {what} {folder}: {exc.strerror or exc}; choose another folder"
        ) from None
    _MADE.extend(missing)  # deepest first
    return folder


#: The folders :func:`make_folder` created in this command, deepest first
#: (:func:`drop_unused_folders`).
_MADE: list[Path] = []


def forget_made_folders() -> None:
    """Start a command: no folder made yet (:func:`drop_unused_folders`)."""
    _MADE.clear()


def drop_unused_folders() -> None:
    """A command that failed: each folder it created that holds nothing but this tool's
    marker is removed again, so that a refused command leaves nothing behind. A folder with
    anything else in it (a store's finished episodes) stays."""
    for folder in _MADE:
        try:
            entries = [p.name for p in folder.iterdir()]
            if set(entries) <= {MARKER}:
                if entries:
                    (folder / MARKER).unlink()
                folder.rmdir()
        except OSError:
            continue
    _MADE.clear()


def mark_folder(folder: Path, *, what: str = "--out", kind: str | None = None) -> None:
    """Write acord-bench's marker (:data:`MARKER`, naming the command ``kind`` where given)
    into ``folder``; a folder that cannot take it is a :class:`BadArgumentError` in one line."""
    marker: dict[str, str] = {"made_by": "acord-bench"}
    if kind is not None:
        marker["kind"] = kind
    try:
        (Path(folder) / MARKER).write_text(json.dumps(marker) + "\n", encoding="utf-8")
    except OSError as exc:
        raise BadArgumentError(
            f"{what} {folder} is not writable ({exc.strerror or exc}); "
            "choose another folder or fix its permissions"
        ) from None


def claim_report(path: Path, *, force: bool = False, folder: bool = False) -> Path:
    """Make ``path`` a report file this tool may write: new, or one it wrote before (its text
    names acord-bench); with ``folder``, its companion folder (``path``'s stem beside it, for
    figures) claimed as by :func:`claim_folder`. Anything else only with ``force``."""
    path = Path(path)
    if path.is_dir():
        raise BadArgumentError(
            f"--out {path} is a folder; give the report's file name "
            "(FILE.md), its figures go in a folder beside it"
        )
    if path.is_file() and not force:
        try:
            head = path.read_text(errors="replace", encoding="utf-8")[:4000]
        except OSError as exc:
            raise BadArgumentError(
                f"--out {path} cannot be read ({exc.strerror or exc}); choose another file"
            ) from None
        if "acord-bench" not in head:
            raise BadArgumentError(
                f"--out {path} exists and was not written by acord-bench; "
                "choose another file, or pass --force to replace it"
            )
    if folder:
        claim_folder(
            path.parent / path.stem,
            force=force,
            what="the report's folder",
            ours_if=("figures.json",),
        )
    return path


def write_atomic(
    path: str | Path,
    write: Callable[[BinaryIO], object],
    *,
    private: bool = False,
    durable: bool = False,
) -> Path:
    """Write ``path`` whole or not at all: ``write`` fills a new temporary file beside it
    (``.NAME.XXXXXXXX.tmp``, opened for binary writing), which is then renamed over
    ``path``. A failure or an interruption before the rename leaves the old file as it was
    (or none), and a failure removes the temporary file; a process killed mid-write leaves
    at most that hidden temporary file. The folder is created if missing.

    :param private: the file's mode is ``0o600`` (only its owner reads it: a person's
        data); otherwise ``0o666`` less the umask, as an ordinary new file.
    :param durable: the file is flushed to disk before the rename, and the rename after it
        (the folder synced), so a power cut leaves the old file or the new one as well: for
        data that cannot be made again (a study's). It costs a disk flush a write.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _temporary_beside(path, 0o600 if private else 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise
    if durable:
        _sync_folder(path.parent)
    return path


def write_text_atomic(
    path: str | Path, text: str, *, private: bool = False, durable: bool = False
) -> Path:
    """``text`` as UTF-8 at ``path``, byte for byte (no newline translation), whole or not
    at all (:func:`write_atomic`, whose options these are)."""
    data = text.encode("utf-8")
    return write_atomic(path, lambda fh: fh.write(data), private=private, durable=durable)


def _temporary_beside(path: Path, mode: int) -> tuple[int, Path]:
    """A new file beside ``path``, opened for writing, and its name. Not
    :func:`tempfile.mkstemp`: it always makes mode ``0o600``; ``os.open`` applies the umask
    to ``mode``, as an ordinary open does."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(tmp, flags, mode), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary file name beside {path}")


def _sync_folder(folder: Path) -> None:
    """Flush a rename in ``folder`` to disk (where a folder can be opened: not on Windows,
    whose rename stands as it is)."""
    try:
        dir_fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)


_MD = str.maketrans(
    {
        "&": "&amp;",
        "<": "&lt;",
        ">": "&gt;",
        "|": "\\|",
        "\n": " ",
        "\r": " ",
        "`": "'",
        # what would make emphasis, a link, an image or struck text of a name
        "\\": "\\\\",
        "*": "\\*",
        "[": "\\[",
        "]": "\\]",
        "~": "\\~",
    }
)
#: An underscore that could open or close emphasis: not between two letters or digits
#: (``shared_autonomy`` stays as it is).
_EMPHASIS_UNDERSCORE = re.compile(r"(?<![^\W_])_|_(?![^\W_])")
#: A ``#`` that could close a heading ("### a #" is the heading "a"): one after a blank or at
#: the start (``heart#9de4e651`` stays as it is).
_HEADING_MARK = re.compile(r"(?<!\S)#")


def md_text(name: object) -> str:
    """A name as Markdown text, inert: no raw HTML (``<``, ``>``, ``&`` as entities), no
    emphasis, link, image, strike-through or heading mark (``*``, ``[``, ``]``, ``~``,
    ``\\``, an underscore at a word's edge and a ``#`` after a blank escaped), no broken
    table cell (``|`` escaped), no broken code span, one line. Not for inside a code span
    (:func:`md_code`)."""
    text = _EMPHASIS_UNDERSCORE.sub(r"\\_", str(name).translate(_MD))
    return _HEADING_MARK.sub(r"\\#", text)


def md_code(name: object) -> str:
    """A name for inside a Markdown code span (shown as typed there: no entity or escape is
    read in one), on one line and without the backtick that would end it."""
    return str(name).translate(_MD_CODE)


_MD_CODE = str.maketrans({"\n": " ", "\r": " ", "`": "'"})


def csv_text(name: object) -> str:
    """A name as a CSV cell that no spreadsheet reads as a formula (OWASP's rule: a cell
    starting with ``=``, ``+``, ``-``, ``@``, a tab or a carriage return gets a leading
    ``'``)."""
    text = str(name)
    return "'" + text if text[:1] in ("=", "+", "-", "@", "\t", "\r") else text


def plot_text(name: object) -> str:
    """A name as a matplotlib label: ``$`` escaped, so no mathtext is parsed from it."""
    return str(name).replace("$", r"\$")
