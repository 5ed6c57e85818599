"""The ``cost_weighted`` strategy: search theory's "probability per unit cost" rule."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from rocsafe_dbn.strategies.base import BatchStrategy, StrategyName, check_batch, check_real
from rocsafe_dbn.strategies.greedy import pairwise_distances
from rocsafe_dbn.strategies.ties import CandidateTable

if TYPE_CHECKING:
    from rocsafe_dbn.strategies.information import InformationRateStrategy

__all__ = ["MIN_SECONDS", "CostWeightedStrategy"]

#: The least cost in seconds a reading is given (a drone with no hover time re-reading its own
#: cell would otherwise cost nothing).
MIN_SECONDS = 1e-3


@dataclass(frozen=True, eq=False)
class CostWeightedStrategy(BatchStrategy):
    """The cell with the highest belief per unit cost of looking there.

    Score of cell ``i`` for an agent at cell ``a``::

        score_i = b_i / (look_cost + travel_cost * d(a, i))

    with ``b_i`` the agent's belief that the target is in ``i`` and ``d`` the Euclidean distance
    in cell units; the own cell (``d = 0``) is a candidate. Ties in the score: nearest, then
    uniformly at random (:class:`~rocsafe_dbn.strategies.ties.CandidateTable`). Draws ``(R, A)``
    uniforms per call. Memory: none.

    Why this strategy. Search theory's classical result (Blackwell; Stone, *Theory of Optimal
    Search*, 1975) for a stationary target is that the look minimising the expected cost of
    finding it is in the cell maximising ``b_i * P_detect_i / c_i``, posterior probability times
    detection probability over the cost of the look. Here every cell has the same detection
    probability ``1 - fnr`` under the agents' model, a constant factor that cannot change the
    choice, so it is left out. The issue records travel distance because people flying real
    drones pay for it, while ``saccadic`` jumps across the grid whenever the maximum moves; with
    the cost of a look made ``look_cost`` plus ``travel_cost`` per cell flown, the rule trades a
    little time to decision for much shorter flights, and ``travel_cost = 0`` is exactly
    ``saccadic``, so the experiments can measure that trade-off along one parameter. (With a
    travel cost the cost depends on where the agent is, which is outside Blackwell's setting;
    the rule is then the standard myopic index heuristic, not a proven optimum.)

    The alternative considered, the cell with the largest expected reduction in the entropy of
    the *presence* decision, was rejected because it chooses what ``saccadic`` chooses: a
    reading at cell ``i`` is Bernoulli(``fpr``) if no target is present and
    Bernoulli(``fpr + (b_i / P) (1 - fnr - fpr)``) if one is (``P`` = belief in presence), so
    the mutual information between presence and the reading depends on the cell only through
    ``b_i``. Mutual information is convex in the channel for a fixed input distribution and zero
    when the two rows are equal, hence non-decreasing in ``b_i`` whenever ``1 - fnr > fpr``: its
    argmax is the most probable cell.

    In a scene (a search in seconds, :meth:`select_timed`) the cost is the drone's own: the
    seconds until a reading at ``i`` would end (the flight at its speed and the hover, and
    when the battery is too low for that and the way home, the return, the recharge and the
    flight out again), so ``score_i = b_i / seconds_i`` and ``look_cost``/``travel_cost`` are
    not used (a cost of zero seconds counts as :data:`MIN_SECONDS`).

    Parameters
    ----------
    grid:
        The cells.
    look_cost:
        Cost of one reading, ``> 0`` (the unit of cost).
    travel_cost:
        Cost per cell unit flown, ``>= 0``.
    """

    look_cost: float = 1.0
    travel_cost: float = 0.1
    name: ClassVar[StrategyName] = StrategyName.COST_WEIGHTED
    weighs_time: ClassVar[bool] = True  # type: ignore[misc]
    candidates: CandidateTable = field(init=False, repr=False)
    _inverse_costs: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        init_cell_costs(self)

    def choose(self, cells_belief: np.ndarray, positions: np.ndarray, memory: np.ndarray,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        scores = cells_belief * self._inverse_costs[positions]  # (R, A, n)
        return self.candidates.choose(scores, positions, rng), memory

    def select_timed(self, belief: np.ndarray, positions: np.ndarray, memory: np.ndarray,
                     rng: np.random.Generator, seconds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        check_batch(self.grid, belief, positions, memory)
        scores = belief[..., : self.grid.n_cells] / np.maximum(seconds, MIN_SECONDS)
        return self.candidates.choose(scores, positions, rng), memory


def init_cell_costs(strategy: CostWeightedStrategy | InformationRateStrategy) -> None:
    """Check a strategy's ``look_cost`` and ``travel_cost`` and set its ``candidates`` and
    ``_inverse_costs`` (``1 / (look_cost + travel_cost * d(a, i))``, ``(n, n)``), the cell-unit
    cost used when no scene is given."""
    look = check_real("look_cost", strategy.look_cost, low=0.0, low_open=True)
    travel = check_real("travel_cost", strategy.travel_cost, low=0.0)
    object.__setattr__(strategy, "look_cost", look)
    object.__setattr__(strategy, "travel_cost", travel)
    d = pairwise_distances(strategy.grid)
    table = CandidateTable.build(d, np.ones(d.shape, dtype=bool))
    # Multiplying by the reciprocal is cheaper per call than dividing (the engine calls this
    # for thousands of runs every step); the rounding difference is far below TIE_RTOL.
    inverse_costs = 1.0 / (look + travel * d)
    inverse_costs.setflags(write=False)
    object.__setattr__(strategy, "candidates", table)
    object.__setattr__(strategy, "_inverse_costs", inverse_costs)
