"""The most probable explanation against brute-force enumeration.

The reference multiplies every CPD of the unrolled network into one array over all hidden
variables of all slices (tests/reference.py, which uses no inference code); its arg-max is the
most probable trajectory and its maximum the joint probability with the evidence.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import BruteForce, random_model, random_sequence

from rocsafe_dbn.inference.mpe import MAX_MPE_STATES, most_probable_explanation
from rocsafe_dbn.models import RandomWalk, Role, search_model


def brute_force_mpe(model, controls, evidence, initial=None):
    brute = BruteForce(model, initial)
    for u, e in zip(controls, evidence, strict=True):
        brute.step(u, e)
    index = np.unravel_index(int(np.argmax(brute.joint)), brute.joint.shape)
    hidden = model.names(Role.HIDDEN)
    states = np.zeros((brute.slices + 1, len(hidden)), dtype=np.int64)
    for (name, t), value in zip(brute.axes, index, strict=True):
        states[t, hidden.index(name)] = value
    return states, float(np.log(brute.joint.max()))


@pytest.mark.parametrize("seed", range(12))
def test_mpe_equals_brute_force_on_random_models(seed):
    rng = np.random.default_rng(seed)
    model = random_model(rng, deterministic=seed % 3 == 1, structured=seed % 3 == 2, max_states=16)
    steps = 3
    controls, evidence = random_sequence(rng, model, steps, p_unobserved=0.2)
    states, log_p = brute_force_mpe(model, controls, evidence)
    best = most_probable_explanation(model, controls, evidence)
    assert best.log_probability == pytest.approx(log_p, abs=1e-10)
    assert (best.states == states).all()


def test_mpe_on_a_moving_target_with_a_known_start():
    # 1 x 2 keeps the unrolled joint of 4 slices enumerable (24 hidden states per slice).
    model = search_model(1, 2, fpr=0.2, fnr=0.15, p_present=0.7, motion=RandomWalk(0.6))
    controls = [{"Action": c} for c in (0, 1, 1)]
    evidence = [{"SensorReading": r} for r in (0, 1, 1)]
    states, log_p = brute_force_mpe(model, controls, evidence, initial={"AgentLoc": 1})
    best = most_probable_explanation(model, controls, evidence, initial={"AgentLoc": 1})
    assert best.log_probability == pytest.approx(log_p, abs=1e-10)
    assert (best.states == states).all()
    assert best.of("AgentLoc").tolist() == [1, 0, 1, 1]  # known: where the actions sent it


def test_hand_worked_static_case():
    # 1 x 2 grid, p_present 0.5: P(cell) = 0.25 each, P(absent) = 0.5. Readings 1 then 0 at
    # cell 0 with fpr = fnr = 0.1: cell 0 gives 0.25 * 0.9 * 0.1, cell 1 gives 0.25 * 0.1 * 0.9,
    # absent 0.5 * 0.1 * 0.9 = 0.045, the largest.
    model = search_model(1, 2, fpr=0.1, fnr=0.1, p_present=0.5)
    best = most_probable_explanation(model, [{"Action": 0}] * 2,
                                     [{"SensorReading": 1}, {"SensorReading": 0}])
    assert best.of("TargetLoc").tolist() == [2, 2, 2]
    assert best.log_probability == pytest.approx(np.log(0.045), abs=1e-12)


def test_errors():
    model = search_model(1, 2, fpr=0.1, fnr=0.1)
    with pytest.raises(ValueError, match="2 control settings but 1 evidence"):
        most_probable_explanation(model, [{"Action": 0}] * 2, [{}])
    big = search_model(10, 10, fpr=0.1, fnr=0.1, motion=RandomWalk(0.5))
    assert big.variable("TargetLoc").cardinality < MAX_MPE_STATES  # 101 states: allowed
    with pytest.raises(ValueError, match="not a hidden variable"):
        most_probable_explanation(model, [], []).of("Action")
