"""The ``random`` strategy: every agent moves to a cell drawn uniformly from all cells."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from rocsafe_dbn.strategies.base import BatchStrategy, StrategyName

__all__ = ["RandomStrategy"]


@dataclass(frozen=True, eq=False)
class RandomStrategy(BatchStrategy):
    """A cell uniformly at random from all ``n`` cells, the agent's own cell included.

    The baseline of the source's experiments: it ignores the belief entirely. Draws ``(R, A)``
    uniforms per call, cell ``floor(u n)`` (uniforms rather than ``Generator.integers``, whose
    buffered bounded draws a compiled per-run loop could not replay variate for variate).
    Memory: none (``m = 0``).

    Examples
    --------
    >>> s = RandomStrategy(Grid.lattice(2, 2))
    >>> rng = np.random.default_rng(1)
    >>> pos = np.zeros((1, 1), dtype=np.int64)
    >>> cells, _ = s.select(np.full((1, 1, 5), 0.2), pos, s.initial_memory(pos, rng), rng)
    >>> cells.shape
    (1, 1)
    """

    name: ClassVar[StrategyName] = StrategyName.RANDOM

    def choose(self, cells_belief: np.ndarray, positions: np.ndarray, memory: np.ndarray,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        n = self.grid.n_cells
        # The minimum guards u * n rounding up to n for u just below 1.
        cells = np.minimum((rng.random(positions.shape) * n).astype(np.int64), n - 1)
        return cells, memory
