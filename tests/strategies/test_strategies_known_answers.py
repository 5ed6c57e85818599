"""Each strategy on small hand-worked cases (derivations in the comments).

Lattice cells are numbered row-major: on a 3 x 3 lattice cell ``3 r + c`` is ``(r, c)``::

    0 1 2
    3 4 5
    6 7 8
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chisquare

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.strategies import (
    CostWeightedStrategy,
    EpsilonGreedyStrategy,
    RandomStrategy,
    SaccadicStrategy,
    SweepStrategy,
    make_strategy,
)

GRID3 = Grid.lattice(3, 3)


def batch(belief: list[float], position: int, rows: int = 1):
    """``rows`` copies of one agent's belief and position, as (R, 1, n+1) and (R, 1) arrays."""
    b = np.tile(np.asarray(belief, dtype=float), (rows, 1, 1))
    assert np.isclose(b[0, 0].sum(), 1.0)
    return b, np.full((rows, 1), position, dtype=np.int64)


def run(strategy, belief, positions, seed=0):
    rng = np.random.default_rng(seed)
    memory = strategy.initial_memory(positions, rng)
    cells, _ = strategy.select(belief, positions, memory, rng)
    return cells


# ----------------------------------------------------------------------------- saccadic


def test_saccadic_goes_to_the_clear_maximum():
    # Cell 7 has 0.3, the other eight 0.05 each (0.4), absent 0.3.
    belief = [0.05] * 7 + [0.3, 0.05] + [0.3]
    assert run(SaccadicStrategy(GRID3), *batch(belief, 0)).tolist() == [[7]]


def test_saccadic_never_chooses_absent():
    # Absent has 0.91, far above every cell; cell 2 has the most of the rest.
    belief = [0.01] * 9 + [0.91]
    belief[2] = 0.02
    belief[0] = 0.0
    assert run(SaccadicStrategy(GRID3), *batch(belief, 0)).tolist() == [[2]]


def test_saccadic_includes_the_own_cell():
    # After a positive reading at cell 4 its belief is the maximum: re-sample it at once.
    # Cell 4 has 0.2, the other eight 0.05 (0.4), absent 0.4.
    belief = [0.05] * 9 + [0.4]
    belief[4] = 0.2
    assert run(SaccadicStrategy(GRID3), *batch(belief, 4)).tolist() == [[4]]


def test_saccadic_ties_go_to_the_nearest():
    # Cells 2 (0,2), 4 (1,1), 8 (2,2) tie at 0.2; from cell 0 (0,0) they are at distances
    # 2, sqrt(2) = 1.41, sqrt(8) = 2.83: the nearest is 4.
    belief = [0.05] * 9 + [0.1]
    for c in (2, 4, 8):
        belief[c] = 0.2
    assert np.isclose(sum(belief), 1.0)
    assert run(SaccadicStrategy(GRID3), *batch(belief, 0)).tolist() == [[4]]


def test_saccadic_equidistant_ties_are_uniform():
    # Uniform prior after one negative reading at the centre: cell 4 drops, the other eight tie.
    # From (1,1) the edge cells 1, 3, 5, 7 are at distance 1, the corners at sqrt(2): each edge
    # cell should get a quarter of the 8000 choices and the corners none.
    belief = [0.1] * 9 + [0.1]
    belief[4] = 0.02
    belief[9] = 0.18
    rows = 8000
    cells = run(SaccadicStrategy(GRID3), *batch(belief, 4, rows), seed=2024)
    counts = np.bincount(cells.ravel(), minlength=9)
    assert set(np.flatnonzero(counts)) == {1, 3, 5, 7}
    assert chisquare(counts[[1, 3, 5, 7]]).pvalue > 1e-3


def test_saccadic_uniform_prior_reads_the_start_cell_first():
    # Every cell ties; the nearest tied cell is the agent's own (distance 0).
    belief = [0.5 / 9] * 9 + [0.5]
    assert run(SaccadicStrategy(GRID3), *batch(belief, 5)).tolist() == [[5]]


# ----------------------------------------------------------------------- epsilon-greedy


