"""``make_strategy``, ``strategy_parameters`` and the single-agent ``select_one``."""

from __future__ import annotations

import numpy as np
import pytest

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.strategies import (
    CostWeightedStrategy,
    EpsilonGreedyStrategy,
    RandomStrategy,
    SaccadicStrategy,
    Strategy,
    StrategyName,
    SweepStrategy,
    make_strategy,
    select_one,
    strategy_parameters,
)

GRID = Grid.lattice(2, 3)


@pytest.mark.parametrize(
    ("name", "cls"),
    [
        ("random", RandomStrategy),
        ("sweep", SweepStrategy),
        ("epsilon_greedy", EpsilonGreedyStrategy),
        ("saccadic", SaccadicStrategy),
        ("cost_weighted", CostWeightedStrategy),
        (StrategyName.SACCADIC, SaccadicStrategy),
    ],
)
def test_names_build_their_strategy(name, cls):
    s = make_strategy(name, GRID)
    assert isinstance(s, cls)
    assert s.name == StrategyName(name) and s.name == str(name)
    assert s.grid is GRID


def test_defaults_are_the_spec_ones():
    s = make_strategy("epsilon_greedy", GRID)
    assert (s.epsilon, s.radius) == (0.2, 4.0)
    s = make_strategy("epsilon_greedy", GRID, epsilon=0, radius=1)
    assert (s.epsilon, s.radius) == (0.0, 1.0) and isinstance(s.epsilon, float)


def test_unknown_name_lists_the_allowed_ones():
    with pytest.raises(ValueError, match="unknown strategy 'greedy'") as info:
        make_strategy("greedy", GRID)
    for name in ("random", "sweep", "epsilon_greedy", "saccadic", "cost_weighted"):
        assert repr(name) in str(info.value)


def test_unknown_parameter_is_named():
    with pytest.raises(ValueError, match="'radius'.*takes: no parameters"):
        make_strategy("saccadic", GRID, radius=2)
    with pytest.raises(ValueError, match="'epsilom'.*epsilon, radius"):
        make_strategy("epsilon_greedy", GRID, epsilom=0.1)


def test_strategy_parameters():
    assert strategy_parameters("random") == ()
    assert strategy_parameters("sweep") == ("path",)
    assert strategy_parameters("epsilon_greedy") == ("epsilon", "radius")
    assert strategy_parameters("saccadic") == ()
    assert strategy_parameters(StrategyName.COST_WEIGHTED) == ("look_cost", "travel_cost")
    with pytest.raises(ValueError, match="unknown strategy"):
        strategy_parameters("nope")


def test_filtering_a_shared_config_section():
    # The engine's [search] section carries epsilon and radius for every listed strategy.
    section = {"epsilon": 0.1, "radius": 2.0}
    for name in StrategyName:
        params = {k: v for k, v in section.items() if k in strategy_parameters(name)}
        make_strategy(name, GRID, **params)


def test_select_one_threads_the_sweep_memory():
    # 2 x 3 lattice sweep cycle: 0 1 2 5 4 3 4 5 2 1 (see test_strategies_known_answers).
    s: Strategy = make_strategy("sweep", GRID)
    rng = np.random.default_rng(0)
    belief = np.full(7, 1 / 7)
    cell, memory = select_one(s, belief, 2, rng)
    seen = [cell]
    for _ in range(5):
        cell, memory = select_one(s, belief, cell, rng, memory)
        seen.append(cell)
    assert seen == [2, 5, 4, 3, 4, 5]
    assert isinstance(seen[0], int) and memory.shape == (1,)


def test_select_one_saccadic_and_bad_inputs():
    s = make_strategy("saccadic", GRID)
    rng = np.random.default_rng(0)
    cell, memory = select_one(s, np.array([0.1, 0.1, 0.1, 0.1, 0.3, 0.1, 0.2]), 0, rng)
    assert (cell, memory.shape) == (4, (0,))
    with pytest.raises(ValueError, match="belief"):
        select_one(s, np.full((1, 7), 1 / 7), 0, rng)
    with pytest.raises(ValueError, match="belief"):
        select_one(s, np.full(6, 1 / 6), 0, rng)
    with pytest.raises(ValueError, match="outside"):
        select_one(s, np.full(7, 1 / 7), 6, rng)
