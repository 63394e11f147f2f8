"""The results store moved to :mod:`acord_bench.store` (below the sweep and the reports, which
both read it). This module re-exports its public names for callers not yet moved; import them
from :mod:`acord_bench.store`."""

from __future__ import annotations

from acord_bench.store import (
    EpisodeRow,
    ResultsStore,
    StoredTemplate,
    check_store_file,
    lock_store,
    pack_raster,
    unpack_raster,
)

__all__ = [
    "EpisodeRow",
    "ResultsStore",
    "StoredTemplate",
    "check_store_file",
    "lock_store",
    "pack_raster",
    "unpack_raster",
]
