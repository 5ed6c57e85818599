"""The radiation point-source sensor and its calibration (docs/concepts/sensors.md).

Expected values are written out by hand from the Poisson pmf ``P(N = j) = e^-mu mu^j / j!``, or
estimated by a seeded Monte Carlo of :meth:`RadiationSensor.sample`, never taken from
:func:`calibrate` itself.
"""

import dataclasses
import math

import numpy as np
import pytest

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.radiation import RadiationSensor, calibrate, default_sensor


def _sensor(**changes: float) -> RadiationSensor:
    # s = 1 uSv/s at 1 m, no background, 1 m cells at 1 m altitude, c T = 2 counts per uSv/s.
    base = RadiationSensor(strength=1.0, background=0.0, altitude_m=1.0, cell_size_m=1.0,
                           integration_s=1.0, counts_per_usv=2.0, threshold=1.5)
    return dataclasses.replace(base, **changes)


def _within(estimate: float, expected: float, n: int, z: float = 4.0) -> bool:
    se = math.sqrt(max(expected * (1.0 - expected), 1e-12) / n)
    return abs(estimate - expected) <= z * se


# --- known answers by hand -------------------------------------------------------------------

def test_known_answer_point_source() -> None:
    # k = ceil(1.5 * 2) = 3. Over the source r^2 = h^2 = 1: mu = (1/1) * 2 = 2 and
    # fnr = P(N <= 2) = e^-2 (1 + 2 + 2) = 5 e^-2 = 0.676676.
    # One cell away r^2 = 1 + 1 = 2: mu = 1, fpr = 1 - e^-1 (1 + 1 + 1/2) = 1 - 2.5 e^-1 = 0.080301.
    # Diagonal r^2 = 2 + 1 = 3: mu = 2/3, fpr = 1 - e^-2/3 (1 + 2/3 + 2/9) = 0.030212.
    sensor = _sensor()
    assert sensor.count_threshold == 3
    rates = calibrate(sensor, Grid.lattice(2, 2))
    assert rates.fnr == pytest.approx(5 * math.exp(-2), abs=1e-12)
    np.testing.assert_allclose(rates.distances, [1.0, math.sqrt(2)])
    np.testing.assert_allclose(
        rates.fpr_by_distance,
        [1 - 2.5 * math.exp(-1), 1 - math.exp(-2 / 3) * (1 + 2 / 3 + 2 / 9)], atol=1e-12)
    # On a 2 x 2 lattice each cell has two side neighbours and one diagonal: 8 and 4 ordered pairs.
    np.testing.assert_array_equal(rates.pair_counts, [8, 4])
    fpr_mean = (2 * (1 - 2.5 * math.exp(-1)) + (1 - math.exp(-2 / 3) * (1 + 2 / 3 + 2 / 9))) / 3
    assert rates.fpr_mean == pytest.approx(fpr_mean, abs=1e-12)
    np.testing.assert_allclose(rates.fpr_per_cell, [fpr_mean] * 4, atol=1e-12)
    assert rates.fpr_background == 0.0  # no background, k = 3 > 0: never 1
    assert rates.binary_sensor().fnr == rates.fnr


@pytest.mark.parametrize(
    ("threshold", "k", "expected"),
    [
        # Background only: mu = b c T = 0.25 * 2 * 1 = 0.5.
        (0.5, 1, 1 - math.exp(-0.5)),  # P(N >= 1) = 1 - e^-0.5 = 0.393469
        (1.0, 2, 1 - 1.5 * math.exp(-0.5)),  # P(N >= 2) = 1 - e^-0.5 (1 + 0.5) = 0.090204
        (1.5, 3, 1 - 1.625 * math.exp(-0.5)),  # 1 - e^-0.5 (1 + 0.5 + 0.125) = 0.014388
        (0.0, 0, 1.0),  # threshold 0: every reading is 1
    ],
)
def test_known_answer_background_only(threshold: float, k: int, expected: float) -> None:
    sensor = _sensor(strength=0.0, background=0.25, threshold=threshold)
    assert sensor.count_threshold == k
    rates = calibrate(sensor, Grid.lattice(3, 2))
    assert rates.fpr_background == pytest.approx(expected, abs=1e-12)
    # Without a source signal, distance does not matter: the binary model's assumption holds.
    np.testing.assert_allclose(rates.fpr_by_distance, expected, atol=1e-12)
    assert rates.fpr_mean == pytest.approx(expected, abs=1e-12)
    assert rates.fnr == pytest.approx(1 - expected, abs=1e-12)


def test_count_threshold_tolerates_rounding() -> None:
    # 0.3 * 10 is 3.0000000000000004 in floating point; the threshold is meant as 3 counts.
    assert _sensor(threshold=0.3, counts_per_usv=10.0).count_threshold == 3
    assert _sensor(threshold=0.31, counts_per_usv=10.0).count_threshold == 4


def test_default_sensor_by_hand() -> None:
    # mu over the source = (0.05 / 10^2 + 3e-5) * 9000 * 1 = 4.77, k = ceil(3e-4 * 9000) = 3:
    # fnr = e^-4.77 (1 + 4.77 + 4.77^2 / 2) = 0.145449.
    sensor = default_sensor()
    assert sensor.count_threshold == 3
    mu = 4.77
    assert calibrate(sensor, Grid.lattice(3, 3)).fnr == pytest.approx(
        math.exp(-mu) * (1 + mu + mu**2 / 2), rel=1e-9)


# --- against a seeded Monte Carlo of sample ---------------------------------------------------

