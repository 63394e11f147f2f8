"""Whether a data file read earlier still holds what was read: the check behind the caches of
loaded users, populations and scenario files (:mod:`.users`, :mod:`.population`,
:mod:`.shapes`), which a sweep worker asks for every episode.

:func:`read_checked` reads a file (:func:`acord_bench.tomlfile.read_toml_text`) and keeps, with
its text, its stamp: device, inode, size, modification and change times (ns), taken before
the read, where the file had been left alone for :data:`SETTLED_NS` by then (the change time
too: ``cp -p`` or ``touch -r`` can set a rewritten file's modification time back).
:func:`unchanged` trusts an equal stamp (a later write gives a later change time, whatever
the file system's clock granularity) and otherwise compares the text, so an edit made just
before or after the read is seen at once. A file that cannot be read now counts as changed
(the caller loads it again and gives its error).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from pathlib import Path
from stat import S_ISREG
from typing import TYPE_CHECKING, NamedTuple

from acord_bench import tomlfile
from acord_bench.errors import ConfigFileError

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

#: How long (ns) before it is read a file must have been left alone for its stamp to be
#: trusted (else it is compared by its text).
SETTLED_NS = 2_000_000_000


class FileRead(NamedTuple):
    """A file read: where (and the labels :func:`tomlfile.read_toml_text` took), its text, and
    its stamp (None: compared by its text)."""

    node: Path | Traversable
    source: str | None
    what: str
    text: str
    stamp: tuple[int, int, int, int, int] | None


def stamp(node: Path | Traversable) -> tuple[int, int, int, int, int] | None:
    """``node``'s device, inode, size, modification and change times (ns); None where it is
    no regular file on disk (a package in a zip, a folder) or cannot be read."""
    if not isinstance(node, os.PathLike):
        return None
    try:
        st = os.stat(node)
    except (OSError, ValueError):
        return None
    if not S_ISREG(st.st_mode):
        return None
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns


def read_checked(node: Path | Traversable, source: str | None = None, what: str = "") -> FileRead:
    """The text of a file (:func:`tomlfile.read_toml_text`, its errors), with its stamp taken
    before the read (None where the file was modified less than :data:`SETTLED_NS` ago)."""
    before = stamp(node)
    text = tomlfile.read_toml_text(node, source=source, what=what)
    if before is not None and time.time_ns() - max(before[3], before[4]) < SETTLED_NS:
        before = None
    return FileRead(node, source, what, text, before)


def unchanged(reads: Iterable[FileRead]) -> bool:
    """Whether every file read still holds the text it was read with: the same stamp, or
    else the same text."""
    for node, source, what, text, kept in reads:
        if kept is not None and stamp(node) == kept:
            continue
        try:
            if tomlfile.read_toml_text(node, source=source, what=what) != text:
                return False
        except ConfigFileError:
            return False
    return True


__all__ = ["SETTLED_NS", "FileRead", "read_checked", "stamp", "unchanged"]
