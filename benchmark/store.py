"""The results store: one SQLite file, one row per episode, written as each episode ends.

Every row carries its provenance: scores, the resolved config, seed, package and code
versions and the controller's version, plus the painting itself (bit-packed, compressed) so
reports and heatmaps can be made again without re-running anything. A row is committed the
moment its episode ends, so a sweep that is killed loses at most the episodes in flight, and
the primary key (the job key) means nothing is recorded twice.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.errors import StoreError
from acord_bench.jsonable import to_jsonable
from acord_bench.store_files import _damaged, _refuse_foreign, table_names
from acord_bench.store_files import check_store_file as check_store_file  # importable from here
from acord_bench.store_files import lock_store as lock_store  # importable from here

SCHEMA_VERSION = 2
#: What a row's status may be (see the ``episodes`` table).
STATUSES = ("ok", "failed", "error")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS episodes (
    key TEXT PRIMARY KEY,
    controller TEXT NOT NULL,
    scenario TEXT NOT NULL,
    user TEXT NOT NULL,
    seed INTEGER NOT NULL,
    status TEXT NOT NULL,            -- 'ok' (the episode ran; it may still have failed its task),
                                     -- 'failed' (its controller ended it: a wall-clock timeout,
                                     -- sys.exit, a crash; kept) or 'error' (the harness could
                                     -- not run it; not a result: the next sweep runs it again)
    failure TEXT,
    scores TEXT NOT NULL,            -- JSON
    config TEXT NOT NULL,            -- JSON: the resolved config of the episode
    versions TEXT NOT NULL,          -- JSON: package, code and controller versions
    controller_version TEXT,
    paint BLOB,                      -- zlib(packbits(paint)), shape in config
    created_at TEXT NOT NULL DEFAULT (datetime('now'))
);
CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT NOT NULL);
-- The resolved scenario of each episode (its definition and the template raster it was scored
-- against), once per distinct content: a report redraws and re-aligns without a physics world.
CREATE TABLE IF NOT EXISTS templates (
    digest TEXT PRIMARY KEY,         -- sha256 of the definition and the raster
    scenario TEXT NOT NULL,
    definition TEXT NOT NULL,        -- JSON: the scenario's fields, points included
    shape TEXT NOT NULL,             -- JSON [rows, cols]
    resolution REAL NOT NULL,        -- m per pixel
    raster BLOB NOT NULL             -- zlib(packbits(template))
);
"""


@dataclass(frozen=True)
class EpisodeRow:
    key: str
    controller: str
    scenario: str
    user: str
    seed: int
    status: str
    failure: str | None
    scores: dict[str, Any]
    config: dict[str, Any]
    versions: dict[str, Any]
    controller_version: str | None
    paint_blob: bytes | None
    #: the episode's template, on its way into the store (rows read back carry None)
    template: StoredTemplate | None = None

    def paint(self) -> np.ndarray | None:
        if self.paint_blob is None:
            return None
        try:
            return unpack_raster(self.paint_blob, tuple(self.config["paint_shape"]))
        except (zlib.error, ValueError, KeyError, TypeError) as exc:
            raise StoreError(
                f"the stored painting of episode {self.key!r} is damaged ({exc}); "
                f"{_drop_row_hint(self.key)}"
            ) from None

    @property
    def protocol(self) -> str:
        """The protocol the episode ran under (stores from before protocols: ``open``)."""
        return str(self.config.get("protocol", "open"))

    @property
    def template_digest(self) -> str | None:
        return self.config.get("template_digest")


