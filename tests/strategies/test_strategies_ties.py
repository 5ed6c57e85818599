"""The shared tie-breaking rule: highest score, then nearest, then uniformly at random."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chisquare

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.strategies.ties import TIE_RTOL, CandidateTable, pick_uniform

# 3 x 3 lattice, cells row-major:  0 1 2 / 3 4 5 / 6 7 8.
GRID3 = Grid.lattice(3, 3)
D3 = GRID3.distances(np.arange(9))
ALL3 = CandidateTable.build(D3, np.ones((9, 9), dtype=bool))


def choose(table, scores, origin, rows=1, seed=0):
    scores = np.tile(np.asarray(scores, dtype=float), (rows, 1))
    origins = np.full(rows, origin)
    return table.choose(scores, origins, np.random.default_rng(seed))


def test_pick_uniform_maps_uniforms_to_the_ranked_true_entries():
    # Row [F, T, T, F, T] has three True entries, at 1, 2, 4: u in [0, 1/3) -> 1,
    # [1/3, 2/3) -> 2, [2/3, 1) -> 4.
    mask = np.array([[False, True, True, False, True]] * 3)
    assert pick_uniform(mask, np.array([0.0, 0.5, 0.999])).tolist() == [1, 2, 4]


def test_pick_uniform_returns_minus_one_for_an_empty_row():
    mask = np.array([[False, False], [True, False]])
    assert pick_uniform(mask, np.array([0.3, 0.3])).tolist() == [-1, 0]
    assert pick_uniform(np.zeros((2, 0), dtype=bool), np.array([0.1, 0.9])).tolist() == [-1, -1]


def test_table_orders_candidates_nearest_first_in_shells():
    # From corner 0: distance 0: {0}; 1: {1, 3}; sqrt(2): {4}; 2: {2, 6}; sqrt(5): {5, 7};
    # sqrt(8): {8}. Shells end at positions 0, 2, 3, 5, 7, 8.
    assert ALL3.cells[0].tolist() == [0, 1, 3, 4, 2, 6, 5, 7, 8]
    assert ALL3.shell_end[0].tolist() == [0, 2, 2, 3, 5, 5, 7, 7, 8]
    # From the centre the four edge cells, then the four corners, share a shell each.
    assert ALL3.cells[4].tolist() == [4, 1, 3, 5, 7, 0, 2, 6, 8]
    assert ALL3.max_shell == 4
    assert ALL3.rank[4, [4, 1, 8]].tolist() == [0, 1, 8]


def test_table_pads_rows_with_fewer_candidates():
    within = (D3 <= 1.0) & ~np.eye(9, dtype=bool)
    t = CandidateTable.build(D3, within)
    # Corner 0 has 2 neighbours (1, 3), the centre 4 (1, 3, 5, 7): width 4, corner padded with 0.
    assert t.width == 4 and t.counts[[0, 4]].tolist() == [2, 4]
    assert t.cells[0].tolist() == [1, 3, 0, 0]
    assert t.rank[0, 8] == 4  # not a candidate: rank k


def test_unique_best_score_wins_whatever_the_distance():
    scores = np.full(9, 0.1)
    scores[8] = 0.5  # the farthest cell from 0
    assert choose(ALL3, scores, 0).tolist() == [8]


def test_tied_scores_go_to_the_nearest():
    # Cells 2, 4, 7 tie; from 0 they are at 2, sqrt(2) = 1.414, sqrt(5) = 2.236: the nearest is 4.
    scores = np.full(9, 0.1)
    scores[[2, 4, 7]] = 0.4
    assert choose(ALL3, scores, 0).tolist() == [4]


def test_tolerance_defines_a_tie():
    # Cell 1 (distance 1 from 0) is nearer than cell 2 (distance 2).
    scores = np.zeros(9)
    scores[2] = 0.3
    scores[1] = 0.3 * (1 - 1e-15)  # below by rounding: tied, the nearer wins
    assert choose(ALL3, scores, 0).tolist() == [1]
    assert TIE_RTOL < 1e-9
    scores[1] = 0.3 * (1 - 1e-9)  # below by far more than TIE_RTOL: not tied
    assert choose(ALL3, scores, 0).tolist() == [2]


def test_equidistant_ties_are_chosen_uniformly():
    # From the centre 4, cells 1, 3, 5, 7 (distance 1) tie with corner 0 (distance 1.41) and
    # score above cell 4 itself: each edge cell should get a quarter of 8000 draws (2000).
    scores = np.full(9, 0.1)
    scores[[0, 1, 3, 5, 7]] = 0.3
    counts = np.bincount(choose(ALL3, scores, 4, rows=8000, seed=12345), minlength=9)
    assert set(np.flatnonzero(counts)) == {1, 3, 5, 7}
    assert chisquare(counts[[1, 3, 5, 7]]).pvalue > 1e-3
    assert np.all(np.abs(counts[[1, 3, 5, 7]] - 2000) < 200)  # ~5 binomial SDs (sd = 38.7)


def test_no_tied_candidate_gives_minus_one():
    # Only 1 and 3 are candidates from 0; the best score is elsewhere (the caller's duty to mask).
    within = (D3 <= 1.0) & ~np.eye(9, dtype=bool)
    t = CandidateTable.build(D3, within)
    scores = np.zeros(9)
    scores[8] = 1.0
    assert choose(t, scores, 0).tolist() == [-1]
    empty = CandidateTable.build(np.zeros((1, 1)), np.zeros((1, 1), dtype=bool))
    assert empty.width == 0
    assert empty.choose(
        np.ones((2, 1)), np.zeros(2, dtype=int), np.random.default_rng(0)
    ).tolist() == [
        -1,
        -1,
    ]


@pytest.mark.parametrize("shape", [(1,), (3,), (4, 2)])
def test_draws_one_uniform_per_row_whatever_the_scores(shape):
    rows = int(np.prod(shape))
    for scores in (np.zeros(shape + (9,)), np.random.default_rng(1).random(shape + (9,))):
        rng = np.random.default_rng(7)
        ALL3.choose(scores, np.zeros(shape, dtype=int), rng)
        reference = np.random.default_rng(7)
        reference.random(rows)
        assert rng.random() == reference.random()
