"""The ``information_rate`` strategy: the most expected information about the target per second."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from rocsafe_dbn.strategies.base import BatchStrategy, StrategyName, check_batch, check_real
from rocsafe_dbn.strategies.cost import MIN_SECONDS, init_cell_costs
from rocsafe_dbn.strategies.ties import CandidateTable

__all__ = ["InformationRateStrategy", "reading_information"]


def _entropy_bits(p: np.ndarray) -> np.ndarray:
    """Binary entropy in bits, 0 at p = 0 and p = 1."""
    p = np.clip(p, 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(p * np.log2(p) + (1.0 - p) * np.log2(1.0 - p))
    return np.nan_to_num(h, nan=0.0)


def reading_information(cells_belief: np.ndarray, fpr: float, fnr: float) -> np.ndarray:
    """Mutual information (bits) between the target's state and a reading at each cell.

    A reading at cell ``i`` is 1 with probability ``1 - fnr`` if the target is there and
    ``fpr`` otherwise (in another cell, or absent), so with ``b_i`` the belief in cell ``i``::

        I_i = H(fpr + b_i (1 - fnr - fpr)) - b_i H(1 - fnr) - (1 - b_i) H(fpr)

    (``H`` the binary entropy): what one reading there is expected to tell about where the target
    is. It depends on the cell through ``b_i`` only; it is concave in ``b_i``, 0 at ``b_i = 0``
    and at ``b_i = 1`` (a cell already certain has nothing left to tell), with its maximum in
    between (near one half for the default rates).

    Examples
    --------
    >>> float(reading_information(np.array([0.0]), 0.2, 0.15)[0])
    0.0
    """
    b = np.asarray(cells_belief, dtype=float)
    on = fpr + b * (1.0 - fnr - fpr)
    return _entropy_bits(on) - b * _entropy_bits(np.array(1.0 - fnr)) - (1.0 - b) * _entropy_bits(
        np.array(fpr))


@dataclass(frozen=True, eq=False)
class InformationRateStrategy(BatchStrategy):
    """The cell whose reading is expected to tell most about the target per unit of cost.

    Score of cell ``i`` for an agent at cell ``a``::

        score_i = I_i / cost_i

    with ``I_i`` the mutual information between the target's state and a reading at ``i``
    (:func:`reading_information`, from the agents' modelled ``fpr``/``fnr``). In a scene (a
    search in seconds, :meth:`select_timed`) ``cost_i`` is the drone's seconds until that reading
    would end (flight at its speed, hover, and the way home with a recharge when the battery
    calls for it); otherwise it is ``look_cost + travel_cost * d(a, i)`` in cell units, as for
    ``cost_weighted``. Ties: nearest, then uniformly at random; draws ``(R, A)`` uniforms per
    call. Memory: none.

    Why. ``cost_weighted`` ranks belief per second; belief is what a reading may *confirm*, but
    the SPRT stops on evidence either way, and a reading at a cell of middling belief carries the
    most of it. Weighing that against seconds is the information-gathering rate
    that search theory's index rules approximate.

    Parameters
    ----------
    grid:
        The cells.
    fpr, fnr:
        The agents' modelled sensor rates, each in (0, 1).
    look_cost, travel_cost:
        The cost of a reading and per cell unit flown when no scene is given.
    """

    fpr: float = 0.2
    fnr: float = 0.15
    look_cost: float = 1.0
    travel_cost: float = 0.1
    name: ClassVar[StrategyName] = StrategyName.INFORMATION_RATE
    weighs_time: ClassVar[bool] = True  # type: ignore[misc]
    candidates: CandidateTable = field(init=False, repr=False)
    _inverse_costs: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for key in ("fpr", "fnr"):
            value = check_real(key, getattr(self, key), low=0.0, low_open=True, high=1.0)
            if value >= 1.0:
                raise ValueError(f"{key} must be < 1, got {value!r}")
            object.__setattr__(self, key, value)
        if self.fpr + self.fnr >= 1.0:
            raise ValueError(f"fpr + fnr must be < 1 (an informative sensor), got "
                             f"{self.fpr} + {self.fnr}")
        init_cell_costs(self)

    def choose(self, cells_belief: np.ndarray, positions: np.ndarray, memory: np.ndarray,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        scores = reading_information(cells_belief, self.fpr, self.fnr) * self._inverse_costs[positions]
        return self.candidates.choose(scores, positions, rng), memory

    def select_timed(self, belief: np.ndarray, positions: np.ndarray, memory: np.ndarray,
                     rng: np.random.Generator, seconds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        check_batch(self.grid, belief, positions, memory)
        information = reading_information(belief[..., : self.grid.n_cells], self.fpr, self.fnr)
        scores = information / np.maximum(seconds, MIN_SECONDS)
        return self.candidates.choose(scores, positions, rng), memory
