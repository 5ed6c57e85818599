"""The move-selection protocol shared by every strategy (docs/concepts/strategies.md).

Axis conventions (every strategy, every call):

- ``R`` independent runs are advanced at once, each with ``A`` agents; the grid has ``n`` cells,
  numbered ``0 .. n-1`` as in :class:`~rocsafe_dbn.models.grid.Grid`.
- ``belief``: ``(R, A, n + 1)`` float, each agent's normalised belief over ``TargetLoc``; the last
  entry is ``absent``, which is never a cell to move to.
- ``positions``: ``(R, A)`` int64, the cell each agent is in now.
- ``memory``: ``(R, A, m)`` int64, the only per-run state a strategy has (``m`` may be 0). The
  Monte Carlo engine may drop finished runs between calls by indexing ``belief``, ``positions``
  and ``memory`` with the same row mask, so nothing per-run may live on the strategy object.

Strategies see the belief and the positions only, never the true target. All randomness comes
from the :class:`numpy.random.Generator` passed to each call. Each strategy documents the
variates it draws per call; the number drawn depends only on the array shapes, never on the
belief, so a given seed and batch layout always reproduce the same stream.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.strategies.names import StrategyName

__all__ = ["BatchStrategy", "Strategy", "StrategyName", "check_batch", "check_real", "empty_memory"]


class Strategy(Protocol):
    """What the agent loop and the Monte Carlo engine call to choose the next cell of every agent.

    Implementations are frozen dataclasses holding their parameters, the grid and any
    precomputed arrays; they hold no per-run state.
    """

    @property
    def name(self) -> StrategyName:
        """Which strategy this is."""
        ...

    @property
    def grid(self) -> Grid:
        """The cells the strategy chooses among."""
        ...

    def initial_memory(self, positions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Memory before the first move.

        Parameters
        ----------
        positions:
            ``(R, A)`` int64 start cells.
        rng:
            Source of any randomness.

        Returns
        -------
        numpy.ndarray
            ``(R, A, m)`` int64 memory, ``m`` fixed per strategy (may be 0).
        """
        ...

    def select(
        self,
        belief: np.ndarray,
        positions: np.ndarray,
        memory: np.ndarray,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The next cell of every agent.

        Parameters
        ----------
        belief:
            ``(R, A, n + 1)`` normalised beliefs, last entry ``absent``.
        positions:
            ``(R, A)`` current cells.
        memory:
            ``(R, A, m)`` as returned by the previous call (or :meth:`initial_memory`).
        rng:
            Source of any randomness.

        Returns
        -------
        tuple of numpy.ndarray
            ``cells``: ``(R, A)`` int64 cells in ``0 .. n-1``; ``memory``: ``(R, A, m)`` int64.
        """
        ...

    @property
    def weighs_time(self) -> bool:
        """Whether :meth:`select_timed` reads the seconds (else the engine need not compute them)."""
        ...

    def select_timed(
        self,
        belief: np.ndarray,
        positions: np.ndarray,
        memory: np.ndarray,
        rng: np.random.Generator,
        seconds: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`select` in a scene: ``seconds`` ``(R, A, n)`` is how long each agent's drone
        would take until a reading at each cell ends (flight, hover, and a return to the depot
        with its recharge when the battery calls for one). Draws what :meth:`select` draws."""
        ...


def check_batch(grid: Grid, belief: np.ndarray, positions: np.ndarray, memory: np.ndarray) -> None:
    """Raise ``ValueError`` if the batch arrays do not have the shapes of the protocol."""
    n = grid.n_cells
    if belief.ndim != 3 or belief.shape[-1] != n + 1:
        raise ValueError(
            f"belief must have shape (R, A, {n + 1}) for a grid of {n} cells plus 'absent', "
            f"got {belief.shape}"
        )
    if positions.shape != belief.shape[:2]:
        raise ValueError(
            f"positions must have shape (R, A) = {belief.shape[:2]}, got {positions.shape}"
        )
    if memory.ndim != 3 or memory.shape[:2] != positions.shape:
        raise ValueError(
            f"memory must have shape (R, A, m) with (R, A) = {positions.shape}, got {memory.shape}"
        )


def empty_memory(positions: np.ndarray) -> np.ndarray:
    """The ``(R, A, 0)`` memory of a strategy that needs none."""
    return np.zeros(np.shape(positions) + (0,), dtype=np.int64)


def check_real(
    name: str,
    value: object,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
) -> float:
    """``value`` as a float if it is a finite real in the given range, else ``ValueError`` naming it.

    ``low`` is inclusive unless ``low_open``; ``high`` is inclusive; ``high=inf`` admits infinity.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        # ValueError, not TypeError: callers (configs, the factory) get one error type per bad value.
        raise ValueError(f"{name} must be a real number, got {value!r}")
    x = float(value)
    if np.isnan(x) or (np.isinf(x) and not (high == np.inf and x > 0)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if low is not None and (x < low or (low_open and x == low)):
        relation = ">" if low_open else ">="
        raise ValueError(f"{name} must be {relation} {low}, got {value!r}")
    if high is not None and x > high:
        raise ValueError(f"{name} must be <= {high}, got {value!r}")
    return x


@dataclass(frozen=True, eq=False)
class BatchStrategy(abc.ABC):
    """What every strategy of this package shares: the grid, the protocol's shape checks, and
    no memory unless it says otherwise. A strategy implements :meth:`choose` on the cells' part
    of the belief, ``(R, A, n)`` (``absent`` is never a cell to move to)."""

    grid: Grid
    name: ClassVar[StrategyName]
    weighs_time: ClassVar[bool] = False  # type: ignore[misc]  # the protocol's read-only property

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
        return self.choose(belief[..., : self.grid.n_cells], positions, memory, rng)

    def select_timed(
        self,
        belief: np.ndarray,
        positions: np.ndarray,
        memory: np.ndarray,
        rng: np.random.Generator,
        seconds: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`select` (a strategy that does not weigh time ignores ``seconds``)."""
        return self.select(belief, positions, memory, rng)

    @abc.abstractmethod
    def choose(self, cells_belief: np.ndarray, positions: np.ndarray, memory: np.ndarray,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """The next cell ``(R, A)`` of every agent and the memory for the next call."""
