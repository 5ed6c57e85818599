"""The most probable cell's ties rule: cells whose beliefs differ by at most TIE_RTOL relative
are tied, and the lowest-numbered of them is reported.

Expected cells are read off the constructed inputs: two cells whose values differ by 1e-15
relative (rounding) tie, so the lower index wins even though it is smaller; at 1e-9 relative
(a real difference, far above TIE_RTOL = 1e-12) the larger wins.
"""

from __future__ import annotations

import numpy as np
import pytest

from rocsafe_dbn.inference import BatchStaticTargetFilter
from rocsafe_dbn.inference.ties import first_best


@pytest.mark.parametrize(("gap", "expected"), [(1e-15, 1), (1e-9, 2)])
def test_first_best_ties_within_the_tolerance(gap: float, expected: int):
    scores = np.array([[0.1, 0.3, 0.3 * (1 + gap), 0.2]])
    assert first_best(scores).tolist() == [expected]
    assert first_best(np.log(scores), log=True).tolist() == [expected]
    assert np.argmax(scores, axis=1).tolist() == [2]  # what an exact comparison would say


def test_first_best_on_rows_of_zeros_and_minus_infinity():
    # All zero: every entry ties with the best, 0. All -inf on a log scale: likewise. A finite
    # best never ties with -inf.
    assert first_best(np.zeros((1, 3))).tolist() == [0]
    assert first_best(np.full((1, 3), -np.inf), log=True).tolist() == [0]
    assert first_best(np.array([[-np.inf, -1.0, -np.inf]]), log=True).tolist() == [1]


@pytest.mark.parametrize(("gap", "expected"), [(1e-15, 1), (1e-9, 2)])
def test_the_static_filter_reports_the_lowest_of_tied_cells(gap: float, expected: int):
    prior = np.array([[0.1, 0.3, 0.3 * (1 + gap), 0.1, 0.2]])  # 4 cells and absent
    filt = BatchStaticTargetFilter(prior / prior.sum())
    assert filt.most_probable_cells().tolist() == [expected]
    # The same after a reading elsewhere, which rescales both cells alike.
    filt.update(np.array([0]), np.array([0]), np.array([False]), 0.2, 0.15)
    assert filt.most_probable_cells().tolist() == [expected]
