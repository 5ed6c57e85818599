"""Move selection: the next cell of every agent from its belief and position (SPEC section 5).

One protocol for all strategies (:class:`Strategy`), vectorised over ``R`` runs and ``A`` agents;
see :mod:`rocsafe_dbn.strategies.base` for the axis conventions. Strategies:

- ``random``          a cell uniformly at random (:class:`RandomStrategy`)
- ``sweep``           a coverage path walked back and forth (:class:`SweepStrategy`)
- ``epsilon_greedy``  the most probable neighbour, or a random one (:class:`EpsilonGreedyStrategy`)
- ``saccadic``        the most probable cell of the grid (:class:`SaccadicStrategy`)
- ``cost_weighted``   the highest belief per unit look-plus-travel cost (:class:`CostWeightedStrategy`)

Ties in "most probable" are broken by :meth:`CandidateTable.choose`: nearest, then uniformly at random.
"""

from rocsafe_dbn.strategies.base import Strategy, StrategyName
from rocsafe_dbn.strategies.cost import CostWeightedStrategy
from rocsafe_dbn.strategies.factory import (
    make_strategy,
    parse_strategy_name,
    select_one,
    strategy_parameters,
)
from rocsafe_dbn.strategies.greedy import EpsilonGreedyStrategy, SaccadicStrategy
from rocsafe_dbn.strategies.sweep import SweepStrategy
from rocsafe_dbn.strategies.ties import CandidateTable, pick_uniform
from rocsafe_dbn.strategies.uniform import RandomStrategy

__all__ = [
    "CandidateTable",
    "CostWeightedStrategy",
    "EpsilonGreedyStrategy",
    "RandomStrategy",
    "SaccadicStrategy",
    "Strategy",
    "StrategyName",
    "SweepStrategy",
    "make_strategy",
    "parse_strategy_name",
    "pick_uniform",
    "select_one",
    "strategy_parameters",
]