@dataclass(frozen=True)
class StoredTemplate:
    """A scenario as scored: its definition and the template raster."""

    digest: str
    scenario: str
    definition: dict[str, Any]
    shape: tuple[int, int]
    resolution: float
    raster_blob: bytes

    @classmethod
    def make(
        cls, scenario: str, definition: dict[str, Any], raster: np.ndarray, resolution: float
    ) -> StoredTemplate:
        blob = pack_raster(raster)
        text = json.dumps(to_jsonable(definition), sort_keys=True, allow_nan=False)
        digest = hashlib.sha256(
            text.encode() + repr((raster.shape, resolution)).encode() + blob
        ).hexdigest()
        shape = (int(raster.shape[0]), int(raster.shape[1]))
        return cls(digest, scenario, to_jsonable(definition), shape, float(resolution), blob)

    def raster(self) -> np.ndarray:
        try:
            return unpack_raster(self.raster_blob, self.shape)
        except (zlib.error, ValueError) as exc:
            raise StoreError(
                f"the stored template {self.digest[:12]} of scenario {self.scenario!r} is "
                f"damaged ({exc}); move the store aside and run again to start a new one"
            ) from None


def pack_raster(raster: np.ndarray) -> bytes:
    """A bool raster's bits (:func:`numpy.packbits`, row by row) in a zlib stream at level 6:
    how a template is stored (its digest hashes these bytes, so they stay as they were)."""
    # packed as it is, without a copy first
    return zlib.compress(np.packbits(np.asarray(raster, dtype=bool).ravel()).tobytes(), 6)


def pack_painting(paint: np.ndarray) -> bytes:
    """An episode's painting as a row stores it: the same zlib stream of the same bits as
    :func:`pack_raster` makes, read back by the same :func:`unpack_raster` (and any zlib),
    but deflated by run lengths (zlib's ``Z_RLE`` strategy), not level 6's string search.
    A painting is a few strokes on a blank sheet, whose bits are long runs of zero bytes:
    about a ninth of the time (0.07 against 0.68 ms a painting over the default
    leaderboard's 400, 520 x 520 pixels) for blobs about a third larger (1.9 against
    1.4 kB). Rows written at level 6 before read as they always did."""
    deflate = zlib.compressobj(1, zlib.DEFLATED, zlib.MAX_WBITS, 8, zlib.Z_RLE)
    bits = np.packbits(np.asarray(paint, dtype=bool).ravel()).tobytes()
    return deflate.compress(bits) + deflate.flush()


def unpack_raster(blob: bytes, shape: tuple[int, ...]) -> np.ndarray:
    bits = np.frombuffer(zlib.decompress(blob), dtype=np.uint8)
    return np.unpackbits(bits)[: shape[0] * shape[1]].reshape(shape).astype(bool)


