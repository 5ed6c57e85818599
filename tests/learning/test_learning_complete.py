"""Complete-data estimates against counts made by hand (plain loops over the sampled data).

The data are drawn by forward sampling the declared model with random controls; the expected
values are the closed-form frequencies, counted here without the learning code.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import random_model

from rocsafe_dbn.inference import ForwardSampler
from rocsafe_dbn.learning import Trajectory, fit_complete
from rocsafe_dbn.models import RandomWalk, Role, TabularCPD, search_model
from rocsafe_dbn.models.variables import split_reference


def sample_trajectories(model, runs: int, steps: int, rng: np.random.Generator) -> list[Trajectory]:
    """Complete trajectories: every variable of every slice (controls uniform at random)."""
    sampler = ForwardSampler(model)
    cards = model.cardinalities
    state = sampler.initial(runs, rng)
    columns = {n: [v] for n, v in state.items()}
    for name in (*model.names(Role.CONTROL), *model.names(Role.EVIDENCE)):
        columns[name] = [np.full(runs, -1)]
    for _ in range(steps):
        controls = {u: rng.integers(cards[u], size=runs) for u in model.names(Role.CONTROL)}
        state = sampler.step(state, controls, rng)
        for name, value in state.items():
            columns[name].append(value)
    stacked = {n: np.stack(v, axis=1) for n, v in columns.items()}
    return [Trajectory({n: v[r] for n, v in stacked.items()}) for r in range(runs)]


@pytest.mark.parametrize("pseudo_count", [0.0, 1.0])
def test_sensor_rates_are_the_closed_form_frequencies(pseudo_count):
    truth = search_model(3, 3, fpr=0.2, fnr=0.15, p_present=0.7)
    data = sample_trajectories(truth, 200, 10, np.random.default_rng(0))
    fitted = fit_complete(search_model(3, 3, fpr=0.4, fnr=0.4), data, ["SensorReading"],
                          pseudo_count=pseudo_count)
    # By hand: a hit is a slice whose drone cell holds the target (cell i is state i of both).
    hits = zeros_at_hits = misses = ones_at_misses = 0
    for trajectory in data:
        v = trajectory.values
        for t in range(1, trajectory.steps + 1):
            if v["AgentLoc"][t] == v["TargetLoc"][t]:
                hits += 1
                zeros_at_hits += v["SensorReading"][t] == 0
            else:
                misses += 1
                ones_at_misses += v["SensorReading"][t] == 1
    sensor = fitted.transition_cpd("SensorReading")
    c = pseudo_count
    assert sensor.fnr == pytest.approx((zeros_at_hits + c) / (hits + 2 * c), abs=1e-12)
    assert sensor.fpr == pytest.approx((ones_at_misses + c) / (misses + 2 * c), abs=1e-12)
    assert sensor.match == truth.transition_cpd("SensorReading").match  # structure kept


def test_tabular_cpds_are_column_frequencies_and_unseen_columns_are_kept():
    rng = np.random.default_rng(3)
    model = random_model(rng, n_hidden=2, n_evidence=2)
    data = sample_trajectories(model, 30, 6, np.random.default_rng(4))
    learn = [c.variable for c in model.transition if isinstance(c, TabularCPD)]
    fitted = fit_complete(model, data, learn)
    cards = model.cardinalities
    for name in learn:
        cpd = model.transition_cpd(name)
        shape = (cards[name], *(cards[split_reference(p)[0]] for p in cpd.parents))
        counts = np.zeros(shape)
        for trajectory in data:
            v = trajectory.values
            for t in range(1, trajectory.steps + 1):
                index = [v[name][t]]
                for parent in cpd.parents:
                    base, lag = split_reference(parent)
                    index.append(v[base][t - lag])
                counts[tuple(index)] += 1
        totals = counts.sum(axis=0)
        learned = fitted.transition_cpd(name).values
        seen = totals > 0
        assert np.allclose(learned[:, seen], (counts / np.where(seen, totals, 1))[:, seen], atol=1e-12)
        assert np.allclose(learned[:, ~seen], cpd.values[:, ~seen])


def test_random_walk_learns_its_stay_probability_and_keeps_its_moves():
    truth = search_model(3, 3, fpr=0.2, fnr=0.15, p_present=1.0, motion=RandomWalk(0.7))
    data = sample_trajectories(truth, 100, 20, np.random.default_rng(5))
    start = search_model(3, 3, fpr=0.2, fnr=0.15, motion=RandomWalk(0.3))
    fitted = fit_complete(start, data, ["TargetLoc"])
    stays = moves = 0
    for trajectory in data:
        target = trajectory.values["TargetLoc"]
        stays += int((target[1:] == target[:-1]).sum())
        moves += int((target[1:] != target[:-1]).sum())
    matrix = fitted.transition_cpd("TargetLoc").matrix.toarray()
    stay = stays / (stays + moves)
    assert np.allclose(np.diag(matrix)[:9], stay, atol=1e-12)
    assert matrix[9, 9] == 1.0  # absent stays absent
    # Moves keep the walk's shape: uniform over the 4-neighbours (cell 4 has four, cell 0 two).
    assert np.allclose(matrix[[1, 3, 5, 7], 4], (1 - stay) / 4)
    assert np.allclose(matrix[[1, 3], 0], (1 - stay) / 2)


def test_errors_name_the_problem():
    model = search_model(2, 2, fpr=0.2, fnr=0.15)
    data = sample_trajectories(model, 2, 3, np.random.default_rng(0))
    with pytest.raises(ValueError, match="no variable 'Nope'"):
        fit_complete(model, data, ["Nope"])
    with pytest.raises(ValueError, match="static CPD"):
        fit_complete(model, data, ["TargetLoc"])
    hidden = [Trajectory({k: v for k, v in t.values.items() if k != "TargetLoc"}) for t in data]
    with pytest.raises(ValueError, match="needs 'TargetLoc'.*use EM"):
        fit_complete(model, hidden, ["SensorReading"])
    with pytest.raises(ValueError, match="'SensorReading' at slice 1 is 7"):
        bad = dict(data[0].values)
        bad["SensorReading"] = np.array([-1, 7, 0, 0])
        fit_complete(model, [Trajectory(bad)], ["SensorReading"])
