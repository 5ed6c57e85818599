"""Building strategies by name, and choosing one cell for one agent (notebooks, agent loops)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.strategies.base import Strategy, StrategyName
from rocsafe_dbn.strategies.cost import CostWeightedStrategy
from rocsafe_dbn.strategies.greedy import EpsilonGreedyStrategy, SaccadicStrategy
from rocsafe_dbn.strategies.information import InformationRateStrategy
from rocsafe_dbn.strategies.sweep import SweepStrategy
from rocsafe_dbn.strategies.uniform import RandomStrategy

__all__ = ["make_strategy", "parse_strategy_name", "select_one", "strategy_parameters"]

_CLASSES: dict[StrategyName, type] = {
    StrategyName.RANDOM: RandomStrategy,
    StrategyName.SWEEP: SweepStrategy,
    StrategyName.EPSILON_GREEDY: EpsilonGreedyStrategy,
    StrategyName.SACCADIC: SaccadicStrategy,
    StrategyName.COST_WEIGHTED: CostWeightedStrategy,
    StrategyName.INFORMATION_RATE: InformationRateStrategy,
}


def parse_strategy_name(name: str | StrategyName) -> StrategyName:
    """The :class:`StrategyName` of ``name``, or ``ValueError`` listing the allowed names."""
    try:
        return StrategyName(name)
    except ValueError:
        allowed = ", ".join(repr(s.value) for s in StrategyName)
        raise ValueError(f"unknown strategy {name!r}; allowed: {allowed}") from None


def strategy_parameters(name: str | StrategyName) -> tuple[str, ...]:
    """The keyword parameters that strategy ``name`` takes (besides the grid), in order.

    Useful to pass a shared configuration section (``epsilon``, ``radius``, ...) to each of
    several strategies: keep only the keys the strategy takes.

    >>> strategy_parameters("epsilon_greedy")
    ('epsilon', 'radius')
    >>> strategy_parameters("saccadic")
    ()
    """
    cls = _CLASSES[parse_strategy_name(name)]
    return tuple(f.name for f in dataclasses.fields(cls) if f.init and f.name != "grid")


def make_strategy(name: str | StrategyName, grid: Grid, **params: Any) -> Strategy:
    """The strategy called ``name`` on ``grid`` with the given parameters.

    Parameters
    ----------
    name:
        One of :class:`StrategyName` (or its string value).
    grid:
        The cells.
    **params:
        The strategy's parameters (see :func:`strategy_parameters`): ``sweep``: ``path``;
        ``epsilon_greedy``: ``epsilon``, ``radius``; ``cost_weighted``: ``look_cost``,
        ``travel_cost``; ``information_rate``: ``fpr``, ``fnr``, ``look_cost``,
        ``travel_cost``; ``random`` and ``saccadic`` take none.

    Raises
    ------
    ValueError
        For an unknown name (listing the allowed ones), a parameter the strategy does not take
        (naming it and listing those it takes) or a bad parameter value (naming it).

    Examples
    --------
    >>> make_strategy("epsilon_greedy", Grid.lattice(10, 10), epsilon=0.1).radius
    4.0
    """
    key = parse_strategy_name(name)
    allowed = strategy_parameters(key)
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        takes = ", ".join(allowed) if allowed else "no parameters"
        raise ValueError(
            f"strategy {key.value!r} has no parameter {unknown[0]!r}; it takes: {takes}"
        )
    strategy: Strategy = _CLASSES[key](grid, **params)
    return strategy


def select_one(
    strategy: Strategy,
    belief: np.ndarray,
    position: int,
    rng: np.random.Generator,
    memory: np.ndarray | None = None,
) -> tuple[int, np.ndarray]:
    """The next cell of a single agent in a single run.

    Parameters
    ----------
    strategy:
        Any strategy.
    belief:
        ``(n + 1,)`` normalised belief, last entry ``absent``.
    position:
        The agent's current cell.
    rng:
        Source of any randomness.
    memory:
        ``(m,)`` memory returned by the previous call; ``None`` on the first call (the
        strategy's initial memory for ``position`` is used).

    Returns
    -------
    tuple
        ``(cell, memory)``: the next cell (int) and the ``(m,)`` memory to pass next time.

    Examples
    --------
    >>> grid = Grid.lattice(1, 3)
    >>> cell, _ = select_one(make_strategy("saccadic", grid), np.array([0.1, 0.6, 0.2, 0.1]),
    ...                      0, np.random.default_rng(0))
    >>> cell
    1
    """
    b = np.asarray(belief, dtype=float)
    if b.ndim != 1:
        raise ValueError(f"belief must be a 1-d vector over the cells and 'absent', got {b.shape}")
    pos = np.array([[strategy.grid.index(int(position))]], dtype=np.int64)
    if memory is None:
        mem = strategy.initial_memory(pos, rng)
    else:
        mem = np.asarray(memory, dtype=np.int64).reshape(1, 1, -1)
    cells, new_memory = strategy.select(b[None, None, :], pos, mem, rng)
    return int(cells[0, 0]), new_memory[0, 0]
