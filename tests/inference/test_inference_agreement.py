"""The generic filter, the grid fast path, pgmpy and brute force agree (docs/concepts/filters.md).

References (``tests/reference.py``, checked in ``test_inference_reference.py``): brute force
enumerates the full joint of the unrolled network; pgmpy runs VariableElimination on the
unrolled DiscreteBayesianNetwork. Neither uses ``rocsafe_dbn.inference``. Tolerance 1e-9
everywhere. pgmpy is slow, so it gets few examples and brute force many.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import (
    brute_force_filter,
    brute_force_predict,
    brute_force_smooth,
    marginalise,
    pgmpy_filter,
    random_model,
    random_sequence,
)

from rocsafe_dbn.inference import ExactFilter, StaticTargetFilter
from rocsafe_dbn.models import (
    BinarySensor,
    Grid,
    RandomWalk,
    Role,
    TabularCPD,
    TwoTBN,
    Variable,
    grid_search_model,
    joint_targets_model,
    occupancy_model,
    previous,
    search_model,
)

TOL = 1e-9
seeds = st.integers(0, 2**32 - 1)


def assert_filter_matches(f: ExactFilter, ref, t: int, model: TwoTBN) -> None:
    """Every hidden marginal, the tracked joint and the log-evidence at step ``t``."""
    hidden = model.names(Role.HIDDEN)
    for name in hidden:
        np.testing.assert_allclose(f.marginal(name), ref.marginal(t, name), atol=TOL, err_msg=name)
    np.testing.assert_allclose(f.joint, marginalise(ref.joints[t], hidden, f.tracked), atol=TOL)
    assert f.log_evidence == pytest.approx(ref.log_evidence[t], abs=TOL)


def run_and_compare(model, controls, evidence, ref, initial=None) -> ExactFilter:
    f = ExactFilter(model, initial, keep_history=True)
    assert_filter_matches(f, ref, 0, model)
    for t, (u, e) in enumerate(zip(controls, evidence), start=1):
        step_log = f.step(u, e)
        # The step's return is its log normaliser, log P(e_t | e_1:t-1, u_1:t).
        assert step_log == pytest.approx(ref.log_evidence[t] - ref.log_evidence[t - 1], abs=TOL)
        assert_filter_matches(f, ref, t, model)
    return f


# ---- random models ---------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(seed=seeds, deterministic=st.booleans(), structured=st.booleans())
def test_exact_filter_agrees_with_brute_force(seed, deterministic, structured):
    rng = np.random.default_rng(seed)
    model = random_model(rng, deterministic=deterministic, structured=structured, max_states=32)
    controls, evidence = random_sequence(rng, model, 3, p_unobserved=0.25)
    run_and_compare(model, controls, evidence, brute_force_filter(model, controls, evidence))


@settings(max_examples=4, deadline=None)
@given(seed=seeds, deterministic=st.booleans(), structured=st.booleans())
def test_exact_filter_agrees_with_pgmpy(seed, deterministic, structured):
    # Longer sequences and larger slices than brute force can enumerate.
    rng = np.random.default_rng(seed)
    model = random_model(rng, deterministic=deterministic, structured=structured, max_states=48)
    controls, evidence = random_sequence(rng, model, 5, p_unobserved=0.2)
    run_and_compare(model, controls, evidence, pgmpy_filter(model, controls, evidence))


@settings(max_examples=30, deadline=None)
@given(seed=seeds, deterministic=st.booleans(), structured=st.booleans(), k=st.integers(0, 2),
       explicit=st.booleans())
def test_prediction_agrees_with_brute_force(seed, deterministic, structured, k, explicit):
    rng = np.random.default_rng(seed)
    model = random_model(rng, deterministic=deterministic, structured=structured, max_states=32)
    controls, evidence = random_sequence(rng, model, 1, p_unobserved=0.25)
    f = ExactFilter(model)
    for u, e in zip(controls, evidence):
        f.step(u, e)
    if explicit:
        future = random_sequence(rng, model, k)[0]
        predicted = f.predict(k, future)
    else:
        future = [controls[-1]] * k  # the documented default: repeat the last controls
        predicted = f.predict(k)
    expected = brute_force_predict(model, controls, evidence, future)
    np.testing.assert_allclose(predicted, marginalise(expected, model.names(Role.HIDDEN), f.tracked), atol=TOL)


@settings(max_examples=30, deadline=None)
@given(seed=seeds, deterministic=st.booleans(), structured=st.booleans())
def test_smoothing_agrees_with_brute_force(seed, deterministic, structured):
    rng = np.random.default_rng(seed)
    model = random_model(rng, deterministic=deterministic, structured=structured, max_states=32)
    controls, evidence = random_sequence(rng, model, 3, p_unobserved=0.25)
    f = ExactFilter(model, keep_history=True)
    for u, e in zip(controls, evidence):
        f.step(u, e)
    smoothed = f.smooth()
    expected = brute_force_smooth(model, controls, evidence)
    assert len(smoothed) == len(expected) == 4
    for k, (got, want) in enumerate(zip(smoothed, expected)):
        np.testing.assert_allclose(got, marginalise(want, model.names(Role.HIDDEN), f.tracked), atol=TOL,
                                   err_msg=f"slice {k}")


def test_smoothing_when_a_previous_slice_is_read_by_nobody():
    # A_t depends on B_{t-1} only, so A_{t-1} is read by no CPD; the backward message is then
    # constant along A_{t-1}. One step, e1 = 1; the smoothed joint of slice 0 is by brute force.
    variables = (Variable("A", ("a0", "a1")), Variable("B", ("b0", "b1", "b2")),
                 Variable("U", ("u0",), Role.CONTROL), Variable("E", ("e0", "e1"), Role.EVIDENCE))
    model = TwoTBN(
        variables,
        (TabularCPD("A", (), [0.5, 0.5]), TabularCPD("B", (), [0.2, 0.3, 0.5])),
        (TabularCPD("A", (previous("B"),), [[0.9, 0.5, 0.1], [0.1, 0.5, 0.9]]),
         TabularCPD("B", (previous("B"),), np.full((3, 3), 1 / 3)),
         TabularCPD("E", ("A",), [[0.7, 0.2], [0.3, 0.8]])),
    )
    f = ExactFilter(model, keep_history=True)
    f.step({"U": 0}, {"E": 1})
    expected = brute_force_smooth(model, [{"U": 0}], [{"E": 1}])
    np.testing.assert_allclose(f.smooth()[0], expected[0], atol=TOL)


@settings(max_examples=15, deadline=None)
@given(seed=seeds)
def test_initial_state_of_a_known_variable(seed):
    # Overriding a known variable's start (Mode is a point mass in B0, deterministic after);
    # brute force sets the root's prior to the same point mass.
    rng = np.random.default_rng(seed)
    model = random_model(rng, deterministic=True, structured=False, max_states=32)
    start = int(rng.integers(model.variable("Mode").cardinality))
    controls, evidence = random_sequence(rng, model, 3, p_unobserved=0.25)
    ref = brute_force_filter(model, controls, evidence, initial_values={"Mode": start})
    run_and_compare(model, controls, evidence, ref, initial={"Mode": start})


def test_initial_state_of_a_tracked_variable():
    # H is a root of B0 with a stochastic transition: fixing H_0 = h0 must give P(H_0) = (1, 0, 0).
    variables = (Variable("H", ("h0", "h1", "h2")), Variable("U", ("u0",), Role.CONTROL),
                 Variable("E", ("e0", "e1"), Role.EVIDENCE))
    model = TwoTBN(variables, (TabularCPD("H", (), [0.2, 0.3, 0.5]),),
                   (TabularCPD("H", (previous("H"),), np.full((3, 3), 1 / 3)),
                    TabularCPD("E", ("H",), [[0.4, 0.6, 0.5], [0.6, 0.4, 0.5]])))
    np.testing.assert_allclose(ExactFilter(model, initial={"H": "h0"}).marginal("H"), [1.0, 0.0, 0.0])


def test_evidence_reading_the_previous_slice_is_refused():
    # A reading depends on its own slice only; the model says so at declaration.
    variables = (Variable("H", ("h0", "h1")), Variable("U", ("u0",), Role.CONTROL),
                 Variable("E", ("e0", "e1"), Role.EVIDENCE))
    with pytest.raises(ValueError, match=r"evidence 'E': parent 'H\[t-1\]' is in the previous slice"):
        TwoTBN(variables, (TabularCPD("H", (), [0.5, 0.5]),),
               (TabularCPD("H", (previous("H"),), [[0.9, 0.2], [0.1, 0.8]]),
                TabularCPD("E", (previous("H"),), [[0.7, 0.2], [0.3, 0.8]])))


# ---- search models: the grid fast path -------------------------------------------------------

rates = st.tuples(st.floats(0.01, 0.45), st.floats(0.01, 0.45))


def search_case(draw_grid, data):
    """A random static search model and a random sequence of (agent, cell, reading)."""
    rows, cols = draw_grid
    fpr, fnr = data.draw(rates)
    p_present = data.draw(st.floats(0.05, 0.95))
    n = rows * cols
    start = data.draw(st.integers(0, n - 1))
    if data.draw(st.booleans()):
        mean = (data.draw(st.floats(0, rows - 1)), data.draw(st.floats(0, cols - 1)))
        model = search_model(rows, cols, fpr, fnr, p_present, "gaussian", prior_mean=mean,
                             prior_variance=data.draw(st.floats(0.5, 4.0)), start=start)
    else:
        model = search_model(rows, cols, fpr, fnr, p_present, start=start)
    return model, start


def search_inputs(model: TwoTBN, starts, moves):
    """Controls and evidence of the moves ``(agent, cell, reading)``: the acting agent moves to
    ``cell`` and reads, every other agent moves to where it is and reads nothing."""
    layout = model.layout
    where = list(starts)
    controls, evidence = [], []
    for agent, cell, reading in moves:
        where[agent] = cell
        controls.append({a: f"move_{layout.grid.cell_label(c)}" for a, c in zip(layout.actions, where)})
        evidence.append({layout.readings[agent]: str(reading)})
    return controls, evidence


def assert_search_filter(f, ref, t: int) -> None:
    np.testing.assert_allclose(f.belief, ref.marginal(t, "TargetLoc"), atol=TOL)
    assert f.p_present == pytest.approx(1.0 - ref.marginal(t, "TargetLoc")[-1], abs=TOL)
    assert f.log_evidence == pytest.approx(ref.log_evidence[t], abs=TOL)


@settings(max_examples=40, deadline=None)
@given(grid=st.sampled_from([(1, 2), (2, 1)]), data=st.data())
def test_grid_and_exact_filters_agree_with_brute_force(grid, data):
    model, start = search_case(grid, data)
    moves = data.draw(st.lists(st.tuples(st.just(0), st.integers(0, 1), st.integers(0, 1)),
                               min_size=1, max_size=3))
    controls, evidence = search_inputs(model, [start], moves)
    ref = brute_force_filter(model, controls, evidence)
    fast, exact = StaticTargetFilter(model), ExactFilter(model)
    assert_search_filter(fast, ref, 0)
    assert_search_filter(exact, ref, 0)
    for t, (_, cell, reading) in enumerate(moves, start=1):
        fast.update(cell, reading)
        exact.update(cell, reading)
        assert_search_filter(fast, ref, t)
        assert_search_filter(exact, ref, t)


@settings(max_examples=40, deadline=None)
@given(grid=st.sampled_from([(2, 2), (2, 3), (3, 3), (1, 5)]), data=st.data())
def test_grid_filter_agrees_with_exact_filter(grid, data):
    model, _ = search_case(grid, data)
    n = grid[0] * grid[1]
    moves = data.draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, 1)), max_size=40))
    fast, exact = StaticTargetFilter(model), ExactFilter(model)
    for cell, reading in moves:
        a, b = fast.update(cell, reading), exact.update(cell, reading)
        assert a == pytest.approx(b, abs=TOL)
        np.testing.assert_allclose(fast.belief, exact.belief, atol=TOL)
        assert fast.p_present == pytest.approx(exact.p_present, abs=TOL)
        assert fast.log_evidence == pytest.approx(exact.log_evidence, abs=TOL)


@settings(max_examples=3, deadline=None)
@given(grid=st.sampled_from([(2, 2), (2, 3)]), data=st.data())
def test_grid_and_exact_filters_agree_with_pgmpy(grid, data):
    model, start = search_case(grid, data)
    n = grid[0] * grid[1]
    moves = data.draw(st.lists(st.tuples(st.just(0), st.integers(0, n - 1), st.integers(0, 1)),
                               min_size=1, max_size=5))
    controls, evidence = search_inputs(model, [start], moves)
    ref = pgmpy_filter(model, controls, evidence)
    fast, exact = StaticTargetFilter(model), ExactFilter(model)
    for t, (_, cell, reading) in enumerate(moves, start=1):
        fast.update(cell, reading)
        exact.update(cell, reading)
        assert_search_filter(fast, ref, t)
        assert_search_filter(exact, ref, t)


# ---- the declared variants ---------------------------------------------------------------------


def test_two_agents_with_different_sensors_agree_with_pgmpy():
    model = grid_search_model(Grid.lattice(2, 2), [BinarySensor(0.2, 0.15), BinarySensor(0.05, 0.4)],
                              p_present=0.6, starts=[0, 3])
    moves = [(0, 1, 1), (1, 1, 0), (1, 2, 1), (0, 3, 1), (0, 1, 0)]
    controls, evidence = search_inputs(model, [0, 3], moves)
    ref = pgmpy_filter(model, controls, evidence)
    fast, exact = StaticTargetFilter(model), ExactFilter(model)
    for t, (agent, cell, reading) in enumerate(moves, start=1):
        fast.update(cell, reading, agent=agent)
        exact.update(cell, reading, agent=agent)
        assert_search_filter(fast, ref, t)
        assert_search_filter(exact, ref, t)
    np.testing.assert_allclose(exact.marginal("AgentLoc_2"), [0, 0, 1, 0])


@pytest.mark.parametrize("variant", ["moving target", "joint 2 targets", "occupancy"])
def test_variants_agree_with_pgmpy(variant):
    sensor = BinarySensor(0.2, 0.15)
    grid = Grid.lattice(2, 2)
    model = {
        "moving target": lambda: search_model(2, 2, 0.2, 0.15, p_present=0.8, motion=RandomWalk(0.6, 4)),
        "joint 2 targets": lambda: joint_targets_model(grid, 2, sensor, p_present=0.7),
        "occupancy": lambda: occupancy_model(grid, sensor, [0.1, 0.3, 0.5, 0.7]),
    }[variant]()
    moves = [(0, 1, 1), (0, 1, 1), (0, 2, 0), (0, 3, 1), (0, 0, 0)]
    controls, evidence = search_inputs(model, [0], moves)
    run_and_compare(model, controls, evidence, pgmpy_filter(model, controls, evidence))


def test_moving_target_agrees_with_brute_force_with_smoothing_and_prediction():
    # 1 x 2 so that the joint over 4 slices stays small: (3 * 2 * 4) ** 4 entries.
    model = search_model(1, 2, 0.2, 0.15, p_present=0.8, motion=RandomWalk(0.3, 4))
    moves = [(0, 1, 1), (0, 0, 0)]
    controls, evidence = search_inputs(model, [0], moves)
    f = run_and_compare(model, controls, evidence, brute_force_filter(model, controls, evidence))
    hidden = model.names(Role.HIDDEN)
    for got, want in zip(f.smooth(), brute_force_smooth(model, controls, evidence)):
        np.testing.assert_allclose(got, marginalise(want, hidden, f.tracked), atol=TOL)
    predicted = brute_force_predict(model, controls, evidence, [controls[-1]])
    np.testing.assert_allclose(f.predict(1), marginalise(predicted, hidden, f.tracked), atol=TOL)
