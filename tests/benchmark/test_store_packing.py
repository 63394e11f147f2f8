"""How a row stores its painting (``store.pack_painting``, zlib's run-length strategy since
issue 38) and its template (``store.pack_raster``, level 6): every painting comes back as
the same array, and the blobs stores hold from before still read."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.store import (
    EpisodeRow,
    ResultsStore,
    StoredTemplate,
    pack_painting,
    pack_raster,
    unpack_raster,
)

#: A 37 x 53 ring and diagonal as a row stored its painting before pack_painting (the code
#: of git 9b6f8d1: ``zlib.compress(np.packbits(raster.ravel()).tobytes(), 6)``).
OLD_BLOB = bytes.fromhex(
    "789c7d4f390ec320101c4c011d3f30482ef28928f952ca1491bd2fb3acbc843225a58b489b1de88304a3b9"
    "6011704dfd441c50060842b7bc0aad4d6905fdd2dab499156a3acc5a7137ed72e065b0c35770276bcdc0d5"
    "b406675a1024232b98f39f9ecb05d9b4a75806fecd0ce6d84b671917c9cd489e5c6337f225772e24413911"
    "3247c1180fd0dae121fffe851f55ae2a45"
)


def _ring() -> np.ndarray:
    i, j = np.mgrid[0:37, 0:53]
    d2 = (i - 18) ** 2 + (j - 26) ** 2
    return ((d2 >= 100) & (d2 < 200)) | (i == j)


def _row(blob: bytes, shape: tuple[int, int]) -> EpisodeRow:
    return EpisodeRow(
        "k1",
        "tracer",
        "heart",
        "steady",
        0,
        "ok",
        None,
        {"success": True},
        {"paint_shape": list(shape)},
        {"acord_bench": "0"},
        "1",
        blob,
    )


def test_a_painting_stored_before_reads_as_it_was(tmp_path: Path) -> None:
    ring = _ring()
    assert np.array_equal(unpack_raster(OLD_BLOB, ring.shape), ring)
    with ResultsStore(tmp_path / "results.sqlite") as store:
        store.add(_row(OLD_BLOB, (37, 53)))
    with ResultsStore(tmp_path / "results.sqlite") as store:
        (row,) = store.rows()
    painting = row.paint()
    assert painting is not None and painting.dtype == np.bool_
    assert np.array_equal(painting, ring)


def test_a_template_is_packed_as_before() -> None:
    # A template's digest hashes its blob: the bytes of before (level 6) keep every digest.
    ring = _ring()
    made = StoredTemplate.make("ring", {"name": "ring"}, ring, 0.0005)
    assert made.raster_blob == zlib.compress(np.packbits(ring.ravel()).tobytes(), 6)
    assert np.array_equal(made.raster(), ring)


def test_a_painting_packed_now_reads_back_through_a_store(tmp_path: Path) -> None:
    ring = _ring()
    with ResultsStore(tmp_path / "results.sqlite") as store:
        store.add(_row(pack_painting(ring), (37, 53)))
    with ResultsStore(tmp_path / "results.sqlite") as store:
        (row,) = store.rows()
    painting = row.paint()
    assert painting is not None and np.array_equal(painting, ring)


@settings(max_examples=150, deadline=None)
@given(
    rows=st.integers(1, 70),
    cols=st.integers(1, 70),
    density=st.sampled_from([0.0, 0.02, 0.5, 1.0]),
    seed=st.integers(0, 2**16),
    strided=st.booleans(),
)
def test_every_painting_comes_back_as_the_same_array(
    rows: int, cols: int, density: float, seed: int, strided: bool
) -> None:
    """Any raster, blank, full or sparse, of any width (not a multiple of 8 too), C-ordered or
    not: the same bits in the stream as level 6's, and the same array back."""
    raster = np.random.default_rng(seed).random((rows, cols)) < density
    source = np.asfortranarray(raster) if strided else raster
    blob = pack_painting(source)
    assert zlib.decompress(blob) == zlib.decompress(pack_raster(raster))
    back = unpack_raster(blob, raster.shape)
    assert back.dtype == np.bool_ and back.shape == raster.shape
    assert np.array_equal(back, raster)


def test_a_blank_sheet_packs_small() -> None:
    blank = np.zeros((520, 520), dtype=bool)
    blob = pack_painting(blank)
    assert np.array_equal(unpack_raster(blob, blank.shape), blank)
    assert len(blob) < 200  # runs of zero bytes: a few bytes a run, not 33,800 bytes
