"""Belief-driven strategies of the source: ``saccadic`` and ``epsilon_greedy`` (SPEC section 5)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.strategies.base import StrategyName, check_batch, check_real, empty_memory
from rocsafe_dbn.strategies.ties import break_ties, pick_uniform

__all__ = ["EpsilonGreedyStrategy", "SaccadicStrategy", "pairwise_distances"]

# Relative slack on the radius test, so that a radius such as sqrt(2) computed in floating
# point still includes the diagonal neighbours whose distance is the same number.
_RADIUS_RTOL = 1e-12


def pairwise_distances(grid: Grid) -> np.ndarray:
    """``(n, n)`` read-only Euclidean distances between all cells, in cell units."""
    d = grid.distances(np.arange(grid.n_cells))
    d.setflags(write=False)
    return d


@dataclass(frozen=True, eq=False)
class SaccadicStrategy:
    """The most probable cell of the whole grid, the agent's own cell included.

    Including the own cell means a positive reading (which raises the belief of the cell just
    read) is re-sampled at once. Ties: nearest, then uniformly at random
    (:func:`~rocsafe_dbn.strategies.ties.break_ties`). Draws ``(R, A)`` uniforms per call.
    Memory: none.
    """

    grid: Grid
    name: ClassVar[StrategyName] = StrategyName.SACCADIC
    _distances: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_distances", pairwise_distances(self.grid))

    def initial_memory(self, positions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return empty_memory(positions)

    def select(
        self,
        belief: np.ndarray,
        positions: np.ndarray,
        memory: np.ndarray,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray]:
        check_batch(self.grid, belief, positions, memory)
        n = self.grid.n_cells
        cells = break_ties(belief[..., :n], self._distances[positions], rng)
        return cells, memory


@dataclass(frozen=True, eq=False)
class EpsilonGreedyStrategy:
    """The most probable neighbour with probability ``1 - epsilon``, else a random neighbour.

    The neighbourhood of cell ``c`` is every *other* cell within Euclidean distance ``radius``
    of it (clipped to the grid, so a corner cell has fewer neighbours). On a lattice, radius 1
    gives the 4-neighbours, radius 1.5 the 8-neighbours, radius 4 up to 48 cells. A cell with
    an empty neighbourhood (a one-cell grid, or ``radius < 1`` on a lattice) stays where it is.

    Neighbourhoods are precomputed as a padded ``(n, k_max)`` index array with a mask, ordered
    by cell index. Per call, three ``(R, A)`` uniform arrays are drawn, in this order: whether
    to explore (``u < epsilon``), the exploring choice, the greedy tie-break. So ``epsilon = 0``
    is purely greedy and ``epsilon = 1`` uniform over the neighbourhood. Memory: none.

    Parameters
    ----------
    grid:
        The cells.
    epsilon:
        Exploration probability, in ``[0, 1]``.
    radius:
        Neighbourhood radius in cell units, ``> 0`` (``inf``: every other cell).
    """

    grid: Grid
    epsilon: float = 0.2
    radius: float = 4.0
    name: ClassVar[StrategyName] = StrategyName.EPSILON_GREEDY
    neighbours: np.ndarray = field(init=False, repr=False)
    neighbour_mask: np.ndarray = field(init=False, repr=False)
    _neighbour_distances: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        epsilon = check_real("epsilon", self.epsilon, low=0.0, high=1.0)
        radius = check_real("radius", self.radius, low=0.0, low_open=True, high=np.inf)
        object.__setattr__(self, "epsilon", epsilon)
        object.__setattr__(self, "radius", radius)
        d = pairwise_distances(self.grid)
        n = self.grid.n_cells
        within = (d <= radius * (1 + _RADIUS_RTOL)) & ~np.eye(n, dtype=bool)
        k_max = int(within.sum(axis=1).max())
        # A stable sort of "not within" puts each row's neighbours first, in index order.
        order = np.argsort(~within, axis=1, kind="stable")[:, :k_max].astype(np.int64)
        mask = np.take_along_axis(within, order, axis=1)
        nd = np.take_along_axis(d, order, axis=1)
        for a in (order, mask, nd):
            a.setflags(write=False)
        object.__setattr__(self, "neighbours", order)
        object.__setattr__(self, "neighbour_mask", mask)
        object.__setattr__(self, "_neighbour_distances", nd)

    def neighbourhood(self, cell: int) -> np.ndarray:
        """The neighbours of ``cell``, ascending cell indices."""
        c = self.grid.index(cell)
        return self.neighbours[c][self.neighbour_mask[c]].copy()

    def initial_memory(self, positions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return empty_memory(positions)

    def select(
        self,
        belief: np.ndarray,
        positions: np.ndarray,
        memory: np.ndarray,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray]:
        check_batch(self.grid, belief, positions, memory)
        n = self.grid.n_cells
        explore = rng.random(positions.shape) < self.epsilon
        u_explore = rng.random(positions.shape)
        cand = self.neighbours[positions]  # (R, A, k_max)
        mask = self.neighbour_mask[positions]
        scores = np.take_along_axis(belief[..., :n], cand, axis=-1)
        greedy = break_ties(scores, self._neighbour_distances[positions], rng, valid=mask)
        pick = np.where(explore, pick_uniform(mask, u_explore), greedy)
        if cand.shape[-1] == 0:  # no cell has a neighbour: everyone stays
            return positions.astype(np.int64), memory
        chosen = np.take_along_axis(cand, np.maximum(pick, 0)[..., None], axis=-1)[..., 0]
        cells = np.where(pick >= 0, chosen, positions).astype(np.int64)
        return cells, memory