def test_calibration_matches_monte_carlo_fixed_source() -> None:
    grid = Grid.lattice(3, 4)
    sensor = default_sensor()
    source = 5  # (1, 1)
    rates = calibrate(sensor, grid, source_cell=source)
    reps = 40_000
    rng = np.random.default_rng(20261213)
    drones = np.tile(np.arange(grid.n_cells), (reps, 1))  # (R, A = every cell)
    sources = np.full((reps, 1), source)
    freq = sensor.sample(rng, drones, sources, grid).mean(axis=0)
    assert np.isnan(rates.fpr_per_cell[source])
    assert _within(1.0 - freq[source], rates.fnr, reps)
    for cell in range(grid.n_cells):
        if cell != source:
            assert _within(freq[cell], rates.fpr_per_cell[cell], reps), cell
    # With a given source, the pairs are the other cells.
    assert rates.pair_counts.sum() == grid.n_cells - 1


def test_grid_average_fpr_matches_monte_carlo() -> None:
    grid = Grid.lattice(5, 5)
    sensor = default_sensor()
    rates = calibrate(sensor, grid)
    n, reps = grid.n_cells, 200_000
    rng = np.random.default_rng(7)
    drone = rng.integers(0, n, size=reps)
    source = (drone + rng.integers(1, n, size=reps)) % n  # uniformly among the other cells
    ones = sensor.sample(rng, drone[:, None], source[:, None], grid)[:, 0]
    assert _within(ones.mean(), rates.fpr_mean, reps)
    assert rates.pair_counts.sum() == n * (n - 1)
    # Per sampled cell, too (about reps / n = 8000 draws each).
    for cell in range(n):
        sel = drone == cell
        assert _within(ones[sel].mean(), rates.fpr_per_cell[cell], int(sel.sum())), cell


def test_background_only_and_empty_slots_match_monte_carlo() -> None:
    grid = Grid.lattice(2, 3)
    sensor = _sensor(strength=1.0, background=0.5, threshold=1.0)  # mu_b = 1, k = 2
    rates = calibrate(sensor, grid)
    reps = 50_000
    rng = np.random.default_rng(3)
    ones = sensor.sample(rng, np.zeros((reps, 2), dtype=np.int64), np.full((reps, 3), -1), grid)
    assert ones.shape == (reps, 2)
    # 1 - e^-1 (1 + 1) = 0.264241
    assert rates.fpr_background == pytest.approx(1 - 2 * math.exp(-1), abs=1e-12)
    assert _within(ones.mean(), rates.fpr_background, 2 * reps)


def test_two_sources_add_their_rates() -> None:
    # Drone over cell (0, 0); sources at (0, 0) and (0, 1): rates 1/1 + 1/2 = 1.5 uSv/s,
    # mu = 1.5 * 2 = 3, k = 3: P(N >= 3) = 1 - e^-3 (1 + 3 + 4.5) = 1 - 8.5 e^-3 = 0.576810.
    grid = Grid.lattice(1, 2)
    sensor = _sensor()
    reps = 50_000
    rng = np.random.default_rng(11)
    ones = sensor.sample(rng, np.zeros((reps, 1), dtype=np.int64), np.tile([0, 1], (reps, 1)), grid)
    assert _within(ones.mean(), 1 - 8.5 * math.exp(-3), reps)


# --- monotonicity -----------------------------------------------------------------------------

def test_rates_monotone_in_threshold_and_distance() -> None:
    grid = Grid.lattice(6, 6)
    base = default_sensor()
    fnr, fpr_mean, fpr_d = [], [], []
    for threshold in np.linspace(0.0, 1.2e-3, 13):  # k = 0, 1, ..., 11 (and one repeat)
        rates = calibrate(dataclasses.replace(base, threshold=float(threshold)), grid)
        fnr.append(rates.fnr)
        fpr_mean.append(rates.fpr_mean)
        fpr_d.append(rates.fpr_by_distance)
        # A stronger signal nearer the source: fpr falls with distance, towards the background.
        assert np.all(np.diff(rates.fpr_by_distance) <= 1e-15)
        assert rates.fpr_by_distance.min() >= rates.fpr_background - 1e-15
    assert fnr[0] == 0.0 and fpr_mean[0] == 1.0
    assert np.all(np.diff(fnr) >= 0) and np.all(np.diff(fpr_mean) <= 0)
    assert np.all(np.diff(np.array(fpr_d), axis=0) <= 0)
    assert fnr[-1] > fnr[1] and fpr_mean[-1] < fpr_mean[1]  # strictly, across several k


# --- refusals ---------------------------------------------------------------------------------

@pytest.mark.parametrize(
    ("field", "value"),
    [("altitude_m", 0.0), ("strength", -1.0), ("cell_size_m", 0.0), ("counts_per_usv", float("nan")),
     ("threshold", -1e-3), ("integration_s", float("inf"))],
)
def test_invalid_parameters_are_refused(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        _sensor(**{field: value})


def test_bad_cell_arrays_are_refused() -> None:
    grid = Grid.lattice(2, 2)
    sensor = _sensor()
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="same R"):
        sensor.sample(rng, np.zeros((3, 1), dtype=np.int64), np.zeros((2, 1), dtype=np.int64), grid)
    with pytest.raises(ValueError, match="outside"):
        sensor.sample(rng, np.array([[4]]), np.array([[0]]), grid)
    with pytest.raises(ValueError, match="at least 2"):
        calibrate(sensor, Grid.lattice(1, 1))
