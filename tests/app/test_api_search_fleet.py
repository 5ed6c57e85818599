"""Search jobs with the planned fleet: the drones of a plan request fly the surveyed grid in
seconds; the result equals ``rocsafe-dbn simulate --json`` on the exported ``search.toml``."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from conftest import RECTANGLE, polygon_geometry, wait

from rocsafe_dbn.cli.main import main

CONFIG = {
    "search": {"strategy": ["saccadic", "information_rate"]},
    "sensor": {"fpr": 0.1, "fnr": 0.1},
    "model": {"fpr": 0.1, "fnr": 0.1},
    "run": {"runs": 40, "block_size": 20, "seed": 5},
}

# Two drones as the plan step sends them: the first from the shared depot (the rectangle's
# first corner), the second from its own depot, the opposite corner, with a battery.
DRONES = [
    {"speed_m_s": 5.0, "sample_time_s": 2.0, "flight_time_s": None},
    {"speed_m_s": 8.0, "sample_time_s": 1.0, "flight_time_s": 400.0, "recharge_time_s": 120.0,
     "initial_charge": 0.5, "depot": list(RECTANGLE[2])},
]
TIMED = ("mean_time_s", "sd_time_s", "mean_air_time_s", "mean_recharges", "max_sortie_air_time_s")


@pytest.fixture(scope="module")
def coarse_points(client):
    response = client.post("/api/grid", json={"polygon": polygon_geometry(), "spacing_m": [46, 50]})
    return response.json()


@pytest.fixture(scope="module")
def fleet_job(client, coarse_points):
    body = {"config": CONFIG, "points": coarse_points, "drones": DRONES,
            "depot": list(RECTANGLE[0]), "altitude_m": 20.0}
    response = client.post("/api/search", json=body)
    assert response.status_code == 202, response.text
    job = wait(client, response.json()["job"])
    assert job["state"] == "done", job["error"]
    return job


def _nearest(points: dict, latlon) -> int:
    """The waypoint nearest (lat, lon), by the equirectangular distance (cells 46 m x 50 m
    apart: a few metres of error cannot change which is nearest here)."""
    lat, lon = latlon
    best, index = math.inf, -1
    for f in points["features"]:
        plon, plat = f["geometry"]["coordinates"]
        d = math.hypot((plat - lat) * 111_000, (plon - lon) * 111_000 * math.cos(math.radians(lat)))
        if d < best:
            best, index = d, f["properties"]["index"]
    return index


def test_the_fleet_runs_in_seconds_with_its_depots(client, fleet_job, coarse_points):
    toml = tomllib.loads(client.get(f"/api/jobs/{fleet_job['id']}/export/search.toml").text)
    # The exported configuration holds the fleet: spacing, drones, depots as cells.
    assert toml["grid"]["spacing_m"] == coarse_points["spacing_m"]
    assert [d["depot"] for d in toml["drone"]] == [_nearest(coarse_points, RECTANGLE[0]),
                                                   _nearest(coarse_points, RECTANGLE[2])]
    first, second = toml["drone"]
    assert (first["speed_m_s"], first["sample_time_s"]) == (5.0, 2.0)
    assert first["flight_time_s"] == math.inf  # no battery limit
    assert (second["speed_m_s"], second["flight_time_s"], second["recharge_time_s"],
            second["initial_charge"]) == (8.0, 400.0, 120.0, 0.5)
    assert first["altitude_m"] == second["altitude_m"] == 20.0  # the plan's altitude
    assert toml["search"]["agents"] == 2
    for summary in fleet_job["result"]["results"]:
        for key in TIMED:
            assert summary[key] is not None, key
        # Every run takes at least one reading: at least the take-off climb (20 m at 3 m/s)
        # and one hover (1 s for the faster drone) elapse before any decision.
        assert summary["mean_time_s"] >= 20 / 3 + 1.0
        # The second drone's sorties stay within its usable charge (400 s above a 5 % reserve);
        # the first, without a battery, never recharges, so every sortie is bounded by it.
        assert summary["mean_air_time_s"] >= summary["mean_time_s"] - 1e-9 or summary["mean_recharges"] > 0
    assert set(json.dumps(fleet_job["result"]["loops"]).split('"')) >= {"timed event loop"}


def test_the_result_equals_simulate_on_the_exported_toml(client, fleet_job, tmp_path, capsys):
    exported = tmp_path / "search.toml"
    exported.write_text(client.get(f"/api/jobs/{fleet_job['id']}/export/search.toml").text)
    capsys.readouterr()
    assert main(["simulate", str(exported), "--json", "--no-store"]) == 0
    assert json.loads(capsys.readouterr().out) == fleet_job["result"]


def test_the_replay_is_run_zero_in_seconds(fleet_job):
    view = fleet_job["view"]
    assert len(view["replays"]) == 2
    for replay in view["replays"]:
        times = replay["times_s"]
        assert len(times) == len(replay["steps"]) == replay["frames"] == len(replay["positions"])
        assert times == sorted(times)
        # The last frame is the reading that stopped the SPRT: run 0's own TTD (team readings),
        # with the belief in presence beyond one of Wald's thresholds there.
        assert replay["steps"][-1] == replay["ttd"]
        last = replay["presence"][-1]
        assert last >= view["thresholds"]["upper"] - 1e-9 or last <= view["thresholds"]["lower"] + 1e-9
        assert all(len(p) == 2 for p in replay["positions"])
        belief = np.array(replay["belief"])
        assert belief.max() <= replay["belief_max"] + 1e-3


def test_the_fleet_needs_the_surveyed_grid(client):
    response = client.post("/api/search", json={"config": CONFIG, "drones": DRONES})
    assert response.status_code == 422
    assert response.json()["field"] == "drones"


def test_the_fleet_and_configuration_drones_are_not_both_given(client, coarse_points):
    config = {**CONFIG, "drone": [{"depot": 0}]}
    response = client.post("/api/search", json={"config": config, "points": coarse_points,
                                                "drones": DRONES})
    assert response.status_code == 422
    assert response.json()["field"] == "config.drone"


def test_a_bad_drone_is_named(client, coarse_points):
    drones = [{"speed_m_s": -1.0}]
    response = client.post("/api/search", json={"config": CONFIG, "points": coarse_points,
                                                "drones": drones})
    assert response.status_code == 422
    assert response.json()["field"].startswith("drones.0")


def test_a_far_depot_is_refused(client, coarse_points):
    response = client.post("/api/search", json={"config": CONFIG, "points": coarse_points,
                                                "drones": DRONES[:1], "depot": [-9.06, 53.28]})
    assert response.status_code == 422
    assert response.json()["field"] == "depot"


def test_the_server_caps_the_fleet(client, coarse_points):
    response = client.post("/api/search", json={"config": CONFIG, "points": coarse_points,
                                                "drones": [{}] * 21})
    assert response.status_code == 422
    assert response.json()["field"] == "drones"


def test_a_battery_too_small_for_the_grid_is_a_422(client, coarse_points):
    drones = [{"flight_time_s": 30.0}]
    response = client.post("/api/search", json={"config": CONFIG, "points": coarse_points,
                                                "drones": drones})
    assert response.status_code == 422
    assert "cannot reach cell" in response.json()["error"]


def test_the_replay_starts_from_the_first_reading_worked_by_hand(fleet_job, coarse_points):
    # After one reading at cell c (the prior: p_present 0.5 spread evenly over the n cells), the
    # belief of c over that of any other cell is P(reading | target at c) / P(reading | not):
    # 0.9 / 0.1 for a 1, 0.1 / 0.9 for a 0 (fpr = fnr = 0.1); and the belief in presence is
    # 0.5 (L_c / n + (n - 1) / n * L_o) / (that + 0.5 L_o).
    n = len(coarse_points["features"])
    for replay in fleet_job["view"]["replays"]:
        assert replay["steps"][0] == 1
        first = np.array(replay["belief"][0])
        # The cell whose belief differs from the rest is the one read, and the drone that read
        # it is over it (the other is still at its depot).
        odd = [c for c in range(n) if not np.isclose(first[c], np.median(first))]
        assert len(odd) == 1 and odd[0] in replay["positions"][0]
        ratio = first[odd[0]] / np.median(first)
        value = 1 if ratio > 1 else 0
        l_c, l_o = (0.9, 0.1) if value else (0.1, 0.9)
        assert ratio == pytest.approx(l_c / l_o, rel=2e-3)  # 4 significant digits sent
        present = 0.5 * (l_c / n + (n - 1) / n * l_o)
        assert replay["presence"][0] == pytest.approx(present / (present + 0.5 * l_o), abs=1e-6)


def test_the_fleet_flying_the_survey_first_has_no_replay(client, coarse_points):
    # Its search starts from the survey's posterior, which run 0's search readings alone do
    # not give: the result is simulate's, the page has no belief to replay.
    config = {**CONFIG, "search": {"strategy": "saccadic"}, "survey": {"first": True}}
    response = client.post("/api/search", json={"config": config, "points": coarse_points,
                                                "drones": DRONES[:1]})
    assert response.status_code == 202, response.text
    job = wait(client, response.json()["job"])
    assert job["state"] == "done", job["error"]
    assert job["result"]["results"][0]["mean_time_s"] is not None
    assert job["view"]["replays"] == []
