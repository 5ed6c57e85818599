"""EM for a sensor's rates from logged searches whose target was never seen.

The logs are simulated from a known truth; the test's standard errors come from the observed
information of the marginal log-likelihood, computed here by finite differences of the exact
filter's log-evidence (no EM code), and EM's estimate must lie within 3 of them of the truth.
"""

from __future__ import annotations

import numpy as np
import pytest

from rocsafe_dbn.inference import BatchExactFilter, ForwardSampler
from rocsafe_dbn.learning import Trajectory, fit_em, read_search_log, write_search_log
from rocsafe_dbn.models import search_model

SIDE, RUNS, STEPS = 3, 150, 30
TRUE_FPR, TRUE_FNR = 0.2, 0.15
P_PRESENT = 0.8  # known (B0 is not learned); a present target is read about 3 times a run


def model(fpr: float, fnr: float):
    return search_model(SIDE, SIDE, fpr=fpr, fnr=fnr, p_present=P_PRESENT)


def simulated_logs(rng: np.random.Generator):
    """Readings at uniformly random cells, drawn from the truth; the target is left out."""
    truth = model(TRUE_FPR, TRUE_FNR)
    sampler = ForwardSampler(truth)
    n = SIDE * SIDE
    state = sampler.initial(RUNS, rng)
    cells = rng.integers(n, size=(STEPS, RUNS))
    readings = np.empty((STEPS, RUNS), dtype=np.int64)
    for t in range(STEPS):
        state = sampler.step(state, {"Action": cells[t]}, rng)
        readings[t] = state["SensorReading"]
    logs = [Trajectory({"Action": np.concatenate([[-1], cells[:, r]]),
                        "SensorReading": np.concatenate([[-1], readings[:, r]])})
            for r in range(RUNS)]
    return logs, cells, readings


def log_likelihood(fpr: float, fnr: float, cells: np.ndarray, readings: np.ndarray) -> float:
    filt = BatchExactFilter(model(fpr, fnr), RUNS)
    rows = np.arange(RUNS)
    for t in range(STEPS):
        filt.step(rows, {"Action": cells[t]}, {"SensorReading": readings[t]})
    return float(filt.log_evidence.sum())


@pytest.fixture(scope="module")
def fitted():
    logs, cells, readings = simulated_logs(np.random.default_rng(2024))
    result = fit_em(model(0.35, 0.35), logs, ["SensorReading"], tolerance=1e-8)
    return result, cells, readings


def test_log_likelihood_never_decreases_and_converges(fitted):
    result, cells, readings = fitted
    path = np.array(result.log_likelihoods)
    assert result.converged
    assert (np.diff(path) >= -1e-9 * np.abs(path[1:])).all()
    assert path[-1] > path[0]
    # The recorded values are the exact filter's log-likelihoods of the starting parameters.
    assert path[0] == pytest.approx(log_likelihood(0.35, 0.35, cells, readings), abs=1e-8)


def test_em_recovers_the_rates_within_three_standard_errors(fitted):
    result, cells, readings = fitted
    sensor = result.model.transition_cpd("SensorReading")
    theta = np.array([sensor.fpr, sensor.fnr])
    # Observed information: minus the Hessian of the log-likelihood at the estimate
    # (central differences, step h).
    h = 1e-3

    def ll(point):
        return log_likelihood(point[0], point[1], cells, readings)

    hessian = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * h, np.eye(2)[j] * h
            hessian[i, j] = (ll(theta + ei + ej) - ll(theta + ei - ej) - ll(theta - ei + ej)
                             + ll(theta - ei - ej)) / (4 * h * h)
    standard_errors = np.sqrt(np.diag(np.linalg.inv(-hessian)))
    assert (np.abs(theta - [TRUE_FPR, TRUE_FNR]) < 3 * standard_errors).all(), (theta, standard_errors)
    # And it is a stationary point of the likelihood: the gradient is ~0 on the SE scale.
    gradient = np.array([(ll(theta + np.eye(2)[i] * h) - ll(theta - np.eye(2)[i] * h)) / (2 * h)
                         for i in range(2)])
    assert (np.abs(gradient * standard_errors) < 0.05).all(), gradient


