"""Every episode of a results store as one table: a row per episode with each of its scores
and its provenance (``acord-bench export``), for R, JASP, pandas or a spreadsheet.

Columns, in this order:

* provenance: ``key`` (the store's key of the episode: what it ran and under which scoring),
  ``protocol``, ``controller``, ``controller_version``, ``scenario``, ``user``, ``seed``,
  ``status`` (``ok``, ``failed``, ``error``), ``failure``, ``input_kind``, ``menu_choice``;
* every metric of :data:`acord_bench.metrics.METRICS`, by its name (``success`` as 1 or 0);
* the other numbers an episode's scores hold (``steps``, ``wall_time_s``, the alignment's
  shift as ``alignment_shift_row_mm`` and ``alignment_shift_col_mm``, ...), sorted by name;
* ``version_<package>``: the versions the episode ran with (Python, acord-bench, numpy, ...,
  ``git_commit``).

A score an episode does not have (an episode that did not run, or a NaN) is an empty cell in
CSV and a null in Parquet: NA in R and JASP, NaN in pandas. Names are written as CSV cells no
spreadsheet reads as a formula (:func:`acord_bench.outputs.csv_text`). Parquet needs pyarrow
(``pip install pyarrow``), imported only when asked for.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO

from acord_bench.errors import BadArgumentError, StoreError
from acord_bench.metrics import METRICS
from acord_bench.outputs import csv_text, write_atomic
from acord_bench.store import EpisodeRow

__all__ = ["FORMATS", "PROVENANCE", "episode_table", "is_export", "write_episodes"]

FORMATS = ("csv", "parquet")
#: The provenance columns (text, but for ``seed``).
PROVENANCE = (
    "key",
    "protocol",
    "controller",
    "controller_version",
    "scenario",
    "user",
    "seed",
    "status",
    "failure",
    "input_kind",
    "menu_choice",
)
#: Scores that are not numbers of the episode (the failure is a provenance column already).
_NOT_SCORES = frozenset({"failure"})
#: What a Parquet file this module writes says of itself (its schema's metadata).
MADE_BY = "acord-bench export"
#: How a CSV this module writes begins (its header).
CSV_HEADER = ",".join(PROVENANCE)


def is_export(path: Path) -> bool:
    """Whether ``path`` is a file this module wrote (so writing it again replaces nothing of
    the user's): a CSV beginning with its header, a Parquet file whose footer names it."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(CSV_HEADER))
            fh.seek(max(0, path.stat().st_size - 65536))
            tail = fh.read()
    except OSError:
        return False
    return head == CSV_HEADER.encode() or (tail.endswith(b"PAR1") and MADE_BY.encode() in tail)


def _number(value: Any) -> float | None:
    if isinstance(value, bool):
        return 1.0 if value else 0.0
    if isinstance(value, (int, float)) and math.isfinite(value):
        return float(value)
    return None


def _score_columns(rows: Sequence[EpisodeRow]) -> list[str]:
    metrics = [m.name for m in METRICS]
    extra: set[str] = set()
    for row in rows:
        for key, value in row.scores.items():
            if key in metrics or key in _NOT_SCORES:
                continue
            if key == "alignment_shift_mm":
                extra |= {"alignment_shift_row_mm", "alignment_shift_col_mm"}
            elif isinstance(value, (int, float)) or value is None:
                extra.add(key)
    return metrics + sorted(extra)


def _scores(row: EpisodeRow, columns: Sequence[str]) -> list[float | None]:
    scores = dict(row.scores)
    shift = scores.pop("alignment_shift_mm", None)
    if isinstance(shift, (list, tuple)) and len(shift) == 2:
        scores["alignment_shift_row_mm"], scores["alignment_shift_col_mm"] = shift
    return [_number(scores.get(c)) for c in columns]


def episode_table(rows: Sequence[EpisodeRow]) -> tuple[list[str], list[str], list[list[Any]]]:
    """(score columns, version columns, one record per episode): each record is the
    provenance values (:data:`PROVENANCE`), then the scores (None where missing), then the
    versions (None where the episode did not record that package)."""
    score_cols = _score_columns(rows)
    packages = sorted({k for row in rows for k in row.versions})
    records = []
    for row in sorted(
        rows, key=lambda r: (r.protocol, r.controller, r.scenario, r.user, r.seed, r.key)
    ):
        choice = row.config.get("menu_choice")
        provenance = [
            row.key,
            row.protocol,
            row.controller,
            row.controller_version,
            row.scenario,
            row.user,
            int(row.seed),
            row.status,
            row.failure,
            row.config.get("input_kind"),
            None if choice is None else str(choice),
        ]
        versions = [None if row.versions.get(p) is None else str(row.versions[p]) for p in packages]
        records.append(provenance + _scores(row, score_cols) + versions)
    return score_cols, [f"version_{p}" for p in packages], records


def _pyarrow() -> Any:
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401  (pyarrow.parquet, used below, is a submodule)
    except ImportError:
        raise BadArgumentError(
            "--format parquet needs pyarrow, which is not installed: "
            "install it with `pip install pyarrow`, or export --format csv"
        ) from None
    return pyarrow


def write_episodes(rows: Sequence[EpisodeRow], out: Path, fmt: str = "csv") -> int:
    """Write every row to ``out`` as ``fmt`` (``csv`` or ``parquet``); the number written.
    The file is written whole or not at all (through a temporary file beside it)."""
    if fmt not in FORMATS:
        raise BadArgumentError(f"--format {fmt!r}: choose csv or parquet")
    pa = _pyarrow() if fmt == "parquet" else None  # before anything is written
    score_cols, version_cols, records = episode_table(rows)
    columns = [*PROVENANCE, *score_cols, *version_cols]
    out = Path(out)

    def write(fh: BinaryIO) -> None:
        if pa is None:
            text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
            writer = csv.writer(text)
            writer.writerow(columns)
            for record in records:
                writer.writerow([_csv_cell(v) for v in record])
            text.flush()
            text.detach()  # the file stays open for write_atomic to close
        else:
            _write_parquet(pa, columns, len(PROVENANCE), len(score_cols), records, fh)

    try:
        write_atomic(out, write)
    except OSError as exc:
        raise StoreError(f"cannot write {out} ({exc.strerror or exc})") from None
    return len(records)


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    return csv_text(value)


def _write_parquet(
    pa: Any,
    columns: list[str],
    n_provenance: int,
    n_scores: int,
    records: list[list[Any]],
    fh: BinaryIO,
) -> None:
    types = (
        [pa.string()] * n_provenance
        + [pa.float64()] * n_scores
        + [pa.string()] * (len(columns) - n_provenance - n_scores)
    )
    types[PROVENANCE.index("seed")] = pa.int64()
    arrays = [pa.array([r[i] for r in records], type=t) for i, t in enumerate(types)]
    schema = pa.schema(
        [pa.field(c, t) for c, t in zip(columns, types)], metadata={"made_by": MADE_BY}
    )
    pa.parquet.write_table(pa.Table.from_arrays(arrays, schema=schema), fh)
