"""``/api/live`` against a real ``rocsafe-dbn serve``: the scripted session over HTTP, a
restart of the server on the same data folder, lat/lon readings on surveyed points, and the
refusals (422 naming the field, 404, the Host check)."""

from __future__ import annotations

import json

import httpx
import pytest
from conftest import polygon_geometry
from live import serve
from live_script import ONE_DRONE, TWO_DRONES, config, expected, saccadic_choices

from rocsafe_dbn.live import LiveSearch

TIMEOUT = httpx.Timeout(60.0)


def strict(response: httpx.Response) -> dict:
    assert response.status_code in (200, 201), response.text
    return json.loads(response.text, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tmp_path_factory.mktemp("data")


@pytest.fixture(scope="module")
def server(data):
    with serve("--data-dir", str(data)) as served:
        yield served


@pytest.fixture(scope="module")
def http(server):
    with httpx.Client(base_url=server.base, timeout=TIMEOUT) as client:
        yield client


def start(http, agents: int) -> str:
    made = strict(http.post("/api/live", json={"config": config(agents), "starts": [0, 35][:agents]}))
    assert made["state"]["decision"] == "continue" and made["state"]["readings"] == 0
    return made["session"]


def reading(drone, cell, value, time_s) -> dict:
    return {"drone": drone, "cell": cell, "reading": value, "time_s": time_s}


@pytest.mark.parametrize(("agents", "readings"), [(1, ONE_DRONE), (2, TWO_DRONES)])
def test_scripted_session_over_http(http, agents, readings):
    session = start(http, agents)
    for r, want in zip(readings, expected(readings, agents)):
        got = strict(http.post(f"/api/live/{session}/readings", json=reading(*r)))
        assert got["p_present"] == pytest.approx(want["p_present"], abs=1e-12)
        assert got["decision"] == want["decision"]
        assert got["most_probable_cell"] == want["most_probable_cell"]
        assert str(r[0]) in got["next"]
        for d, cell in enumerate(got["next_cells"]):
            assert cell in saccadic_choices(want["belief"], got["positions"][d])
    document = strict(http.get(f"/api/live/{session}"))
    assert document["state"]["decision"] == "present" and document["state"]["found"] == [14]
    assert [(e["drone"], e["cell"], e["reading"], e["time_s"]) for e in document["log"]] == \
        sorted(readings, key=lambda r: r[3])


def test_a_restart_loses_no_session(data):
    half = len(TWO_DRONES) // 2
    with serve("--data-dir", str(data)) as first, httpx.Client(base_url=first.base, timeout=TIMEOUT) as client:
        session = start(client, 2)
        for r in TWO_DRONES[:half]:
            strict(client.post(f"/api/live/{session}/readings", json=reading(*r)))
        before = strict(client.get(f"/api/live/{session}"))
    with serve("--data-dir", str(data)) as second, httpx.Client(base_url=second.base, timeout=TIMEOUT) as client:
        after = strict(client.get(f"/api/live/{session}"))
        assert after == before
        # Replaying the saved log gives the same state.
        saved = LiveSearch.load(data / "live" / session / "session.json")
        assert saved.replayed().state().to_json() == after["state"]
        for r, want in zip(TWO_DRONES[half:], expected(TWO_DRONES, 2)[half:]):
            got = strict(client.post(f"/api/live/{session}/readings", json=reading(*r)))
            assert got["p_present"] == pytest.approx(want["p_present"], abs=1e-12)
            assert got["decision"] == want["decision"]
        assert session in strict(client.get("/api/live"))["sessions"]


def test_lat_lon_readings_on_surveyed_points(http):
    points = strict(http.post("/api/grid", json={"polygon": polygon_geometry(), "spacing_m": [46, 50]}))
    made = strict(http.post("/api/live", json={"config": {"search": {"strategy": ["saccadic"]}},
                                               "points": points}))
    session = made["session"]
    lon, lat = points["features"][3]["geometry"]["coordinates"]
    got = strict(http.post(f"/api/live/{session}/readings",
                           json={"drone": 0, "latlon": [lat, lon], "reading": 1, "time_s": 1.0}))
    assert got["positions"] == [3]
    # A reading of 1 at waypoint 3 makes it the most probable cell, which saccadic re-reads.
    assert got["next_cells"] == [3]
    assert got["next_latlon"] == [[pytest.approx(lat, abs=1e-9), pytest.approx(lon, abs=1e-9)]]
    far = http.post(f"/api/live/{session}/readings", json={"drone": 0, "latlon": [lat + 1, lon], "reading": 1})
    assert far.status_code == 422 and far.json()["field"] == "latlon"
    assert "outside the surveyed area" in far.json()["error"]



def test_the_cells_places_on_the_map(http):
    """``map``: each cell's waypoint and a footprint of the grid's spacing around it (measured
    on the WGS84 ellipsoid with pyproj's geodesic, not the page's projection); none without points."""
    from pyproj import Geod

    points = strict(http.post("/api/grid", json={"polygon": polygon_geometry(), "spacing_m": [46, 50]}))
    made = strict(http.post("/api/live", json={"config": {"search": {"strategy": ["saccadic"]}},
                                               "points": points}))
    shown = strict(http.get(f"/api/live/{made['session']}"))["map"]
    waypoints = [f["geometry"]["coordinates"][::-1] for f in points["features"]]
    assert shown["latlon"] == [[pytest.approx(v, abs=1e-9) for v in w] for w in waypoints]
    assert shown["spacing_m"] == [46, 50]
    geod = Geod(ellps="WGS84")
    for (lat, lon), ((south, west), (north, east)) in zip(waypoints, shown["bounds"]):
        assert south < lat < north and west < lon < east
        assert geod.inv(west, lat, east, lat)[2] == pytest.approx(50, abs=0.05)  # east-west
        assert geod.inv(lon, south, lon, north)[2] == pytest.approx(46, abs=0.05)  # north-south
    lattice = strict(http.post("/api/live", json={"config": config(1)}))
    assert strict(http.get(f"/api/live/{lattice['session']}"))["map"] is None


@pytest.mark.parametrize(("body", "field", "words"), [
    ({"drone": 5, "cell": 0, "reading": 1}, "drone", "drone must be a drone index 0..1, got 5"),
    ({"drone": 0, "cell": 36, "reading": 1}, "cell", "cell index 36 is outside 0..35"),
    ({"drone": 0, "cell": 0, "reading": 2}, "reading", "0 or 1"),
    ({"drone": 0, "reading": 1}, "cell", "give cell"),
    ({"drone": 0, "cell": 0, "latlon": [53.0, -9.0], "reading": 1}, "cell", "one of them"),
    ({"drone": 0, "latlon": [53.0, -9.0], "reading": 1}, "latlon", "no points"),
    ({"drone": 0, "cell": 0, "reading": 1, "when": 3}, "when", "allowed: drone, cell, latlon, reading, time_s"),
    ({"drone": 0, "cell": 0, "reading": 1, "time_s": "soon"}, "time_s", ""),
])
def test_bad_readings_are_refused_naming_the_field(http, body, field, words):
    session = start(http, 2)
    response = http.post(f"/api/live/{session}/readings", json=body)
    assert response.status_code == 422, response.text
    assert response.json()["field"] == field and words in response.json()["error"]
    assert strict(http.get(f"/api/live/{session}"))["log"] == []


def test_bad_sessions_are_refused(http, server):
    occupancy = http.post("/api/live", json={"config": {"search": {"method": "occupancy"}}})
    assert occupancy.status_code == 422 and "search.method" in occupancy.json()["error"]
    starts = http.post("/api/live", json={"config": config(2), "starts": [0]})
    assert starts.status_code == 422 and starts.json()["field"] == "starts"
    assert http.get("/api/live/0123456789abcdef0123456789abcdef").status_code == 404
    assert http.get("/api/live/..%2F..%2Fetc").status_code == 404
    foreign = httpx.get(f"{server.base}/api/live", headers={"Host": "evil.example"}, timeout=TIMEOUT)
    assert foreign.status_code == 400 and foreign.json()["field"] == "host"
