"""The drain learned from flight logs: the closed form recovers the generating parameters,
equals a numerical maximum of the likelihood, and ``fit --learn Charge`` writes it into the
model; bad logs are refused naming the line or the sortie."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import optimize

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.learning.drain import (
    fit_drain,
    fit_drain_model,
    legs_of,
    read_flight_log,
    simulate_flights,
    write_flight_log,
)
from rocsafe_dbn.models import BinarySensor, Drain, Grid, TwoTBN, battery_charge_model, search_model

TRUTH = Drain(rate=1.2, noise=0.8)


def _legs(rows):
    arrays = [np.array([row[i] for row in rows]) for i in range(5)]
    return legs_of(*arrays)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_closed_form_recovers_the_generating_drain(seed):
    rows = simulate_flights(TRUTH, sorties=40, legs=25, rng=np.random.default_rng(seed))
    legs = _legs(rows)
    fit = fit_drain(legs)
    n, air = fit.legs, legs.air_s.sum()
    assert n == 1000 and fit.sorties == 40
    # The rate estimate is normal with sd noise / sqrt(total air time) (weighted least squares
    # with weights 1/a of independent legs whose variance is noise^2 a); the noise estimate's
    # sd is about noise / sqrt(2 n) (a chi-square's). 4 sd each.
    assert abs(fit.drain.rate - TRUTH.rate) <= 4 * TRUTH.noise / math.sqrt(air)
    assert abs(fit.drain.noise - TRUTH.noise) <= 4 * TRUTH.noise / math.sqrt(2 * n)
    assert fit.rate_se == pytest.approx(fit.drain.noise / math.sqrt(air))


def test_the_closed_form_is_the_maximum_of_the_likelihood():
    legs = _legs(simulate_flights(TRUTH, sorties=5, legs=12, rng=np.random.default_rng(9)))
    air, used = legs.air_s, legs.used_s

    def negative_log_likelihood(theta):
        rate, log_noise = theta
        var = np.exp(2 * log_noise) * air
        return 0.5 * np.sum(np.log(2 * np.pi * var) + (used - rate * air) ** 2 / var)

    best = optimize.minimize(negative_log_likelihood, x0=[1.0, 0.0], method="Nelder-Mead",
                             options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 10_000})
    fit = fit_drain(legs)
    assert fit.drain.rate == pytest.approx(best.x[0], abs=1e-6)
    assert fit.drain.noise == pytest.approx(math.exp(best.x[1]), abs=1e-6)


def test_legs_by_hand_whatever_the_row_order():
    # Sortie 7: 100 s on the ground, 9 s + 1 s of air using 12 s, 5 s + 0 s (home) using 4 s.
    rows = [(7, 2, 5.0, 0.0, 84.0), (3, 1, 2.0, 2.0, 46.0), (7, 0, 0.0, 0.0, 100.0),
            (7, 1, 9.0, 1.0, 88.0), (3, 0, 0.0, 0.0, 50.0)]
    legs = _legs(rows)
    assert legs.sorties == 2
    np.testing.assert_allclose(legs.air_s, [4.0, 10.0, 5.0])
    np.testing.assert_allclose(legs.used_s, [4.0, 12.0, 4.0])
    # rate = 20 / 19; noise^2 = mean of (used - rate a)^2 / a.
    rate = 20 / 19
    noise = math.sqrt(np.mean([(4 - 4 * rate) ** 2 / 4, (12 - 10 * rate) ** 2 / 10,
                               (4 - 5 * rate) ** 2 / 5]))
    fit = fit_drain(legs)
    assert fit.drain.rate == pytest.approx(rate, abs=1e-12)
    assert fit.drain.noise == pytest.approx(noise, abs=1e-12)


@pytest.mark.parametrize("text, words", [
    ("sortie,leg,flight_s,hover_s\n0,0,0,0\n", ["missing column", "charge_s"]),
    ("sortie,leg,flight_s,hover_s,charge_s\n0,0,0,0,10\n0,1,x,1,9\n", ["line 3", "'x'"]),
    ("sortie,leg,flight_s,hover_s,charge_s\n0,0,3,0,10\n", ["line 2", "leg 0"]),
    ("sortie,leg,flight_s,hover_s,charge_s\n0,0,0,0,10\n0,1,0,0,9\n", ["line 3", "no air time"]),
    ("sortie,leg,flight_s,hover_s,charge_s\n0,0,0,0,10\n0,1,-2,1,9\n", ["line 3", ">= 0"]),
    ("sortie,leg,flight_s,hover_s,charge_s\n0,0,0,0,10\n0,2,1,1,9\n", ["sortie 0", "0..K"]),
    ("sortie,leg,flight_s,hover_s,charge_s\n0,0,0,0,10\n0,1,1,1\n", ["line 3", "4 field(s)"]),
])
def test_bad_flight_logs_are_refused_naming_the_place(tmp_path, text, words):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError) as caught:
        read_flight_log(path)
    for word in [str(path), *words]:
        assert word in str(caught.value), str(caught.value)


def test_fit_learns_the_drain_into_the_model(tmp_path, capsys):
    model = battery_charge_model(Grid.lattice(2, 2), BinarySensor(0.2, 0.15), flight_time_s=600.0,
                                 spacing_m=20.0, speed_m_s=5.0, sample_time_s=2.0)
    model.save(tmp_path / "battery.json")
    rows = simulate_flights(TRUTH, sorties=20, legs=30, rng=np.random.default_rng(5))
    write_flight_log(tmp_path / "flights.csv", rows)
    assert main(["fit", str(tmp_path / "battery.json"), str(tmp_path / "flights.csv"),
                 "--learn", "Charge", "-o", str(tmp_path / "fitted.json"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    expected = fit_drain(read_flight_log(tmp_path / "flights.csv"))
    assert report["legs"] == 600 and report["sorties"] == 20
    assert report["learned"]["Charge"]["rate"] == pytest.approx(expected.drain.rate, abs=1e-12)
    fitted = TwoTBN.load(tmp_path / "fitted.json").transition_cpd("Charge")
    assert fitted.drain == expected.drain
    # Everything else kept: the same rule with the new drain.
    original = model.transition_cpd("Charge")
    np.testing.assert_array_equal(fitted.flight_s, original.flight_s)
    assert (fitted.levels, fitted.hover_s, fitted.depot) == (original.levels, 2.0, 0)
    # And the text form says the rate and its standard error.
    assert main(["fit", str(tmp_path / "battery.json"), str(tmp_path / "flights.csv"),
                 "--learn", "Charge", "-o", str(tmp_path / "again.json")]) == 0
    assert f"rate = {expected.drain.rate:.6g} +/-" in capsys.readouterr().out


def test_a_flight_log_fits_only_a_battery_charge(tmp_path):
    with pytest.raises(ValueError, match="not a battery charge"):
        fit_drain_model(search_model(2, 2, 0.2, 0.15),
                        _legs([(0, 0, 0.0, 0.0, 9.0), (0, 1, 1.0, 1.0, 7.0), (0, 2, 1.0, 1.0, 5.0)]),
                        ["SensorReading"])


def test_fit_refuses_a_flight_log_for_a_sensor_and_a_charge_at_once(tmp_path, capsys):
    model = battery_charge_model(Grid.lattice(2, 2), BinarySensor(0.2, 0.15), flight_time_s=60.0)
    model.save(tmp_path / "battery.json")
    write_flight_log(tmp_path / "flights.csv", simulate_flights(TRUTH, 2, 3, np.random.default_rng(0)))
    assert main(["fit", str(tmp_path / "battery.json"), str(tmp_path / "flights.csv"),
                 "--learn", "Charge", "--learn", "SensorReading",
                 "-o", str(tmp_path / "out.json")]) == 2
    assert "battery charges only" in capsys.readouterr().err
    assert not (tmp_path / "out.json").exists()
