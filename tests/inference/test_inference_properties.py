"""Properties of the filters (Hypothesis) and known answers derived by hand.

The independent reference used here is the closed form of the static-target search model:
readings are conditionally independent given the target's state ``X``, so

    P(e_1:t, X = i) = prior_i * prod_{s <= t} P(r_s | a_s, X = i),
    P(r | a, X = i) = hit(r) if i == a else miss(r),
    hit(1) = 1 - fnr, hit(0) = fnr, miss(1) = fpr, miss(0) = 1 - fpr   (docs/concepts/world-model.md).

Taking logs and grouping the readings by (sensor, cell, reading), with ``c[s, i, r]`` the number
of readings ``r`` of sensor ``s`` at cell ``i`` and ``C[s, r] = sum_i c[s, i, r]``:

    log P(e, X = i)      = log prior_i + sum_{s, r} c[s, i, r] log hit_s(r)
                                        + (C[s, r] - c[s, i, r]) log miss_s(r),
    log P(e, X = absent) = log prior_absent + sum_{s, r} C[s, r] log miss_s(r),

since a reading at cell ``a`` is a hit only for ``X = a`` and a miss for every other state
(absent included). That needs only the counts, so it is exact whatever the order of readings
and is computed here without the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from rocsafe_dbn.inference import BatchStaticTargetFilter, ExactFilter, StaticTargetFilter
from rocsafe_dbn.inference.static_target import RECOMPUTE_TOLERANCE
from rocsafe_dbn.models import (
    BinarySensor,
    Grid,
    RandomWalk,
    TabularCPD,
    grid_search_model,
    search_model,
)

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

rates = st.floats(0.01, 0.45)
shapes = st.tuples(st.integers(1, 3), st.integers(1, 4))


def log_joint_from_counts(log_prior, counts, sensors):
    """``log P(e, X = i)`` for every state (cells then absent), from the formula above.

    ``log_prior`` has length ``n+1``; ``counts[s]`` is an ``(n, 2)`` array of the readings
    ``0``/``1`` of sensor ``s`` at each cell; ``sensors[s] = (fpr, fnr)``.
    """
    n = len(log_prior) - 1
    out = []
    for i in range(n + 1):
        terms = [log_prior[i]]
        for (fpr, fnr), c in zip(sensors, counts):
            hit = {1: math.log(1.0 - fnr) if fnr < 1 else -math.inf,
                   0: math.log(fnr) if fnr > 0 else -math.inf}
            miss = {1: math.log(fpr) if fpr > 0 else -math.inf,
                    0: math.log(1.0 - fpr) if fpr < 1 else -math.inf}
            for r in (0, 1):
                at_i = int(c[i, r]) if i < n else 0
                others = int(c[:, r].sum()) - at_i
                if at_i:
                    terms.append(at_i * hit[r])
                if others:
                    terms.append(others * miss[r])
        out.append(-math.inf if -math.inf in terms else math.fsum(terms))
    return np.array(out)


def normalise_log(log_joint):
    """Belief and log evidence from log joints (log-sum-exp written out)."""
    top = max(log_joint)
    weights = [math.exp(v - top) if v > -math.inf else 0.0 for v in log_joint]
    total = math.fsum(weights)
    return np.array(weights) / total, top + math.log(total)


def uniform_log_prior(n, p_present):
    with np.errstate(divide="ignore"):
        return np.log(np.append(np.full(n, p_present / n), 1.0 - p_present))


@st.composite
def search_case(draw, max_readings=30, agents=1):
    rows, cols = draw(shapes)
    n = rows * cols
    sensors = [(draw(rates), draw(rates)) for _ in range(agents)]
    p_present = draw(st.floats(0.05, 0.95))
    readings = draw(st.lists(
        st.tuples(st.integers(0, n - 1), st.integers(0, 1), st.integers(0, agents - 1)),
        max_size=max_readings,
    ))
    return rows, cols, sensors, p_present, readings


def build(rows, cols, sensors, p_present, motion=None):
    if len(sensors) == 1 and motion is None:
        return search_model(rows, cols, *sensors[0], p_present=p_present)
    return grid_search_model(Grid.lattice(rows, cols), [BinarySensor(*s) for s in sensors],
                             p_present=p_present, motion=motion)


def counts_of(readings, n, agents):
    counts = [np.zeros((n, 2), dtype=np.int64) for _ in range(agents)]
    for cell, reading, agent in readings:
        counts[agent][cell, reading] += 1
    return counts


# ---- normalised and non-negative ------------------------------------------------------------


@SETTINGS
@given(search_case(agents=2))
def test_beliefs_stay_normalised_and_non_negative(case):
    rows, cols, sensors, p_present, readings = case
    model = build(rows, cols, sensors, p_present)
    for filt in (StaticTargetFilter(model), ExactFilter(model)):
        previous = filt.log_evidence
        assert previous == pytest.approx(0.0, abs=1e-15)  # log P(no evidence) = log 1
        for cell, reading, agent in readings:
            step = filt.update(cell, reading, agent)
            belief = filt.belief
            assert belief.shape == (rows * cols + 1,)
            assert (belief >= 0).all() and np.isfinite(belief).all()
            assert belief.sum() == pytest.approx(1.0, abs=1e-12)
            assert 0.0 <= filt.p_present <= 1.0
            assert filt.p_present == pytest.approx(belief[:-1].sum(), abs=1e-12)
            # Each step's normaliser is a probability, so the evidence never grows.
            assert step <= 1e-15 and filt.log_evidence <= previous + 1e-15
            assert filt.log_evidence == pytest.approx(previous + step, rel=1e-12, abs=1e-12)
            previous = filt.log_evidence


@SETTINGS
@given(st.integers(1, 6), st.integers(2, 12), st.integers(0, 2**32 - 1))
def test_batched_beliefs_stay_normalised_and_non_negative(runs, n, seed):
    rng = np.random.default_rng(seed)
    prior = rng.dirichlet(np.ones(n + 1), size=runs)
    prior[:, rng.integers(0, n)] = 0.0  # a zero cell in every run
    prior /= prior.sum(axis=1, keepdims=True)
    filt = BatchStaticTargetFilter(prior)
    for _ in range(50):
        rows = np.flatnonzero(rng.random(runs) < 0.7)
        filt.update(rows, rng.integers(0, n, rows.size), rng.integers(0, 2, rows.size),
                    rng.uniform(0.01, 0.45, rows.size), rng.uniform(0.01, 0.45, rows.size))
        belief = filt.belief()
        assert belief.shape == (runs, n + 1)
        assert (belief >= 0).all() and np.isfinite(belief).all()
        # Normalised by the running total, whose relative error the filter keeps below
        # RECOMPUTE_TOLERANCE (1e-10) before recomputing it: the sums are 1 to that bound.
        np.testing.assert_allclose(belief.sum(axis=1), 1.0, rtol=0, atol=2 * RECOMPUTE_TOLERANCE)
        np.testing.assert_allclose(filt.p_present(), belief[:, :-1].sum(axis=1), rtol=0,
                                   atol=2 * RECOMPUTE_TOLERANCE)
        assert (filt.log_evidence <= 1e-15).all()


# ---- the order of readings does not matter ---------------------------------------------------


@SETTINGS
@given(search_case(agents=2), st.randoms(use_true_random=False))
def test_order_of_readings_from_several_sensors_does_not_matter(case, random):
    rows, cols, sensors, p_present, readings = case
    model = build(rows, cols, sensors, p_present)
    shuffled = list(readings)
    random.shuffle(shuffled)
    expected_belief, expected_log_evidence = normalise_log(log_joint_from_counts(
        uniform_log_prior(rows * cols, p_present), counts_of(readings, rows * cols, 2), sensors))
    for make in (StaticTargetFilter, ExactFilter):
        a, b = make(model), make(model)
        for cell, reading, agent in readings:
            a.update(cell, reading, agent)
        for cell, reading, agent in shuffled:
            b.update(cell, reading, agent)
        np.testing.assert_allclose(b.belief, a.belief, rtol=1e-12, atol=1e-300)
        assert b.log_evidence == pytest.approx(a.log_evidence, rel=1e-12, abs=1e-300)
        # ... and both equal the closed form from the counts.
        np.testing.assert_allclose(a.belief, expected_belief, rtol=1e-12, atol=1e-300)
        assert a.log_evidence == pytest.approx(expected_log_evidence, rel=1e-12, abs=1e-13)


@SETTINGS
@given(st.integers(2, 10), st.integers(0, 2**32 - 1))
def test_order_of_readings_does_not_matter_batched(n, seed):
    # Run 0 gets the readings in one order, run 1 the same readings shuffled; rates differ
    # per reading (several sensors).
    rng = np.random.default_rng(seed)
    k = 40
    cells, values = rng.integers(0, n, k), rng.integers(0, 2, k)
    fpr, fnr = rng.uniform(0.01, 0.45, k), rng.uniform(0.01, 0.45, k)
    order = rng.permutation(k)
    prior = rng.dirichlet(np.ones(n + 1))
    filt = BatchStaticTargetFilter(np.stack([prior, prior]))
    for t in range(k):
        s = order[t]
        filt.update([0, 1], [cells[t], cells[s]], [values[t], values[s]],
                    [fpr[t], fpr[s]], [fnr[t], fnr[s]])
    belief = filt.belief()
    np.testing.assert_allclose(belief[1], belief[0], rtol=1e-12, atol=1e-300)
    assert filt.log_evidence[1] == pytest.approx(filt.log_evidence[0], rel=1e-12)


# ---- zero stays zero ------------------------------------------------------------------------


@SETTINGS
@given(search_case(max_readings=25), st.integers(0, 11))
def test_a_zero_prior_cell_stays_zero(case, zero):
    rows, cols, sensors, p_present, readings = case
    n = rows * cols
    zero %= n
    assume(n > 1)
    prior = np.append(np.full(n, p_present / (n - 1)), 1.0 - p_present)
    prior[zero] = 0.0
    model = build(rows, cols, sensors, p_present).with_cpd(
        TabularCPD("TargetLoc", (), prior), network="initial")
    readings = readings + [(zero, 1, 0)] * 3  # readings at the zero cell too
    batch = BatchStaticTargetFilter(prior[None, :])
    for filt in (StaticTargetFilter(model), ExactFilter(model)):
        for cell, reading, agent in readings:
            filt.update(cell, reading, agent)
            assert filt.belief[zero] == 0.0
    for cell, reading, _ in readings:
        batch.update([0], [cell], [reading], *sensors[0])
        assert batch.belief()[0, zero] == 0.0


@SETTINGS
@given(search_case(max_readings=20), st.integers(0, 11))
def test_reading_0_with_fnr_0_zeroes_the_cell_for_good(case, cell):
    # fnr = 0: P(0 | target at the sampled cell) = 0, so a reading of 0 there rules it out.
    rows, cols, sensors, p_present, readings = case
    cell %= rows * cols
    model = search_model(rows, cols, fpr=sensors[0][0], fnr=0.0, p_present=p_present)
    for filt in (StaticTargetFilter(model), ExactFilter(model)):
        filt.update(cell, 0)
        assert filt.belief[cell] == 0.0
        # Later readings, a 1 at that cell included (a false positive), cannot revive it.
        for other, reading, _ in readings:
            filt.update(other, reading)
            assert filt.belief[cell] == 0.0


def test_reading_1_with_fpr_0_rules_out_everything_else():
    # fpr = 0: a 1 is impossible unless the target is in the sampled cell: belief one-hot there.
    # Prior 2x2, p_present 0.5; after a 1 at cell 2: P(e, X=2) = 0.125 * 0.9, others 0;
    # log evidence = log(0.1125).
    model = search_model(2, 2, fpr=0.0, fnr=0.1)
    for filt in (StaticTargetFilter(model), ExactFilter(model)):
        filt.update((1, 0), 1)
        np.testing.assert_array_equal(filt.belief, [0, 0, 1, 0, 0])
        assert filt.p_present == 1.0
        assert filt.log_evidence == pytest.approx(math.log(0.1125), rel=1e-14)
        filt.update(3, 0)  # readings elsewhere change nothing relative
        np.testing.assert_array_equal(filt.belief, [0, 0, 1, 0, 0])


def test_impossible_evidence_is_an_error():
    # 1x2 grid, p_present 1, fpr = fnr = 0 (a perfect sensor). A 0 at cell 0 puts the target
    # at cell 1; a 1 at cell 0 afterwards has probability 0 (P(1 | target elsewhere) = fpr = 0).
    model = search_model(1, 2, fpr=0.0, fnr=0.0, p_present=1.0)
    for make in (StaticTargetFilter, ExactFilter):
        filt = make(model)
        filt.update(0, 0)  # target not at 0: it is at 1
        with pytest.raises(ValueError, match=r"zero probability"):
            filt.update(0, 1)


def test_batched_filter_refuses_zero_rates():
    filt = BatchStaticTargetFilter(np.full((1, 3), 1.0 / 3))
    with pytest.raises(ValueError, match=r"strictly inside \(0, 1\)"):
        filt.update([0], [0], [0], 0.2, 0.0)


# ---- a million readings: no NaN and no drift -------------------------------------------------


@pytest.mark.slow
def test_a_million_readings_no_nan_no_drift():
    # 10x10 grid, p_present 0.5, fpr 0.2, fnr 0.15, no target: a 1 comes with probability fpr
    # everywhere. Saccadic-like moves: 70 % of the time the most probable cell, else a uniform
    # random one. The filter is compared at the end with the closed form from the counts.
    rows, cols, fpr, fnr, p_present = 10, 10, 0.2, 0.15, 0.5
    n, steps = rows * cols, 10**6
    rng = np.random.default_rng(20240611)
    jumps = (rng.random(steps) < 0.3).tolist()
    random_cells = rng.integers(0, n, steps).tolist()
    values = (rng.random(steps) < fpr).astype(int).tolist()
    filt = StaticTargetFilter(search_model(rows, cols, fpr, fnr, p_present=p_present))
    cells = np.empty(steps, dtype=np.int64)
    update = filt.update
    for t in range(steps):
        cell = random_cells[t] if jumps[t] else filt.most_probable_cell
        update(cell, values[t])
        cells[t] = cell
    counts = np.zeros((n, 2), dtype=np.int64)
    np.add.at(counts, (cells, np.array(values)), 1)
    expected = log_joint_from_counts(uniform_log_prior(n, p_present), [counts], [(fpr, fnr)])
    belief, log_evidence = normalise_log(expected)
    assert np.isfinite(filt.belief).all() and not np.isnan(filt.p_present)
    assert filt.log_evidence == pytest.approx(log_evidence, rel=1e-9)
    assert filt.log_joint_absent == pytest.approx(expected[n], rel=1e-9)
    present = math.log(math.fsum(np.exp(expected[:n] - expected[:n].max()))) + expected[:n].max()
    assert filt.log_joint_present == pytest.approx(present, rel=1e-9)
    np.testing.assert_allclose(filt.belief, belief, rtol=1e-9, atol=1e-300)
    # The belief over the cells given presence keeps its precision too (p_present is tiny).
    cells_given_present = np.exp(expected[:n] - expected[:n].max())
    cells_given_present /= cells_given_present.sum()
    got = filt.belief[:n] / filt.belief[:n].sum() if filt.belief[:n].sum() > 0 else None
    if got is not None:
        np.testing.assert_allclose(got, cells_given_present, rtol=1e-9, atol=1e-15)
    assert filt.most_probable_cell == int(np.argmax(expected[:n]))


@pytest.mark.slow
def test_batched_runs_of_a_hundred_thousand_readings_no_drift():
    # 64 runs x 100 cells x 10^5 readings. Each run has its own sensor (fpr, fnr), a target in
    # half of the runs, and reads its favourite cell (its target's cell or a fixed one) 70 % of
    # the time, a random one otherwise.
    runs, n, steps = 64, 100, 10**5
    rng = np.random.default_rng(7)
    fpr = rng.uniform(0.05, 0.4, runs)
    fnr = rng.uniform(0.05, 0.4, runs)
    fpr = np.minimum(fpr, 0.95 - fnr)
    target = np.where(rng.random(runs) < 0.5, rng.integers(0, n, runs), n)
    favourite = np.where(target < n, target, rng.integers(0, n, runs))
    p_present = rng.uniform(0.1, 0.9, runs)
    prior = np.column_stack([np.outer(p_present, np.full(n, 1.0 / n)), 1.0 - p_present])
    filt = BatchStaticTargetFilter(prior)
    all_rows = np.arange(runs)
    counts = np.zeros((runs, n, 2), dtype=np.int64)
    chunk = 10_000
    for start in range(0, steps, chunk):
        jump = rng.random((chunk, runs)) < 0.3
        cells = np.where(jump, rng.integers(0, n, (chunk, runs)), favourite)
        p_one = np.where(cells == target, 1.0 - fnr, fpr)
        values = (rng.random((chunk, runs)) < p_one).astype(np.int64)
        for t in range(chunk):
            filt.update(all_rows, cells[t], values[t], fpr, fnr)
        np.add.at(counts, (np.broadcast_to(all_rows, cells.shape), cells, values), 1)
    log_evidence = filt.log_evidence
    beliefs = filt.belief()
    assert np.isfinite(beliefs).all() and np.isfinite(log_evidence).all()
    for r in range(runs):
        expected = log_joint_from_counts(np.log(prior[r]), [counts[r]], [(fpr[r], fnr[r])])
        belief, evidence = normalise_log(expected)
        assert log_evidence[r] == pytest.approx(evidence, rel=1e-9)
        assert filt.log_joints()[1][r] == pytest.approx(expected[n], rel=1e-9)
        np.testing.assert_allclose(beliefs[r], belief, rtol=1e-9, atol=1e-300)


# ---- the running total stays exact (regression) ---------------------------------------------


@SETTINGS
@given(st.floats(0.05, 0.45), st.integers(1, 200), st.integers(2, 6), st.floats(0.1, 0.9))
def test_a_climb_and_descent_of_one_cell_returns_to_the_prior(rate, climbs, cols, p_present):
    # fpr = fnr = q: a 1 at cell 0 multiplies cell 0 by (1-q) and every other state by q; a 0
    # multiplies cell 0 by q and the others by (1-q). After k ones then k zeros at cell 0 every
    # state has been multiplied by (q (1-q))^k: the posterior is the prior and
    # log P(e) = k log(q (1 - q)). On the way cell 0 towers over the rest (by k log((1-q)/q)),
    # and then sinks back: a running total that lost the small cells to cancellation would
    # come back wrong.
    model = search_model(1, cols, fpr=rate, fnr=rate, p_present=p_present)
    prior = np.append(np.full(cols, p_present / cols), 1.0 - p_present)
    grid = StaticTargetFilter(model)
    batch = BatchStaticTargetFilter(prior[None, :])
    for reading in [1] * climbs + [0] * climbs:
        grid.update(0, reading)
        batch.update([0], [0], [reading], rate, rate)
    log_evidence = climbs * math.log(rate * (1.0 - rate))
    for belief, p, evidence in ((grid.belief, grid.p_present, grid.log_evidence),
                                (batch.belief()[0], batch.p_present()[0], batch.log_evidence[0])):
        np.testing.assert_allclose(belief, prior, rtol=1e-9)
        assert p == pytest.approx(p_present, rel=1e-9)
        assert evidence == pytest.approx(log_evidence, rel=1e-9)


def test_no_target_for_a_long_time_leaves_no_nan():
    # 1x2 grid, p_present 0.5, fpr 0.01, fnr 0.4; 1000 zeros at each cell. A 0 at a cell
    # multiplies it by fnr = 0.4 and every other state by 1 - fpr = 0.99, so
    #   log P(e, X=i) = log 0.25 + 1000 log 0.4 + 1000 log 0.99   (i = 0, 1)
    #   log P(e, absent) = log 0.5 + 2000 log 0.99
    # and the cells trail absent by log 0.5 + 1000 log(0.4 / 0.99) = -906.9 nats: the belief is
    # (0, 0, 1) in double precision (e^-906 underflows), and
    #   log P(e) = log 0.5 + 2000 log 0.99 + log(1 + e^-906.9) = log 0.5 + 2000 log 0.99.
    model = search_model(1, 2, fpr=0.01, fnr=0.4)
    grid, batch = StaticTargetFilter(model), BatchStaticTargetFilter.from_model(model, runs=1)
    for t in range(2000):
        grid.update(t % 2, 0)
        batch.update([0], [t % 2], [0], 0.01, 0.4)
    log_evidence = math.log(0.5) + 2000 * math.log(0.99)
    present = math.log(0.5) + 1000 * math.log(0.4) + 1000 * math.log(0.99)
    for belief, evidence, joint_present in ((grid.belief, grid.log_evidence, grid.log_joint_present),
                                            (batch.belief()[0], batch.log_evidence[0],
                                             batch.log_joints()[0][0])):
        np.testing.assert_array_equal(belief, [0.0, 0.0, 1.0])
        # 2000 log-space additions (and rebases of a weight near 900): rounding stays ~1e-12.
        assert evidence == pytest.approx(log_evidence, rel=1e-10)
        assert joint_present == pytest.approx(present, rel=1e-10)
    with np.errstate(over="ignore"):
        assert grid.p_present == pytest.approx(0.0, abs=1e-300)
        assert batch.p_present()[0] == pytest.approx(0.0, abs=1e-300)


# ---- known answers by hand ------------------------------------------------------------------


def test_one_reading_on_a_2x2_grid_by_hand():
    # 2x2 grid, p_present 0.5: each cell 0.125, absent 0.5. A 1 at cell 0, fpr 0.2, fnr 0.15:
    #   cell 0: 0.125 * 0.85 = 0.10625; cells 1..3: 0.125 * 0.2 = 0.025 each; absent: 0.5 * 0.2 = 0.1
    #   denominator 0.10625 + 0.075 + 0.1 = 0.28125 = 9/32
    #   belief = (0.10625, 0.025, 0.025, 0.025, 0.1) / 0.28125 = (17, 4, 4, 4, 16) / 45
    #   p_present = 29/45, log evidence = log(9/32).
    expected = np.array([17, 4, 4, 4, 16]) / 45
    model = search_model(2, 2, fpr=0.2, fnr=0.15)
    batch = BatchStaticTargetFilter.from_model(model, runs=3)
    batch.update([1], [0], [1], 0.2, 0.15)
    for filt in (StaticTargetFilter(model), ExactFilter(model)):
        step = filt.update(0, 1)
        np.testing.assert_allclose(filt.belief, expected, rtol=1e-14)
        assert filt.p_present == pytest.approx(29 / 45, rel=1e-14)
        assert filt.log_evidence == pytest.approx(math.log(9 / 32), rel=1e-14)
        assert step == pytest.approx(math.log(9 / 32), rel=1e-14)
    np.testing.assert_allclose(batch.belief([1])[0], expected, rtol=1e-14)
    np.testing.assert_allclose(batch.belief([0, 2]), np.full((2, 5), [0.125] * 4 + [0.5]), rtol=1e-14)
    assert batch.log_evidence[1] == pytest.approx(math.log(9 / 32), rel=1e-14)
    assert batch.log_evidence[0] == 0.0


def test_two_readings_on_a_2x2_grid_by_hand():
    # Continue with a 0 at cell (1, 1) = 3: a 0 multiplies cell 3 by fnr = 0.15, the rest by 0.8:
    #   cell 0: 0.10625 * 0.8 = 0.085; cells 1, 2: 0.025 * 0.8 = 0.02; cell 3: 0.025 * 0.15 = 0.00375;
    #   absent: 0.1 * 0.8 = 0.08; total P(e1, e2) = 0.085 + 0.04 + 0.00375 + 0.08 = 0.20875.
    expected = np.array([0.085, 0.02, 0.02, 0.00375, 0.08]) / 0.20875
    model = search_model(2, 2, fpr=0.2, fnr=0.15)
    for filt in (StaticTargetFilter(model), ExactFilter(model)):
        filt.update((0, 0), 1)
        filt.update((1, 1), 0)
        np.testing.assert_allclose(filt.belief, expected, rtol=1e-14)
        assert filt.log_evidence == pytest.approx(math.log(0.20875), rel=1e-14)
        assert filt.log_joint_present == pytest.approx(math.log(0.12875), rel=1e-14)
        assert filt.log_joint_absent == pytest.approx(math.log(0.08), rel=1e-14)
        assert filt.prior_log_odds == pytest.approx(0.0, abs=1e-15)  # 0.5 / 0.5


def test_two_heterogeneous_agents_by_hand():
    # 1x2 grid, p_present 0.5 (cells 0.25 each, absent 0.5). Agent 0 (fpr 0.1, fnr 0.2) reads 1
    # at cell 0; agent 1 (fpr 0.3, fnr 0.05) reads 0 at cell 1:
    #   cell 0: 0.25 * 0.8 * (1 - 0.3) = 0.14; cell 1: 0.25 * 0.1 * 0.05 = 0.00125;
    #   absent: 0.5 * 0.1 * 0.7 = 0.035; total 0.17625.
    model = grid_search_model(Grid.lattice(1, 2), [BinarySensor(0.1, 0.2), BinarySensor(0.3, 0.05)])
    expected = np.array([0.14, 0.00125, 0.035]) / 0.17625
    for filt in (StaticTargetFilter(model), ExactFilter(model)):
        filt.update(0, 1, agent=0)
        filt.update(1, 0, agent=1)
        np.testing.assert_allclose(filt.belief, expected, rtol=1e-14)
        assert filt.log_evidence == pytest.approx(math.log(0.17625), rel=1e-14)


@SETTINGS
@given(rates, rates, st.floats(0.05, 0.95), st.lists(st.integers(0, 1), max_size=60))
def test_likelihood_ratio_identity_on_a_single_cell(fpr, fnr, p_present, readings):
    # One cell: "present" is X = cell 0, so P(e, present) = p * prod_t hit(r_t) and
    # P(e, absent) = (1 - p) * prod_t miss(r_t). Subtracting the logs:
    #   log_joint_present - log_joint_absent - log(p / (1 - p)) = sum_t log(hit(r_t) / miss(r_t))
    #     = k1 log((1 - fnr) / fpr) + k0 log(fnr / (1 - fpr))
    # with k1, k0 the numbers of ones and zeros. (With several cells P(e, present) is a mixture
    # over the cells and the ratio no longer splits into per-reading terms.)
    k1, k0 = sum(readings), len(readings) - sum(readings)
    expected = k1 * math.log((1 - fnr) / fpr) + k0 * math.log(fnr / (1 - fpr))
    model = search_model(1, 1, fpr=fpr, fnr=fnr, p_present=p_present)
    for filt in (StaticTargetFilter(model), ExactFilter(model)):
        assert filt.prior_log_odds == pytest.approx(math.log(p_present / (1 - p_present)), rel=1e-12)
        for r in readings:
            filt.update(0, r)
        got = filt.log_joint_present - filt.log_joint_absent - filt.prior_log_odds
        assert got == pytest.approx(expected, rel=1e-10, abs=1e-10)


def test_exact_filter_on_a_moving_target_two_steps_by_hand():
    # 1x2 grid, target on a lazy walk with stay 0.75 (each cell's only neighbour is the other),
    # prior (0.3, 0.2, absent 0.5), sensor fpr 0.2, fnr 0.1. Each step predicts, then weighs.
    # Step 1, predict: cell 0 = 0.75*0.3 + 0.25*0.2 = 0.275; cell 1 = 0.25*0.3 + 0.75*0.2 = 0.225;
    #   absent 0.5. A 1 at cell 0 (hit 0.9, miss 0.2): 0.2475, 0.045, 0.1; sum 0.3925.
    # Step 2, predict (unnormalised): cell 0 = 0.75*0.2475 + 0.25*0.045 = 0.196875;
    #   cell 1 = 0.25*0.2475 + 0.75*0.045 = 0.095625; absent 0.1. A 0 at cell 1 (hit = fnr 0.1,
    #   miss = 1 - fpr = 0.8): 0.1575, 0.0095625, 0.08; sum P(e1, e2) = 0.2470625.
    # Predict one more step from there: cell 0 = 0.75*0.1575 + 0.25*0.0095625 = 0.11851...,
    #   precisely 0.118125 + 0.002390625 = 0.120515625; cell 1 = 0.039375 + 0.007171875
    #   = 0.046546875; absent 0.08 (all over 0.2470625).
    model = search_model(1, 2, fpr=0.2, fnr=0.1, motion=RandomWalk(stay=0.75)).with_cpd(
        TabularCPD("TargetLoc", (), [0.3, 0.2, 0.5]), network="initial")
    filt = ExactFilter(model)
    step1 = filt.update(0, 1)
    np.testing.assert_allclose(filt.belief, np.array([0.2475, 0.045, 0.1]) / 0.3925, rtol=1e-14)
    assert step1 == pytest.approx(math.log(0.3925), rel=1e-14)
    filt.update((0, 1), 0)
    np.testing.assert_allclose(filt.belief, np.array([0.1575, 0.0095625, 0.08]) / 0.2470625, rtol=1e-14)
    assert filt.log_evidence == pytest.approx(math.log(0.2470625), rel=1e-14)
    np.testing.assert_allclose(filt.predict(1),
                               np.array([0.120515625, 0.046546875, 0.08]) / 0.2470625, rtol=1e-14)
    with pytest.raises(ValueError, match=r"static target"):
        StaticTargetFilter(model)


# ---- most probable cell and exclusion -------------------------------------------------------


@SETTINGS
@given(search_case(max_readings=40, agents=2))
def test_most_probable_cell_is_the_argmax_of_the_belief(case):
    rows, cols, sensors, p_present, readings = case
    filt = StaticTargetFilter(build(rows, cols, sensors, p_present))
    assert filt.most_probable_cell == 0  # a uniform prior: all tie, the lowest index wins
    for cell, reading, agent in readings:
        filt.update(cell, reading, agent)
        belief = filt.belief[:-1]
        # np.argmax returns the first maximum: the lowest index among ties.
        assert filt.most_probable_cell == int(np.argmax(belief))


def test_most_probable_cell_ties_go_to_the_lowest_index():
    # 1x4 grid: a 0 at cells 0 and 1 lowers them; cells 2 and 3 tie at the top -> 2.
    filt = StaticTargetFilter(search_model(1, 4, fpr=0.2, fnr=0.15))
    filt.update(0, 0)
    filt.update(1, 0)
    assert filt.most_probable_cell == 2
    filt.update(2, 0)
    assert filt.most_probable_cell == 3
    filt.update(1, 1)
    filt.update(1, 1)  # cell 1: one 0 and two 1s, far above the rest
    assert filt.most_probable_cell == 1


def test_exclude_a_cell_by_hand():
    # 2x2 grid, p_present 0.5 (0.125 per cell, absent 0.5); exclude cell 0: renormalise over
    # the rest, 0.875 in all: cells 1..3 get 0.125/0.875 = 1/7, absent 0.5/0.875 = 4/7.
    model = search_model(2, 2, fpr=0.2, fnr=0.15)
    filt = StaticTargetFilter(model)
    filt.exclude(0)
    np.testing.assert_allclose(filt.belief, [0, 1 / 7, 1 / 7, 1 / 7, 4 / 7], rtol=1e-14)
    assert filt.p_present == pytest.approx(3 / 7, rel=1e-14)
    assert filt.most_probable_cell == 1
    # A 1 at the excluded cell is a false positive for every remaining state: nothing changes.
    filt.update(0, 1)
    np.testing.assert_allclose(filt.belief, [0, 1 / 7, 1 / 7, 1 / 7, 4 / 7], rtol=1e-14)
    batch = BatchStaticTargetFilter.from_model(model, runs=2)
    batch.exclude([1], [0])
    np.testing.assert_allclose(batch.belief(), [[0.125] * 4 + [0.5], [0, 1 / 7, 1 / 7, 1 / 7, 4 / 7]],
                               rtol=1e-14)


@SETTINGS
@given(search_case(max_readings=30), st.integers(0, 11))
def test_exclude_zeroes_the_cell_and_renormalises(case, excluded):
    rows, cols, sensors, p_present, readings = case
    n = rows * cols
    assume(n > 1)
    excluded %= n
    filt = StaticTargetFilter(build(rows, cols, sensors, p_present))
    half = len(readings) // 2
    for cell, reading, agent in readings[:half]:
        filt.update(cell, reading, agent)
    before = filt.belief
    filt.exclude(excluded)
    expected = before.copy()
    expected[excluded] = 0.0
    expected /= expected.sum()
    np.testing.assert_allclose(filt.belief, expected, rtol=1e-12, atol=1e-300)
    for cell, reading, agent in readings[half:]:
        filt.update(cell, reading, agent)
        assert filt.belief[excluded] == 0.0
        assert filt.most_probable_cell != excluded
