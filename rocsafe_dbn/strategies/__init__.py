"""Move selection: the next cell of every agent from its belief and position (docs/concepts/strategies.md).

One protocol for all strategies (:class:`Strategy`), vectorised over ``R`` runs and ``A`` agents;
see :mod:`rocsafe_dbn.strategies.base` for the axis conventions. Strategies:

- ``random``          a cell uniformly at random (:class:`RandomStrategy`)
- ``sweep``           a coverage path walked back and forth (:class:`SweepStrategy`)
- ``epsilon_greedy``  the most probable neighbour, or a random one (:class:`EpsilonGreedyStrategy`)
- ``saccadic``        the most probable cell of the grid (:class:`SaccadicStrategy`)
- ``cost_weighted``   the highest belief per unit look-plus-travel cost, or per second in a scene
                      (:class:`CostWeightedStrategy`)
- ``information_rate`` the most expected information about the target per unit cost, or per
                      second in a scene (:class:`InformationRateStrategy`)

Ties in "most probable" are broken by :meth:`CandidateTable.choose`: nearest, then uniformly at random.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from rocsafe_dbn.strategies.names import StrategyName

if TYPE_CHECKING:
    from rocsafe_dbn.strategies.base import Strategy
    from rocsafe_dbn.strategies.cost import CostWeightedStrategy
    from rocsafe_dbn.strategies.factory import (
        make_strategy,
        parse_strategy_name,
        select_one,
        strategy_parameters,
    )
    from rocsafe_dbn.strategies.greedy import EpsilonGreedyStrategy, SaccadicStrategy
    from rocsafe_dbn.strategies.information import InformationRateStrategy
    from rocsafe_dbn.strategies.sweep import SweepStrategy
    from rocsafe_dbn.strategies.ties import CandidateTable, pick_uniform
    from rocsafe_dbn.strategies.uniform import RandomStrategy

# Where each public name lives. They are imported on first use (PEP 562), so that
# ``StrategyName`` (the command line's help) costs no numpy.
_HOMES = {
    "Strategy": "base",
    "CostWeightedStrategy": "cost",
    "make_strategy": "factory",
    "parse_strategy_name": "factory",
    "select_one": "factory",
    "strategy_parameters": "factory",
    "EpsilonGreedyStrategy": "greedy",
    "SaccadicStrategy": "greedy",
    "InformationRateStrategy": "information",
    "SweepStrategy": "sweep",
    "CandidateTable": "ties",
    "pick_uniform": "ties",
    "RandomStrategy": "uniform",
}


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "CandidateTable",
    "CostWeightedStrategy",
    "EpsilonGreedyStrategy",
    "InformationRateStrategy",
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
