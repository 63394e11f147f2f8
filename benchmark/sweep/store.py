"""The results store: one SQLite file, one row per episode, written as each episode ends.

Every row carries its provenance: scores, the resolved config, seed, package and code
versions and the controller's version, plus the painting itself (bit-packed, compressed) so
reports and heatmaps can be made again without re-running anything. A row is committed the
moment its episode ends, so a sweep that is killed loses at most the episodes in flight, and
the primary key (the job key) means nothing is recorded twice.
"""

from __future__ import annotations

import json
import sqlite3
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.errors import AcordBenchError
from acord_bench.jsonable import to_jsonable

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS episodes (
    key TEXT PRIMARY KEY,
    controller TEXT NOT NULL,
    scenario TEXT NOT NULL,
    user TEXT NOT NULL,
    seed INTEGER NOT NULL,
    status TEXT NOT NULL,            -- 'ok' (the episode ran; it may still have failed its task)
                                     -- or 'error' (the harness could not run it)
    failure TEXT,
    scores TEXT NOT NULL,            -- JSON
    config TEXT NOT NULL,            -- JSON: the resolved config of the episode
    versions TEXT NOT NULL,          -- JSON: package, code and controller versions
    controller_version TEXT,
    paint BLOB,                      -- zlib(packbits(paint)), shape in config
    created_at TEXT NOT NULL DEFAULT (datetime('now'))
);
CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT NOT NULL);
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

    def paint(self) -> np.ndarray | None:
        if self.paint_blob is None:
            return None
        shape = tuple(self.config["paint_shape"])
        bits = np.frombuffer(zlib.decompress(self.paint_blob), dtype=np.uint8)
        return np.unpackbits(bits)[: shape[0] * shape[1]].reshape(shape).astype(bool)


def pack_paint(paint: np.ndarray) -> bytes:
    return zlib.compress(np.packbits(paint.astype(bool).ravel()).tobytes(), 6)


class ResultsStore:
    """An SQLite results store (the embedded default). Use as a context manager."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.db = sqlite3.connect(self.path, timeout=30.0)
            self.db.executescript(_SCHEMA)
            self.db.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)",
                            (str(SCHEMA_VERSION),))
            self.db.commit()
        except sqlite3.DatabaseError as exc:
            raise AcordBenchError(f"{self.path} is not a usable results store ({exc}); "
                                  "move it aside or choose another --out") from exc

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.db.close()

    def keys(self) -> set[str]:
        return {k for (k,) in self.db.execute("SELECT key FROM episodes")}

    def add(self, row: EpisodeRow) -> bool:
        """Insert ``row`` and commit; False (and nothing written) if its key is present."""
        cur = self.db.execute(
            "INSERT OR IGNORE INTO episodes (key, controller, scenario, user, seed, status, "
            "failure, scores, config, versions, controller_version, paint) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (row.key, row.controller, row.scenario, row.user, row.seed, row.status,
             row.failure, json.dumps(to_jsonable(row.scores), allow_nan=False),
             json.dumps(to_jsonable(row.config), allow_nan=False),
             json.dumps(to_jsonable(row.versions), allow_nan=False), row.controller_version,
             row.paint_blob))
        self.db.commit()
        return cur.rowcount == 1

    def rows(self, keys: Iterable[str] | None = None) -> Iterator[EpisodeRow]:
        wanted = None if keys is None else set(keys)
        for rec in self.db.execute(
                "SELECT key, controller, scenario, user, seed, status, failure, scores, config, "
                "versions, controller_version, paint FROM episodes ORDER BY controller, "
                "scenario, user, seed"):
            if wanted is not None and rec[0] not in wanted:
                continue
            yield EpisodeRow(rec[0], rec[1], rec[2], rec[3], int(rec[4]), rec[5], rec[6],
                             json.loads(rec[7]), json.loads(rec[8]), json.loads(rec[9]),
                             rec[10], rec[11])

    def count(self) -> int:
        return int(self.db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])

