"""The ``sweep`` strategy: a fixed coverage path walked back and forth (docs/concepts/strategies.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from rocsafe_dbn.strategies.base import BatchStrategy, StrategyName

__all__ = ["SweepStrategy"]


@dataclass(frozen=True, eq=False)
class SweepStrategy(BatchStrategy):
    """Walk a coverage path over all cells forwards, then backwards, then forwards again, ...

    The path ``p_0 .. p_{n-1}`` is a permutation of the cells; by default the survey planner's
    :func:`~rocsafe_dbn.survey.coverage.coverage_path` (boustrophedon rows on a full lattice,
    row-major numbering). Reflecting at the ends without reading an end cell twice gives the
    cycle ``p_0, p_1, .., p_{n-1}, p_{n-2}, .., p_1`` of period ``P = 2 (n - 1)`` (``P = 1`` on a
    one-cell grid); on a 2 x 3 lattice it is ``0 1 2 5 4 3 4 5 2 1`` (period 10).

    Memory (``m = 1``): the cycle index of the cell the agent reads at its *next* move.
    A single agent joins the cycle at the path cell nearest its start, which, the path covering
    every cell, is its start cell itself, walking forwards; its first reading is there. Several
    sweeping agents share the one path: agent 0 joins as a single agent would, and agent ``k``
    of ``A`` starts ``floor(k P / A)`` cycle steps ahead of it, so the agents are spaced evenly
    along the cycle, walk in the same direction and together cover the path ``A`` times as fast
    (their start cells matter only for agent 0: moves cost one step whatever the distance).

    Draws no random variates. The choices are deterministic.

    Parameters
    ----------
    grid:
        The cells.
    path:
        Optional explicit path, a permutation of ``0 .. n-1``. ``None``: the survey planner's.
    """

    path: np.ndarray | None = None
    name: ClassVar[StrategyName] = StrategyName.SWEEP
    cycle: np.ndarray = field(init=False, repr=False)
    _join: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = self.grid.n_cells
        if self.path is None:
            # Imported here: the survey planner pulls in scipy.spatial, which the other
            # strategies (and an engine that never sweeps) do not need.
            from rocsafe_dbn.survey.coverage import coverage_path

            path = np.asarray(coverage_path(self.grid.coordinates), dtype=np.int64)
        else:
            raw = np.asarray(self.path)
            if raw.ndim != 1 or not np.issubdtype(raw.dtype, np.integer):
                raise ValueError(f"path must be a 1-d sequence of cell indices, got {self.path!r}")
            path = raw.astype(np.int64)
            if len(path) != n or not np.array_equal(np.sort(path), np.arange(n)):
                raise ValueError(
                    f"path must visit each of the {n} cells exactly once "
                    f"(a permutation of 0..{n - 1}), got {path.tolist()}"
                )
        path = path.copy()
        path.setflags(write=False)
        cycle = np.concatenate([path, path[-2:0:-1]])
        cycle.setflags(write=False)
        join = np.empty(n, dtype=np.int64)
        join[path] = np.arange(n)
        join.setflags(write=False)
        object.__setattr__(self, "path", path)
        object.__setattr__(self, "cycle", cycle)
        object.__setattr__(self, "_join", join)

    @property
    def period(self) -> int:
        """Length of the back-and-forth cycle, ``2 (n - 1)`` (1 on a one-cell grid)."""
        return len(self.cycle)

    def initial_memory(self, positions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        positions = np.asarray(positions, dtype=np.int64)
        agents = positions.shape[1]
        if agents == 0:
            return np.zeros(positions.shape + (1,), dtype=np.int64)
        offsets = (np.arange(agents, dtype=np.int64) * self.period) // agents
        start = self._join[positions[:, :1]]  # (R, 1): agent 0's join index anchors the team
        return ((start + offsets) % self.period)[..., None]

    def choose(self, cells_belief: np.ndarray, positions: np.ndarray, memory: np.ndarray,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        if memory.shape[-1] != 1:
            raise ValueError(f"sweep memory must have shape (R, A, 1), got {memory.shape}")
        index = memory[..., 0] % self.period
        return self.cycle[index], ((index + 1) % self.period)[..., None]
