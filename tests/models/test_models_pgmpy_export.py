"""Export to pgmpy: a 2-slice DynamicBayesianNetwork and the unrolled DiscreteBayesianNetwork.

pgmpy is imported (lazily, by the export) only by these tests and the inference references.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import random_model

from rocsafe_dbn.models import (
    BinarySensor,
    Grid,
    RandomWalk,
    Role,
    StaticCPD,
    TabularCPD,
    TwoTBN,
    Variable,
    grid_search_model,
    joint_targets_model,
    occupancy_model,
    previous,
    search_model,
)
from rocsafe_dbn.models.pgmpy_export import to_pgmpy_dbn, unroll_to_bayesian_network
from rocsafe_dbn.models.variables import split_reference

MODELS = {
    "search 2x2": lambda: search_model(2, 2, fpr=0.2, fnr=0.15),
    "search 2x3": lambda: search_model(2, 3, fpr=0.1, fnr=0.3, p_present=0.7),
    "moving target": lambda: search_model(2, 2, fpr=0.2, fnr=0.15, motion=RandomWalk(0.6, 8)),
    "two agents": lambda: grid_search_model(Grid.lattice(2, 2), [BinarySensor(0.2, 0.15), BinarySensor(0.05, 0.4)],
                                            starts=[0, 3]),
    "joint 2 targets": lambda: joint_targets_model(Grid.lattice(2, 2), 2, BinarySensor(0.2, 0.15)),
    "occupancy": lambda: occupancy_model(Grid.lattice(2, 2), BinarySensor(0.2, 0.15), [0.1, 0.2, 0.3, 0.4]),
}


def values_over(cpd, variables) -> np.ndarray:
    """A pgmpy CPD's values as an array with axes in the order ``variables`` (child first)."""
    values = np.asarray(cpd.values)  # axes follow cpd.variables (child, then evidence)
    return np.transpose(values, [list(cpd.variables).index(v) for v in variables])


def check_complete_dbn(model: TwoTBN, dbn) -> None:
    assert dbn.check_model()
    nodes = {tuple(node) for node in dbn.nodes()}
    assert nodes == {(v.name, t) for v in model.variables for t in (0, 1)}
    assert {tuple(c.variable) for c in dbn.cpds} == nodes  # one CPD for every node of both slices
    assert len(dbn.cpds) == len(nodes)


def check_values_equal_ours(model: TwoTBN, dbn) -> None:
    """Every exported table equals our ``table()``, constant along any parent pgmpy added."""
    cards = model.cardinalities
    for cpd in dbn.cpds:
        name, t = cpd.variable
        variable = model.variable(name)
        if variable.role is Role.CONTROL:
            np.testing.assert_allclose(np.asarray(cpd.values), 1.0 / cards[name])
            assert len(cpd.variables) == 1
            continue
        ours = model.initial_cpd(name) if (t == 0 and variable.role is Role.HIDDEN) else model.transition_cpd(name)
        refs = {r: cards[split_reference(r)[0]] for r in ours.parents}
        table = ours.table({name: cards[name], **refs})
        if t == 0 and variable.role is Role.EVIDENCE:
            # Slice-0 evidence: previous-slice parents averaged out (the search models have none).
            lagged = tuple(1 + i for i, r in enumerate(ours.parents) if split_reference(r)[1])
            table = table.mean(axis=lagged) if lagged else table
            own = [(r, 0) for r in ours.parents if not split_reference(r)[1]]
        else:
            own = [(split_reference(r)[0], t - split_reference(r)[1]) for r in ours.parents]
        extra = [tuple(v) for v in cpd.variables[1:] if tuple(v) not in own]
        exported = values_over(cpd, [cpd.variable, *own, *[v for v in cpd.variables[1:] if tuple(v) in extra]])
        expected = table.reshape(table.shape + (1,) * len(extra))
        np.testing.assert_allclose(exported, np.broadcast_to(expected, exported.shape), atol=1e-15)


@pytest.fixture(scope="module", params=list(MODELS))
def exported(request):
    model = MODELS[request.param]()
    return model, to_pgmpy_dbn(model)


def test_check_model_passes_and_every_node_has_a_cpd(exported):
    check_complete_dbn(*exported)


def test_exported_values_equal_ours(exported):
    check_values_equal_ours(*exported)


def test_state_names_round_trip(exported):
    model, dbn = exported
    for cpd in dbn.cpds:
        for node in cpd.variables:
            assert cpd.state_names[node] == list(model.variable(node[0]).states)
    states = dbn.states
    for variable in model.variables:
        for t in (0, 1):
            assert states[(variable.name, t)] == list(variable.states)


def test_to_pgmpy_is_the_export():
    model = MODELS["search 2x2"]()
    dbn = model.to_pgmpy()
    check_complete_dbn(model, dbn)


def test_search_sensor_values_by_hand():
    # P(SensorReading = 1 | AgentLoc = a, TargetLoc = x) = 1 - fnr = 0.85 if x == a else fpr = 0.2;
    # the absent state (index 4) never matches.
    model = MODELS["search 2x2"]()
    cpd = to_pgmpy_dbn(model).get_cpds(node=("SensorReading", 1))
    on = values_over(cpd, [("SensorReading", 1), ("AgentLoc", 1), ("TargetLoc", 1)])[1]
    expected = np.full((4, 5), 0.2)
    expected[np.arange(4), np.arange(4)] = 0.85
    np.testing.assert_allclose(on, expected, atol=1e-15)
    # The C-order layout of pgmpy: column index = a * 5 + x when the evidence is (AgentLoc, TargetLoc).
    assert [tuple(v) for v in cpd.variables[1:]] == [("AgentLoc", 1), ("TargetLoc", 1)]
    flat = np.asarray(cpd.get_values())
    assert flat[1, 2 * 5 + 2] == pytest.approx(0.85) and flat[1, 2 * 5 + 3] == pytest.approx(0.2)


