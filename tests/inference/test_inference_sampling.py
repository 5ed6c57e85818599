"""Forward sampling of declared models against the probabilities the declarations give.

Each CPD's draws are compared with its own dense table (whose entries other tests check by
hand, by brute force and against pgmpy); the batched sampler's whole slices are compared with
the exact joint of the unrolled network enumerated by tests/reference.py. Chi-square tests with
a fixed seed and a significance of 1e-4 (so a correct sampler fails with probability 1e-4 per
test, once, for the fixed seeds).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse
from reference import BruteForce, random_model
from scipy import stats

from rocsafe_dbn.inference import ForwardSampler
from rocsafe_dbn.models import (
    BinarySensor,
    BinarySensorCPD,
    DistinctCellCPD,
    Grid,
    RandomWalk,
    Role,
    SwitchedSensorCPD,
    TabularCPD,
    TransitionCPD,
    battery_search_model,
    noisy_position_model,
    previous,
    world_model,
)
from rocsafe_dbn.models.radiation import RadiationSensor, RadiationSensorCPD

SIGNIFICANCE = 1e-4


def chi_square_p(counts: np.ndarray, expected_p: np.ndarray) -> float:
    """Pearson's test, bins with an expected count under 5 merged into one."""
    counts, expected = np.asarray(counts, float).ravel(), np.asarray(expected_p, float).ravel()
    assert abs(expected.sum() - 1.0) < 1e-9
    assert counts[expected == 0].sum() == 0, "a draw of probability zero"
    expected = expected * counts.sum()
    small = expected < 5
    if small.any():
        counts = np.append(counts[~small], counts[small].sum())
        expected = np.append(expected[~small], expected[small].sum())
    keep = expected > 0
    if keep.sum() < 2:
        return 1.0
    return float(stats.chisquare(counts[keep], expected[keep]).pvalue)


def cards_of(cpd, card: int, parent_cards) -> dict[str, int]:
    return {cpd.variable: card, **dict(zip(cpd.parents, parent_cards))}


CASES = [
    # (cpd, variable's cardinality, parents' cardinalities)
    (TabularCPD("X", ("P",), [[0.1, 0.6, 0.0], [0.3, 0.4, 0.5], [0.6, 0.0, 0.5]]), 3, (3,)),
    (TabularCPD("X", (), [0.2, 0.5, 0.3]), 3, ()),
    (TransitionCPD("X", (previous("X"),), matrix=RandomWalk(0.4, 8).matrix(Grid.lattice(2, 3))), 7, (7,)),
    (DistinctCellCPD("T2", ("T1",), n_cells=4, p_present=0.7), 5, (5,)),
    (DistinctCellCPD("T3", ("T1", "T2"), n_cells=4, p_present=1.0), 5, (5, 5)),
    (BinarySensorCPD("R", ("L", "T"), fpr=0.2, fnr=0.15, match=(0, 1, 2)), 2, (3, 4)),
    (SwitchedSensorCPD("R", ("B", "L", "T"), fpr=(0.3, 0.1), fnr=(0.6, 0.2), match=(0, 1)), 2, (2, 2, 3)),
    (RadiationSensorCPD("R", ("L", "T"), sensor=RadiationSensor(1.0, 0.1, 1.0, 1.0, 1.0, 2.0, 1.5),
                        cells=Grid.lattice(1, 3).coordinates), 2, (3, 4)),
]


@pytest.mark.parametrize("cpd, card, parent_cards", CASES, ids=lambda c: getattr(c, "kind", None))
def test_each_cpd_draws_its_own_table(cpd, card, parent_cards):
    table = cpd.table(cards_of(cpd, card, parent_cards))
    rng = np.random.default_rng(3)
    draws = 4000
    for states in itertools.product(*(range(c) for c in parent_cards)):
        parents = [np.full(draws, s, dtype=np.int64) for s in states]
        values = cpd.sample(parents, draws, rng)
        assert values.shape == (draws,) and values.dtype == np.int64
        counts = np.bincount(values, minlength=card)
        assert chi_square_p(counts, table[(slice(None), *states)]) > SIGNIFICANCE, states


def test_a_distinct_cell_chain_places_every_target_in_a_distinct_cell_uniformly():
    # Three targets on four cells, all present: each of the 4 * 3 * 2 = 24 ordered placements
    # has probability 1/24.
    names = ("T1", "T2", "T3")
    cpds = [DistinctCellCPD(n, names[:j], n_cells=4, p_present=1.0) for j, n in enumerate(names)]
    rng = np.random.default_rng(5)
    state: dict[str, np.ndarray] = {}
    for cpd in cpds:
        state[cpd.variable] = cpd.sample([state[p] for p in cpd.parents], 24000, rng)
    placed = np.stack([state[n] for n in names], axis=1)
    assert (placed < 4).all() and all(len(set(row)) == 3 for row in placed[:500].tolist())
    codes = placed[:, 0] * 16 + placed[:, 1] * 4 + placed[:, 2]
    possible = [a * 16 + b * 4 + c for a, b, c in itertools.permutations(range(4), 3)]
    counts = np.array([(codes == code).sum() for code in possible])
    assert counts.sum() == 24000
    assert chi_square_p(counts, np.full(24, 1 / 24)) > SIGNIFICANCE


