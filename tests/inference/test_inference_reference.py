"""The test references themselves: brute force against hand-worked answers, and against pgmpy.

Everything the agreement tests lean on is checked here first, so that a disagreement there
points at the code under test and not at its reference.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import (
    BruteForce,
    brute_force_filter,
    brute_force_predict,
    brute_force_smooth,
    pgmpy_filter,
    random_model,
    random_sequence,
)

from rocsafe_dbn.models import (
    BinarySensor,
    Grid,
    Role,
    StaticCPD,
    TabularCPD,
    TwoTBN,
    Variable,
    joint_targets_model,
    previous,
    search_model,
)


def hmm(transition: np.ndarray, emission: np.ndarray, prior: np.ndarray, static: bool = False) -> TwoTBN:
    """A one-variable HMM ``H -> E`` with a (dummy, 2-state) control that nothing reads."""
    k = len(prior)
    variables = (
        Variable("H", tuple(f"h{i}" for i in range(k))),
        Variable("U", ("u0", "u1"), Role.CONTROL),
        Variable("E", tuple(f"e{i}" for i in range(emission.shape[0])), Role.EVIDENCE),
    )
    hidden_cpd = StaticCPD("H", (previous("H"),)) if static else TabularCPD("H", (previous("H"),), transition)
    return TwoTBN(
        variables,
        (TabularCPD("H", (), prior),),
        (hidden_cpd, TabularCPD("E", ("H",), emission)),
    )


STATIC_HMM = hmm(None, np.array([[0.8, 0.1], [0.2, 0.9]]), np.array([0.6, 0.4]), static=True)
FLIP_HMM = hmm(np.array([[0.9, 0.1], [0.1, 0.9]]), np.array([[0.8, 0.4], [0.2, 0.6]]), np.array([0.5, 0.5]))


def test_static_hmm_known_answer():
    # P(E=1 | H) = (0.2, 0.9), prior (0.6, 0.4).
    # e1 = 1: joint (0.6*0.2, 0.4*0.9) = (0.12, 0.36), P(e1) = 0.48, P(H=1 | e1) = 0.75.
    # e2 = 0: P(E=0 | H) = (0.8, 0.1): joint (0.096, 0.036), P(e1, e2) = 0.132, P(H=1 | e) = 3/11.
    ref = brute_force_filter(STATIC_HMM, [{"U": 0}, {"U": 1}], [{"E": 1}, {"E": "e0"}])
    np.testing.assert_allclose(ref.joints[0], [0.6, 0.4], atol=1e-15)
    np.testing.assert_allclose(ref.joints[1], [0.25, 0.75], atol=1e-15)
    np.testing.assert_allclose(ref.joints[2], [8 / 11, 3 / 11], atol=1e-15)
    np.testing.assert_allclose(ref.log_evidence, [0.0, math.log(0.48), math.log(0.132)], atol=1e-14)


def test_unobserved_evidence_changes_nothing():
    # A missing reading is summed out: P(H_2 | e1) = P(H_1 | e1) for a static H.
    ref = brute_force_filter(STATIC_HMM, [{"U": 0}, {"U": 0}], [{"E": 1}, {}])
    np.testing.assert_allclose(ref.joints[2], [0.25, 0.75], atol=1e-15)
    assert ref.log_evidence[2] == pytest.approx(math.log(0.48), abs=1e-14)


def test_flip_hmm_smoothing_known_answer():
    # T = [[0.9, 0.1], [0.1, 0.9]], P(E=1 | H) = (0.2, 0.6), prior (0.5, 0.5), e1 = e2 = 1.
    # alpha1 = (0.5*0.2, 0.5*0.6) = (0.1, 0.3) (the prior stays uniform through T).
    # beta1 = (0.9*0.2 + 0.1*0.6, 0.1*0.2 + 0.9*0.6) = (0.24, 0.56).
    # gamma1 ∝ (0.024, 0.168): P(e1, e2) = 0.192, P(H1=1 | e) = 0.875.
    # beta0 = (0.9*0.2*0.24 + 0.1*0.6*0.56, 0.1*0.2*0.24 + 0.9*0.6*0.56) = (0.0768, 0.3072),
    # gamma0 ∝ (0.0384, 0.1536): P(H0=1 | e) = 0.8.
    # alpha2 = ((0.1*0.9 + 0.3*0.1)*0.2, (0.1*0.1 + 0.3*0.9)*0.6) = (0.024, 0.168): filtered 0.875.
    controls, evidence = [{"U": 0}] * 2, [{"E": 1}] * 2
    smoothed = brute_force_smooth(FLIP_HMM, controls, evidence)
    np.testing.assert_allclose([s[1] for s in smoothed], [0.8, 0.875, 0.875], atol=1e-14)
    ref = brute_force_filter(FLIP_HMM, controls, evidence)
    np.testing.assert_allclose(ref.joints[1], [0.25, 0.75], atol=1e-14)
    assert ref.log_evidence[2] == pytest.approx(math.log(0.192), abs=1e-14)


def test_prediction_known_answer():
    # A 3-state lazy cycle: stay 1/2, else j -> j+1 (mod 3), from a point mass on state 0.
    # One step: (1/2, 1/2, 0); two: stay (1/4, 1/4, 0) + move (0, 1/4, 1/4) = (1/4, 1/2, 1/4).
    cycle = 0.5 * np.eye(3) + 0.5 * np.roll(np.eye(3), 1, axis=0)
    model = hmm(cycle, np.full((2, 3), 0.5), np.array([1.0, 0.0, 0.0]))
    predicted = brute_force_predict(model, [], [], [{"U": 0}, {"U": 1}])
    np.testing.assert_allclose(predicted, [0.25, 0.5, 0.25], atol=1e-15)


def test_search_model_known_answer():
    # 1 x 2 grid, fpr 0.2, fnr 0.15, p_present 0.5 uniform: prior (0.25, 0.25, 0.5) over
    # (cell 0, cell 1, absent). Move to cell 0, read 1: likelihood (0.85, 0.2, 0.2),
    # joint (0.2125, 0.05, 0.1), P(e) = 0.3625.
    model = search_model(1, 2, fpr=0.2, fnr=0.15)
    ref = brute_force_filter(model, [{"Action": "move_cell_0_0"}], [{"SensorReading": "1"}])
    target = ref.marginal(1, "TargetLoc")
    np.testing.assert_allclose(target, np.array([0.2125, 0.05, 0.1]) / 0.3625, atol=1e-15)
    assert ref.log_evidence[1] == pytest.approx(math.log(0.3625), abs=1e-14)
    np.testing.assert_allclose(ref.marginal(1, "AgentLoc"), [1.0, 0.0])


def test_initial_values_set_roots_of_slice_zero():
    # Setting H_0 = h1 in the static HMM: after e1 = 1 the state is still h1, P(e1 | h1) = 0.9.
    ref = brute_force_filter(STATIC_HMM, [{"U": 0}], [{"E": 1}], initial_values={"H": "h1"})
    np.testing.assert_allclose(ref.joints[1], [0.0, 1.0])
    assert ref.log_evidence[1] == pytest.approx(math.log(0.9), abs=1e-15)
    # A state of zero prior mass can be set too (a point-mass start moved elsewhere).
    model = search_model(1, 2, fpr=0.2, fnr=0.15, start=0)
    ref = brute_force_filter(model, [], [], initial_values={"AgentLoc": 1})
    np.testing.assert_allclose(ref.marginal(0, "AgentLoc"), [0.0, 1.0])
    with pytest.raises(ValueError, match="roots"):
        BruteForce(joint_targets_model(Grid.lattice(1, 2), 2, BinarySensor(0.2, 0.1)), {"Target_2": 0})


def test_brute_force_refuses_large_joints():
    brute = BruteForce(search_model(2, 2, 0.2, 0.1), max_entries=10_000)
    with pytest.raises(ValueError, match="entries"):
        for _ in range(3):
            brute.step({"Action": 0}, {"SensorReading": 1})


@pytest.mark.parametrize("flags", [{}, {"deterministic": True}, {"structured": True}])
def test_random_models_are_valid_and_non_binary(flags):
    cards = set()
    for seed in range(20):
        model = random_model(np.random.default_rng(seed), **flags)
        cards |= {v.cardinality for v in model.variables}
        assert len(model.names(Role.CONTROL)) == 1
        assert 1 <= len(model.names(Role.EVIDENCE)) <= 2
    assert {3, 4} <= cards


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), deterministic=st.booleans(), structured=st.booleans())
def test_filtered_joints_are_distributions_and_smoothing_ends_at_filtering(seed, deterministic, structured):
    rng = np.random.default_rng(seed)
    model = random_model(rng, deterministic=deterministic, structured=structured, max_states=32)
    controls, evidence = random_sequence(rng, model, 3, p_unobserved=0.3)
    ref = brute_force_filter(model, controls, evidence)
    for joint in ref.joints:
        assert (joint >= 0).all() and joint.sum() == pytest.approx(1.0, abs=1e-12)
    assert all(b <= a + 1e-12 for a, b in zip(ref.log_evidence, ref.log_evidence[1:]))
    smoothed = brute_force_smooth(model, controls, evidence)
    np.testing.assert_allclose(smoothed[-1], ref.joints[-1], atol=1e-13)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), deterministic=st.booleans(), structured=st.booleans())
def test_brute_force_agrees_with_pgmpy(seed, deterministic, structured):
    rng = np.random.default_rng(seed)
    model = random_model(rng, deterministic=deterministic, structured=structured, max_states=32)
    controls, evidence = random_sequence(rng, model, 3, p_unobserved=0.2)
    brute = brute_force_filter(model, controls, evidence)
    pgm = pgmpy_filter(model, controls, evidence)
    for a, b in zip(brute.joints, pgm.joints):
        np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(brute.log_evidence, pgm.log_evidence, atol=1e-12)


def test_brute_force_agrees_with_pgmpy_on_the_search_model():
    # Start at cell 0 (the builder's default), then set the agent to start at cell 2 instead.
    model = search_model(2, 2, fpr=0.2, fnr=0.15, p_present=0.7)
    # Two steps: the brute-force joint has (5 * 4 * 6) ** 3 entries.
    controls = [{"Action": "move_cell_0_1"}, {"Action": "move_cell_1_1"}]
    evidence = [{"SensorReading": "1"}, {"SensorReading": "0"}]
    brute = brute_force_filter(model, controls, evidence, initial_values={"AgentLoc": 2})
    pgm = pgmpy_filter(model, controls, evidence, initial_values={"AgentLoc": 2})
    for a, b in zip(brute.joints, pgm.joints):
        np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(brute.log_evidence, pgm.log_evidence, atol=1e-12)
