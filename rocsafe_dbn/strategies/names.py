"""The names of the move-selection strategies, in a module of their own that imports nothing
heavy (the command line lists them in its help without loading numpy)."""

from __future__ import annotations

import enum

__all__ = ["StrategyName"]


class StrategyName(enum.StrEnum):
    """The names of the move-selection strategies (the values are the names used in configs)."""

    RANDOM = "random"
    SWEEP = "sweep"
    EPSILON_GREEDY = "epsilon_greedy"
    SACCADIC = "saccadic"
    COST_WEIGHTED = "cost_weighted"
    INFORMATION_RATE = "information_rate"
