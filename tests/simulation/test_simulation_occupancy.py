"""The occupancy-map search method (rocsafe_dbn.simulation.occupancy_engine): decision
matrices, finding targets with an accurate sensor, the per-cell SPRT and the strategies' belief."""

from __future__ import annotations

import numpy as np
import pytest

from rocsafe_dbn.simulation import config_from_dict, run_block, teams
from rocsafe_dbn.simulation.config import TargetMethod
from rocsafe_dbn.simulation.occupancy_engine import (
    CLEARED,
    OCCUPIED,
    UNDECIDED,
    occupancy_priors,
    run_occupancy_block,
    strategy_belief,
)
from rocsafe_dbn.simulation.results import Records, summarise
from rocsafe_dbn.simulation.scenario import build_scenario


def make_config(**sections):
    base = {"grid": {"rows": 4, "cols": 4}, "run": {"runs": 200, "seed": 3, "max_steps": 5000}}
    for key, value in sections.items():
        base.setdefault(key, {}).update(value)
    return config_from_dict(base)


def test_config_parses_the_method():
    config = make_config(search={"method": "occupancy"})
    assert config.search.method is TargetMethod.OCCUPANCY
    with pytest.raises(ValueError, match="allowed"):
        make_config(search={"method": "joint"})


@pytest.mark.parametrize("targets,max_targets", [(2, None), (1, 2), (3, 3)])
def test_decision_matrix_rows_and_consistency(targets, max_targets):
    search = {"method": "occupancy", "targets": targets, "strategy": ["sweep", "epsilon_greedy"]}
    if max_targets is not None:
        search["max_targets"] = max_targets
    config = make_config(search=search)
    K = config.search.target_limit
    for team in teams(config):
        result = run_occupancy_block(build_scenario(config), team, 0, 200)
        assert result.found.shape == (200, K)
        # n_found counts the non-padding entries, all distinct cells.
        assert np.array_equal(result.n_found, (result.found >= 0).sum(axis=1))
        for row, count in zip(result.found, result.n_found):
            assert len(set(row[:count].tolist())) == count and (row[count:] == -1).all()
        summary = summarise(Records.from_blocks(team.label, [result]), K)
        matrix = summary.decision_matrix * 200  # counts
        assert matrix.shape == (K + 1, K + 1)
        # Row i counts the runs that returned i cells; it sums to that number of runs.
        for i in range(K + 1):
            assert matrix[i].sum() == pytest.approx((result.n_found == i).sum())
        assert matrix.sum() == pytest.approx(200)
        # Never more correct cells than returned cells, nor than true targets.
        rows, cols = np.nonzero(matrix)
        assert (cols <= rows).all() and (cols <= targets).all()


def test_accurate_sensor_finds_the_targets():
    # fpr = fnr = 0.02 (true and modelled), alpha = beta = 0.01, likelihood statistic: one
    # reading moves a cell's log-LR by +-log(0.98/0.02) = +-3.89, short of log A = log(99) =
    # 4.60, so a cell is decided by two agreeing readings; a wrong decision then needs two
    # errors in a row at one cell (0.02^2 = 4e-4 per cell and 16 cells), so nearly every run
    # must return both targets and nothing else.
    config = make_config(
        search={"method": "occupancy", "targets": 2, "strategy": ["sweep", "epsilon_greedy"]},
        sensor={"fpr": 0.02, "fnr": 0.02}, model={"fpr": 0.02, "fnr": 0.02},
        sprt={"alpha": 0.01, "beta": 0.01, "statistic": "likelihood"},
    )
    for team in teams(config):
        result = run_block(build_scenario(config), team, 0, 200)  # through the engine's dispatch
        direct = run_occupancy_block(build_scenario(config), team, 0, 200)
        for name, array in direct.arrays().items():
            np.testing.assert_array_equal(getattr(result, name), array, err_msg=name)
        summary = summarise(Records.from_blocks(team.label, [result]), 2)
        assert summary.decision_matrix[2, 2] >= 0.9, team.label
        assert not result.truncated.any()
        assert (result.ttd >= 2).all()


def test_several_agents_perfect_comms_and_lossy_refused():
    config = make_config(search={"method": "occupancy", "targets": 2, "agents": 2,
                                 "strategy": ["epsilon_greedy"]})
    team = teams(config)[0]
    result = run_occupancy_block(build_scenario(config), team, 0, 50)
    assert result.agent_found.shape == (50, 2, 2)
    assert (result.agent_ttd == result.ttd[:, None]).all()
    assert (result.readings == 2 * result.ttd).all()  # both agents read every step
    lossy = make_config(search={"method": "occupancy", "agents": 2},
                        comms={"model": "inverse_distance", "range": 3.0})
    with pytest.raises(ValueError, match="perfect"):  # refused when the scenario is built
        build_scenario(lossy)


def test_posterior_statistic_with_low_prior_clears_before_reading():
    # Uniform prior, p_present = 0.1: posterior log-odds log(1/9) = -2.20 <= log B =
    # log(0.15/0.9) = -1.79, so every cell is cleared at step 0 and the search returns nothing.
    config = make_config(search={"method": "occupancy"}, model={"p_present": 0.1})
    result = run_occupancy_block(build_scenario(config), teams(config)[0], 0, 20)
    assert (result.ttd == 0).all() and (result.n_found == 0).all()


def test_strategy_belief_hand_computed():
    # p = (0.5, 0.2, 0.8, 0.5), cell 2 decided occupied, cell 3 cleared: weights
    # (0.5, 0.2, 0, 0) and absent (1 - 0.5)(1 - 0.2) = 0.4; total 1.1.
    p = np.array([[0.5, 0.2, 0.8, 0.5]])
    decided = np.array([[UNDECIDED, UNDECIDED, OCCUPIED, CLEARED]])
    np.testing.assert_allclose(strategy_belief(p, decided),
                               [[0.5 / 1.1, 0.2 / 1.1, 0, 0, 0.4 / 1.1]], atol=1e-15)


def test_occupancy_priors():
    targets = np.array([[5], [10]])
    uniform = make_config(grid={"rows": 4, "cols": 4}, search={"method": "occupancy"},
                          model={"p_present": 0.3})
    models = build_scenario(uniform).models_of(teams(uniform)[0])
    assert np.allclose(occupancy_priors(build_scenario(uniform).prior, models, targets), 0.3)
    gaussian = make_config(grid={"rows": 4, "cols": 4}, search={"method": "occupancy"},
                           model={"p_present": 0.3, "prior": "gaussian"})
    built = build_scenario(gaussian)
    prior = occupancy_priors(built.prior, built.models_of(teams(gaussian)[0]), targets)
    # The Gaussian is centred on the true target: that cell gets p_present, the others less.
    assert prior[0, 5] == pytest.approx(0.3) and prior[1, 10] == pytest.approx(0.3)
    assert (prior < 0.3 + 1e-15).all()
