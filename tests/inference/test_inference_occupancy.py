"""The occupancy fast path against the generic exact filter on the declared occupancy map,
and against per-cell log-odds written out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from rocsafe_dbn.inference import BatchOccupancyFilter, ExactFilter
from rocsafe_dbn.models import Grid, occupancy_model
from rocsafe_dbn.models.builders import BinarySensor

FPR, FNR = 0.2, 0.15


@pytest.mark.parametrize("seed", range(5))
def test_batch_occupancy_equals_exact_filter_marginals(seed):
    rng = np.random.default_rng(seed)
    prior = rng.uniform(0.1, 0.9, size=4)  # a different prior per cell of the 2x2 grid
    exact = ExactFilter(occupancy_model(Grid.lattice(2, 2), BinarySensor(FPR, FNR), prior))
    fast = BatchOccupancyFilter(np.stack([prior, prior]))
    for _ in range(10):
        cell, reading = int(rng.integers(0, 4)), int(rng.integers(0, 2))
        exact.update(cell, reading)
        fast.update(np.array([0]), np.array([cell]), np.array([reading]), FPR, FNR)
        expected = np.array([exact.marginal(f"Occupied_{i}")[1] for i in range(4)])
        np.testing.assert_allclose(fast.p_occupied[0], expected, rtol=0, atol=1e-12)
    # Row 1 saw nothing: still the prior.
    np.testing.assert_allclose(fast.p_occupied[1], prior, rtol=0, atol=1e-15)


def test_known_answer_two_readings_in_one_call():
    # Cell 1, prior 0.5: readings 1 then 0 give odds 1 * (0.85/0.2) * (0.15/0.8) = 0.796875,
    # P = 0.796875 / 1.796875 = 0.443478...; the repeated (row, cell) pair must add both terms.
    f = BatchOccupancyFilter(np.full((1, 4), 0.5))
    f.update(np.array([0, 0]), np.array([1, 1]), np.array([1, 0]), FPR, FNR)
    assert f.p_occupied[0, 1] == pytest.approx(0.796875 / 1.796875, abs=1e-12)
    assert f.log_likelihood_ratio[0, 1] == pytest.approx(np.log(0.796875), abs=1e-12)
    assert f.p_occupied[0, 0] == pytest.approx(0.5)


def test_rejects_degenerate_prior():
    with pytest.raises(ValueError, match="strictly between 0 and 1"):
        BatchOccupancyFilter(np.array([[0.5, 1.0]]))