@pytest.mark.parametrize(
    ("radius", "expected"),
    [
        # From corner (0,0): (0,1) and (1,0) are at 1; (1,1) at sqrt(2) = 1.41; (0,2), (2,0) at 2;
        # (1,2), (2,1) at sqrt(5) = 2.24; (2,2) at sqrt(8) = 2.83.
        (0.5, []),
        (1.0, [1, 3]),
        (1.5, [1, 3, 4]),
        (float(np.sqrt(2.0)), [1, 3, 4]),
        (2.0, [1, 2, 3, 4, 6]),
        (2.5, [1, 2, 3, 4, 5, 6, 7]),
        (float("inf"), [1, 2, 3, 4, 5, 6, 7, 8]),
    ],
)
def test_epsilon_greedy_neighbourhood_of_a_corner(radius, expected):
    assert EpsilonGreedyStrategy(GRID3, radius=radius).neighbourhood(0).tolist() == expected


def test_epsilon_greedy_neighbourhood_sizes_at_radius_4():
    # Lattice points (dx, dy) with dx^2 + dy^2 <= 16, by |dx| = 0..4: 9 + 2*7 + 2*7 + 2*5 + 2*1
    # = 49, minus the own cell = 48 for an interior cell. A corner keeps one quadrant:
    # dx = 0..4 gives 5 + 4 + 4 + 3 + 1 = 17 points, minus itself = 16.
    s = EpsilonGreedyStrategy(Grid.lattice(10, 10), radius=4)
    assert len(s.neighbourhood((5, 5))) == 48
    assert len(s.neighbourhood((0, 0))) == 16
    assert s.candidates.cells.shape == (100, 48)


def test_epsilon_zero_is_greedy_over_the_neighbourhood_only():
    # The grid maximum is cell 8 (0.3), outside radius 1 of cell 0; of the neighbours 1 (0.2)
    # and 3 (0.1), cell 1 is the most probable.
    belief = [0.05] * 9 + [0.0]
    belief[1], belief[3], belief[8] = 0.2, 0.1, 0.3
    belief[9] = 1 - sum(belief)
    rows = 500
    cells = run(EpsilonGreedyStrategy(GRID3, epsilon=0.0, radius=1), *batch(belief, 0, rows))
    assert (cells == 1).all()


def test_epsilon_greedy_excludes_the_own_cell():
    # Cell 4 holds the maximum, but the agent is on it: the best of 1, 3, 5, 7 is 5 (0.15).
    belief = [0.05] * 9 + [0.0]
    belief[4], belief[5] = 0.4, 0.15
    belief[9] = 1 - sum(belief)
    s = EpsilonGreedyStrategy(GRID3, epsilon=0.0, radius=1)
    assert run(s, *batch(belief, 4)).tolist() == [[5]]


def test_epsilon_one_is_uniform_over_the_neighbourhood():
    # Corner 0 with radius 1.5 has neighbours 1, 3, 4: each a third of 6000 moves, whatever the
    # belief (cell 1 is the most probable here).
    belief = [0.05] * 9 + [0.0]
    belief[1] = 0.4
    belief[9] = 1 - sum(belief)
    cells = run(EpsilonGreedyStrategy(GRID3, epsilon=1.0, radius=1.5), *batch(belief, 0, 6000), 3)
    counts = np.bincount(cells.ravel(), minlength=9)
    assert set(np.flatnonzero(counts)) == {1, 3, 4}
    assert chisquare(counts[[1, 3, 4]]).pvalue > 1e-3


def test_epsilon_greedy_mixes_greedy_and_uniform():
    # Same case with epsilon = 0.2: P(cell 1) = 0.8 + 0.2 / 3 = 0.8667, P(3) = P(4) = 0.0667.
    # With 20000 moves the binomial SD of the frequency of cell 1 is 0.0024; allow 0.01.
    belief = [0.05] * 9 + [0.0]
    belief[1] = 0.4
    belief[9] = 1 - sum(belief)
    s = EpsilonGreedyStrategy(GRID3, epsilon=0.2, radius=1.5)
    cells = run(s, *batch(belief, 0, 20000), 4).ravel()
    freq = np.bincount(cells, minlength=9) / len(cells)
    assert abs(freq[1] - 0.8 - 0.2 / 3) < 0.01
    assert abs(freq[3] - 0.2 / 3) < 0.01 and abs(freq[4] - 0.2 / 3) < 0.01


@pytest.mark.parametrize(("grid", "radius"), [(Grid.lattice(1, 1), 4.0), (Grid.lattice(2, 2), 0.5)])
def test_epsilon_greedy_stays_when_the_neighbourhood_is_empty(grid, radius):
    n = grid.n_cells
    belief = [0.5 / n] * n + [0.5]
    for eps in (0.0, 1.0):
        s = EpsilonGreedyStrategy(grid, epsilon=eps, radius=radius)
        assert run(s, *batch(belief, n - 1, 5)).tolist() == [[n - 1]] * 5


