"""The battery-charge variant: the drain rule by hand, the level spreading against numerical
integration, sampling against the table, exact filtering against brute force and pgmpy, the
model file round trip, and a search with it against the reference loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import brute_force_filter, pgmpy_filter
from scipy import integrate, stats

from rocsafe_dbn.inference import BatchExactFilter, ExactFilter
from rocsafe_dbn.models import (
    BinarySensor,
    ChargeCPD,
    Drain,
    Grid,
    TwoTBN,
    battery_charge_model,
    charge_after,
    fits_with_return,
    flight_seconds,
)
from rocsafe_dbn.models.battery import level_weights

SENSOR = BinarySensor(0.1, 0.05)


def line_model(**keys):
    """1 x 3 cells 3 m apart at 1.5 m/s: 2 s between neighbours, 4 s from end to end; 1 s
    hovers; 12 s of charge in 5 levels (0, 3, 6, 9, 12 s)."""
    keys = {"flight_time_s": 12.0, "levels": 5, "spacing_m": 3.0, "speed_m_s": 1.5,
            "sample_time_s": 1.0, **keys}
    return battery_charge_model(Grid.lattice(1, 3), SENSOR, **keys)


def test_the_plain_rule():
    assert charge_after(600.0, 40.0, 2.0) == 558.0
    assert charge_after(600.0, 40.0, 2.0, Drain(rate=0.5)) == 579.0
    # 10 s there, 2 s hover, 8 s back: 20 s of air time at rate 1, 30 s at rate 1.5.
    assert fits_with_return(20.0, 10.0, 2.0, 8.0)
    assert not fits_with_return(19.9, 10.0, 2.0, 8.0)
    assert not fits_with_return(29.0, 10.0, 2.0, 8.0, Drain(1.5))
    np.testing.assert_allclose(flight_seconds(Grid.lattice(1, 3), 3.0, 1.5)[0], [0, 2, 4])
    # A 3-4-5 triangle: cells (0, 0) and (1, 1) with spacing 3 m north-south, 4 m east-west.
    assert flight_seconds(Grid.lattice(2, 2), (3.0, 4.0), 5.0)[0, 3] == pytest.approx(1.0)


@pytest.mark.parametrize("bad, words", [
    ({"rate": 0.0}, "drain rate"), ({"noise": -1.0}, "noise"), ({"depot": 3}, "depot"),
    ({"levels": 1}, "levels"), ({"flight_time_s": 0.0}, "flight_time_s"),
    ({"hover_s": -1.0}, "hover_s"),
])
def test_bad_parameters_are_refused_naming_them(bad, words):
    keys = {"levels": 5, "flight_time_s": 12.0, "flight_s": np.zeros((3, 3)), "hover_s": 1.0,
            "depot": 0, "rate": 1.0, "noise": 0.0, **bad}
    with pytest.raises(ValueError, match=words):
        ChargeCPD("Charge", ("Charge[t-1]", "AgentLoc[t-1]", "AgentLoc"), **keys)


def test_a_deterministic_drain_by_hand():
    model = line_model()
    table = model.transition_cpd("Charge").table(model.cardinalities)  # [next, level, from, to]
    assert table.shape == (5, 5, 3, 3)
    # Full (12 s) at cell 0, sent to cell 2: 4 s + 1 s there, 4 s home, 9 <= 12 fits; 7 s left,
    # a third of the way from level 2 (6 s) to level 3 (9 s): weights 2/3 and 1/3.
    np.testing.assert_allclose(table[:, 4, 0, 2], [0, 0, 2 / 3, 1 / 3, 0], atol=1e-12)
    # 3 s at cell 1, sent to cell 2: 2 + 1 there and 4 home, 7 > 3: home, recharge, then the
    # 5 s leg from the depot: 7 s left again.
    np.testing.assert_allclose(table[:, 1, 1, 2], [0, 0, 2 / 3, 1 / 3, 0], atol=1e-12)
    # 9 s over cell 2, reading it again: 1 s hover, 4 s home, fits; 8 s left.
    np.testing.assert_allclose(table[:, 3, 2, 2], [0, 0, 1 / 3, 2 / 3, 0], atol=1e-12)
    # Empty at the depot, reading it: a recharge, then 1 s of hover: 11 s.
    np.testing.assert_allclose(table[:, 0, 0, 0], [0, 0, 0, 1 / 3, 2 / 3], atol=1e-12)
    # Twice the drain: full at 0 to cell 1, 2 * 3 s there and 2 * 2 s home fit; 6 s left.
    doubled = line_model(drain=Drain(2.0)).transition_cpd("Charge").table(model.cardinalities)
    np.testing.assert_allclose(doubled[:, 4, 0, 1], [0, 0, 1, 0, 0], atol=1e-12)


def _hat_weights(mean: float, sd: float, levels: int, full: float) -> np.ndarray:
    """``E[hat_k(clip(X, 0, full))]`` for ``X ~ N(mean, sd^2)`` by numerical quadrature."""
    step = full / (levels - 1)
    density = stats.norm(mean, sd)
    out = []
    for k in range(levels):
        def hat(x, k=k):
            return max(0.0, 1.0 - abs(min(max(x, 0.0), full) - k * step) / step)
        lo, hi = (k - 1) * step, (k + 1) * step
        inner = integrate.quad(lambda x: hat(x) * density.pdf(x), max(lo, 0.0), min(hi, full),
                               limit=200)[0]
        if k == 0:
            inner += density.cdf(0.0)  # clipped up to 0: weight 1 on level 0
        if k == levels - 1:
            inner += density.sf(full)
        out.append(inner)
    return np.array(out)


@pytest.mark.parametrize("mean, sd", [(7.0, 1.0), (0.5, 2.0), (11.5, 0.7), (-3.0, 1.0),
                                      (6.0, 5.0)])
def test_noise_spreads_the_charge_as_the_integral_says(mean, sd):
    got = level_weights(np.array(mean), np.array(sd), 5, 12.0)
    np.testing.assert_allclose(got, _hat_weights(mean, sd, 5, 12.0), atol=1e-7)


def test_the_noisy_table_is_the_integral_of_the_legs():
    # Noise 0.6 s / sqrt(s): the 5 s leg from full at 0 to cell 2 has sd 0.6 * sqrt(5).
    model = line_model(drain=Drain(1.0, 0.6))
    table = model.transition_cpd("Charge").table(model.cardinalities)
    np.testing.assert_allclose(table[:, 4, 0, 2], _hat_weights(7.0, 0.6 * math.sqrt(5), 5, 12.0),
                               atol=1e-7)
    np.testing.assert_allclose(table.sum(axis=0), 1.0, atol=1e-12)


def test_sampling_draws_the_table():
    model = line_model(drain=Drain(1.0, 0.6))
    cpd = model.transition_cpd("Charge")
    table = cpd.table(model.cardinalities)
    rng = np.random.default_rng(4)
    size = 20_000
    parents = [np.full(size, 4), np.zeros(size, dtype=int), np.full(size, 2)]
    counts = np.bincount(cpd.sample(parents, size, rng), minlength=5) / size
    p = table[:, 4, 0, 2]
    # 5 standard errors of a proportion from 20,000 draws.
    assert np.all(np.abs(counts - p) <= 5 * np.sqrt(p * (1 - p) / size) + 1e-12)


def test_the_model_file_keeps_the_charge(tmp_path):
    model = line_model(drain=Drain(1.3, 0.4), gauge_sd_s=1.5, initial_charge=0.5)
    model.save(tmp_path / "m.json")
    back = TwoTBN.load(tmp_path / "m.json")
    cards = model.cardinalities
    np.testing.assert_array_equal(back.transition_cpd("Charge").table(cards),
                                  model.transition_cpd("Charge").table(cards))
    assert back.transition_cpd("Charge").drain == Drain(1.3, 0.4)
    # Half of 12 s is level 2 exactly.
    np.testing.assert_allclose(back.initial_cpd("Charge").values, [0, 0, 1, 0, 0])


def small_model():
    """The matrix test's case: 1 x 2 cells 2 s apart, 1 s hovers, 6 s in 4 levels, a gauge."""
    return battery_charge_model(Grid.lattice(1, 2), SENSOR, flight_time_s=6.0, levels=4,
                                spacing_m=2.0, speed_m_s=1.0, sample_time_s=1.0,
                                drain=Drain(0.8, 0.5), gauge_sd_s=1.0, p_present=0.4)


