"""Re-plan jobs: the result and exports equal ``rocsafe-dbn replan``'s on the same inputs, and
bad input refused with a 422 naming the field."""

from __future__ import annotations

import io
import json
import zipfile

import pytest
from conftest import wait

from rocsafe_dbn.cli.main import main

DRONES_JSON = [
    {"flight_time_s": 1200.0, "initial_charge": 0.175},
    {"flight_time_s": 1200.0, "initial_charge": 0.333},
    {"flight_time_s": 2400.0},
]
DRONES_TOML = """
[[drone]]
flight_time_s = 1200.0
initial_charge = 0.175

[[drone]]
flight_time_s = 1200.0
initial_charge = 0.333

[[drone]]
flight_time_s = 2400.0
"""


@pytest.fixture(scope="module")
def plan_job(client, points):
    response = client.post("/api/plan", json={"points": points, "drones": DRONES_JSON, "method": "nearest"})
    assert response.status_code == 202, response.text
    job = wait(client, response.json()["job"])
    assert job["state"] == "done", job["error"]
    return job


def _done(plan) -> list[int]:
    """The first third of every route."""
    return [w for r in plan["routes"] for w in r["waypoints"][: len(r["waypoints"]) // 3]]


def _body(points, plan, **extra):
    return {"points": points, "drones": DRONES_JSON, "method": "nearest", "plan": plan,
            "done": _done(plan), "lost": [1], **extra}


def test_replan_job_equals_the_cli(client, points, plan_job, tmp_path, capsys):
    plan = plan_job["result"]
    response = client.post("/api/replan", json=_body(points, plan))
    assert response.status_code == 202, response.text
    job = wait(client, response.json()["job"])
    assert job["state"] == "done", job["error"]
    assert job["kind"] == "replan"
    (tmp_path / "points.geojson").write_text(json.dumps(points))
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    (tmp_path / "drones.toml").write_text(DRONES_TOML)
    (tmp_path / "done.csv").write_text("waypoint\n" + "\n".join(map(str, _done(plan))) + "\n")
    capsys.readouterr()
    assert main(["replan", str(tmp_path / "plan.json"), "--points", str(tmp_path / "points.geojson"),
                 "--drone-config", str(tmp_path / "drones.toml"), "--done", str(tmp_path / "done.csv"),
                 "--lost", "1", "--method", "nearest", "--json", "--qgc", str(tmp_path / "qgc")]) == 0
    expected = json.loads(capsys.readouterr().out)
    assert job["result"] == expected
    assert [r["drone"] for r in expected["routes"]] == [0, 2]

    def export(name):
        response = client.get(f"/api/jobs/{job['id']}/export/{name}")
        assert response.status_code == 200, response.text
        return response

    assert export("plan.json").json() == expected
    routes = export("routes.geojson").json()
    drawn = {f["properties"]["drone"] for f in routes["features"] if f["properties"]["role"] == "route"}
    assert drawn == {0, 2}
    with zipfile.ZipFile(io.BytesIO(export("qgc.zip").content)) as archive:
        assert sorted(archive.namelist()) == sorted(p.name for p in (tmp_path / "qgc").iterdir())
        assert not any(name.startswith("drone1") for name in archive.namelist())
    # The re-plan's result is a plan again: losing drone 0 too leaves drone 2 alone.
    response = client.post("/api/replan", json={**_body(points, job["result"]), "lost": [0], "done": []})
    assert response.status_code == 202, response.text
    again = wait(client, response.json()["job"])
    assert again["state"] == "done", again["error"]
    assert [r["drone"] for r in again["result"]["routes"]] == [2]
    assert again["result"]["replan"]["lost"] == [0, 1]


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"lost": [0, 1, 2]}, "lost", "every drone is lost"),
        ({"lost": [7]}, "lost", "lost drone 7: no such drone"),
        ({"done": [100000]}, "done", "not in the plan"),
        ({"at": [None]}, "at", "one position"),
        ({"at": [[53.2790, -9.0650], [95.0, 0.0]]}, "at.1", "latitude first"),
        ({"charge": [0.5]}, "charge", "one charge per drone left"),
        ({"charge": [0.5, 1.5]}, "charge.1", "less than or equal to 1"),
        ({"plan": {"routes": "none"}}, "plan", "not a plan"),
        ({"lost": ["1"]}, "lost.0", "valid integer"),
        ({"dones": [1]}, "dones", "unknown field; allowed: points, drones"),
    ],
)
def test_bad_replans_are_refused_naming_the_field(client, points, plan_job, change, field, words):
    body = {**_body(points, plan_job["result"]), **change}
    response = client.post("/api/replan", json=body)
    assert response.status_code == 422, response.text
    error = response.json()
    assert error["field"] == field
    assert words in error["error"]


def test_a_plan_of_other_points_is_refused(client, points, plan_job):
    moved = json.loads(json.dumps(plan_job["result"]))
    moved["routes"][0]["length_m"] += 10.0
    response = client.post("/api/replan", json=_body(points, moved))
    assert response.status_code == 422
    assert response.json()["field"] == "plan"
    assert "the plan was made with" in response.json()["error"]
