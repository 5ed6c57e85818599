"""The radiation sensor wired into the experiment: configuration, calibrated model, readings."""

import numpy as np
import pytest

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.radiation import RadiationSensor, calibrate
from rocsafe_dbn.simulation import config_from_dict, run_experiment
from rocsafe_dbn.simulation.scenario import build_scenario, modelled_rates, teams


def test_calibrated_binary_model_is_the_truth():
    config = config_from_dict({"sensor": {"fpr": 0.3, "fnr": 0.1}, "model": {"calibrated": True}})
    assert modelled_rates(config) == (0.3, 0.1)
    assert [s.fpr for s in teams(config)[0].sensors] == [0.3]


def test_calibrated_radiation_model_uses_the_grid_average_rates():
    radiation = {"strength": 1.0, "background": 0.0, "altitude_m": 1.0, "cell_size_m": 1.0,
                 "integration_s": 1.0, "counts_per_usv": 2.0, "threshold": 1.5}
    config = config_from_dict({"grid": {"rows": 2, "cols": 2}, "sensor": {"kind": "radiation"},
                               "radiation": radiation, "model": {"calibrated": True}})
    rates = calibrate(RadiationSensor(**radiation), Grid.lattice(2, 2))
    assert modelled_rates(config) == pytest.approx((rates.fpr_mean, rates.fnr))


def test_the_world_reads_radiation_through_its_cpd_with_the_poisson_law():
    """The world model's reading CPD of the radiation sensor: P(1) is P(Poisson(mu) >= k) with
    mu = (s / (d_m^2 + h^2) + b) c T, written out here with scipy.stats; its draws match it."""
    from scipy import stats

    config = config_from_dict({"grid": {"rows": 3, "cols": 3}, "sensor": {"kind": "radiation"}})
    team = teams(config)[0]
    world = build_scenario(config).models_of(team).world
    cpd = world.transition_cpd("SensorReading")
    sensor = RadiationSensor(**config.to_dict()["radiation"])
    cells = np.array([0, 4, 8, 4, 2])
    sources = np.array([4, 4, 4, 0, 9])  # 9 = absent: background only
    xy = Grid.lattice(3, 3).coordinates
    d2 = np.where(sources < 9, ((xy[cells] - xy[np.minimum(sources, 8)]) ** 2).sum(axis=1), 0)
    signal = np.where(sources < 9, sensor.strength / (d2 * sensor.cell_size_m**2 + sensor.altitude_m**2), 0)
    mu = (signal + sensor.background) * sensor.counts_per_usv * sensor.integration_s
    want = stats.poisson.sf(sensor.count_threshold - 1, mu)
    np.testing.assert_allclose(cpd.p_one([cells, sources]), want, rtol=1e-12)
    draws = 20000
    got = cpd.sample([np.repeat(cells, draws), np.repeat(sources, draws)], 5 * draws,
                     np.random.default_rng(7)).reshape(5, draws).mean(axis=1)
    se = np.sqrt(want * (1 - want) / draws)
    assert (np.abs(got - want) <= 4 * se + 1e-12).all()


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
