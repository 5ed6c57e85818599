"""The shared tie-breaking rule: highest score, then nearest, then uniformly at random."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chisquare

from rocsafe_dbn.strategies.ties import TIE_RTOL, break_ties, pick_uniform


def test_pick_uniform_maps_uniforms_to_the_ranked_true_entries():
    # Row [F, T, T, F, T] has three True entries, at 1, 2, 4: u in [0, 1/3) -> 1,
    # [1/3, 2/3) -> 2, [2/3, 1) -> 4.
    mask = np.array([[False, True, True, False, True]] * 3)
    assert pick_uniform(mask, np.array([0.0, 0.5, 0.999])).tolist() == [1, 2, 4]


def test_pick_uniform_returns_minus_one_for_an_empty_row():
    mask = np.array([[False, False], [True, False]])
    assert pick_uniform(mask, np.array([0.3, 0.3])).tolist() == [-1, 0]
    assert pick_uniform(np.zeros((2, 0), dtype=bool), np.array([0.1, 0.9])).tolist() == [-1, -1]


def test_unique_best_score_wins_whatever_the_distance():
    rng = np.random.default_rng(0)
    scores = np.array([0.2, 0.5, 0.3])
    distances = np.array([0.0, 9.0, 1.0])
    assert break_ties(scores, distances, rng) == 1


def test_tied_scores_go_to_the_nearest():
    # Scores 0.4 tie at candidates 0, 2, 3 with distances 2.0, sqrt(2) = 1.414, sqrt(5) = 2.236:
    # the nearest is candidate 2.
    rng = np.random.default_rng(0)
    scores = np.array([0.4, 0.1, 0.4, 0.4])
    distances = np.array([2.0, 0.0, np.sqrt(2.0), np.sqrt(5.0)])
    assert break_ties(scores, distances, rng) == 2


def test_tolerance_defines_a_tie():
    rng = np.random.default_rng(0)
    distances = np.array([1.0, 2.0])
    # Candidate 0 is nearer. Below by a relative 1e-15 (rounding): tied, so the nearer wins.
    assert break_ties(np.array([0.3 * (1 - 1e-15), 0.3]), distances, rng) == 0
    # Below by a relative 1e-9, far above TIE_RTOL: not tied, the higher score wins.
    assert TIE_RTOL < 1e-9
    assert break_ties(np.array([0.3 * (1 - 1e-9), 0.3]), distances, rng) == 1


def test_equidistant_ties_are_chosen_uniformly():
    # Four candidates tie on score and distance, a fifth ties on score but is farther, a sixth
    # is nearer but scores lower. Each of the four should get 1/4 of 8000 draws (2000).
    rows = 8000
    scores = np.tile([0.3, 0.3, 0.3, 0.3, 0.3, 0.1], (rows, 1))
    distances = np.tile([1.0, 1.0, 1.0, 1.0, 1.5, 0.0], (rows, 1))
    chosen = break_ties(scores, distances, np.random.default_rng(12345))
    counts = np.bincount(chosen, minlength=6)
    assert counts[4] == 0 and counts[5] == 0
    assert chisquare(counts[:4]).pvalue > 1e-3
    assert np.all(np.abs(counts[:4] - 2000) < 200)  # ~4.5 binomial SDs (sd = 38.7)


def test_valid_mask_excludes_padding():
    rng = np.random.default_rng(0)
    scores = np.array([[0.9, 0.1, 0.2], [0.5, 0.5, 0.5]])
    distances = np.array([[0.0, 1.0, 1.0], [3.0, 1.0, 2.0]])
    valid = np.array([[False, True, True], [True, False, True]])
    # Row 0: 0.9 is padding; 0.2 beats 0.1 -> 2. Row 1: candidates 0 and 2 tie, 2 nearer -> 2.
    assert break_ties(scores, distances, rng, valid=valid).tolist() == [2, 2]
    assert break_ties(scores, distances, rng, valid=np.zeros((2, 3), bool)).tolist() == [-1, -1]


@pytest.mark.parametrize("shape", [(3,), (2, 3), (4, 2, 3)])
def test_draws_one_uniform_per_row_whatever_the_scores(shape):
    rows = int(np.prod(shape[:-1]))
    for scores in (np.zeros(shape), np.random.default_rng(1).random(shape)):
        rng = np.random.default_rng(7)
        break_ties(scores, np.zeros(shape), rng)
        reference = np.random.default_rng(7)
        reference.random(rows)
        assert rng.random() == reference.random()
