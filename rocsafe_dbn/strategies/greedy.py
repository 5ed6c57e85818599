"""Belief-driven strategies of the source: ``saccadic`` and ``epsilon_greedy`` (docs/concepts/strategies.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.strategies.base import BatchStrategy, StrategyName, check_real
from rocsafe_dbn.strategies.ties import CandidateTable

__all__ = ["EpsilonGreedyStrategy", "SaccadicStrategy", "pairwise_distances"]

# Relative slack on the radius test, so that a radius such as sqrt(2) computed in floating
# point still includes the diagonal neighbours whose distance is the same number.
_RADIUS_RTOL = 1e-12


def pairwise_distances(grid: Grid) -> np.ndarray:
    """``(n, n)`` Euclidean distances between all cells, in cell units."""
    return grid.distances(np.arange(grid.n_cells))


@dataclass(frozen=True, eq=False)
class SaccadicStrategy(BatchStrategy):
    """The most probable cell of the whole grid, the agent's own cell included.

    Including the own cell means a positive reading (which raises the belief of the cell just
    read) is re-sampled at once. Ties: nearest, then uniformly at random
    (:class:`~rocsafe_dbn.strategies.ties.CandidateTable`). Draws ``(R, A)`` uniforms per
    call. Memory: none.
    """

    name: ClassVar[StrategyName] = StrategyName.SACCADIC
    candidates: CandidateTable = field(init=False, repr=False)

    def __post_init__(self) -> None:
        d = pairwise_distances(self.grid)
        table = CandidateTable.build(d, np.ones(d.shape, dtype=bool))
        object.__setattr__(self, "candidates", table)

    def choose(self, cells_belief: np.ndarray, positions: np.ndarray, memory: np.ndarray,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        cells = self.candidates.choose(cells_belief, positions, rng)
        return cells, memory


@dataclass(frozen=True, eq=False)
class EpsilonGreedyStrategy(BatchStrategy):
    """The most probable neighbour with probability ``1 - epsilon``, else a random neighbour.

    The neighbourhood of cell ``c`` is every *other* cell within Euclidean distance ``radius``
    of it (clipped to the grid, so a corner cell has fewer neighbours). On a lattice, radius 1
    gives the 4-neighbours, radius 1.5 the 8-neighbours, radius 4 up to 48 cells. A cell with
    an empty neighbourhood (a one-cell grid, or ``radius < 1`` on a lattice) stays where it is.

    Neighbourhoods are precomputed as a padded ``(n, k_max)`` table with a count per cell and an ``(n, n)`` mask
    (:class:`~rocsafe_dbn.strategies.ties.CandidateTable`). Per call, three ``(R, A)`` uniform
    arrays are drawn, in this order: whether to explore (``u < epsilon``), the exploring
    choice, the greedy tie-break. So ``epsilon = 0`` is purely greedy and ``epsilon = 1``
    uniform over the neighbourhood. Memory: none.

    Parameters
    ----------
    grid:
        The cells.
    epsilon:
        Exploration probability, in ``[0, 1]``.
    radius:
        Neighbourhood radius in cell units, ``> 0`` (``inf``: every other cell).
    """

    epsilon: float = 0.2
    radius: float = 4.0
    name: ClassVar[StrategyName] = StrategyName.EPSILON_GREEDY
    candidates: CandidateTable = field(init=False, repr=False)
    _penalty: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        epsilon = check_real("epsilon", self.epsilon, low=0.0, high=1.0)
        radius = check_real("radius", self.radius, low=0.0, low_open=True, high=np.inf)
        object.__setattr__(self, "epsilon", epsilon)
        object.__setattr__(self, "radius", radius)
        d = pairwise_distances(self.grid)
        within = (d <= radius * (1 + _RADIUS_RTOL)) & ~np.eye(self.grid.n_cells, dtype=bool)
        table = CandidateTable.build(d, within)
        # Added to the beliefs: 0 for a neighbour, -inf elsewhere (never the best neighbour).
        penalty = np.where(within, 0.0, -np.inf)
        penalty.setflags(write=False)
        object.__setattr__(self, "candidates", table)
        object.__setattr__(self, "_penalty", penalty)

    def neighbourhood(self, cell: int | tuple[int, int]) -> np.ndarray:
        """The neighbours of ``cell``, ascending cell indices."""
        c = self.grid.index(cell)
        return np.sort(self.candidates.cells[c, : self.candidates.counts[c]])

    def choose(self, cells_belief: np.ndarray, positions: np.ndarray, memory: np.ndarray,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        table = self.candidates
        explore = rng.random(positions.shape) < self.epsilon
        u_explore = rng.random(positions.shape)
        scores = cells_belief + self._penalty[positions]
        greedy = table.choose(scores, positions, rng)
        count = table.counts[positions]
        # Real candidates come first in every row, so a uniform one is at floor(u * count).
        at = np.minimum((u_explore * count).astype(np.int64), np.maximum(count - 1, 0))
        uniform = table.cells[positions, at] if table.width else positions
        cells = np.where(explore, uniform, greedy)
        # An agent without neighbours stays (greedy gives -1 and uniform its own cell for it).
        cells = np.where(count > 0, cells, positions)
        return cells.astype(np.int64), memory
