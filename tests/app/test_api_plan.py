"""Plan jobs: results and exports equal to ``rocsafe-dbn plan``'s, the job life cycle,
several jobs at once, cancellation, bad input."""

from __future__ import annotations

import io
import json
import tomllib
import zipfile

import pytest
from conftest import polygon_geometry, wait, wait_for_state

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.survey.drones import parse_drone_file

# Two unlike drones, the second with a battery that forces recharges and its own depot.
DRONES_JSON = [
    {"speed_m_s": 4.0, "sample_time_s": 1.0},
    {"flight_time_s": 300.0, "initial_charge": 0.5, "recharge_time_s": 120.0, "depot": [53.2790, -9.0650]},
]
# The file flies at the 40 m both plans below are made at (the exported drones.toml keeps it).
DRONES_TOML = """
[[drone]]
speed_m_s = 4.0
sample_time_s = 1.0
altitude_m = 40.0

[[drone]]
flight_time_s = 300.0
altitude_m = 40.0
initial_charge = 0.5
recharge_time_s = 120.0
depot = [53.2790, -9.0650]
"""


@pytest.fixture(scope="module")
def nearest_job(client, points):
    body = {"points": points, "drones": DRONES_JSON, "method": "nearest", "depot": [53.2784, -9.0668],
            "polygon": polygon_geometry(), "altitude_m": 40.0}
    response = client.post("/api/plan", json=body)
    assert response.status_code == 202, response.text
    job = wait(client, response.json()["job"])
    assert job["state"] == "done", job["error"]
    return job


def test_plan_and_exports_equal_the_cli(client, points, nearest_job, tmp_path, capsys):
    (tmp_path / "points.geojson").write_text(json.dumps(points))
    (tmp_path / "scene.geojson").write_text(json.dumps(polygon_geometry()))
    (tmp_path / "drones.toml").write_text(DRONES_TOML)
    capsys.readouterr()
    code = main([
        "plan", str(tmp_path / "points.geojson"), "--drone-config", str(tmp_path / "drones.toml"),
        "--method", "nearest", "--depot", "53.2784,-9.0668", "--json", "--altitude", "40",
        "-o", str(tmp_path / "routes.geojson"), "--csv", str(tmp_path / "routes.csv"),
        "--qgc", str(tmp_path / "qgc"), "--wpl", str(tmp_path / "wpl"), "--map", str(tmp_path / "map.html"),
        "--polygon", str(tmp_path / "scene.geojson"),
    ])
    assert code == 0
    expected = json.loads(capsys.readouterr().out)
    job_id = nearest_job["id"]
    assert nearest_job["result"] == expected
    assert nearest_job["progress"] == 1.0

    def export(name):
        response = client.get(f"/api/jobs/{job_id}/export/{name}")
        assert response.status_code == 200, response.text
        return response

    assert export("plan.json").json() == expected
    assert export("points.geojson").json() == points
    assert export("routes.geojson").json() == json.loads((tmp_path / "routes.geojson").read_text())
    assert export("routes.csv").content == (tmp_path / "routes.csv").read_bytes()
    assert export("map.html").text == (tmp_path / "map.html").read_text()
    for archive_name, folder in (("qgc.zip", tmp_path / "qgc"), ("wpl.zip", tmp_path / "wpl")):
        with zipfile.ZipFile(io.BytesIO(export(archive_name).content)) as archive:
            names = sorted(archive.namelist())
            assert names == sorted(p.name for p in folder.iterdir()) and names
            for name in names:
                assert archive.read(name) == (folder / name).read_bytes()
    # The fleet file reads back as the drones that were planned.
    assert parse_drone_file(export("drones.toml").text) == parse_drone_file(DRONES_TOML)
    assert tomllib.loads(export("drones.toml").text)["drone"][1]["depot"] == [53.2790, -9.0650]


def test_the_exported_map_needs_no_network(nearest_job, client):
    text = client.get(f"/api/jobs/{nearest_job['id']}/export/map.html").text
    # Everything is inline: no script, style sheet or image is loaded from anywhere.
    assert "<script src" not in text and "<link" not in text and "<img" not in text
    assert "L.map(" in text and '"role": "route"' in text


