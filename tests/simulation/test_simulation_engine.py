"""Tests of the vectorised Monte Carlo engine (rocsafe_dbn.simulation.engine and runner).

- reproducibility: workers, the result store and resuming never change results;
- agreement in distribution with the per-run reference loop (rocsafe_dbn.simulation.agent);
- the SPRT's error guarantees on a one-cell grid (Wald's bounds, the exact operating characteristic);
- decision matrices and sequential multi-target search;
- multi-agent exchange: identical beliefs under perfect comms; under lossy comms every agent's
  belief is exactly the one implied by the readings it holds (none applied twice, any order);
- truth against model: a mis-specified sensor model changes results in the expected direction.

Statistical checks compare independent estimates with |difference| < 4 standard errors (a
two-sided 4-sigma test: a false alarm has probability about 6e-5 per comparison; the seeds are
fixed, so the tests are deterministic).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rocsafe_dbn.inference import BatchStaticTargetFilter
from rocsafe_dbn.models import Grid
from rocsafe_dbn.simulation import (
    build_scenario,
    config_from_dict,
    run_block,
    run_experiment,
    teams,
)
from rocsafe_dbn.simulation.agent import Agent, World, search_once
from rocsafe_dbn.simulation.engine import StepView
from rocsafe_dbn.sprt import SPRT, Statistic, exact_operating_characteristic

Z = 4.0  # standard errors allowed between two estimates of the same quantity


def make_config(**sections) -> object:
    return config_from_dict({key: dict(value) if isinstance(value, dict) else value
                             for key, value in sections.items()})


def mean_se(x: np.ndarray) -> tuple[float, float]:
    x = np.asarray(x, dtype=float)
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(len(x)))


def assert_same_mean(a: np.ndarray, b: np.ndarray, what: str) -> None:
    (ma, sa), (mb, sb) = mean_se(a), mean_se(b)
    se = math.hypot(sa, sb)
    assert abs(ma - mb) < Z * se, f"{what}: {ma:.4f} vs {mb:.4f} differ by more than {Z} SE ({se:.4f})"


# ---- (a) reproducibility ---------------------------------------------------------------------


def small_experiment():
    return make_config(grid={"rows": 3, "cols": 3},
                       search={"strategy": ["random", "saccadic"]},
                       run={"runs": 250, "block_size": 100, "seed": 11})


def assert_same_records(first, second) -> None:
    assert [r.label for r in first.records] == [r.label for r in second.records]
    for a, b in zip(first.records, second.records):
        assert a.arrays.keys() == b.arrays.keys()
        for key in a.arrays:
            np.testing.assert_array_equal(a.arrays[key], b.arrays[key], err_msg=f"{a.label}.{key}")
        np.testing.assert_array_equal(a.trace, b.trace)
        np.testing.assert_array_equal(a.snapshots, b.snapshots)
    assert [s.to_json() for s in first.summaries] == [s.to_json() for s in second.summaries]


def test_results_do_not_depend_on_workers_or_the_store(tmp_path):
    config = small_experiment()
    serial = run_experiment(config, workers=1, progress=False)
    parallel = run_experiment(config, workers=2, progress=False)
    stored = run_experiment(config, out=tmp_path, workers=1, progress=False)
    assert_same_records(serial, parallel)
    assert_same_records(serial, stored)
    # 250 runs in blocks of 100: sizes 100, 100, 50, for each of the two strategies.
    assert serial.simulated_blocks == 6 and serial.loaded_blocks == 0
    assert [r.runs for r in serial.records] == [250, 250]


def test_a_resumed_run_gives_identical_results(tmp_path):
    config = small_experiment()
    first = run_experiment(config, out=tmp_path, progress=False)
    blocks = sorted(tmp_path.rglob("block_*.npz"))
    assert len(blocks) == 6
    blocks[1].unlink()  # as if the run had been interrupted before this block was written
    resumed = run_experiment(config, out=tmp_path, progress=False)
    assert resumed.simulated_blocks == 1 and resumed.loaded_blocks == 5
    assert_same_records(first, resumed)
    again = run_experiment(config, out=tmp_path, progress=False)
    assert again.simulated_blocks == 0 and again.loaded_blocks == 6
    assert_same_records(first, again)


def test_the_observer_does_not_change_results():
    config = small_experiment()
    team = teams(config)[1]
    steps = []
    # The vectorised loop on both sides (an observer always runs there; without one a
    # one-agent team would run on the compiled kernel, compared in its own test file).
    plain = run_block(build_scenario(config), team, 0, 40, compiled=False)
    observed = run_block(build_scenario(config), team, 0, 40, observer=lambda view: steps.append(view.step))
    for key, value in plain.arrays().items():
        np.testing.assert_array_equal(value, observed.arrays()[key], err_msg=key)
    assert steps == list(range(1, len(steps) + 1)) and len(steps) == plain.ttd.max()


# ---- (b) agreement with the per-run reference loop --------------------------------------------


def reference_runs(config, strategy: str, runs: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """TTD and "concluded absent" of ``runs`` searches by the agent loop, worlds drawn as the
    engine draws them (distinct uniform targets, uniform start), from an independent stream."""
    grid = Grid.lattice(config.grid.rows, config.grid.cols)
    rng = np.random.default_rng(seed)
    agent = Agent.from_scenario(build_scenario(config), strategy)
    ttd, absent = np.zeros(runs), np.zeros(runs)
    for i in range(runs):
        targets = rng.permutation(grid.n_cells)[: config.search.targets]
        world = World(grid, tuple(int(t) for t in targets), config.sensor.fpr, config.sensor.fnr)
        result = search_once(world, agent, int(rng.integers(grid.n_cells)), rng,
                             max_steps=config.run.max_steps)
        ttd[i], absent[i] = result.ttd, len(result.found) == 0
    return ttd, absent


@pytest.mark.parametrize("strategy, reference_runs_count", [("saccadic", 800), ("random", 250)])
def test_engine_agrees_with_the_agent_loop(strategy, reference_runs_count):
    config = make_config(grid={"rows": 3, "cols": 3}, search={"strategy": strategy},
                         run={"runs": 4000, "block_size": 1000, "seed": 3})
    engine = run_experiment(config, progress=False).records[0].arrays
    assert not engine["truncated"].any()
    ttd, absent = reference_runs(config, strategy, reference_runs_count, seed=12345)
    assert_same_mean(engine["ttd"], ttd, f"{strategy} mean TTD")
    assert_same_mean(engine["n_found"] == 0, absent, f"{strategy} false-negative rate")


# ---- (c) the SPRT's error guarantees on one cell ----------------------------------------------


@pytest.mark.parametrize("targets, p_present", [(1, 0.25), (0, 0.25), (1, 0.75), (0, 0.75)])
def test_likelihood_sprt_error_rates_on_one_cell(targets, p_present):
    """One cell read again and again: the log statistic is the log-LR random walk of
    rocsafe_dbn.sprt.operating. Wald: P(accept H1 | H0) <= 1/A = alpha / (1 - beta) and
    P(accept H0 | H1) <= B = beta / (1 - alpha), whatever p_present for the likelihood
    statistic. With alpha = 0.1, beta = 0.15: 0.1 / 0.85 = 0.1176..., 0.15 / 0.9 = 0.1667."""
    alpha, beta, fpr, fnr = 0.1, 0.15, 0.2, 0.15
    config = make_config(
        grid={"rows": 1, "cols": 1},
        sensor={"fpr": fpr, "fnr": fnr},
        model={"fpr": fpr, "fnr": fnr, "p_present": p_present},
        sprt={"alpha": alpha, "beta": beta, "statistic": "likelihood"},
        search={"targets": targets, "max_targets": 1},
        run={"runs": 6000, "block_size": 2000, "seed": 5},
    )
    a = run_experiment(config, progress=False).records[0].arrays
    assert not a["truncated"].any()
    wrong = (a["n_found"] == 0) if targets else (a["n_found"] == 1)
    rate, se = mean_se(wrong)
    bound = beta / (1 - alpha) if targets else alpha / (1 - beta)
    assert rate < bound + Z * se
    # The exact operating characteristic of the same walk, started at 0 (likelihood statistic).
    p_one = 1 - fnr if targets else fpr
    exact = exact_operating_characteristic(SPRT(alpha, beta, Statistic.LIKELIHOOD), fpr, fnr,
                                           p_true=p_one)
    expected = exact.p_accept_absent if targets else exact.p_accept_present
    assert abs(rate - expected) < Z * math.sqrt(expected * (1 - expected) / len(wrong))
    assert abs(a["ttd"].mean() - exact.expected_samples) < Z * a["ttd"].std(ddof=1) / math.sqrt(len(wrong))


# ---- (d) decision matrices and sequential search ----------------------------------------------


def test_decision_matrix_rows_sum_to_the_runs_returning_that_many_cells():
    config = make_config(grid={"rows": 3, "cols": 3}, search={"strategy": ["saccadic", "random"],
                                                             "targets": 2},
                         run={"runs": 600, "block_size": 300, "seed": 2})
    result = run_experiment(config, progress=False)
    for record, summary in zip(result.records, result.summaries):
        a = record.arrays
        matrix = summary.decision_matrix
        assert matrix.shape == (3, 3)  # rows and columns 0..K, K = 2
        assert math.isclose(matrix.sum(), 1.0, abs_tol=1e-12)
        counts = np.bincount(a["n_found"], minlength=3)[:3] / record.runs
        np.testing.assert_allclose(matrix.sum(axis=1), counts, atol=1e-12)
        # Never more cells correctly localised than cells returned.
        assert np.all(np.triu(matrix, k=1) == 0)
        # A returned cell holds a target or not: row i splits the runs returning i cells.
        assert summary.false_negative_rate == pytest.approx(matrix[0].sum())
        for found, n_found in zip(a["found"], a["n_found"]):
            cells = found[found >= 0]
            assert len(cells) == n_found and len(set(cells.tolist())) == n_found


def test_sequential_agent_loop_never_returns_a_cell_twice():
    config = make_config(grid={"rows": 2, "cols": 3}, search={"targets": 2})
    grid = Grid.lattice(2, 3)
    rng = np.random.default_rng(8)
    for strategy in ("saccadic", "random", "sweep"):
        agent = Agent.from_scenario(build_scenario(config), strategy)
        for _ in range(20):
            world = World(grid, (0, 4), 0.2, 0.15)
            result = search_once(world, agent, int(rng.integers(6)), rng)
            assert len(set(result.found)) == len(result.found) <= 2
            assert result.ttd == len(result.cells) == len(result.readings) == len(result.p_present)


# ---- (e) several agents -------------------------------------------------------------------------


def test_perfect_comms_give_every_active_agent_the_same_belief():
    """With every message arriving, after each exchange every agent holds every reading
    (known[r, j, :] == n_read[r, :]), so the active agents of a run have one belief (up to the
    rounding of applying the same readings in another order)."""
    config = make_config(grid={"rows": 4, "cols": 4}, search={"strategy": "saccadic", "agents": 3},
                         run={"runs": 60, "seed": 4})
    team = teams(config)[0]
    checked = []

    def observe(view: StepView) -> None:
        np.testing.assert_array_equal(view.known, np.broadcast_to(view.n_read[:, None, :], view.known.shape))
        for r in np.flatnonzero(view.active.sum(axis=1) >= 2):
            rows = r * 3 + np.flatnonzero(view.active[r])
            beliefs = view.beliefs.belief(rows)
            np.testing.assert_allclose(beliefs, np.broadcast_to(beliefs[0], beliefs.shape),
                                       rtol=1e-9, atol=1e-15)
            checked.append(r)

    result = run_block(build_scenario(config), team, 0, 60, observer=observe)
    assert len(checked) > 100
    assert (result.agent_ttd > 0).all()


def held_readings(view: StepView, r: int, j: int, fpr: np.ndarray, fnr: np.ndarray):
    """(cell, value, fpr, fnr) of every reading agent j of run r holds, reader by reader."""
    out = []
    for k in range(view.known.shape[1]):
        for i in range(view.known[r, j, k]):
            out.append((int(view.history_cell[r, k, i]), bool(view.history_value[r, k, i]),
                        float(fpr[k]), float(fnr[k])))
    return out


def belief_from_readings(prior: np.ndarray, readings, excluded) -> np.ndarray:
    """the filters (docs/concepts/filters.md) written out: prior times, per reading, (1-fnr or fnr) at the read cell and
    (fpr or 1-fpr) at every other state; excluded cells zero; normalised."""
    log_w = np.log(prior)
    for cell, value, fpr, fnr in readings:
        hit, miss = (1 - fnr, fpr) if value else (fnr, 1 - fpr)
        factor = np.full(len(prior), math.log(miss))
        factor[cell] = math.log(hit)
        log_w = log_w + factor
    log_w[list(excluded)] = -np.inf
    w = np.exp(log_w - log_w.max())
    return w / w.sum()


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    shape=st.sampled_from([(1, 2), (2, 2), (2, 3), (3, 3)]),
    agents=st.lists(st.tuples(st.sampled_from([0.05, 0.2, 0.3]), st.sampled_from([0.02, 0.15, 0.4]),
                              st.sampled_from(["random", "saccadic", "sweep"])),
                    min_size=2, max_size=3),
    comms_range=st.floats(0.5, 3.0),
    targets=st.integers(1, 2),
    seed=st.integers(0, 2**16),
    order_seed=st.integers(0, 2**16),
)
def test_lossy_exchange_applies_each_held_reading_exactly_once(shape, agents, comms_range, targets,
                                                              seed, order_seed):
    """Under lossy, range-limited comms, every active agent's belief equals the belief
    recomputed from exactly the readings it holds (known[r, j, k] prefixes of each reader's log),
    and applying those readings through a fresh filter in a shuffled order gives it too: no
    reading is applied twice or missed, and the order of fusion does not matter."""
    rows, cols = shape
    n = rows * cols
    config = make_config(
        grid={"rows": rows, "cols": cols},
        search={"targets": min(targets, n - 1)},
        agent=[{"fpr": f, "fnr": e, "strategy": s, "true_fpr": 0.2, "true_fnr": 0.15}
               for f, e, s in agents],
        comms={"model": "inverse_distance", "range": comms_range},
        run={"runs": 6, "seed": seed, "max_steps": 40},
    )
    team = teams(config)[0]
    A = team.size
    prior = np.append(np.full(n, 0.5 / n), 0.5)
    order_rng = np.random.default_rng(order_seed)
    state = {"known": None, "checks": 0}

    def observe(view: StepView) -> None:
        known = view.known.copy()
        if state["known"] is not None:
            assert (known >= state["known"]).all(), "a log never shrinks"
        state["known"] = known
        for j in range(A):
            np.testing.assert_array_equal(known[:, j, j], view.n_read[:, j])
        assert (known <= view.n_read[:, None, :]).all()
        for r, j in zip(*np.nonzero(view.active)):
            readings = held_readings(view, r, j, np.array([s.fpr for s in team.sensors]),
                                     np.array([s.fnr for s in team.sensors]))
            excluded = view.agent_found[r, j, : view.agent_n_found[r, j]].tolist()
            expected = belief_from_readings(prior, readings, excluded)
            got = view.beliefs.belief(np.array([r * A + j]))[0]
            np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
            fresh = BatchStaticTargetFilter(prior[None, :])
            for i in order_rng.permutation(len(readings)):
                cell, value, fpr, fnr = readings[i]
                fresh.update(np.array([0]), np.array([cell]), np.array([value]), fpr, fnr)
            for cell in excluded:
                fresh.exclude(np.array([0]), np.array([cell]))
            np.testing.assert_allclose(fresh.belief()[0], expected, rtol=1e-9, atol=1e-12)
            state["checks"] += 1

    run_block(build_scenario(config), team, 0, 6, observer=observe)
    assert state["checks"] > 0


# ---- (f) truth against model --------------------------------------------------------------------


def test_a_mis_specified_sensor_model_moves_results_the_expected_way():
    """Truth (0.2, 0.15). Over-estimated rates (0.4, 0.4) make every reading weaker evidence
    (log-LR steps log(0.6/0.4) = 0.41 and log(0.4/0.6) = -0.41 against log(0.85/0.2) = 1.45 and
    log(0.15/0.8) = -1.67), so decisions take longer. Under-estimated rates (0.05, 0.02) make
    them stronger than they are (log(0.98/0.05) = 2.98), so decisions come sooner and a
    false positive is taken for the target more often."""
    results = {}
    for rates in ((0.05, 0.02), (0.2, 0.15), (0.4, 0.4)):
        config = make_config(grid={"rows": 4, "cols": 4}, search={"strategy": "saccadic"},
                             model={"fpr": rates[0], "fnr": rates[1]},
                             run={"runs": 1500, "block_size": 1500, "seed": 9})
        results[rates] = run_experiment(config, progress=False).records[0].arrays
    under, calibrated, over = results[(0.05, 0.02)], results[(0.2, 0.15)], results[(0.4, 0.4)]

    def longer(a, b) -> bool:
        (ma, sa), (mb, sb) = mean_se(a["ttd"]), mean_se(b["ttd"])
        return ma - mb > Z * math.hypot(sa, sb)

    assert longer(over, calibrated)
    assert longer(calibrated, under)

    def wrong(a) -> np.ndarray:  # concluded absent, or returned a cell without the target
        return ~((a["n_found"] == 1) & (a["found"][:, 0] == a["targets"][:, 0]))

    (mu, su), (mc, sc) = mean_se(wrong(under)), mean_se(wrong(calibrated))
    assert mu - mc > Z * math.hypot(su, sc)
