"""Every filter kind x every declared variant, through the protocols only, with the SPRT on top.

The reference is the brute-force enumeration of tests/reference.py (the unrolled network from
the CPDs' tables): from its joint at each slice come ``log P(e, present)``, ``log P(e, absent)``,
the belief over the (first) target and the SPRT's decision (posterior odds against Wald's
thresholds written out: ``A = 0.85 / 0.1``, ``B = 0.15 / 0.9``). Exact filters must match to
1e-9. Particle filters run 20,000 particles with a fixed seed: the belief and the presence
probability within 0.02 (about 5 standard errors of a proportion from 20,000 equally weighted
particles; weights make the effective number smaller, but these runs keep it above 5,000), the
log joints within 0.05, and the decision wherever the reference's log-odds is at least 0.3 from
a threshold. A filter that cannot take a variant must say so with a ValueError.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import brute_force_filter

from rocsafe_dbn.inference import (
    BatchExactFilter,
    BatchFilter,
    BatchParticleFilter,
    BatchStaticTargetFilter,
    ExactFilter,
    Filter,
    ParticleFilter,
    StaticTargetFilter,
)
from rocsafe_dbn.models import (
    BinarySensor,
    Drain,
    Grid,
    RandomWalk,
    Role,
    battery_charge_model,
    battery_search_model,
    joint_targets_model,
    noisy_position_model,
    search_model,
)
from rocsafe_dbn.sprt import SPRT, Decision

EXACT_TOL = 1e-9
PARTICLES = 20_000
MC_BELIEF, MC_LOG, MC_MARGIN = 0.02, 0.05, 0.3
LOG_A, LOG_B = math.log(0.85 / 0.1), math.log(0.15 / 0.9)
TEST = SPRT(0.1, 0.15)


def variants():
    """``{name: (model, three sequences of (cell sent to, reading[, gps cell]))}``.

    A sharp sensor (fpr 0.1, fnr 0.05) reaches every decision within two readings (the
    enumeration's size limits the sequences to two): two 1s at one cell accept presence, two 0s
    at two cells absence, a 1 and a 0 continue.
    """
    sensor = BinarySensor(0.1, 0.05)
    runs = [[(1, 1), (1, 1)], [(0, 0), (1, 0)], [(1, 1), (0, 0)]]
    return {
        "static": (search_model(1, 3, 0.1, 0.05, p_present=0.25), runs),
        "moving": (search_model(1, 3, 0.1, 0.05, p_present=0.25, motion=RandomWalk(0.6)), runs),
        "noisy position": (noisy_position_model(Grid.lattice(1, 2), sensor, slip=0.3,
                                                gps_accuracy=0.75, p_present=0.25),
                           [[(1, 1, 1), (1, 1, 1)], [(0, 0, 0), (1, 0, 1)], [(0, 1, 1), (1, 0, 0)]]),
        "battery": (battery_search_model(Grid.lattice(1, 2), [BinarySensor(0.25, 0.6), sensor],
                                         drain=0.3, p_present=0.25), runs),
        "two targets": (joint_targets_model(Grid.lattice(1, 2), 2, sensor, p_present=0.25), runs),
        # Flights of 2 s, 1 s hovers, 6 s of charge in 4 levels: a return from cell 1 to the
        # depot at the second step needs a recharge from the lower charge levels. The third
        # entry is the battery gauge's level.
        "battery charge": (battery_charge_model(Grid.lattice(1, 2), sensor, flight_time_s=6.0,
                                                levels=4, spacing_m=2.0, speed_m_s=1.0,
                                                sample_time_s=1.0, drain=Drain(1.0, 0.5),
                                                gauge_sd_s=1.0, p_present=0.25),
                           [[(1, 1, 2), (1, 1, 1)], [(0, 0, 3), (1, 0, 2)], [(1, 1, 2), (0, 0, 1)]]),
    }


VARIANTS = variants()


def inputs(model, moves):
    layout = model.layout
    # The third entry of a move is the variant's other evidence (a GPS cell, a gauge level).
    other = [e for e in model.names(Role.EVIDENCE) if e not in layout.readings]
    controls = [{layout.actions[0]: m[0]} for m in moves]
    evidence = [{layout.readings[0]: m[1], **({other[0]: m[2]} if len(m) > 2 else {})}
                for m in moves]
    return controls, evidence


def reference(model, moves):
    """Per slice ``t = 1..T``: ``(log P(e, present), log P(e, absent), belief, decision, margin)``."""
    controls, evidence = inputs(model, moves)
    ref = brute_force_filter(model, controls, evidence)
    hidden = model.names(Role.HIDDEN)
    targets = model.hypothesis.variables
    absent = model.hypothesis.absent
    out = []
    for t in range(1, len(moves) + 1):
        joint = ref.joints[t]
        index = [slice(None)] * joint.ndim
        for name in targets:
            index[hidden.index(name)] = absent
        p_absent = float(joint[tuple(index)].sum() / joint.sum())
        log_odds = math.log(1 - p_absent) - math.log(p_absent)
        decision = (Decision.PRESENT if log_odds >= LOG_A else
                    Decision.ABSENT if log_odds <= LOG_B else Decision.CONTINUE)
        margin = min(abs(log_odds - LOG_A), abs(log_odds - LOG_B))
        out.append((ref.log_evidence[t] + math.log(1 - p_absent), ref.log_evidence[t] + math.log(p_absent),
                    ref.marginal(t, targets[0]), decision, margin))
    return out


SINGLE = {
    "exact": lambda model: ExactFilter(model),
    "grid fast path": lambda model: StaticTargetFilter(model),
    "particle": lambda model: ParticleFilter(model, PARTICLES, np.random.default_rng(7)),
}
BATCH = {
    "batched exact": lambda model, runs: BatchExactFilter(model, runs),
    "batched grid fast path": lambda model, runs: BatchStaticTargetFilter.from_model(model, runs),
    "batched particle": lambda model, runs: BatchParticleFilter(model, runs, PARTICLES,
                                                                np.random.default_rng(7)),
}
# What each filter refuses (with a ValueError): the fast path takes a static single target with
# known positions only; the batched exact filter one target variable.
REFUSED = {
    "grid fast path": {"moving", "noisy position", "battery", "two targets", "battery charge"},
    "batched grid fast path": {"moving", "noisy position", "battery", "two targets",
                               "battery charge"},
    "batched exact": {"two targets"},
}


def check(got_joints, belief, p_present, decision, expected, exact):
    present, absent, ref_belief, ref_decision, margin = expected
    if exact:
        assert got_joints[0] == pytest.approx(present, abs=EXACT_TOL)
        assert got_joints[1] == pytest.approx(absent, abs=EXACT_TOL)
        np.testing.assert_allclose(belief, ref_belief, rtol=0, atol=EXACT_TOL)
        assert p_present == pytest.approx(1 - math.exp(absent - np.logaddexp(present, absent)),
                                          abs=EXACT_TOL)
        assert decision == ref_decision
    else:
        assert got_joints[0] == pytest.approx(present, abs=MC_LOG)
        assert got_joints[1] == pytest.approx(absent, abs=MC_LOG)
        np.testing.assert_allclose(belief, ref_belief, rtol=0, atol=MC_BELIEF)
        assert p_present == pytest.approx(1 - math.exp(absent - np.logaddexp(present, absent)),
                                          abs=MC_BELIEF)
        if margin >= MC_MARGIN:
            assert decision == ref_decision


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("kind", list(SINGLE))
def test_single_run_filters_against_brute_force(kind, variant):
    model, sequences = VARIANTS[variant]
    if variant in REFUSED.get(kind, ()):
        with pytest.raises(ValueError):
            SINGLE[kind](model)
        return
    for moves in sequences:
        filt = SINGLE[kind](model)
        assert isinstance(filt, Filter)
        controls, evidence = inputs(model, moves)
        for u, e, expected in zip(controls, evidence, reference(model, moves), strict=True):
            filt.step(u, e)
            decision = TEST.decide_filter(filt)
            check(filt.log_joints(), filt.belief, filt.p_present, decision, expected,
                  exact=kind != "particle" or variant == "static")


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("kind", list(BATCH))
def test_batched_filters_against_brute_force(kind, variant):
    model, sequences = VARIANTS[variant]
    runs = len(sequences)
    if variant in REFUSED.get(kind, ()):
        with pytest.raises(ValueError):
            BATCH[kind](model, runs)
        return
    filt = BATCH[kind](model, runs)
    assert isinstance(filt, BatchFilter)
    per_run = [list(zip(*inputs(model, moves), reference(model, moves), strict=True))
               for moves in sequences]
    rows = np.arange(runs)
    for t in range(len(sequences[0])):
        steps = [per_run[r][t] for r in rows]
        controls = {name: np.array([s[0][name] for s in steps]) for name in steps[0][0]}
        evidence = {name: np.array([s[1][name] for s in steps]) for name in steps[0][1]}
        filt.step(rows, controls, evidence)
        decisions = TEST.decide_filter(filt)
        present, absent = filt.log_joints()
        belief, p_present = filt.belief(), filt.p_present()
        for r in rows:
            check((present[r], absent[r]), belief[r], p_present[r], Decision(int(decisions[r])),
                  steps[r][2], exact=kind != "batched particle" or variant == "static")


def test_the_sequences_reach_every_decision():
    # So that the SPRT on top is not vacuous: each variant's reference accepts presence or
    # absence somewhere, and all three outcomes occur over the matrix.
    seen = set()
    for model, sequences in VARIANTS.values():
        decisions = {step[3] for moves in sequences for step in reference(model, moves)}
        assert decisions - {Decision.CONTINUE}
        seen |= decisions
    assert seen == set(Decision)