# ----------------------------------------------------------------------------- random


def test_random_covers_all_cells_uniformly():
    # 2 x 3 lattice, 30000 choices: 5000 expected per cell whatever the belief and position.
    grid = Grid.lattice(2, 3)
    belief = np.zeros((10000, 3, 7))
    belief[..., 2] = 1.0
    positions = np.zeros((10000, 3), dtype=np.int64)
    cells = run(RandomStrategy(grid), belief, positions, seed=5)
    counts = np.bincount(cells.ravel(), minlength=6)
    assert counts.sum() == 30000 and (counts > 0).all()
    assert chisquare(counts).pvalue > 1e-3


# ----------------------------------------------------------------------------- sweep


def walk(strategy, positions, steps):
    """The cells chosen over ``steps`` calls, ``(steps, R, A)``."""
    rng = np.random.default_rng(0)
    positions = np.asarray(positions, dtype=np.int64)
    n = strategy.grid.n_cells
    belief = np.full(positions.shape + (n + 1,), 1 / (n + 1))
    memory = strategy.initial_memory(positions, rng)
    out = []
    for _ in range(steps):
        cells, memory = strategy.select(belief, positions, memory, rng)
        out.append(cells)
        positions = cells
    return np.array(out)


def test_sweep_boustrophedon_with_reflection_on_2x3():
    # Boustrophedon rows: 0 1 2 / 5 4 3; reflecting at 3 and 0 without re-reading them gives the
    # period-10 cycle 0 1 2 5 4 3 4 5 2 1.
    s = SweepStrategy(Grid.lattice(2, 3))
    assert s.path.tolist() == [0, 1, 2, 5, 4, 3]
    assert s.period == 10
    cells = walk(s, [[0]], 13)[:, 0, 0]
    assert cells.tolist() == [0, 1, 2, 5, 4, 3, 4, 5, 2, 1, 0, 1, 2]


def test_sweep_joins_at_the_start_cell_walking_forwards():
    # Cell 4 is path[4]: first reading at 4, then 3 (the end), then back 4 5 2 1 0 and forwards.
    cells = walk(SweepStrategy(Grid.lattice(2, 3)), [[4]], 10)[:, 0, 0]
    assert cells.tolist() == [4, 3, 4, 5, 2, 1, 0, 1, 2, 5]


def test_two_sweepers_are_half_a_cycle_apart():
    # Agent 0 joins at cycle index 0 (cell 0); agent 1 is 10 / 2 = 5 steps ahead: cycle index 5,
    # cell 3, then 4 5 2 1 0 1 ... Together they read all six cells in the first 5 steps.
    cells = walk(SweepStrategy(Grid.lattice(2, 3)), [[0, 5]], 7)[:, 0, :]
    assert cells[:, 0].tolist() == [0, 1, 2, 5, 4, 3, 4]
    assert cells[:, 1].tolist() == [3, 4, 5, 2, 1, 0, 1]
    assert set(cells[:5].ravel().tolist()) == set(range(6))


def test_three_sweepers_use_floor_offsets():
    # Period 10, three agents: offsets floor(10 k / 3) = 0, 3, 6 -> cycle indices 0, 3, 6 ->
    # cells 0, 5, 4 (cycle 0 1 2 5 4 3 4 5 2 1).
    cells = walk(SweepStrategy(Grid.lattice(2, 3)), [[0, 0, 0]], 1)[0, 0]
    assert cells.tolist() == [0, 5, 4]


def test_sweep_explicit_path_and_one_cell_grid():
    # Path 2 1 0 on a 1 x 3 lattice: cycle 2 1 0 1 (period 4).
    s = SweepStrategy(Grid.lattice(1, 3), path=np.array([2, 1, 0]))
    assert walk(s, [[2]], 6)[:, 0, 0].tolist() == [2, 1, 0, 1, 2, 1]
    one = SweepStrategy(Grid.lattice(1, 1))
    assert one.period == 1
    assert walk(one, [[0]], 3)[:, 0, 0].tolist() == [0, 0, 0]


@pytest.mark.parametrize("path", [[0, 1], [0, 1, 1], [0, 1, 3], [[0, 1, 2]], [0.0, 1.0, 2.0]])
def test_sweep_rejects_a_path_that_is_not_a_permutation(path):
    with pytest.raises(ValueError, match="path"):
        SweepStrategy(Grid.lattice(1, 3), path=np.array(path))


# ------------------------------------------------------------------------ cost-weighted


