"""Declaring 2-TBNs: validation errors, JSON files, parameter swaps, priors and random walks.

Every expected value is derived by hand in a comment; none is computed by the code under test.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from rocsafe_dbn.inference import ExactFilter, StaticTargetFilter
from rocsafe_dbn.models import (
    BinarySensor,
    BinarySensorCPD,
    Grid,
    RandomWalk,
    Role,
    StaticCPD,
    TabularCPD,
    TransitionCPD,
    TwoTBN,
    Variable,
    cell_prior,
    cpd_from_dict,
    grid_search_model,
    joint_targets_model,
    occupancy_model,
    previous,
    search_model,
)

# ---- a tiny hand-declared model with non-binary variables ----------------------------------
#
# X: hidden, 3 states; Y: hidden, 4 states; U: control, 2 states; E: evidence, 2 states.
# B0: P(X), P(Y | X).  B->: P(X_t | X_{t-1}, U_t), Y static, P(E_t | X_t, Y_t).

X = Variable("X", ("a", "b", "c"))
Y = Variable("Y", ("p", "q", "r", "s"))
U = Variable("U", ("left", "right"), Role.CONTROL)
E = Variable("E", ("0", "1"), Role.EVIDENCE)


def _column_stochastic(shape: tuple[int, ...], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    table = rng.uniform(0.1, 1.0, size=shape)
    return table / table.sum(axis=0, keepdims=True)


def _cpds() -> dict[str, object]:
    return {
        "x0": TabularCPD("X", (), [0.2, 0.3, 0.5]),
        "y0": TabularCPD("Y", ("X",), _column_stochastic((4, 3), 1)),
        "x": TabularCPD("X", (previous("X"), "U"), _column_stochastic((3, 3, 2), 2)),
        "y": StaticCPD("Y", (previous("Y"),)),
        "e": TabularCPD("E", ("X", "Y"), _column_stochastic((2, 3, 4), 3)),
    }


def _model(variables=(X, Y, U, E), **replace_cpds) -> TwoTBN:
    cpds = {**_cpds(), **replace_cpds}
    initial = [c for key, c in cpds.items() if key in ("x0", "y0") and c is not None]
    transition = [c for key, c in cpds.items() if key in ("x", "y", "e") and c is not None]
    return TwoTBN(variables=variables, initial=initial, transition=transition, name="tiny")


def test_the_tiny_model_is_valid():
    model = _model()
    assert model.cardinalities == {"X": 3, "Y": 4, "U": 2, "E": 2}
    assert model.names(Role.CONTROL) == ("U",)


# ---- validation: every error names the variable and the bad value --------------------------


def test_parent_that_does_not_exist():
    bad = TabularCPD("E", ("X", "Z"), _column_stochastic((2, 3, 4), 3))
    with pytest.raises(ValueError, match=r"'E'.*parent 'Z' does not exist"):
        _model(e=bad)


def test_previous_slice_parent_that_does_not_exist():
    bad = TabularCPD("X", (previous("W"), "U"), _column_stochastic((3, 3, 2), 2))
    with pytest.raises(ValueError, match=re.escape("'X': parent 'W[t-1]' does not exist")):
        _model(x=bad)


def test_table_shape_mismatch_names_the_shapes():
    # E has parents (X, Y) with 3 and 4 states: the table must be (2, 3, 4), not (2, 4, 3).
    bad = TabularCPD("E", ("X", "Y"), _column_stochastic((2, 4, 3), 3))
    with pytest.raises(ValueError, match=re.escape("'E': table shape (2, 4, 3) does not match "
                                                   "the cardinalities (2, 3, 4)")):
        _model(e=bad)


def test_table_with_the_wrong_number_of_axes():
    with pytest.raises(ValueError, match=r"'E': table has 2 axes, expected 3"):
        TabularCPD("E", ("X", "Y"), _column_stochastic((2, 3), 3))


def test_column_off_by_1e_8_is_rejected_with_its_sum_and_column():
    # Column (X=1, Y=2) of P(E | X, Y) sums to 1 + 1e-8: outside the 1e-9 tolerance.
    values = _column_stochastic((2, 3, 4), 3)
    values[1, 1, 2] += 1e-8
    with pytest.raises(ValueError) as error:
        TabularCPD("E", ("X", "Y"), values)
    message = str(error.value)
    assert "'E'" in message
    assert "(1, 2)" in message
    # (the value may be shown as a numpy scalar repr, ``np.float64(1.00000001)``)
    assert re.search(r"sums to (np\.float64\()?1\.00000001", message)


def test_column_off_by_1e_8_below_one_is_rejected():
    values = np.array([0.3, 0.7 - 1e-8])
    with pytest.raises(ValueError, match=r"'X'.*sums to (np\.float64\()?0\.9999999"):
        TabularCPD("X", (), values)


def test_column_off_by_1e_10_is_accepted():
    values = _column_stochastic((2, 3, 4), 3)
    values[1, 1, 2] += 1e-10
    cpd = TabularCPD("E", ("X", "Y"), values)
    _model(e=cpd)  # validates in the model too


def test_negative_probability_is_named():
    with pytest.raises(ValueError, match=r"'X'.*>= 0, got (np\.float64\()?-0\.1"):
        TabularCPD("X", (), [0.6, 0.5, -0.1])


def test_nan_probability_is_rejected():
    with pytest.raises(ValueError, match=r"'X'.*got (np\.float64\()?nan"):
        TabularCPD("X", (), [0.5, 0.5, float("nan")])


@pytest.mark.parametrize("name, kwargs, bad", [
    ("fpr", {"fpr": 1.5, "fnr": 0.1}, "1.5"),
    ("fpr", {"fpr": -0.01, "fnr": 0.1}, "-0.01"),
    ("fnr", {"fpr": 0.1, "fnr": 1.0000001}, "1.0000001"),
    ("fnr", {"fpr": 0.1, "fnr": float("nan")}, "nan"),
])
def test_sensor_rates_outside_the_unit_interval(name, kwargs, bad):
    with pytest.raises(ValueError, match=rf"'Reading'.*{name} must be a probability in \[0, 1\], got {bad}"):
        BinarySensorCPD("Reading", ("Loc", "Target"), match=(0, 1), **kwargs)


def test_sensor_rates_at_the_bounds_are_accepted():
    cpd = BinarySensorCPD("Reading", ("Loc", "Target"), fpr=0.0, fnr=1.0, match=(0, 1))
    assert (cpd.fpr, cpd.fnr) == (0.0, 1.0)


@pytest.mark.parametrize("fpr, fnr, bad", [(1.2, 0.1, "1.2"), (0.1, -0.5, "-0.5")])
def test_builder_sensor_rates_outside_the_unit_interval(fpr, fnr, bad):
    with pytest.raises(ValueError, match=rf"must be a probability in \[0, 1\], got {bad}"):
        BinarySensor(fpr, fnr)
    with pytest.raises(ValueError, match=rf"got {bad}"):
        search_model(2, 2, fpr=fpr, fnr=fnr)


def test_p_present_outside_the_unit_interval():
    with pytest.raises(ValueError, match=r"p_present must be a probability in \[0, 1\], got 1.5"):
        search_model(2, 2, fpr=0.2, fnr=0.15, p_present=1.5)


def test_random_walk_stay_outside_the_unit_interval():
    with pytest.raises(ValueError, match=r"stay must be in \[0, 1\], got 1.5"):
        RandomWalk(stay=1.5)
    with pytest.raises(ValueError, match=r"connectivity must be 4 or 8, got 6"):
        RandomWalk(connectivity=6)


def test_duplicated_variable_is_named():
    twin = Variable("X", ("u", "v"))
    with pytest.raises(ValueError, match=r"declared twice: \['X'\]"):
        _model(variables=(X, Y, U, E, twin))


def test_evidence_as_a_parent_is_rejected():
    bad = StaticCPD("Y", (previous("Y"),))
    bad_x = TabularCPD("X", (previous("X"), "E"), _column_stochastic((3, 3, 2), 2))
    with pytest.raises(ValueError, match=r"CPD of 'X': parent 'E' is evidence"):
        _model(x=bad_x, y=bad)


@pytest.mark.parametrize("dropped, network, name", [
    ("x", "transition", "X"),
    ("y", "transition", "Y"),
    ("e", "transition", "E"),
    ("x0", "initial", "X"),
    ("y0", "initial", "Y"),
])
def test_missing_cpd_is_named(dropped, network, name):
    with pytest.raises(ValueError, match=rf"{network} network: no CPD for \['{name}'\]"):
        _model(**{dropped: None})


def test_cpd_of_a_control_variable_is_rejected():
    model = _model()
    with pytest.raises(ValueError, match=r"'U' is a control variable and takes no CPD"):
        TwoTBN(model.variables, model.initial,
               (*model.transition, TabularCPD("U", (), [0.5, 0.5])))


def test_cpd_of_an_unknown_variable_is_rejected():
    model = _model()
    with pytest.raises(ValueError, match=r"CPD of unknown variable 'W'"):
        TwoTBN(model.variables, model.initial, (*model.transition, TabularCPD("W", (), [1.0])))


def test_two_cpds_of_one_variable_are_rejected():
    model = _model()
    with pytest.raises(ValueError, match=r"two CPDs of 'Y'"):
        TwoTBN(model.variables, model.initial, (*model.transition, StaticCPD("Y", (previous("Y"),))))


def test_cycle_within_a_slice_is_named():
    # X_t depends on Y_t and Y_t on X_t: no order of the slice exists.
    bad_x = TabularCPD("X", ("Y",), _column_stochastic((3, 4), 4))
    bad_y = TabularCPD("Y", ("X",), _column_stochastic((4, 3), 5))
    with pytest.raises(ValueError, match=r"transition network has a cycle within the slice: .*X.*Y|"
                                         r"transition network has a cycle within the slice: .*Y.*X"):
        _model(x=bad_x, y=bad_y)


def test_self_loop_within_a_slice_is_a_cycle():
    bad_y = TabularCPD("Y", ("Y",), _column_stochastic((4, 4), 5))
    with pytest.raises(ValueError, match=r"cycle within the slice: Y"):
        _model(y=bad_y)


def test_initial_cpd_with_a_previous_slice_parent_is_rejected():
    bad = TabularCPD("Y", (previous("X"),), _column_stochastic((4, 3), 1))
    with pytest.raises(ValueError, match=re.escape("initial CPD of 'Y': parent 'X[t-1]' must be a hidden")):
        _model(y0=bad)


def test_previous_slice_parent_must_be_hidden():
    bad = TabularCPD("X", (previous("U"),), _column_stochastic((3, 2), 2))
    with pytest.raises(ValueError, match=re.escape("previous-slice parent 'U[t-1]' must be hidden")):
        _model(x=bad)


def test_static_cpd_needs_its_own_previous_slice():
    with pytest.raises(ValueError, match=re.escape("static CPD of 'Y' must have the single parent 'Y[t-1]'")):
        StaticCPD("Y", (previous("X"),))


def test_transition_matrix_column_not_summing_to_one():
    matrix = np.array([[0.5, 0.0], [0.5, 0.9]])
    with pytest.raises(ValueError, match=r"transition CPD of 'T': column 1 sums to (np\.float64\()?0\.9"):
        TransitionCPD("T", (previous("T"),), matrix=matrix)


def test_variable_declaration_errors():
    with pytest.raises(ValueError, match=r"'X' has repeated state names"):
        Variable("X", ("a", "a"))
    with pytest.raises(ValueError, match=r"without brackets, got 'X\[t-1\]'"):
        Variable("X[t-1]", ("a",))
    with pytest.raises(ValueError, match=r"'d' is not a state of 'X'"):
        X.state_index("d")
    with pytest.raises(ValueError, match=r"state index 3 of 'X' is outside 0..2"):
        X.state_index(3)


def test_file_errors():
    with pytest.raises(ValueError, match=r"not a rocsafe-dbn model file"):
        TwoTBN.from_dict({"format": "something else"})
    data = _model().to_dict()
    data["version"] = 99
    with pytest.raises(ValueError, match=r"version 99"):
        TwoTBN.from_dict(data)
    with pytest.raises(ValueError, match=r"unknown CPD kind 'magic'"):
        cpd_from_dict({"kind": "magic", "variable": "X", "parents": []})


def test_invalid_file_is_rejected_with_the_same_errors(tmp_path):
    data = _model().to_dict()
    data["transition"][2]["values"][0][0][0] += 1e-6  # a column of P(E | X, Y) no longer sums to 1
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"CPD of 'E': the column for parent states \(0, 0\)"):
        TwoTBN.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match=r"not valid JSON"):
        TwoTBN.load(path)


# ---- files: every builder variant survives a round trip -------------------------------------


def _variants() -> dict[str, tuple[TwoTBN, list[tuple]]]:
    """Each variant and a sequence of ``(cell, reading, agent)`` inputs to filter."""
    readings = [(0, 1, 0), (3, 0, 0), (0, 1, 0), (2, 1, 0), (1, 0, 0), (0, 0, 0)]
    three = [(c % 3, r, a) for c, r, a in readings]
    return {
        "search": (search_model(2, 2, fpr=0.2, fnr=0.15, p_present=0.6, prior="gaussian",
                                prior_mean=(0.0, 1.0), prior_variance=2.0), readings),
        "moving target": (search_model(2, 2, fpr=0.1, fnr=0.3,
                                       motion=RandomWalk(stay=0.6, connectivity=8)), readings),
        "two heterogeneous agents": (
            grid_search_model(Grid.lattice(2, 2), [BinarySensor(0.1, 0.2), BinarySensor(0.3, 0.05)],
                              p_present=0.7, starts=[0, 3]),
            [(c, r, i % 2) for i, (c, r, _) in enumerate(readings)],
        ),
        "explicit cells": (grid_search_model(Grid.from_cells([(0, 0), (0, 2), (1, 1)]),
                                             [BinarySensor(0.2, 0.15)]), three),
        "joint 2 targets": (joint_targets_model(Grid.lattice(1, 3), 2, BinarySensor(0.2, 0.15),
                                                p_present=0.6), three),
        "occupancy": (occupancy_model(Grid.lattice(1, 3), BinarySensor(0.2, 0.15), [0.2, 0.5, 0.7]),
                      three),
    }


def _run(model: TwoTBN, inputs: list[tuple]) -> tuple[np.ndarray, list[float]]:
    filt = ExactFilter(model)
    steps = [filt.update(cell, reading, agent) for cell, reading, agent in inputs]
    return filt.joint, steps + [filt.log_evidence]


@pytest.mark.parametrize("variant", list(_variants()))
def test_json_round_trip_gives_identical_filtering(variant, tmp_path):
    model, inputs = _variants()[variant]
    path = tmp_path / "model.json"
    model.save(path)
    from_file = TwoTBN.load(path)
    from_dict = TwoTBN.from_dict(json.loads(json.dumps(model.to_dict())))
    assert not list(tmp_path.glob("*.tmp"))
    joint, steps = _run(model, inputs)
    for loaded in (from_file, from_dict):
        assert loaded.to_dict() == model.to_dict()
        assert loaded.name == model.name
        assert [v for v in loaded.variables] == [v for v in model.variables]
        loaded_joint, loaded_steps = _run(loaded, inputs)
        # Same declared numbers, same code path: bit-identical results.
        np.testing.assert_array_equal(loaded_joint, joint)
        assert loaded_steps == steps


def test_round_trip_of_the_hand_declared_model(tmp_path):
    model = _model()
    path = tmp_path / "tiny.json"
    model.save(path)
    loaded = TwoTBN.load(path)
    controls = [{"U": "left"}, {"U": 1}, {"U": "right"}]
    evidence = [{"E": 1}, {"E": "0"}, {}]
    a, b = ExactFilter(model), ExactFilter(loaded)
    for u, e in zip(controls, evidence):
        assert a.step(u, e) == b.step(u, e)
    np.testing.assert_array_equal(a.joint, b.joint)


def test_round_trip_keeps_the_grid_fast_path(tmp_path):
    model = search_model(3, 2, fpr=0.2, fnr=0.15, p_present=0.4)
    model.save(tmp_path / "m.json")
    a, b = StaticTargetFilter(model), StaticTargetFilter(TwoTBN.load(tmp_path / "m.json"))
    for cell, reading in [((1, 1), 1), (0, 0), ((2, 0), 1)]:
        assert a.update(cell, reading) == b.update(cell, reading)
    np.testing.assert_array_equal(a.belief, b.belief)


# ---- with_cpd: change a parameter without rebuilding ----------------------------------------


def test_with_cpd_swaps_a_sensor_rate_without_rebuilding():
    model = search_model(2, 2, fpr=0.2, fnr=0.15)
    sensor = model.transition_cpd("SensorReading")
    swapped = model.with_cpd(BinarySensorCPD(sensor.variable, sensor.parents, fpr=0.3, fnr=0.1,
                                             match=sensor.match))
    # The structure is shared, not rebuilt: same variables, same B0, same other CPD objects.
    assert swapped.variables is model.variables
    assert swapped.initial is model.initial
    for old, new in zip(model.transition, swapped.transition):
        assert (new is old) == (old.variable != "SensorReading")
    assert model.transition_cpd("SensorReading").fpr == 0.2  # the original is untouched
    # One reading of 1 at cell 0 on the 2x2 grid, p_present 0.5 (each cell 0.125, absent 0.5):
    #   cell 0: 0.125 * (1 - 0.1) = 0.1125; cells 1..3: 3 * 0.125 * 0.3 = 0.1125; absent 0.5 * 0.3 = 0.15
    #   total 0.375, so belief = (0.3, 0.1, 0.1, 0.1, 0.4) and log evidence = log(0.375).
    for filt in (StaticTargetFilter(swapped), ExactFilter(swapped)):
        filt.update(0, 1)
        np.testing.assert_allclose(filt.belief, [0.3, 0.1, 0.1, 0.1, 0.4], rtol=1e-14)
        assert filt.log_evidence == pytest.approx(math.log(0.375), rel=1e-14)


def test_with_cpd_swaps_the_prior():
    model = search_model(1, 2, fpr=0.2, fnr=0.15)
    swapped = model.with_cpd(TabularCPD("TargetLoc", (), [0.3, 0.2, 0.5]), network="initial")
    np.testing.assert_array_equal(ExactFilter(swapped).belief, [0.3, 0.2, 0.5])


def test_with_cpd_validates_the_new_cpd():
    model = search_model(2, 2, fpr=0.2, fnr=0.15)
    with pytest.raises(ValueError, match=r"'SensorReading': match has 3 entries"):
        model.with_cpd(BinarySensorCPD("SensorReading", ("AgentLoc", "TargetLoc"), fpr=0.3,
                                       fnr=0.1, match=(0, 1, 2)))
    with pytest.raises(ValueError, match=r"no CPD of 'Nothing' to replace"):
        model.with_cpd(TabularCPD("Nothing", (), [1.0]))
    with pytest.raises(ValueError, match=r"network must be 'initial' or 'transition', got 'other'"):
        model.with_cpd(model.transition_cpd("SensorReading"), network="other")


# ---- priors and random walks by hand --------------------------------------------------------


def test_gaussian_cell_prior_on_a_1x3_grid():
    # Cells at (0,0), (0,1), (0,2); mean (0,1), variance 1: squared distances 1, 0, 1, so the
    # weights are exp(-1/2), 1, exp(-1/2), normalised by 1 + 2 exp(-1/2).
    z = 1.0 + 2.0 * math.exp(-0.5)
    expected = [math.exp(-0.5) / z, 1.0 / z, math.exp(-0.5) / z]
    got = cell_prior(Grid.lattice(1, 3), "gaussian", mean=(0.0, 1.0), variance=1.0)
    np.testing.assert_allclose(got, expected, rtol=1e-15)


def test_gaussian_cell_prior_on_a_2x2_grid_with_variance_2():
    # Mean (0,0), variance 2: squared distances 0, 1, 1, 2 -> exp(0), exp(-1/4), exp(-1/4), exp(-1/2).
    w = [1.0, math.exp(-0.25), math.exp(-0.25), math.exp(-0.5)]
    got = cell_prior(Grid.lattice(2, 2), "gaussian", mean=(0.0, 0.0), variance=2.0)
    np.testing.assert_allclose(got, np.array(w) / sum(w), rtol=1e-15)


def test_search_model_prior_spreads_p_present_over_the_shape():
    # p_present 0.8 on the 1x3 Gaussian above: 0.8 * weights, then 0.2 on absent.
    z = 1.0 + 2.0 * math.exp(-0.5)
    model = search_model(1, 3, fpr=0.2, fnr=0.15, p_present=0.8, prior="gaussian",
                         prior_mean=(0.0, 1.0), prior_variance=1.0)
    expected = [0.8 * math.exp(-0.5) / z, 0.8 / z, 0.8 * math.exp(-0.5) / z, 0.2]
    np.testing.assert_allclose(model.initial_cpd("TargetLoc").values, expected, rtol=1e-15)
    uniform = search_model(2, 2, fpr=0.2, fnr=0.15, p_present=0.6)
    np.testing.assert_allclose(uniform.initial_cpd("TargetLoc").values, [0.15] * 4 + [0.4], rtol=1e-15)


def test_prior_errors():
    grid = Grid.lattice(1, 3)
    with pytest.raises(ValueError, match=r"needs a mean"):
        cell_prior(grid, "gaussian")
    with pytest.raises(ValueError, match=r"variance must be positive, got -1"):
        cell_prior(grid, "gaussian", mean=(0, 0), variance=-1.0)
    with pytest.raises(ValueError, match=r"prior must be one of 'uniform', 'gaussian', got 'cauchy'"):
        cell_prior(grid, "cauchy")


def test_random_walk_matrix_on_a_2x2_grid_4_neighbours():
    # Cells 0=(0,0), 1=(0,1), 2=(1,0), 3=(1,1); state 4 is absent. Every cell has two
    # 4-neighbours (0: 1, 2; 1: 0, 3; 2: 0, 3; 3: 1, 2). With stay 0.4 column j keeps 0.4 on j
    # and gives (1 - 0.4) / 2 = 0.3 to each neighbour; absent stays absent.
    expected = np.array([
        #  0    1    2    3    absent   <- previous state (column)
        [0.4, 0.3, 0.3, 0.0, 0.0],
        [0.3, 0.4, 0.0, 0.3, 0.0],
        [0.3, 0.0, 0.4, 0.3, 0.0],
        [0.0, 0.3, 0.3, 0.4, 0.0],
        [0.0, 0.0, 0.0, 0.0, 1.0],
    ])
    got = RandomWalk(stay=0.4, connectivity=4).matrix(Grid.lattice(2, 2)).toarray()
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)


def test_random_walk_matrix_on_a_2x2_grid_8_neighbours():
    # With 8-neighbours every cell of a 2x2 grid touches the three others: (1 - 0.25) / 3 = 0.25.
    expected = np.full((5, 5), 0.25)
    expected[4, :] = expected[:, 4] = 0.0
    expected[4, 4] = 1.0
    got = RandomWalk(stay=0.25, connectivity=8).matrix(Grid.lattice(2, 2)).toarray()
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)


def test_random_walk_on_a_single_cell_stays_put():
    # No neighbours: the target must stay with probability 1 whatever ``stay`` says.
    got = RandomWalk(stay=0.3).matrix(Grid.lattice(1, 1)).toarray()
    np.testing.assert_array_equal(got, np.eye(2))


def test_random_walk_on_an_explicit_cell_list():
    # Cells (0,0), (0,1), (1,1): 0-1 and 1-2 are 4-neighbours, 0-2 only diagonal.
    grid = Grid.from_cells([(0, 0), (0, 1), (1, 1)])
    four = RandomWalk(stay=0.5, connectivity=4).matrix(grid).toarray()
    np.testing.assert_allclose(four[:3, :3], [[0.5, 0.25, 0.0], [0.5, 0.5, 0.5], [0.0, 0.25, 0.5]],
                               atol=1e-15)


# ---- the builders at scale ------------------------------------------------------------------


def test_search_model_on_a_large_grid_needs_no_n_squared_memory():
    # 300 x 300 = 90 000 cells. A one-hot start vector built as np.eye(n)[start] would need
    # n^2 floats (60 GiB); the declaration must stay O(n).
    model = search_model(300, 300, fpr=0.2, fnr=0.15)
    n = 90_000
    assert model.variable("TargetLoc").cardinality == n + 1
    assert model.variable("Action").cardinality == 2 * n + 1
    start = model.initial_cpd("AgentLoc").values
    assert start.shape == (n,) and start[0] == 1.0 and start.sum() == 1.0
    # One reading of 1 at cell 0, p_present 0.5 spread uniformly (0.5 / n per cell):
    #   unnormalised cell 0: 0.5/n * 0.85; other cells (n - 1) * 0.5/n * 0.2; absent 0.5 * 0.2.
    filt = StaticTargetFilter(model)
    filt.update(0, 1)
    total = 0.5 / n * 0.85 + (n - 1) * 0.5 / n * 0.2 + 0.1
    assert filt.belief[0] == pytest.approx(0.5 / n * 0.85 / total, rel=1e-12)
    assert filt.log_evidence == pytest.approx(math.log(total), rel=1e-12)
