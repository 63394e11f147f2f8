"""A simulated user's random draws, made a block of steps at a time.

Every step of :meth:`~acord_bench.scenarios.simulated_user.SimulatedUser.act` draws the same
numbers from the user's generator, whatever they are used for: four standard normals (the
perception and motor noise), then five uniforms (the lapse, repeat and noise draws and the
random action). :class:`StepDraws` makes them :data:`BLOCK` steps ahead, in that order, step
by step, into the rows of one array: the numbers each step would have drawn itself (the
generator's stream is the same; it only runs ahead of the episode, and what is drawn past its
last step is never used). A loop of draws in one go costs a fraction of the same draws one a
step between the env's and the controller's work, and a compiled one
(:func:`.user_kernels.fill_draws`, where the compiled step is) a fraction of numpy's two calls
a row.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: Steps drawn at a time: a scored episode's worth (the heart's take 251), so that most
#: episodes fill once (a compiled fill's call costs about what 200 rows' draws do).
BLOCK = 256
#: A step's draws: the normals at ``[0, 4)``, the uniforms at ``[4, 9)``.
NORMALS, UNIFORMS, PER_STEP = 4, 5, 9


class StepDraws:
    """The draws of the steps of one episode, :data:`BLOCK` at a time, into ``rows``
    (``(BLOCK, PER_STEP)`` float64, C-contiguous: a view into the compiled step's flat array,
    or an array of its own); ``compiled``: :func:`.user_kernels.fill_draws`, which fills them
    with the same numbers, or None for numpy's calls."""

    def __init__(
        self,
        rng: np.random.Generator | Callable[[], np.random.Generator],
        rows: np.ndarray | None = None,
        compiled: Callable[[np.random.Generator, np.ndarray], None] | None = None,
    ) -> None:
        if rows is None:
            rows = np.zeros((BLOCK, PER_STEP))
        if rows.shape != (BLOCK, PER_STEP) or rows.dtype != np.float64:
            raise ValueError(
                f"StepDraws needs ({BLOCK}, {PER_STEP}) float64 rows, got {rows.shape} {rows.dtype}"
            )
        if not rows.flags.c_contiguous:
            raise ValueError("StepDraws needs C-contiguous rows (each step's draws in a row)")
        self._rng, self.rows, self._compiled = rng, rows, compiled
        self.next = BLOCK  # the row of the next step's draws (none drawn yet)

    @property
    def rng(self) -> np.random.Generator:
        """The generator drawn from: the one given, or the one its maker (given instead)
        makes on the first draw (an episode that draws nothing seeds none)."""
        rng = self._rng
        if not isinstance(rng, np.random.Generator):
            rng = self._rng = rng()
        return rng

    def restart(self, rng: np.random.Generator | Callable[[], np.random.Generator]) -> None:
        """Draw from ``rng`` (or its maker's) from now on, none drawn yet (the rows kept:
        each is drawn before it is read), for a new episode."""
        self._rng, self.next = rng, BLOCK

    def take(self) -> int:
        """The row of this step's draws (the next :data:`BLOCK` steps' drawn first when the
        last block is used up)."""
        i = self.next
        if i == BLOCK:
            self.fill()
            i = 0
        self.next = i + 1
        return i

    def fill(self) -> None:
        """Draw the next :data:`BLOCK` steps' numbers into :attr:`rows`."""
        if self._compiled is not None:
            self._compiled(self.rng, self.rows)
            return
        rng = self.rng
        normal, uniform = rng.standard_normal, rng.random
        for row in self.rows:  # step by step: each step's normals, then its uniforms
            normal(out=row[:NORMALS])
            uniform(out=row[NORMALS:])


def act_generator(seed: int) -> np.random.Generator:
    """A simulated user's step stream for ``seed``: the second child of
    ``np.random.SeedSequence(seed).spawn(2)`` (the first is the menu's), made directly."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))


__all__ = ["BLOCK", "NORMALS", "PER_STEP", "UNIFORMS", "StepDraws", "act_generator"]