@pytest.mark.parametrize(
    ("travel_cost", "expected"),
    [
        # 1 x 3 lattice, agent at cell 0, beliefs 0.3, 0.0, 0.4 (absent 0.3), look cost 1.
        # travel 0.5: scores 0.3/1 = 0.3, 0, 0.4/(1 + 2*0.5) = 0.2 -> cell 0.
        (0.5, 0),
        # travel 0.1: 0.3/1 = 0.3 < 0.4/1.2 = 0.333 -> cell 2.
        (0.1, 2),
        # travel 0: plain belief -> cell 2 (saccadic's choice).
        (0.0, 2),
    ],
)
def test_cost_weighted_trades_belief_against_distance(travel_cost, expected):
    s = CostWeightedStrategy(Grid.lattice(1, 3), look_cost=1.0, travel_cost=travel_cost)
    assert run(s, *batch([0.3, 0.0, 0.4, 0.3], 0)).tolist() == [[expected]]


@pytest.mark.parametrize(("travel_cost", "expected"), [(0.1, 8), (0.5, 1)])
def test_cost_weighted_on_a_3x3_lattice(travel_cost, expected):
    # Agent at 0; cell 1 (distance 1) has 0.2, cell 8 (distance sqrt(8) = 2.828) has 0.3, the
    # other seven 0.05 (0.35), absent 0.15.
    # travel 0.1: cell 8 0.3/1.2828 = 0.234 > cell 1 0.2/1.1 = 0.182 > own cell 0.05 -> 8.
    # travel 0.5: cell 8 0.3/2.414 = 0.124 < cell 1 0.2/1.5 = 0.133 -> 1.
    belief = [0.05] * 9 + [0.15]
    belief[1], belief[8] = 0.2, 0.3
    s = CostWeightedStrategy(GRID3, travel_cost=travel_cost)
    assert run(s, *batch(belief, 0)).tolist() == [[expected]]


def test_cost_weighted_look_cost_scales_the_travel_penalty():
    # Doubling both costs changes nothing: 0.4/(2 + 2*0.2) = 0.1667 > 0.3/2 = 0.15, as
    # 0.4/1.2 > 0.3/1 with (1, 0.1).
    s = CostWeightedStrategy(Grid.lattice(1, 3), look_cost=2.0, travel_cost=0.2)
    assert run(s, *batch([0.3, 0.0, 0.4, 0.3], 0)).tolist() == [[2]]


# ------------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    ("name", "params", "bad"),
    [
        ("epsilon_greedy", {"epsilon": 1.5}, "epsilon"),
        ("epsilon_greedy", {"epsilon": -0.1}, "epsilon"),
        ("epsilon_greedy", {"epsilon": True}, "epsilon"),
        ("epsilon_greedy", {"epsilon": "0.2"}, "epsilon"),
        ("epsilon_greedy", {"radius": 0}, "radius"),
        ("epsilon_greedy", {"radius": float("nan")}, "radius"),
        ("cost_weighted", {"look_cost": 0.0}, "look_cost"),
        ("cost_weighted", {"travel_cost": -1.0}, "travel_cost"),
        ("cost_weighted", {"travel_cost": float("inf")}, "travel_cost"),
    ],
)
def test_bad_parameter_values_are_named(name, params, bad):
    with pytest.raises(ValueError, match=bad):
        make_strategy(name, GRID3, **params)


def test_batch_shapes_are_checked():
    s = SaccadicStrategy(GRID3)
    memory = np.zeros((1, 1, 0), dtype=np.int64)
    with pytest.raises(ValueError, match="belief"):
        s.select(np.full((1, 1, 9), 1 / 9), np.zeros((1, 1), np.int64), memory, None)
    with pytest.raises(ValueError, match="positions"):
        s.select(np.full((1, 1, 10), 0.1), np.zeros((1, 2), np.int64), memory, None)


def test_sweep_on_an_explicit_cell_list():
    # An L of five cells, (0,0) (1,0) (2,0) (2,1) (2,2): not a full lattice, so the planner's
    # nearest-neighbour path from cell 0 walks the L: 0 1 2 3 4; cycle 0 1 2 3 4 3 2 1 (period 8).
    grid = Grid.from_cells([(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)])
    s = SweepStrategy(grid)
    assert s.path.tolist() == [0, 1, 2, 3, 4] and s.period == 8
    assert walk(s, [[0]], 9)[:, 0, 0].tolist() == [0, 1, 2, 3, 4, 3, 2, 1, 0]
