"""The radiation sensor wired into the experiment: configuration, calibrated model, readings."""

import numpy as np
import pytest

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.simulation import config_from_dict, run_experiment
from rocsafe_dbn.simulation.engine import read_world
from rocsafe_dbn.simulation.radiation import RadiationSensor, calibrate
from rocsafe_dbn.simulation.team import modelled_rates, teams


def test_calibrated_binary_model_is_the_truth():
    config = config_from_dict({"sensor": {"fpr": 0.3, "fnr": 0.1}, "model": {"calibrated": True}})
    assert modelled_rates(config) == (0.3, 0.1)
    assert teams(config)[0].model_fpr.tolist() == [0.3]


def test_calibrated_radiation_model_uses_the_grid_average_rates():
    radiation = {"strength": 1.0, "background": 0.0, "altitude_m": 1.0, "cell_size_m": 1.0,
                 "integration_s": 1.0, "counts_per_usv": 2.0, "threshold": 1.5}
    config = config_from_dict({"grid": {"rows": 2, "cols": 2}, "sensor": {"kind": "radiation"},
                               "radiation": radiation, "model": {"calibrated": True}})
    rates = calibrate(RadiationSensor(**radiation), Grid.lattice(2, 2))
    assert modelled_rates(config) == pytest.approx((rates.fpr_mean, rates.fnr))


def test_radiation_readings_come_from_the_radiation_sensor():
    config = config_from_dict({"grid": {"rows": 3, "cols": 3}, "sensor": {"kind": "radiation"}})
    team = teams(config)[0]
    grid = Grid.lattice(3, 3)
    cells = np.array([[0], [4], [8], [4]])
    targets = np.array([[4], [4], [4], [0]])
    got = read_world(config, team, grid, cells, targets, np.random.default_rng(7))
    sensor = RadiationSensor(**config.to_dict()["radiation"])
    want = sensor.sample(np.random.default_rng(7), cells, targets, grid)
    np.testing.assert_array_equal(got, want)


def test_an_experiment_runs_on_the_physical_model():
    config = config_from_dict({"grid": {"rows": 4, "cols": 4}, "sensor": {"kind": "radiation"},
                               "model": {"calibrated": True},
                               "search": {"strategy": "saccadic"}, "run": {"runs": 60, "block_size": 30}})
    summary = run_experiment(config, progress=False).summaries[0]
    assert summary.runs == 60 and summary.undecided_rate == 0.0
    assert np.isclose(summary.decision_matrix.sum(), 1.0)


def test_bad_radiation_parameters_name_the_field():
    with pytest.raises(ValueError, match="altitude_m"):
        config_from_dict({"sensor": {"kind": "radiation"}, "radiation": {"altitude_m": 0.0}})
    with pytest.raises(ValueError, match="sensor.kind = 'gamma' is not allowed"):
        config_from_dict({"sensor": {"kind": "gamma"}})