def test_exact_filtering_against_brute_force_and_pgmpy():
    model = small_model()
    # The return to the depot at the second step needs a recharge from level 1 (2 s): the
    # rule's two branches are both in these steps.
    mean, _ = model.transition_cpd("Charge").leg()
    assert mean[1, 1, 0] == pytest.approx(6.0 - 0.8 * 1.0)  # recharged, 1 s hover at the depot
    assert mean[3, 1, 0] == pytest.approx(6.0 - 0.8 * 3.0)  # from full: 2 s there, 1 s hover
    controls = [{"Action": 1}, {"Action": 0}]
    evidence = [{"SensorReading": 1, "ChargeReading": 2}, {"SensorReading": 0, "ChargeReading": 1}]
    brute = brute_force_filter(model, controls, evidence)
    pg = pgmpy_filter(model, controls, evidence)
    single, batch = ExactFilter(model), BatchExactFilter(model, 2)
    rows = np.arange(2)
    for t, (u, e) in enumerate(zip(controls, evidence, strict=True), start=1):
        single.step(u, e)
        batch.step(rows, {k: np.full(2, v) for k, v in u.items()},
                   {k: np.full(2, v) for k, v in e.items()})
        for reference in (brute, pg):
            assert single.log_evidence == pytest.approx(reference.log_evidence[t], abs=1e-9)
            for name in ("Charge", "TargetLoc"):
                np.testing.assert_allclose(single.marginal(name), reference.marginal(t, name),
                                           atol=1e-9)
        np.testing.assert_allclose(batch.belief()[1], brute.marginal(t, "TargetLoc"), atol=1e-9)
        assert batch.log_evidence[0] == pytest.approx(brute.log_evidence[t], abs=1e-9)