class ResultsStore:
    """An SQLite results store (the embedded default). Use as a context manager."""

    def __init__(self, path: str | Path, *, create: bool = True) -> None:
        """Open the store at ``path``, made there if there is none (``create``; otherwise
        a file without a store, an empty SQLite file included, is refused)."""
        self.path = Path(path)
        check_store_file(self.path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(
                f"cannot create the folder for the results store {self.path}: "
                f"{exc.strerror or exc}; choose another --out"
            ) from exc
        try:
            self.db = sqlite3.connect(self.path, timeout=30.0)
            tables = table_names(self.db)
            _refuse_foreign(self.db, self.path, tables)  # before anything is written
            if not tables and not create:
                raise StoreError(
                    f"{self.path} holds no results store (an SQLite file without tables); "
                    "give the results.sqlite a sweep wrote"
                )
            if tables:
                (verdict,) = self.db.execute("PRAGMA quick_check").fetchone()
                if verdict != "ok":
                    raise sqlite3.DatabaseError(verdict)
            self.db.executescript(_SCHEMA)
            self.db.execute(
                "INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),)
            )
            self.db.commit()
            self._check_schema_version()
        except sqlite3.OperationalError as exc:
            if "readonly" in str(exc) or "unable to open" in str(exc):
                raise StoreError(
                    f"cannot write the results store {self.path} ({exc}); "
                    "check its permissions or choose another --out"
                ) from exc
            if "locked" in str(exc):  # a sweep holds it (exclusively, for 30 s and more)
                raise StoreError(
                    f"the results store {self.path} is in use by another "
                    "acord-bench command (a sweep holds it while it runs); wait "
                    "for that one to finish, or choose another --out"
                ) from exc
            raise _damaged(self.path, str(exc)) from exc
        except sqlite3.DatabaseError as exc:
            raise _damaged(self.path, str(exc)) from exc

    def _check_schema_version(self) -> None:
        (value,) = self.db.execute(
            "SELECT value FROM meta WHERE name = 'schema_version'"
        ).fetchone()
        try:
            version = int(value)
        except (TypeError, ValueError):
            raise _damaged(self.path, f"its schema version is {value!r}, not a number") from None
        if version > SCHEMA_VERSION:
            self.db.close()
            raise StoreError(
                f"the results store {self.path} was written by a newer acord-bench "
                f"(store schema {version}; this version reads up to "
                f"{SCHEMA_VERSION}); nothing was changed: use that newer version, "
                "or choose another --out"
            )

    def hold(self) -> None:
        """Keep every other process out of the store until :meth:`release` (SQLite's
        exclusive locking mode, taken by a write now): a sweep holds it while its workers,
        which may run anyone's plug-in, are alive, so none of them can rewrite a row."""
        self.db.execute("PRAGMA locking_mode = EXCLUSIVE")
        try:
            self.db.execute(
                "INSERT OR REPLACE INTO meta VALUES ('held_by_pid', ?)", (str(os.getpid()),)
            )
            self.db.commit()
        except sqlite3.OperationalError as exc:  # another process holds it (30 s waited)
            self.db.execute("PRAGMA locking_mode = NORMAL")
            raise StoreError(
                f"the results store {self.path} is in use by another acord-bench command "
                f"({exc}); wait for it to finish or choose another --out"
            ) from None

    def release(self) -> None:
        """Let other processes in again (see :meth:`hold`)."""
        self.db.execute("PRAGMA locking_mode = NORMAL")
        self.db.execute("SELECT COUNT(*) FROM meta").fetchone()  # the mode takes effect here

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.db.close()

    def keys(self, *, results_only: bool = False) -> set[str]:
        """Every stored key; with ``results_only``, not those of harness errors."""
        sql = "SELECT key FROM episodes" + (" WHERE status != 'error'" if results_only else "")
        return {k for (k,) in self.db.execute(sql)}

    def add(self, row: EpisodeRow) -> bool:
        """Insert ``row`` and commit; False (and nothing written) if its key already has a
        result. A stored harness error ('error' row) of the same key is replaced."""
        added = self._insert(row)
        self.db.commit()
        return added

    def add_many(self, rows: Iterable[EpisodeRow]) -> int:
        """Insert ``rows`` in one transaction; the number newly added."""
        added = sum(self._insert(row) for row in rows)
        self.db.commit()
        return added

    def _insert(self, row: EpisodeRow) -> bool:
        # A stored harness error ('error' row) of the same key is replaced; results are not.
        self.db.execute("DELETE FROM episodes WHERE key = ? AND status = 'error'", (row.key,))
        cur = self.db.execute(
            "INSERT OR IGNORE INTO episodes (key, controller, scenario, user, seed, status, "
            "failure, scores, config, versions, controller_version, paint) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                row.key,
                row.controller,
                row.scenario,
                row.user,
                row.seed,
                row.status,
                row.failure,
                json.dumps(to_jsonable(row.scores), allow_nan=False),
                json.dumps(to_jsonable(row.config), allow_nan=False),
                json.dumps(to_jsonable(row.versions), allow_nan=False),
                row.controller_version,
                row.paint_blob,
            ),
        )
        if row.template is not None:
            tpl = row.template
            self.db.execute(
                "INSERT OR IGNORE INTO templates (digest, scenario, definition, shape, "
                "resolution, raster) VALUES (?, ?, ?, ?, ?, ?)",
                (
                    tpl.digest,
                    tpl.scenario,
                    json.dumps(tpl.definition, allow_nan=False),
                    json.dumps(list(tpl.shape)),
                    tpl.resolution,
                    tpl.raster_blob,
                ),
            )
        return cur.rowcount == 1

    def templates(self) -> dict[str, StoredTemplate]:
        """Every stored template by digest."""
        return {
            rec[0]: StoredTemplate(
                rec[0], rec[1], json.loads(rec[2]), tuple(json.loads(rec[3])), float(rec[4]), rec[5]
            )
            for rec in self.db.execute(
                "SELECT digest, scenario, definition, shape, resolution, raster FROM templates"
            )
        }

    def rows(self, keys: Iterable[str] | None = None) -> Iterator[EpisodeRow]:
        wanted = None if keys is None else set(keys)
        for rec in self.db.execute(
            "SELECT key, controller, scenario, user, seed, status, failure, scores, config, "
            "versions, controller_version, paint FROM episodes ORDER BY controller, "
            "scenario, user, seed"
        ):
            if wanted is not None and rec[0] not in wanted:
                continue
            # rows asked for by key are this code's plan's (today's scoring: every metric);
            # every row (export) may include rows scored before a metric existed
            yield self._row(rec, complete=wanted is not None)

    def _row(self, rec: tuple[Any, ...], *, complete: bool = False) -> EpisodeRow:
        """A stored row, refused if it is not one this code wrote (an unknown status, JSON
        that does not parse, fields of the wrong type): never served as a result."""
        key = rec[0]
        if rec[5] not in STATUSES:
            raise _damaged(
                self.path,
                f"the row {key!r} has status {rec[5]!r}, not one of {', '.join(STATUSES)}",
            )
        try:
            scores, config, versions = (json.loads(rec[i]) for i in (7, 8, 9))
        except (TypeError, ValueError) as exc:
            raise _damaged(
                self.path, f"the row {key!r} holds JSON that does not parse ({exc})"
            ) from None
        if (
            not all(isinstance(v, dict) for v in (scores, config, versions))
            or not isinstance(rec[4], int)
            or isinstance(rec[4], bool)
        ):
            raise _damaged(self.path, f"the row {key!r} has fields of the wrong type")
        if rec[5] == "ok":  # a result: every metric there, a number or none (NaN, null)
            missing = [m for m in _metric_names() if m not in scores] if complete else []
            wrong = [
                m
                for m in _metric_names()
                # (None: a metric an episode that ended early cannot have)
                if m in scores and scores[m] is not None and not isinstance(scores[m], (int, float))
            ]
            if missing or wrong:
                what = (
                    f"no {', '.join(missing)}" if missing else f"{wrong[0]} = {scores[wrong[0]]!r}"
                )
                raise StoreError(
                    f"the results store {self.path} holds a damaged row: episode {key!r} "
                    f"has {what} among its scores; {_drop_row_hint(key, self.path)}"
                )
        return EpisodeRow(
            key,
            rec[1],
            rec[2],
            rec[3],
            int(rec[4]),
            rec[5],
            rec[6],
            scores,
            config,
            versions,
            rec[10],
            rec[11],
        )

    def count(self) -> int:
        return int(self.db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])


@lru_cache(maxsize=1)
def _metric_names() -> tuple[str, ...]:
    """The scores every result row holds (:data:`acord_bench.metrics.METRICS`)."""
    from acord_bench.metrics import METRICS

    return tuple(m.name for m in METRICS)


def _drop_row_hint(key: str, path: Path | None = None) -> str:
    """How to drop one damaged row and keep the rest: its episode runs again next time."""
    store = str(path) if path is not None else "STORE"
    quoted = key.replace("'", "''")
    return (
        f"delete that row (sqlite3 {store} \"DELETE FROM episodes WHERE key = '{quoted}'\") "
        "and run the same command again to run that episode again; the other rows are kept"
    )
