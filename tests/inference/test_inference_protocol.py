"""The filter protocols: the same names of the same kind on every filter, and the SPRT on all seven.

Expected decisions come from the closed form of the posterior odds on a static target
(``P(e, present) = sum_i prior_i prod_t P(r_t | target at i)``, ``P(e, absent) = (1 - p)
prod_t P(r_t | no target)``) and Wald's thresholds written out (``A = 0.85 / 0.1 = 8.5``,
``B = 0.15 / 0.9 = 1/6``), never from the filters under test.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from rocsafe_dbn.inference import (
    BatchExactFilter,
    BatchFilter,
    BatchOccupancyFilter,
    BatchParticleFilter,
    BatchStaticTargetFilter,
    ExactFilter,
    Filter,
    ParticleFilter,
    StaticTargetFilter,
)
from rocsafe_dbn.models import RandomWalk, search_model
from rocsafe_dbn.simulation.beliefs import ExactBeliefs, ParticleBeliefs, StaticTargetBeliefs
from rocsafe_dbn.sprt import SPRT, Decision

FPR, FNR, P = 0.2, 0.15, 0.5
A_UPPER, B_LOWER = 0.85 / 0.1, 0.15 / 0.9
MODEL = search_model(2, 2, fpr=FPR, fnr=FNR, p_present=P)  # 4 cells, uniform prior
N = 4


def closed_form(readings: list[tuple[int, int]]) -> tuple[float, float]:
    """``(P(e, present), P(e, absent))`` of readings ``(cell, value)`` on the 2 x 2 model."""
    present = 0.0
    for target in range(N):
        likelihood = 1.0
        for cell, value in readings:
            p_one = 1 - FNR if cell == target else FPR
            likelihood *= p_one if value else 1 - p_one
        present += P / N * likelihood
    absent = 1 - P
    for _, value in readings:
        absent *= FPR if value else 1 - FPR
    return present, absent


def wald(present: float, absent: float) -> Decision:
    odds = present / absent
    return Decision.PRESENT if odds >= A_UPPER else Decision.ABSENT if odds <= B_LOWER else Decision.CONTINUE


# Three runs: three 1s at cell 0 (odds 19.9: present), one 1 (odds 1.81: continue), and 0s at
# every cell twice (odds 0.75 * (0.15/0.8 + 3)/4 ... computed by closed_form: absent).
SEQUENCES = [[(0, 1)] * 3, [(0, 1)], [(c, 0) for c in range(N)] * 2]
EXPECTED = [wald(*closed_form(s)) for s in SEQUENCES]


def test_the_expected_decisions_cover_all_three_outcomes():
    # By hand: run 0 odds (0.125 * 0.85^3 + 0.375 * 0.2^3) / (0.5 * 0.2^3) = 19.94 >= 8.5.
    assert closed_form(SEQUENCES[0])[0] / closed_form(SEQUENCES[0])[1] == pytest.approx(19.94140625)
    assert EXPECTED == [Decision.PRESENT, Decision.CONTINUE, Decision.ABSENT]


def single_filters():
    rng = np.random.default_rng(0)
    return [ExactFilter(MODEL), StaticTargetFilter(MODEL), ParticleFilter(MODEL, 50, rng)]


def batch_filters(runs: int):
    rng = np.random.default_rng(0)
    return [BatchExactFilter(MODEL, runs), BatchStaticTargetFilter.from_model(MODEL, runs),
            BatchParticleFilter(MODEL, runs, 50, rng)]


@pytest.mark.parametrize("index", range(3), ids=["exact", "grid", "particle"])
@pytest.mark.parametrize("run", range(3))
def test_decide_filter_on_each_single_run_filter(index, run):
    filt = single_filters()[index]
    assert isinstance(filt, Filter)
    for cell, value in SEQUENCES[run]:
        filt.update(cell, value)
    decision = SPRT(0.1, 0.15).decide_filter(filt)
    assert decision is EXPECTED[run]
    present, absent = closed_form(SEQUENCES[run])
    assert filt.log_joints() == pytest.approx((math.log(present), math.log(absent)), abs=1e-9)


@pytest.mark.parametrize("index", range(3), ids=["exact", "grid", "particle"])
def test_decide_filter_on_each_batched_filter_gives_one_decision_per_run(index):
    filt = batch_filters(3)[index]
    assert isinstance(filt, BatchFilter)
    longest = max(len(s) for s in SEQUENCES)
    for t in range(longest):
        rows = np.array([r for r, s in enumerate(SEQUENCES) if t < len(s)])
        cells = np.array([SEQUENCES[r][t][0] for r in rows])
        values = np.array([SEQUENCES[r][t][1] for r in rows])
        filt.step(rows, {"Action": cells}, {"SensorReading": values})
    decisions = SPRT(0.1, 0.15).decide_filter(filt)
    np.testing.assert_array_equal(decisions, [int(d) for d in EXPECTED])
    present, absent = zip(*(closed_form(s) for s in SEQUENCES))
    np.testing.assert_allclose(filt.log_joints()[0], np.log(present), rtol=0, atol=1e-9)
    np.testing.assert_allclose(filt.log_joints()[1], np.log(absent), rtol=0, atol=1e-9)


def test_decide_filter_on_the_occupancy_map():
    # Four independent cells, prior 0.2 each. Posterior of cell i after its readings:
    # odds_i = 0.25 * prod L(r | occupied) / L(r | free); P(all free | e) = prod 1 / (1 + odds_i).
    # Run 0: three 1s at cell 0: odds_0 = 0.25 * (0.85 / 0.2)^3 = 19.19, the rest 0.25:
    #   P(all free) = 1/20.19 * 0.8^3 = 0.02536: odds of presence 38.4 >= 8.5, present.
    # Run 1: one 0 at every cell: odds_i = 0.25 * 0.15 / 0.8 = 0.046875 each:
    #   P(all free) = (1 / 1.046875)^4 = 0.8325: odds 0.2012 > 1/6, continue.
    # Run 2: two 0s at every cell: odds_i = 0.25 * (0.15 / 0.8)^2 = 0.0087890625:
    #   P(all free) = 1.0087890625^-4 = 0.9656: odds 0.0356 <= 1/6, absent.
    filt = BatchOccupancyFilter(np.full((3, N), 0.2))
    sequences = [[(0, 1)] * 3, [(c, 0) for c in range(N)], [(c, 0) for c in range(N)] * 2]
    evidence = np.zeros(3)
    for r, sequence in enumerate(sequences):
        odds = np.full(N, 0.25)
        for cell, value in sequence:
            filt.update(np.array([r]), np.array([cell]), np.array([value]), FPR, FNR)
            # P(r) = p L(r | occupied) + (1 - p) L(r | free), p the cell's current posterior.
            p = odds[cell] / (1 + odds[cell])
            occupied, free = (1 - FNR, FPR) if value else (FNR, 1 - FPR)
            evidence[r] += math.log(p * occupied + (1 - p) * free)
            odds[cell] *= occupied / free
    np.testing.assert_allclose(filt.log_evidence, evidence, rtol=1e-12)
    all_free = [1 / 20.19140625 * 0.8**3, 1.046875**-4, 1.0087890625**-4]
    np.testing.assert_allclose(filt.p_present(), 1 - np.array(all_free), rtol=1e-12)
    np.testing.assert_array_equal(SPRT(0.1, 0.15).decide_filter(filt), [1, 0, 2])
    assert filt.prior_log_odds == pytest.approx(np.full(3, math.log((1 - 0.8**4) / 0.8**4)))
    assert filt.most_probable_cells([0]).tolist() == [0]


# ---- the same names of the same kind ---------------------------------------------------------


# Two kinds matter to a caller: a value read as ``f.x`` (a property or an attribute) and a
# method called as ``f.x(...)``.


def protocol_members(protocol: type) -> dict[str, str]:
    """``{name: "value" | "method"}`` as the protocol declares them."""
    kinds = {}
    for name, value in vars(protocol).items():
        if name.startswith("_"):
            continue
        kinds[name] = "value" if isinstance(value, property) else "method"
    for name in getattr(protocol, "__annotations__", {}):
        kinds[name] = "value"
    assert kinds, protocol
    return kinds


def kind_on(obj: object, name: str) -> str:
    declared = inspect.getattr_static(type(obj), name, None)
    if isinstance(declared, property):
        return "value"
    if callable(declared):
        return "method"
    return "value" if hasattr(obj, name) else "missing"


def team_beliefs():
    models = (MODEL,)
    starts = np.zeros((2, 1), dtype=np.int64)
    prior = np.tile(np.r_[np.full(N, P / N), 1 - P], (2, 1))
    sensor = MODEL.transition_cpd("SensorReading")
    return [StaticTargetBeliefs(prior, (sensor,)), ExactBeliefs(models, 2, starts, None),
            ParticleBeliefs(models, 2, starts, None, 20, np.random.default_rng(0))]


@pytest.mark.parametrize("filt", single_filters(), ids=["exact", "grid", "particle"])
def test_single_run_filters_have_every_member_of_the_protocol_in_its_kind(filt):
    for name, kind in protocol_members(Filter).items():
        assert kind_on(filt, name) == kind, name


@pytest.mark.parametrize("filt", batch_filters(2) + team_beliefs(),
                         ids=["exact", "grid", "particle", "team grid", "team exact", "team particle"])
def test_batched_filters_have_every_member_of_the_protocol_in_its_kind(filt):
    assert isinstance(filt, BatchFilter)
    for name, kind in protocol_members(BatchFilter).items():
        assert kind_on(filt, name) == kind, name


def test_the_occupancy_map_answers_the_presence_part_in_the_same_kinds():
    filt = BatchOccupancyFilter(np.full((2, N), 0.2))
    presence = ["runs", "prior_log_odds", "log_evidence", "log_joints", "p_present",
                "most_probable_cells", "update", "exclude"]
    kinds = protocol_members(BatchFilter)
    for name in presence:
        assert kind_on(filt, name) == kinds[name], name
    assert not hasattr(filt, "belief")  # no belief over one target's cell


def test_the_old_spellings_still_work_with_a_deprecation_warning():
    grid = BatchStaticTargetFilter.from_model(MODEL, 2)
    grid.update([0], [1], [1], FPR, FNR)
    with pytest.warns(DeprecationWarning, match="log_joints"):
        present = grid.log_joint_present
    np.testing.assert_array_equal(present, grid.log_joints()[0])
    team = team_beliefs()[1]
    with pytest.warns(DeprecationWarning, match="predicted_belief"):
        np.testing.assert_array_equal(team.strategy_belief(np.arange(2)), team.predicted_belief())
    with pytest.warns(DeprecationWarning, match="most_probable_cells"):
        team.most_probable(np.arange(2))
    with pytest.warns(DeprecationWarning, match="update"):
        team.share(np.array([0]), np.array([0]), np.array([2]), np.array([1]))


# ---- issue 22 item 14: particle beliefs never exceed 1 --------------------------------------------


def test_particle_beliefs_are_normalised_to_the_last_bit():
    # A moving target on 2 x 2 with a sharp sensor: without resampling the weights collapse
    # onto particles in one state, where the sum of exp(normalised log weights) was
    # 1.0000000000000002 (seed 0..4 below): a probability above 1.
    model = search_model(2, 2, 0.05, 0.02, p_present=0.9, motion=RandomWalk(0.9))
    worst = 0.0
    for seed in range(5):
        filt = BatchParticleFilter(model, 20, 37, np.random.default_rng(seed), ess_threshold=0.0)
        for _ in range(40):
            filt.step(np.arange(20), {"Action": np.zeros(20, dtype=np.int64)},
                      {"SensorReading": np.ones(20, dtype=np.int64)})
            belief = filt.belief()
            worst = max(worst, float(belief.max()))
            np.testing.assert_allclose(belief.sum(axis=1), 1.0, rtol=0, atol=4e-16)
            assert (filt.p_present() <= 1.0).all()
    assert worst <= 1.0


def test_the_old_module_and_class_names_still_work_with_a_deprecation_warning():
    import importlib

    import rocsafe_dbn.inference as inference
    from rocsafe_dbn.inference import LoweredModel, StaticTargetFilter
    from rocsafe_dbn.simulation import beliefs

    with pytest.warns(DeprecationWarning, match="StaticTargetFilter"):
        assert inference.GridFilter is StaticTargetFilter
    with pytest.warns(DeprecationWarning, match="LoweredModel"):
        assert inference.CompiledModel is LoweredModel
    with pytest.warns(DeprecationWarning, match="lowering"):
        assert importlib.import_module("rocsafe_dbn.inference.compiled").CompiledModel is LoweredModel
    with pytest.warns(DeprecationWarning, match="static_target"):
        assert importlib.import_module("rocsafe_dbn.inference.grid").BatchGridFilter is BatchStaticTargetFilter
    with pytest.warns(DeprecationWarning, match="StaticTargetBeliefs"):
        assert beliefs.GridBeliefs is StaticTargetBeliefs
    with pytest.warns(DeprecationWarning, match="lowered"):
        assert isinstance(ExactFilter(MODEL).compiled, LoweredModel)
    with pytest.raises(AttributeError, match="Nope"):
        inference.Nope