def test_a_search_with_the_charge_agrees_with_the_reference_loop(tmp_path):
    """Searched from a model file like the other variants: the engine's mean TTD and
    false-negative rate against the one-run reference loop of the same model (within 4 SE)."""
    from rocsafe_dbn.inference import FilterKind
    from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_experiment, teams
    from rocsafe_dbn.simulation.agent import Agent, World, search_once

    grid = Grid.lattice(3, 3)
    model = battery_charge_model(grid, BinarySensor(0.2, 0.15), flight_time_s=30.0, levels=5,
                                 spacing_m=10.0, speed_m_s=5.0, sample_time_s=2.0,
                                 drain=Drain(1.0, 0.5), gauge_sd_s=3.0)
    model.save(tmp_path / "charge.json")
    config = config_from_dict({"model": {"file": "charge.json"}, "world": {"file": "charge.json"},
                               "search": {"strategy": "saccadic"},
                               "run": {"runs": 600, "block_size": 300, "seed": 5}}, base=tmp_path)
    assert build_scenario(config).models_of(teams(config)[0]).filter is FilterKind.EXACT
    engine = run_experiment(config, progress=False).records[0].arrays
    assert not engine["truncated"].any()
    agent = Agent.from_scenario(build_scenario(config), "saccadic")
    world = World.from_model(model)
    rng = np.random.default_rng(77)
    runs = 200
    ttd, absent = np.zeros(runs), np.zeros(runs)
    for i in range(runs):
        result = search_once(world, agent, int(rng.integers(9)), rng)
        ttd[i], absent[i] = result.ttd, not result.found
    for what, a, b in (("mean TTD", engine["ttd"], ttd),
                       ("false negatives", engine["n_found"] == 0, absent)):
        se = math.hypot(np.std(a, ddof=1) / math.sqrt(len(a)), np.std(b, ddof=1) / math.sqrt(len(b)))
        assert abs(np.mean(a) - np.mean(b)) < 4 * se + 1e-12, what


def test_the_cpd_follows_the_plain_rule_of_one_leg():
    """``ChargeCPD.leg`` (the mean charge before spreading) against ``next_leg`` at every level
    and pair of cells, the plain-number rule an engine calls, and its air time against the sd."""
    from rocsafe_dbn.models import next_leg

    drain = Drain(1.4, 0.3)
    model = line_model(drain=drain)
    cpd = model.transition_cpd("Charge")
    mean, sd = cpd.leg()
    flights = cpd.flight_s
    for level, charge in enumerate([0.0, 3.0, 6.0, 9.0, 12.0]):
        for a in range(3):
            for b in range(3):
                leg = next_leg(charge, flights[a, b], 1.0, flights[b, 0], home_s=flights[a, 0],
                               out_s=flights[0, b], flight_time_s=12.0, recharge_time_s=60.0,
                               drain=drain)
                assert mean[level, a, b] == pytest.approx(leg.charge_s, abs=1e-12)
                # The noise is that of the leg flown on the charge the CPD keeps: from the
                # depot after a recharge (the flight home is before the recharge).
                air = leg.air_s - (flights[a, 0] if leg.recharged else 0.0)
                assert sd[level, a, b] == pytest.approx(0.3 * math.sqrt(air), abs=1e-12)
