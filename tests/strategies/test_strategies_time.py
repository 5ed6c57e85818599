"""Strategies that know time: ``cost_weighted`` and ``information_rate`` in a scene (seconds
per cell from the timed engine), the information of a reading, ``sweep`` on the surveyed route,
and the timed engine's seconds per cell (``seconds_to_read``), each against answers worked
by hand or by brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_experiment
from rocsafe_dbn.simulation.timed import seconds_to_read
from rocsafe_dbn.strategies import StrategyName, make_strategy
from rocsafe_dbn.strategies.information import reading_information


def brute_information(b: float, fpr: float, fnr: float) -> float:
    """I(X; Z) in bits by its definition, sum p(x) p(z|x) log2(p(z|x) / p(z)), over x in
    {target in the cell, not in it} (the rest of the state does not change the reading)."""
    px = {"in": b, "out": 1.0 - b}
    pz1 = {"in": 1.0 - fnr, "out": fpr}
    total = 0.0
    for x in px:
        for z in (0, 1):
            p_zx = pz1[x] if z else 1.0 - pz1[x]
            p_z = sum(px[y] * (pz1[y] if z else 1.0 - pz1[y]) for y in px)
            if px[x] > 0 and p_zx > 0:
                total += px[x] * p_zx * math.log2(p_zx / p_z)
    return total


@pytest.mark.parametrize("b", [0.0, 0.01, 0.3, 0.5, 0.8, 1.0])
@pytest.mark.parametrize(("fpr", "fnr"), [(0.2, 0.15), (0.05, 0.02), (0.4, 0.4)])
def test_reading_information_is_the_mutual_information(b, fpr, fnr):
    got = float(reading_information(np.array([b]), fpr, fnr)[0])
    assert got == pytest.approx(brute_information(b, fpr, fnr), abs=1e-12)


def test_cost_weighted_in_seconds_ties_go_to_the_nearest():
    # Belief 0.3, 0.2, 0.1 on three cells in a row (0.4 absent), seconds 10, 2, 1: scores 0.03,
    # 0.1, 0.1; the tie between cells 1 and 2 goes to the nearer, cell 1, from cell 0.
    s = make_strategy("cost_weighted", Grid.lattice(1, 3))
    belief = np.array([[[0.3, 0.2, 0.1, 0.4]]])
    positions = np.zeros((1, 1), dtype=np.int64)
    memory = s.initial_memory(positions, np.random.default_rng(0))
    cells, _ = s.select_timed(belief, positions, memory, np.random.default_rng(0),
                              np.array([[[10.0, 2.0, 1.0]]]))
    assert cells.tolist() == [[1]]
    # The same strategy without seconds weighs cell units: 0.3 / 1 is best (own cell).
    assert s.select(belief, positions, memory, np.random.default_rng(0))[0].tolist() == [[0]]


def test_information_rate_in_seconds():
    # Beliefs 0.5 and 0.05 (0.45 absent), 10 s and 1 s: I(0.5)/10 against I(0.05)/1.
    s = make_strategy("information_rate", Grid.lattice(1, 2), fpr=0.2, fnr=0.15)
    belief = np.array([[[0.5, 0.05, 0.45]]])
    positions = np.zeros((1, 1), dtype=np.int64)
    memory = s.initial_memory(positions, np.random.default_rng(0))
    expected = int(np.argmax([brute_information(0.5, 0.2, 0.15) / 10,
                              brute_information(0.05, 0.2, 0.15) / 1]))
    cells, _ = s.select_timed(belief, positions, memory, np.random.default_rng(0),
                              np.array([[[10.0, 1.0]]]))
    assert cells.tolist() == [[expected]]
    # Equal seconds: the more informative cell, 0 (belief 0.5).
    cells, _ = s.select_timed(belief, positions, memory, np.random.default_rng(0),
                              np.array([[[3.0, 3.0]]]))
    assert cells.tolist() == [[0]]


def test_information_rate_refuses_bad_rates():
    with pytest.raises(ValueError, match="fpr"):
        make_strategy("information_rate", Grid.lattice(2, 2), fpr=1.5)
    with pytest.raises(ValueError, match=r"fpr \+ fnr must be < 1"):
        make_strategy("information_rate", Grid.lattice(2, 2), fpr=0.6, fnr=0.5)


def line_scene(**drone):
    config = {"grid": {"rows": 1, "cols": 3, "spacing_m": 10.0},
              "drone": [{"speed_m_s": 5.0, "sample_time_s": 1.0, "altitude_m": 3.0,
                         "climb_rate_m_s": 3.0, "descent_rate_m_s": 1.0, **drone}],
              "run": {"runs": 2}}
    return build_scenario(config_from_dict(config)).scene


def test_seconds_to_read_by_hand():
    scene = line_scene(flight_time_s=20.0, recharge_time_s=10.0)
    # On the ground at cell 0 with 19 s usable: climb 1 + 2 s a hop + hover 1: 2, 4, 6 s.
    got = seconds_to_read(scene, np.array([0]), np.array([0]), np.array([False]), np.array([19.0]))
    np.testing.assert_allclose(got, [[2.0, 4.0, 6.0]])
    # In the air over cell 2 with 9 s left: cell 2 needs 1 + back 4 + land 3 = 8 <= 9 (1 s);
    # cell 1: 2 + 1 + 2 + 3 = 8 <= 9 (3 s); cell 0: 4 + 1 + 0 + 3 = 8 <= 9 (5 s).
    got = seconds_to_read(scene, np.array([0]), np.array([2]), np.array([True]), np.array([9.0]))
    np.testing.assert_allclose(got, [[5.0, 3.0, 1.0]])
    # With 7 s left none fits: home 4 + land 3, recharge 10, climb 1, out and hover:
    # 18 + (0, 2, 4) + 1.
    got = seconds_to_read(scene, np.array([0]), np.array([2]), np.array([True]), np.array([7.0]))
    np.testing.assert_allclose(got, [[19.0, 21.0, 23.0]])


def test_sweep_follows_the_surveyed_route():
    # 3 rows 10 m apart, 2 columns 30 m apart (cells numbered row-major, r * 2 + c): the survey
    # sweeps along the shorter spacing, north-south: down column 0, up column 1.
    config = {"grid": {"rows": 3, "cols": 2, "spacing_m": [10.0, 30.0]}, "drone": [{}],
              "search": {"strategy": "sweep"}, "run": {"runs": 2}}
    scenario = build_scenario(config_from_dict(config))
    assert scenario.strategies[StrategyName.SWEEP].path.tolist() == [0, 2, 4, 5, 3, 1]
    # Without a scene, cell units: row by row.
    del config["grid"]["spacing_m"], config["drone"]
    plain = build_scenario(config_from_dict(config))
    assert plain.strategies[StrategyName.SWEEP].path.tolist() == [0, 1, 3, 2, 4, 5]


def test_the_time_strategies_search_in_seconds():
    # Both decide, on the 10 x 10 scene, in far fewer seconds than random (about 15,000 s).
    config = {"grid": {"rows": 10, "cols": 10, "spacing_m": 20.0}, "drone": [{}],
              "search": {"strategy": ["cost_weighted", "information_rate"]},
              "run": {"runs": 60, "seed": 5}}
    result = run_experiment(config_from_dict(config), progress=False)
    for s in result.summaries:
        assert s.mean_time_s < 2000.0, s.strategy
        assert s.false_negative_rate < 0.4
    # information_rate runs in the stepped engine too (on the vectorised loop).
    del config["grid"]["spacing_m"], config["drone"]
    stepped = run_experiment(config_from_dict(config), progress=False)
    assert stepped.summaries[1].mean_ttd < 300
