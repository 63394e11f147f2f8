"""The results store's file before SQLite opens it: the checks that refuse a file that is no
store (a folder, an empty or non-SQLite file, a truncated one, another program's SQLite
file) with what to do, and the one lock a sweep takes on it (:func:`lock_store`)."""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path
from typing import Any

from acord_bench.errors import StoreError

#: The columns of an episodes table that make an SQLite file an acord-bench results store.
STORE_COLUMNS = frozenset(
    ("key", "controller", "scenario", "user", "seed", "status", "scores", "config", "versions")
)
_SQLITE_MAGIC = b"SQLite format 3\x00"


def _refuse_foreign(db: sqlite3.Connection, path: Path, tables: set[str]) -> None:
    """Raise where the SQLite file's ``tables`` are not an acord-bench results store's."""
    columns = (
        {row[1] for row in db.execute("PRAGMA table_info(episodes)")}
        if "episodes" in tables
        else set()
    )
    if tables and not columns >= STORE_COLUMNS:
        raise StoreError(
            f"{path} is an SQLite file but not an acord-bench results store (its tables: "
            f"{', '.join(sorted(tables))}); move it aside or choose another --out"
        )


def table_names(db: sqlite3.Connection) -> set[str]:
    """The names of the tables of an open SQLite file."""
    return {name for (name,) in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}


def _refuse_before_locking(path: Path) -> None:
    """The refusals of opening the store at ``path`` that need no write (a folder, an empty
    or non-SQLite file, another program's SQLite file), made before its lock file is: a
    refused ``--out`` is left as it was."""
    check_store_file(path)
    if not path.is_file():
        return
    try:
        db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=30.0)
    except sqlite3.Error:
        return  # the store's own open says what is wrong
    try:
        _refuse_foreign(db, path, table_names(db))
    except sqlite3.Error:
        return
    finally:
        db.close()


def _damaged(path: Path, why: str) -> StoreError:
    return StoreError(
        f"the results store {path} is damaged ({why}); nothing was changed: "
        f"move it aside (mv {path} {path}.damaged) and run again to start a "
        "new store"
    )


def check_store_file(path: Path) -> None:
    """Refuse a store file that is empty, not SQLite, or a folder, before SQLite touches it
    (SQLite would silently turn an empty file into a new store)."""
    if not path.exists():
        return
    if path.is_dir():
        raise StoreError(f"the results store {path} is a folder; choose another --out")
    size = path.stat().st_size
    if size == 0:
        raise _damaged(path, "the file is empty, zero bytes")
    try:
        with open(path, "rb") as fh:
            head = fh.read(100)
    except OSError as exc:
        raise StoreError(f"cannot read the results store {path}: {exc.strerror or exc}") from exc
    if not head.startswith(_SQLITE_MAGIC):
        raise _damaged(path, "not an SQLite database")
    journal = Path(f"{path}-journal")
    if journal.is_file() and journal.stat().st_size > 0:
        # A commit broken off (a sweep killed mid-write) or under way in another process:
        # its header may already name pages not yet written. SQLite rolls a hot journal
        # back (or waits for the writer) at its first read, and the store's open checks
        # every page then (``PRAGMA quick_check``), so the header is not judged here.
        return
    if len(head) < 100 or size % 512:
        raise _damaged(path, f"truncated: {size} bytes")
    page_size = int.from_bytes(head[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    pages = int.from_bytes(head[28:32], "big")
    if page_size and pages and size < page_size * pages:
        raise _damaged(path, f"truncated: {size} bytes of {page_size * pages}")


def lock_store(path: Path) -> Any:
    """An exclusive lock on the store at ``path`` for one sweep (a ``filelock`` lock beside it:
    ``results.sqlite.lock``). Raises :class:`StoreError` if another sweep holds it."""
    from filelock import FileLock, Timeout

    _refuse_before_locking(Path(path))
    # The real path: two --out names for one folder (a symlink) must meet at one lock.
    lock = FileLock(os.path.realpath(path) + ".lock", timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise StoreError(
            f"the results store {path} is in use by another sweep (lock "
            f"{path}.lock held); wait for it to finish or choose another "
            "--out"
        ) from None
    except OSError as exc:
        raise StoreError(
            f"cannot lock the results store {path}: {exc.strerror or exc}; "
            "check the folder's permissions or choose another --out"
        ) from None
    return lock