def test_logs_written_and_read_give_the_same_fit(tmp_path, fitted):
    _, cells, readings = fitted
    rows = [(r, t + 1, int(cells[t, r]), int(readings[t, r]))
            for r in range(20) for t in range(STEPS)]
    path = tmp_path / "logs.csv"
    write_search_log(path, rows)
    start = model(0.35, 0.35)
    logs = read_search_log(path, start)
    assert len(logs) == 20 and logs[3].steps == STEPS
    assert (logs[3].values["Action"][1:] == cells[:, 3]).all()
    direct = [Trajectory({"Action": np.concatenate([[-1], cells[:, r]]),
                          "SensorReading": np.concatenate([[-1], readings[:, r]])})
              for r in range(20)]
    a = fit_em(start, logs, ["SensorReading"], max_iterations=3)
    b = fit_em(start, direct, ["SensorReading"], max_iterations=3)
    assert a.log_likelihoods == pytest.approx(b.log_likelihoods, abs=1e-10)


def test_bad_logs_and_options_are_refused(tmp_path):
    model = search_model(2, 2, fpr=0.2, fnr=0.15)
    path = tmp_path / "bad.csv"
    path.write_text("run,step,cell\n0,1,2\n")
    with pytest.raises(ValueError, match=r"missing column\(s\) \['reading'\]"):
        read_search_log(path, model)
    path.write_text("run,step,cell,reading\n0,1,2,1\n0,3,2,1\n")
    with pytest.raises(ValueError, match="steps must be 1..T"):
        read_search_log(path, model)
    path.write_text("run,step,cell,reading\n0,1,9,1\n")
    with pytest.raises(ValueError, match="line 2: cell 9 out of range 0..3"):
        read_search_log(path, model)
    logs = [Trajectory({"Action": [-1, 0], "SensorReading": [-1, 1]})]
    with pytest.raises(ValueError, match="'TargetLoc' is hidden: learn it from complete data"):
        fit_em(model, logs, ["TargetLoc"])
    with pytest.raises(ValueError, match="max_iterations must be a positive integer, got 0"):
        fit_em(model, logs, ["SensorReading"], max_iterations=0)


def test_batched_expected_counts_equal_the_exact_filters_smoothing():
    # Reference: ExactFilter.smooth() per sequence (proven against brute force elsewhere), the
    # counts accumulated by a plain loop. A random model has several tracked variables, known
    # ones and unobserved readings.
    from reference import random_model, random_sequence

    from rocsafe_dbn.inference import ExactFilter
    from rocsafe_dbn.learning import expected_counts
    from rocsafe_dbn.models import Role
    from rocsafe_dbn.models.variables import split_reference

    rng = np.random.default_rng(12)
    model = random_model(rng, n_hidden=2, n_evidence=2, deterministic=True)
    trajectories = []
    for _ in range(5):
        controls, evidence = random_sequence(rng, model, 4, p_unobserved=0.3)
        values = {u: [-1] + [c[u] for c in controls] for u in model.names(Role.CONTROL)}
        for e in model.names(Role.EVIDENCE):
            values[e] = [-1] + [ev.get(e, -1) for ev in evidence]
        trajectories.append(Trajectory(values))
    cpds = [model.transition_cpd(e) for e in model.names(Role.EVIDENCE)]
    counts, total = expected_counts(model, cpds, trajectories)
    cards = model.cardinalities
    expected_total = 0.0
    for cpd, count in zip(cpds, counts, strict=True):
        reference = np.zeros_like(count)
        for trajectory in trajectories:
            filt = ExactFilter(model, keep_history=True)
            known = [filt.known]
            for t in range(1, trajectory.steps + 1):
                filt.step(trajectory.controls(model, t), trajectory.evidence(model, t))
                known.append(filt.known)
            smoothed = filt.smooth()
            for t in range(1, trajectory.steps + 1):
                value = trajectory.values[cpd.variable][t]
                if value < 0:
                    continue
                for flat in range(smoothed[t].size):
                    states = np.unravel_index(flat, smoothed[t].shape)
                    here = dict(zip(filt.tracked, states, strict=True)) | known[t]
                    index = (value, *(here[split_reference(p)[0]] for p in cpd.parents))
                    reference[index] += smoothed[t].flat[flat]
            if cpd is cpds[0]:
                expected_total += filt.log_evidence
        assert count.shape == (cards[cpd.variable], *reference.shape[1:])
        assert np.allclose(count, reference, atol=1e-10)
    assert total == pytest.approx(expected_total, abs=1e-9)
