"""Hypothesis properties of every strategy: valid cells, reproducibility, batch-row independence."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.strategies import StrategyName, make_strategy

SETTINGS = settings(max_examples=60, deadline=None)

PARAMS = {
    StrategyName.RANDOM: {},
    StrategyName.SWEEP: {},
    StrategyName.EPSILON_GREEDY: {"epsilon": 0.3, "radius": 1.5},
    StrategyName.SACCADIC: {},
    StrategyName.COST_WEIGHTED: {"travel_cost": 0.2},
    StrategyName.INFORMATION_RATE: {"travel_cost": 0.2},
}
# Strategies whose choices depend on nothing random when the beliefs have no ties.
DETERMINISTIC = {
    StrategyName.SWEEP: {},
    StrategyName.EPSILON_GREEDY: {"epsilon": 0.0, "radius": 1.5},
    StrategyName.SACCADIC: {},
    StrategyName.COST_WEIGHTED: {"travel_cost": 0.2},
    StrategyName.INFORMATION_RATE: {"travel_cost": 0.2},
}


@st.composite
def batches(draw, distinct: bool = False):
    """A lattice, beliefs (R, A, n+1) and positions (R, A).

    With ``distinct``, every agent's cell beliefs are a permutation of well-separated values
    (no ties, so no tie-breaking randomness); otherwise they are small integer weights, which
    tie a lot, zeros included.
    """
    rows, cols = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    grid = Grid.lattice(rows, cols)
    n = grid.n_cells
    r, a = draw(st.integers(1, 5)), draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**32 - 1))
    gen = np.random.default_rng(seed)
    if distinct:
        weights = np.argsort(gen.random((r, a, n + 1)), axis=-1) + 1.0
    else:
        weights = gen.integers(0, 4, size=(r, a, n + 1)).astype(float)
        weights[..., -1] += 1.0  # never an all-zero belief
    belief = weights / weights.sum(axis=-1, keepdims=True)
    positions = gen.integers(0, n, size=(r, a))
    return grid, belief, positions


def walk(strategy, belief, positions, seed, steps=3):
    """Cells chosen over ``steps`` calls (the belief held fixed), ``(steps, R, A)``."""
    rng = np.random.default_rng(seed)
    memory = strategy.initial_memory(positions, rng)
    out = []
    for _ in range(steps):
        cells, memory = strategy.select(belief, positions, memory, rng)
        out.append(cells)
        positions = cells
    return np.array(out), memory


@SETTINGS
@given(batches(), st.sampled_from(list(StrategyName)))
def test_cells_are_valid_and_shapes_kept(batch, name):
    grid, belief, positions = batch
    s = make_strategy(name, grid, **PARAMS[name])
    rng = np.random.default_rng(0)
    memory = s.initial_memory(positions, rng)
    assert memory.dtype == np.int64 and memory.shape[:2] == positions.shape
    for _ in range(3):
        cells, new_memory = s.select(belief, positions, memory, rng)
        assert cells.shape == positions.shape and cells.dtype == np.int64
        # 0..n-1: never the 'absent' index n, never padding.
        assert ((cells >= 0) & (cells < grid.n_cells)).all()
        assert new_memory.shape == memory.shape and new_memory.dtype == np.int64
        positions, memory = cells, new_memory


@SETTINGS
@given(batches(), st.sampled_from(list(StrategyName)), st.integers(0, 1000))
def test_same_seed_same_choices(batch, name, seed):
    grid, belief, positions = batch
    s = make_strategy(name, grid, **PARAMS[name])
    first, _ = walk(s, belief, positions, seed)
    again, _ = walk(make_strategy(name, grid, **PARAMS[name]), belief, positions, seed)
    assert np.array_equal(first, again)


@SETTINGS
@given(batches(distinct=True), st.sampled_from(list(DETERMINISTIC)), st.data())
def test_dropping_rows_keeps_the_other_rows_choices(batch, name, data):
    grid, belief, positions = batch
    keep = np.array(data.draw(st.lists(st.booleans(), min_size=len(belief), max_size=len(belief))))
    s = make_strategy(name, grid, **DETERMINISTIC[name])
    rng = np.random.default_rng(0)
    memory = s.initial_memory(positions, rng)
    full, full_memory = s.select(belief, positions, memory, rng)
    sub, sub_memory = s.select(
        belief[keep], positions[keep], memory[keep], np.random.default_rng(9)
    )
    assert np.array_equal(full[keep], sub)
    assert np.array_equal(full_memory[keep], sub_memory)


@SETTINGS
@given(batches(), st.integers(0, 1000))
def test_cost_weighted_without_travel_cost_is_saccadic(batch, seed):
    # score = belief / look_cost: the same order, the same ties, the same uniforms drawn.
    grid, belief, positions = batch
    saccadic, _ = walk(make_strategy("saccadic", grid), belief, positions, seed)
    cost, _ = walk(make_strategy("cost_weighted", grid, travel_cost=0.0), belief, positions, seed)
    assert np.array_equal(saccadic, cost)


@SETTINGS
@given(batches(), st.sampled_from([StrategyName.SACCADIC, StrategyName.COST_WEIGHTED]))
def test_chosen_cell_is_a_best_cell(batch, name):
    # Saccadic: no cell beats the chosen one's belief by more than the tie tolerance, and no
    # equally probable cell is nearer.
    grid, belief, positions = batch
    s = make_strategy(name, grid, **PARAMS[name])
    cells, _ = walk(s, belief, positions, 0, steps=1)
    cells = cells[0]
    n = grid.n_cells
    d = grid.distances(positions)  # (R, A, n)
    cost = 1.0 + (0.2 if name == StrategyName.COST_WEIGHTED else 0.0) * d
    score = belief[..., :n] / cost
    chosen = np.take_along_axis(score, cells[..., None], -1)
    assert (score <= chosen * (1 + 1e-9)).all()
    chosen_d = np.take_along_axis(d, cells[..., None], -1)
    equal = np.isclose(score, chosen, rtol=1e-12, atol=0)
    assert (d[equal] >= np.broadcast_to(chosen_d, d.shape)[equal] - 1e-9).all()


@SETTINGS
@given(st.integers(1, 5), st.integers(1, 5), st.integers(1, 3), st.integers(0, 29))
def test_sweepers_cover_every_cell_within_a_share_of_the_cycle(rows, cols, agents, start):
    # A agents spaced floor(P / A) apart cover the whole cycle (hence every cell) in
    # ceil(P / A) steps, P = 2 (n - 1).
    grid = Grid.lattice(rows, cols)
    n = grid.n_cells
    s = make_strategy("sweep", grid)
    positions = np.full((1, agents), start % n)
    steps = -(-s.period // agents)
    belief = np.full((1, agents, n + 1), 1 / (n + 1))
    cells, _ = walk(s, belief, positions, 0, steps=steps)
    assert set(cells.ravel().tolist()) == set(range(n))
    assert cells[0, 0, 0] == start % n  # agent 0's first reading is at its start
