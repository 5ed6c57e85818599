"""A loose guard against a Python loop over runs creeping into a strategy.

The engine advances thousands of runs per call; a loop over 5000 runs costs seconds per call,
the vectorised code milliseconds. The bound is ~20x the time measured on a loaded 2-core
machine, so it only catches order-of-magnitude regressions.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.strategies import StrategyName, make_strategy


@pytest.mark.parametrize("name", list(StrategyName))
def test_5000_runs_of_a_10x10_search_take_milliseconds_per_step(name):
    grid = Grid.lattice(10, 10)
    rng = np.random.default_rng(0)
    runs, steps = 5000, 20
    belief = rng.random((runs, 1, 101))
    belief /= belief.sum(axis=-1, keepdims=True)
    positions = rng.integers(0, 100, size=(runs, 1))
    s = make_strategy(name, grid)
    memory = s.initial_memory(positions, rng)
    start = time.perf_counter()
    for _ in range(steps):
        positions, memory = s.select(belief, positions, memory, rng)
    per_step = (time.perf_counter() - start) / steps
    assert per_step < 0.5, f"{name}: {per_step * 1e3:.0f} ms per step for {runs} runs"