def test_intra_slice_edges_of_b0_and_transition_are_merged():
    # In B0 Target_2 depends on Target_1; in B-> it copies Target_2[t-1]. pgmpy mirrors intra
    # edges, so slice 1 gets Target_1 -> Target_2 too, with a table constant along Target_1.
    model = MODELS["joint 2 targets"]()
    dbn = to_pgmpy_dbn(model)
    cpd = dbn.get_cpds(node=("Target_2", 1))
    assert {tuple(v) for v in cpd.variables[1:]} == {("Target_2", 0), ("Target_1", 1)}
    table = values_over(cpd, [("Target_2", 1), ("Target_2", 0), ("Target_1", 1)])
    for j in range(5):
        np.testing.assert_array_equal(table[:, :, j], np.eye(5))
    # Slice 0 keeps B0: target 2 avoids target 1's cell (p_present 0.5 over the 3 free cells).
    first = values_over(dbn.get_cpds(node=("Target_2", 0)), [("Target_2", 0), ("Target_1", 0)])
    np.testing.assert_allclose(first[:, 0], [0, 1 / 6, 1 / 6, 1 / 6, 0.5])
    np.testing.assert_allclose(first[:, 4], [1 / 8, 1 / 8, 1 / 8, 1 / 8, 0.5])


def test_non_binary_reshape_order():
    # A CPD with parents of cardinalities 3 and 4 (and a child of 2): a transposed reshape
    # would pass check_model but put entries in the wrong columns; check one by state names.
    table = np.random.default_rng(3).dirichlet(np.ones(2), size=(3, 4)).transpose(2, 0, 1)
    variables = (Variable("A", ("a0", "a1", "a2")), Variable("B", ("b0", "b1", "b2", "b3")),
                 Variable("U", ("u0", "u1"), Role.CONTROL), Variable("E", ("e0", "e1"), Role.EVIDENCE))
    model = TwoTBN(
        variables,
        (TabularCPD("A", (), [0.2, 0.3, 0.5]), TabularCPD("B", (), [0.1, 0.2, 0.3, 0.4])),
        (StaticCPD("A", (previous("A"),)), StaticCPD("B", (previous("B"),)), TabularCPD("E", ("A", "B"), table)),
    )
    network = unroll_to_bayesian_network(model, 1)
    assert network.check_model()
    factor = network.get_cpds("E_1").to_factor()
    for a in range(3):
        for b in range(4):
            assert factor.get_value(E_1="e1", A_1=f"a{a}", B_1=f"b{b}") == table[1, a, b]


def test_unrolled_network_nodes_and_initial_values():
    model = MODELS["search 2x2"]()
    network = unroll_to_bayesian_network(model, 2, initial_values={"AgentLoc": "cell_1_1"})
    assert network.check_model()
    names = {"TargetLoc", "AgentLoc", "SearchStatus"}
    expected = {f"{n}_0" for n in names} | {f"{v.name}_{t}" for v in model.variables for t in (1, 2)}
    assert set(network.nodes()) == expected
    np.testing.assert_array_equal(network.get_cpds("AgentLoc_0").values, [0, 0, 0, 1])
    with pytest.raises(ValueError, match="roots of B0"):
        unroll_to_bayesian_network(MODELS["joint 2 targets"](), 1, initial_values={"Target_2": 0})


def test_too_large_models_are_refused_with_the_cpd_named():
    with pytest.raises(ValueError, match=r"'AgentLoc'.*1,458,810,000 entries"):
        search_model(30, 30, fpr=0.2, fnr=0.15).to_pgmpy()
    with pytest.raises(ValueError, match="max_entries"):
        unroll_to_bayesian_network(search_model(6, 6, fpr=0.2, fnr=0.15), 1, max_entries=10_000)


def test_cyclic_union_of_intra_slice_edges_is_refused():
    # B0 has X -> Y, B-> has Y -> X: each slice is acyclic, pgmpy's one intra graph is not.
    variables = (Variable("X", ("x0", "x1")), Variable("Y", ("y0", "y1")),
                 Variable("E", ("e0", "e1"), Role.EVIDENCE))
    half = np.full((2, 2), 0.5)
    model = TwoTBN(
        variables,
        (TabularCPD("X", (), [0.5, 0.5]), TabularCPD("Y", ("X",), half)),
        (TabularCPD("X", ("Y", previous("X")), np.full((2, 2, 2), 0.5)),
         TabularCPD("Y", (previous("Y"),), half), TabularCPD("E", ("X",), half)),
    )
    with pytest.raises(ValueError, match="cycle"):
        to_pgmpy_dbn(model)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), deterministic=st.booleans(), structured=st.booleans())
def test_random_models_export(seed, deterministic, structured):
    model = random_model(np.random.default_rng(seed), deterministic=deterministic, structured=structured)
    dbn = to_pgmpy_dbn(model)
    check_complete_dbn(model, dbn)
    check_values_equal_ours(model, dbn)
    assert unroll_to_bayesian_network(model, 2).check_model()