def test_solver_job_reports_progress_and_a_valid_plan(client, points):
    response = client.post("/api/plan", json={"points": points, "drones": 2, "method": "solver",
                                              "time_limit_s": 2.0})
    job_id = response.json()["job"]
    seen = []
    while True:
        job = client.get(f"/api/jobs/{job_id}").json()
        seen.append((job["state"], job["progress"]))
        if job["state"] in ("done", "failed", "cancelled"):
            break
    assert job["state"] == "done", job["error"]
    progress = [p for _, p in seen]
    assert progress == sorted(progress) and progress[-1] == 1.0
    assert any(state == "running" and 0 < p < 1 for state, p in seen)
    result = job["result"]
    visited = sorted(w for route in result["routes"] for w in route["waypoints"])
    assert visited == list(range(len(points["features"])))
    assert result["longest_time_s"] >= result["lower_bound_time_s"] > 0
    assert result["method"] == "solver"
    assert job["params"]["drones"] == 2 and "points" not in job["params"]


def test_jobs_run_side_by_side_queue_and_cancel(client, points):
    long = {"points": points, "drones": 2, "method": "solver", "time_limit_s": 120.0}
    first, second, third = (client.post("/api/plan", json=long).json()["job"] for _ in range(3))
    wait_for_state(client, first, "running")
    wait_for_state(client, second, "running")  # two slots: both run at once
    assert client.get(f"/api/jobs/{third}").json()["state"] == "queued"
    assert client.get(f"/api/jobs/{first}/export/plan.json").status_code == 409

    queued = client.delete(f"/api/jobs/{third}").json()
    assert queued["state"] == "cancelled" and "before it started" in queued["error"]
    for job_id in (first, second):
        cancelled = client.delete(f"/api/jobs/{job_id}").json()
        assert cancelled["state"] == "cancelled"
        assert cancelled["result"] is None and cancelled["exports"] == []
    listed = {j["id"]: j["state"] for j in client.get("/api/jobs").json()}
    assert {listed[first], listed[second], listed[third]} == {"cancelled"}
    # The slots are free again: a quick job runs to the end.
    quick = client.post("/api/plan", json={"points": points, "drones": 1, "method": "nearest"}).json()["job"]
    assert wait(client, quick)["state"] == "done"


def test_exports_of_a_job_are_listed_and_unknown_ones_404(client, nearest_job):
    assert "qgc.zip" in nearest_job["exports"] and "polygon.geojson" in nearest_job["exports"]
    response = client.get(f"/api/jobs/{nearest_job['id']}/export/secret.txt")
    assert response.status_code == 404
    assert "routes.geojson" in response.json()["error"]


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"drones": 0}, "drones", "greater than or equal to 1"),
        ({"drones": [{"speed_m_s": -1.0}]}, "drones.0", "speed_m_s"),
        ({"drones": [{"speed_m_s": 5.0}, {"colour": "red"}]}, "drones.1.colour", "unknown field"),
        ({"drones": [{"speed_m_s": "fast"}]}, "drones.0.speed_m_s", "number"),
        ({"drones": [{"initial_charge": 1.5}]}, "drones.0", "initial_charge"),
        ({"depot": [-9.0668, 53.2784]}, "depot", "latitude first"),
        ({"drones": [{"depot": [0.0, 0.0]}]}, "drones.0.depot", "km from the nearest waypoint"),
        ({"method": "fastest"}, "method", "nearest"),
        ({"time_limit_s": 0}, "time_limit_s", "greater than 0"),
        ({"points": {"type": "FeatureCollection", "features": []}}, "points", "crs"),
        ({"backend": "pyvrp", "drones": [{"flight_time_s": 100.0}]}, "backend", "battery"),
        ({"seed": 1.5}, "seed", "integer"),
    ],
)
def test_bad_plan_requests_are_422_naming_the_field(client, points, change, field, words):
    body = {"points": points, "drones": 2, "method": "nearest", **change}
    response = client.post("/api/plan", json=body)
    assert response.status_code == 422, response.text
    error = response.json()
    assert error["field"] == field, error
    assert words in error["error"]
