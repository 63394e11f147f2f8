"""The one seed scheme: every random stream in acord-bench is derived here.

An episode has one integer seed (what the user types, what the store keeps). Each part that
draws random numbers gets its own *stream* of it, so that one part drawing more or fewer
numbers never shifts another's:

- ``stream_seed(seed, stream)``: an integer seed for a part, from NumPy's ``SeedSequence``
  with entropy ``[seed, stream]`` (the env, the user and the controller of an episode are
  streams 0, 1 and 2 of the episode seed; ACORD's k resampling is stream 0x4B of the training
  seed);
- ``generator(seed, stream)``: a ``numpy.random.Generator`` on the same sequence;
- ``substreams(seed, n)``: ``n`` independent child sequences of one part's seed (NumPy's
  ``SeedSequence.spawn``), for a part that needs several streams of its own (a simulated
  user's menu pick and its per-step noise).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from enum import IntEnum

import numpy as np

#: The largest episode seed: what the results store keeps a seed as (an SQLite INTEGER). A
#: sweep refuses a larger one before anything runs (its row could not be written).
MAX_SEED = 2**63 - 1


class Stream(IntEnum):
    """The streams of an episode seed."""

    ENV = 0
    USER = 1
    CONTROLLER = 2
    #: The process's global generators, seeded at each episode's start (:func:`seed_globals`).
    GLOBALS = 3
    #: ACORD's k resampling during training (of the training seed).
    BEHAVIOR_PARAMETERS = 0x4B


def sequence(seed: int, stream: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([int(seed), int(stream)])


def stream_seed(seed: int, stream: int) -> int:
    """A part's integer seed: stream ``stream`` of ``seed``."""
    return int(sequence(seed, stream).generate_state(1)[0])


def generator(seed: int, stream: int) -> np.random.Generator:
    """A generator on stream ``stream`` of ``seed``."""
    return np.random.default_rng(sequence(seed, stream))


def substreams(seed: int, n: int) -> list[np.random.SeedSequence]:
    """``n`` independent child sequences of one part's own seed."""
    return np.random.SeedSequence(int(seed)).spawn(n)


def seed_globals(seed: int) -> None:
    """Seed the process's global generators from stream :attr:`Stream.GLOBALS` of the episode
    seed ``seed``: Python's ``random``, numpy's legacy ``np.random`` and, where it is loaded,
    torch's. A plug-in controller that draws from them (rather than from the generator its
    ``reset`` seed makes) paints the same every time; the built-in parts draw from their own
    streams only, so their results do not move."""
    import random
    import sys

    value = stream_seed(seed, Stream.GLOBALS)
    random.seed(value)
    np.random.seed(value % 2**32)
    torch = sys.modules.get("torch")  # never imported for this: a plug-in that uses it has
    if torch is not None:
        _seed_torch(torch, value)


def _seed_torch(torch: object, value: int) -> None:
    """``torch.manual_seed(value)``, without its cost where no accelerator is there: with
    none, it seeds the CPU generator and queues each device's seeding with a captured stack
    (about 0.2 ms, each episode); the CPU generator seeded alone draws the same numbers."""
    accelerator = getattr(torch, "accelerator", None)  # torch >= 2.6
    is_available = getattr(accelerator, "is_available", None)
    if is_available is None or is_available():
        torch.manual_seed(value)  # pyright: ignore[reportAttributeAccessIssue]
    else:
        torch.default_generator.manual_seed(value)  # pyright: ignore[reportAttributeAccessIssue]


@contextlib.contextmanager
def episode_process(seed: int) -> Iterator[None]:
    """What an episode's process is put in for it: its global generators seeded
    (:func:`seed_globals`, before the controller is made: its constructor may draw), and a
    working folder the controller changed (``os.chdir`` in a plug-in's reset) changed back
    when the episode ends, so that it never moves where the command then writes its
    ``--out``, nor the next episode's relative paths."""
    import os

    seed_globals(seed)
    try:
        folder: str | None = os.getcwd()
    except OSError:  # a folder removed under the process: nothing to go back to
        folder = None
    try:
        yield
    finally:
        if folder is not None and os.path.isdir(folder):
            os.chdir(folder)