def slice_frequencies(model, controls: dict[str, int], runs: int, seed: int) -> tuple[np.ndarray, list]:
    """Empirical distribution of (hidden at slice 1, evidence at slice 1)."""
    sampler = ForwardSampler(model)
    rng = np.random.default_rng(seed)
    state = sampler.initial(runs, rng)
    now = sampler.step(state, {u: np.full(runs, v) for u, v in controls.items()}, rng)
    names = [*model.names(Role.HIDDEN), *model.names(Role.EVIDENCE)]
    cards = [model.cardinalities[n] for n in names]
    codes = np.ravel_multi_index([now[n] for n in names], cards)
    return np.bincount(codes, minlength=int(np.prod(cards))), names


def exact_slice(model, controls: dict[str, int]) -> np.ndarray:
    """P(hidden at slice 1, evidence at slice 1) by enumerating the unrolled network."""
    hidden, evidence = model.names(Role.HIDDEN), model.names(Role.EVIDENCE)
    cards = model.cardinalities
    out = np.zeros([cards[n] for n in (*hidden, *evidence)])
    for values in itertools.product(*(range(cards[e]) for e in evidence)):
        brute = BruteForce(model)
        brute.step(controls, dict(zip(evidence, values)))
        axes = [brute.axes.index((h, 1)) for h in hidden]
        drop = tuple(i for i in range(len(brute.axes)) if i not in axes)
        out[(Ellipsis, *values)] = brute.joint.sum(axis=drop)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_sampled_slices_follow_the_unrolled_network(seed):
    rng = np.random.default_rng(seed)
    model = random_model(rng, deterministic=seed % 2 == 0, structured=seed % 3 == 0, max_states=32)
    controls = {u: int(rng.integers(model.cardinalities[u])) for u in model.names(Role.CONTROL)}
    counts, _ = slice_frequencies(model, controls, 30000, seed)
    exact = exact_slice(model, controls)
    assert chi_square_p(counts, exact) > SIGNIFICANCE


@pytest.mark.parametrize("build", [
    lambda g: world_model(g, [BinarySensor(0.2, 0.15)], 1, motion=RandomWalk(0.6)),
    lambda g: world_model(g, [BinarySensor(0.2, 0.15)], 2),
    lambda g: noisy_position_model(g, BinarySensor(0.2, 0.15), slip=0.3, gps_accuracy=0.7),
    lambda g: battery_search_model(g, [BinarySensor(0.3, 0.5), BinarySensor(0.2, 0.15)], drain=0.4),
], ids=["moving target", "two targets", "noisy position", "battery"])
def test_the_variants_are_sampled_as_declared(build):
    model = build(Grid.lattice(1, 3))
    assert model.layout is not None
    controls = {a: 2 for a in model.layout.actions}
    counts, _ = slice_frequencies(model, controls, 40000, 11)
    assert chi_square_p(counts, exact_slice(model, controls)) > SIGNIFICANCE


def test_fixed_states_replace_draws_and_their_children_follow():
    model = noisy_position_model(Grid.lattice(2, 2), BinarySensor(0.2, 0.15))
    sampler = ForwardSampler(model)
    state = sampler.initial(5, np.random.default_rng(0), fixed={"Commanded": [0, 1, 2, 3, 3]})
    # The drone knows where it starts: AgentLoc_0 is the commanded start cell.
    assert state["AgentLoc"].tolist() == [0, 1, 2, 3, 3]
    with pytest.raises(ValueError, match="states of 'Commanded' must lie in 0..3"):
        sampler.initial(2, np.random.default_rng(0), fixed={"Commanded": 4})
    with pytest.raises(ValueError, match="control variable"):
        sampler.step(state, {}, np.random.default_rng(0))


def test_a_transition_draw_follows_each_column_of_a_sparse_matrix():
    # A hand-made 3-state chain with a zero entry in every column.
    matrix = scipy.sparse.csr_array(np.array([[0.0, 0.5, 0.2], [0.25, 0.0, 0.8], [0.75, 0.5, 0.0]]))
    cpd = TransitionCPD("X", (previous("X"),), matrix=matrix)
    rng = np.random.default_rng(1)
    for j in range(3):
        values = cpd.sample([np.full(10000, j)], 10000, rng)
        assert chi_square_p(np.bincount(values, minlength=3), matrix.toarray()[:, j]) > SIGNIFICANCE
