"""The particle filter against exact answers.

- Where the structure lets it condition exactly on everything (a static target, known agent
  position), it must *be* the exact filter: brute-force enumeration (tests/reference.py) to 1e-10.
- Where it samples (a moving target, a hidden own position), its error against the exact filter
  must shrink like 1/sqrt(N): the mean error over independent runs at N and 16 N has ratio
  sqrt(16) = 4, accepted in [4 / 1.6, 4 * 1.6] (seeded; the observed ratios are near 4).
- ``exp(log_evidence)`` is an unbiased estimate of ``P(e_1:t)``: over M independent runs the
  mean of ``exp(log_evidence_hat - log_evidence_exact)`` lies within 4 standard errors of 1.
- Every resampling scheme gives particle ``i`` on average ``N W_i`` offspring.

Exact values come from the brute-force reference or from ``ExactFilter`` (itself proven equal to
brute force and to pgmpy in test_inference_reference.py / test_inference_agreement.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import brute_force_filter, marginalise, random_model, random_sequence

from rocsafe_dbn.inference import BatchExactFilter, ExactFilter, ForwardSampler
from rocsafe_dbn.inference.particle import (
    BatchParticleFilter,
    ParticleFilter,
    Resampling,
    conditioned_variables,
)
from rocsafe_dbn.models import (
    BinarySensor,
    Grid,
    RandomWalk,
    Role,
    noisy_position_model,
    search_model,
)

TOL = 1e-10


def simulated_search(model, steps: int, rng: np.random.Generator):
    """Cells chosen uniformly at random and the readings the model itself would give there
    (the truth drawn by forward sampling, with a target present)."""
    sampler = ForwardSampler(model)
    layout = model.layout
    n = layout.grid.n_cells
    state = sampler.initial(1, rng, fixed={"TargetLoc": int(rng.integers(n))})
    cells, readings, extra = [], [], []
    for _ in range(steps):
        cell = int(rng.integers(n))
        state = sampler.step(state, {layout.actions[0]: [cell]}, rng)
        cells.append(cell)
        readings.append(int(state[layout.readings[0]][0]))
        extra.append({e: int(state[e][0]) for e in model.names(Role.EVIDENCE)
                      if e != layout.readings[0]})
    return cells, readings, extra


# ---- exact where it conditions on everything -------------------------------------------------


def test_static_search_model_is_conditioned_exactly_and_equals_brute_force():
    # A 1 x 2 grid keeps the unrolled joint of 4 slices enumerable (24 states per slice).
    model = search_model(1, 2, fpr=0.2, fnr=0.15, p_present=0.6)
    rng = np.random.default_rng(3)
    filt = ParticleFilter(model, 500, np.random.default_rng(0))
    assert conditioned_variables(model) == ("TargetLoc",)
    assert filt.batch.width == 1  # nothing left to sample: one particle is the exact filter
    controls, evidence = [], []
    for _ in range(3):
        cell, reading = int(rng.integers(2)), int(rng.integers(2))
        controls.append({"Action": cell})
        evidence.append({"SensorReading": reading})
        filt.update(cell, reading)
    reference = brute_force_filter(model, controls, evidence)
    assert np.allclose(filt.belief, reference.marginal(3, "TargetLoc"), atol=TOL)
    assert filt.log_evidence == pytest.approx(reference.log_evidence[3], abs=TOL)
    # Brute force: P(present) is one minus the mass on "absent" (state 2).
    assert filt.p_present == pytest.approx(1 - reference.marginal(3, "TargetLoc")[2], abs=TOL)


def test_static_search_model_equals_the_exact_filter_over_a_long_search():
    model = search_model(4, 4, fpr=0.1, fnr=0.3, p_present=0.4)
    cells, readings, _ = simulated_search(model, 60, np.random.default_rng(7))
    exact, filt = ExactFilter(model), ParticleFilter(model, 50, np.random.default_rng(0))
    for cell, reading in zip(cells, readings, strict=True):
        assert filt.update(cell, reading) == pytest.approx(exact.update(cell, reading), abs=TOL)
    assert np.allclose(filt.belief, exact.belief, atol=TOL)
    assert filt.log_evidence == pytest.approx(exact.log_evidence, abs=TOL)


def test_exclude_and_shared_reading_equal_the_batched_exact_filter_on_a_static_model():
    model = search_model(3, 3, fpr=0.2, fnr=0.15)
    sensor = model.transition_cpd("SensorReading")
    exact = BatchExactFilter(model, 3)
    particle = BatchParticleFilter(model, 3, 100, np.random.default_rng(0))
    rows = np.arange(3)
    for f in (exact, particle):
        f.step(rows, {"Action": [1, 4, 8]}, {"SensorReading": [1, 0, 1]})
        f.apply_reading(rows, [2, 2, 5], [1, 1, 0], sensor)
        f.exclude(rows[:2], [1, 4])
    assert np.allclose(particle.belief(rows), exact.belief(rows), atol=TOL)
    assert np.allclose(particle.log_evidence, exact.log_evidence, atol=TOL)
    for a, b in zip(particle.log_joints(rows), exact.log_joints(rows), strict=True):
        assert np.allclose(a, b, atol=TOL)
    assert (particle.most_probable_cells(rows) == exact.most_probable_cells(rows)).all()


# ---- 1/sqrt(N) on the moving-target search model --------------------------------------------


def _errors(model, cells, readings, n_particles: int, seed: int, runs: int):
    """Mean TV of the TargetLoc marginal and mean |p_present| error over ``runs`` independent
    filters of the same readings."""
    exact = ExactFilter(model)
    for cell, reading in zip(cells, readings, strict=True):
        exact.update(cell, reading)
    filt = BatchParticleFilter(model, runs, n_particles, np.random.default_rng(seed))
    rows = np.arange(runs)
    for cell, reading in zip(cells, readings, strict=True):
        filt.step(rows, {"Action": cell}, {"SensorReading": reading})
    tv = 0.5 * np.abs(filt.belief(rows) - exact.belief[None, :]).sum(axis=1)
    dp = np.abs(filt.p_present(rows) - exact.p_present)
    return tv.mean(), dp.mean()


def test_moving_target_errors_shrink_like_one_over_sqrt_n():
    # The case: 10 x 10, a lazy random walk, 100 readings of the simulated truth.
    model = search_model(10, 10, fpr=0.2, fnr=0.15, motion=RandomWalk(0.8))
    cells, readings, _ = simulated_search(model, 100, np.random.default_rng(11))
    tv_small, dp_small = _errors(model, cells, readings, 250, seed=1, runs=16)
    tv_large, dp_large = _errors(model, cells, readings, 4000, seed=2, runs=16)
    # Error ~ c / sqrt(N): the ratio at N and 16 N is 4 (accepted within a factor 1.6).
    for small, large in ((tv_small, tv_large), (dp_small, dp_large)):
        assert 4 / 1.6 < small / large < 4 * 1.6, (small, large)
    assert tv_large < 0.06 and dp_large < 0.02  # and small in absolute terms at N = 4000


def test_hidden_position_with_conditioned_target_converges_to_the_exact_filter():
    # Noisy own position: AgentLoc is sampled, the static TargetLoc conditioned per particle.
    model = noisy_position_model(Grid.lattice(3, 3), BinarySensor(0.2, 0.15), slip=0.3,
                                 gps_accuracy=0.7)
    assert "TargetLoc" in conditioned_variables(model)
    assert "AgentLoc" not in conditioned_variables(model)
    cells, readings, extra = simulated_search(model, 30, np.random.default_rng(5))
    exact = ExactFilter(model)
    for cell, reading, more in zip(cells, readings, extra, strict=True):
        exact.step({"Action": cell}, {"SensorReading": reading, **more})
    errors = {}
    for n, seed in ((100, 1), (1600, 2)):
        filt = BatchParticleFilter(model, 16, n, np.random.default_rng(seed))
        rows = np.arange(16)
        for cell, reading, more in zip(cells, readings, extra, strict=True):
            filt.step(rows, {"Action": cell}, {"SensorReading": reading, **more})
        errors[n] = (0.5 * np.abs(filt.belief(rows) - exact.belief).sum(axis=1).mean(),
                     0.5 * np.abs(filt.marginal("AgentLoc", rows)
                                  - exact.marginal("AgentLoc")).sum(axis=1).mean())
    for small, large in zip(errors[100], errors[1600], strict=True):
        assert 4 / 1.6 < small / large < 4 * 1.6, errors


def test_general_model_marginals_against_brute_force():
    # A random 2-TBN with a switching (known) mode, a deterministic hidden variable, a static
    # and a sparse-transition variable: everything sampled by its own CPD.
    rng = np.random.default_rng(8)
    model = random_model(rng, n_hidden=1, deterministic=True, structured=True, max_states=32)
    controls, evidence = random_sequence(rng, model, 3)
    reference = brute_force_filter(model, controls, evidence)
    n = 20000
    filt = ParticleFilter(model, n, np.random.default_rng(9))
    for u, e in zip(controls, evidence, strict=True):
        filt.step(u, e)
    ess = filt.ess
    assert ess > n / 10  # the tolerance below uses it: check it is not degenerate
    for name in reference.hidden:
        p = np.clip(marginalise(reference.joints[-1], reference.hidden, (name,)), 0.0, 1.0)
        # Per state, a weighted frequency has standard error about sqrt(p (1 - p) / ESS).
        tolerance = 4 * np.sqrt(p * (1 - p) / ess) + 1e-12
        assert (np.abs(filt.marginal(name) - p) <= tolerance).all(), name


# ---- the evidence estimate is unbiased ------------------------------------------------------


@pytest.mark.parametrize("scheme", list(Resampling))
def test_evidence_estimate_is_unbiased(scheme):
    model = search_model(4, 4, fpr=0.2, fnr=0.15, motion=RandomWalk(0.7))
    cells, readings, _ = simulated_search(model, 20, np.random.default_rng(21))
    exact = ExactFilter(model)
    for cell, reading in zip(cells, readings, strict=True):
        exact.update(cell, reading)
    runs = 2000
    filt = BatchParticleFilter(model, runs, 30, np.random.default_rng(22), resample=scheme)
    rows = np.arange(runs)
    for cell, reading in zip(cells, readings, strict=True):
        filt.step(rows, {"Action": cell}, {"SensorReading": reading})
    assert filt.resampled.sum() > 0  # the estimate went through resampling
    ratio = np.exp(filt.log_evidence - exact.log_evidence)
    standard_error = ratio.std(ddof=1) / np.sqrt(runs)
    assert abs(ratio.mean() - 1.0) < 4 * standard_error, (ratio.mean(), standard_error)


def test_evidence_estimate_is_unbiased_with_a_conditioned_target():
    model = noisy_position_model(Grid.lattice(2, 3), BinarySensor(0.2, 0.15), slip=0.3,
                                 gps_accuracy=0.7)
    cells, readings, extra = simulated_search(model, 15, np.random.default_rng(4))
    exact = ExactFilter(model)
    for cell, reading, more in zip(cells, readings, extra, strict=True):
        exact.step({"Action": cell}, {"SensorReading": reading, **more})
    runs = 1000
    filt = BatchParticleFilter(model, runs, 100, np.random.default_rng(6))
    rows = np.arange(runs)
    for cell, reading, more in zip(cells, readings, extra, strict=True):
        filt.step(rows, {"Action": cell}, {"SensorReading": reading, **more})
    ratio = np.exp(filt.log_evidence - exact.log_evidence)
    standard_error = ratio.std(ddof=1) / np.sqrt(runs)
    assert abs(ratio.mean() - 1.0) < 4 * standard_error, (ratio.mean(), standard_error)


# ---- resampling ------------------------------------------------------------------------------


@pytest.mark.parametrize("scheme", list(Resampling))
def test_resampling_gives_each_particle_n_w_offspring_on_average(scheme):
    model = search_model(2, 2, fpr=0.2, fnr=0.15, motion=RandomWalk(0.5))
    runs, n = 3000, 5
    filt = BatchParticleFilter(model, runs, n, np.random.default_rng(0), resample=scheme)
    weights = np.array([0.05, 0.4, 0.15, 0.3, 0.1])
    filt.log_weights[:] = np.log(weights)
    # Label particle i by its state so offspring can be counted after resampling.
    filt.particles["TargetLoc"][:] = np.arange(n)
    filt.resample(np.arange(runs))
    counts = np.stack([(filt.particles["TargetLoc"] == i).sum(axis=1) for i in range(n)], axis=1)
    assert (counts.sum(axis=1) == n).all()
    mean, se = counts.mean(axis=0), counts.std(axis=0, ddof=1) / np.sqrt(runs) + 1e-12
    assert (np.abs(mean - n * weights) < 4 * se + 1e-9).all(), (mean, n * weights)
    assert np.allclose(filt.weights(np.arange(runs)), 1 / n)
    if scheme is not Resampling.MULTINOMIAL:
        # Low-variance schemes give floor(N W_i) or ceil(N W_i) copies (systematic) or
        # at most ceil + 1 (stratified); multinomial can give any number.
        assert (counts <= np.ceil(n * weights) + 1).all()


# ---- errors ----------------------------------------------------------------------------------


def test_errors_name_the_bad_value():
    model = search_model(2, 2, fpr=0.2, fnr=0.15, motion=RandomWalk(0.5))
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="n_particles must be a positive integer, got 0"):
        ParticleFilter(model, 0, rng)
    with pytest.raises(ValueError, match="resample must be one of .* got 'best'"):
        ParticleFilter(model, 10, rng, resample="best")
    with pytest.raises(ValueError, match="ess_threshold must lie in"):
        ParticleFilter(model, 10, rng, ess_threshold=1.5)
    with pytest.raises(ValueError, match="numpy.random.Generator"):
        ParticleFilter(model, 10, 0)  # type: ignore[arg-type]
    perfect = search_model(2, 2, fpr=0.0, fnr=0.0, p_present=1.0, motion=RandomWalk(1.0))
    filt = ParticleFilter(perfect, 1, rng)
    target = int(np.argmax(filt.belief))
    other = (target + 1) % 4
    with pytest.raises(ValueError, match="zero probability under every particle .* more particles"):
        # A perfect sensor reads 1 only where the one particle's target is not: impossible.
        filt.update(other, 1)
