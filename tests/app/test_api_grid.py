"""The quick endpoints: scene measures, grids as the CLI writes them, drone files, bad input."""

from __future__ import annotations

import json

import pytest
from conftest import BODY_LIMIT, POINT_LIMIT, RECTANGLE, polygon_geometry
from pyproj import Geod

from rocsafe_dbn.cli.main import main


def test_grid_equals_the_cli_output(client, tmp_path, capsys):
    polygon_file = tmp_path / "scene.geojson"
    polygon_file.write_text(json.dumps(polygon_geometry()))
    out = tmp_path / "points.geojson"
    assert main(["grid", str(polygon_file), "--spacing", "23", "25", "-o", str(out)]) == 0
    expected = json.loads(out.read_text())
    response = client.post("/api/grid", json={"polygon": polygon_geometry(), "spacing_m": [23, 25]})
    assert response.status_code == 200
    assert response.json() == expected
    # A Feature holding the polygon is the same scene.
    feature = {"type": "Feature", "properties": {}, "geometry": polygon_geometry()}
    assert client.post("/api/grid", json={"polygon": feature, "spacing_m": [23, 25]}).json() == expected


def test_scene_area_and_perimeter_match_the_geodesic_ones(client):
    response = client.post("/api/scene", json={"polygon": polygon_geometry()})
    assert response.status_code == 200
    measured = response.json()
    # Independent reference: geodesic area and perimeter on the WGS84 ellipsoid (pyproj).
    lats, lons = zip(*RECTANGLE)
    area, perimeter = Geod(ellps="WGS84").polygon_area_perimeter(lons, lats)
    assert measured["vertices"] == 4
    assert measured["area_m2"] == pytest.approx(abs(area), rel=1e-4)
    assert measured["perimeter_m"] == pytest.approx(perimeter, rel=1e-4)


BOWTIE = {"type": "Polygon", "coordinates": [[[-9.067, 53.278], [-9.061, 53.280], [-9.061, 53.278],
                                              [-9.067, 53.280], [-9.067, 53.278]]]}


@pytest.mark.parametrize(
    ("body", "field", "words"),
    [
        ({"polygon": BOWTIE, "spacing_m": [23, 25]}, "polygon", "not valid"),
        ({"polygon": {"type": "Point", "coordinates": [0, 0]}, "spacing_m": [23, 25]}, "polygon", "Polygon"),
        ({"polygon": polygon_geometry(), "spacing_m": [0.05, 0.05]}, "spacing_m", f"max_points={POINT_LIMIT}"),
        ({"polygon": polygon_geometry(), "spacing_m": [-1, 25]}, "spacing_m", "positive"),
        ({"polygon": polygon_geometry(), "spacing_m": ["23", 25]}, "spacing_m.0", "number"),
        ({"polygon": polygon_geometry(), "spacing_m": [23]}, "spacing_m", "2 items"),
        ({"polygon": polygon_geometry(), "spacing_m": [23, 25], "colour": "red"}, "colour", "unknown field"),
        ({"spacing_m": [23, 25]}, "polygon", "missing"),
    ],
)
def test_bad_grid_requests_are_422_naming_the_field(client, body, field, words):
    response = client.post("/api/grid", json=body)
    assert response.status_code == 422, response.text
    error = response.json()
    assert error["field"] == field
    assert error["error"].startswith(field)
    assert words in error["error"]


@pytest.mark.parametrize("text", [b"{not json", b'{"polygon": {}, "spacing_m": [NaN, 1]}', b"[1, 2]"])
def test_malformed_bodies_are_4xx_with_an_error(client, text):
    response = client.post("/api/grid", content=text, headers={"Content-Type": "application/json"})
    assert 400 <= response.status_code < 500
    assert response.json()["error"]


def test_bodies_over_the_limit_are_413(client):
    big = {"polygon": polygon_geometry(), "spacing_m": [23, 25], "pad": "x" * BODY_LIMIT}
    response = client.post("/api/grid", json=big)
    assert response.status_code == 413
    assert str(BODY_LIMIT) in response.json()["error"]

    # Without a Content-Length (chunked), the limit holds as the body arrives.
    def chunks():
        yield b'{"polygon": '
        for _ in range(BODY_LIMIT // 1000 + 1):
            yield b" " * 1000
        yield b"{}}"

    response = client.post("/api/grid", content=chunks(), headers={"Content-Type": "application/json"})
    assert response.status_code == 413


DRONE_FILE = """
[[drone]]
speed_m_s = 4.0
flight_time_s = 1200
initial_charge = 0.175

[[drone]]
depot = [53.2790, -9.0650]
"""


def test_drone_file_is_read_into_drone_objects(client):
    response = client.post("/api/drones", json={"toml": DRONE_FILE})
    assert response.status_code == 200
    first, second = response.json()["drones"]
    # The file's keys, and the keys it leaves out at their documented defaults (take-off and
    # landing: 30 m at 3 m/s up, 1 m/s down).
    assert first == {"speed_m_s": 4.0, "sample_time_s": 2.0, "flight_time_s": 1200.0,
                     "initial_charge": 0.175, "recharge_time_s": 600.0, "altitude_m": 30.0,
                     "climb_rate_m_s": 3.0, "descent_rate_m_s": 1.0, "depot": None}
    assert second["flight_time_s"] is None  # no battery limit
    assert second["depot"] == [53.2790, -9.0650]


@pytest.mark.parametrize(
    ("text", "words"),
    [("[[drone]]\nspeed_m_s = 'fast'\n", "speed_m_s"), ("[[drone]]\ncolour = 1\n", "colour"),
     ("[[drone\n", "TOML"), ("", "[[drone]]")],
)
def test_bad_drone_files_are_422(client, text, words):
    response = client.post("/api/drones", json={"toml": text})
    assert response.status_code == 422
    assert response.json()["field"] == "toml"
    assert words in response.json()["error"]


def test_settings_page_and_api_reference_are_local(client):
    assert client.get("/api/settings").json()["max_points"] == POINT_LIMIT
    page = client.get("/")
    assert page.status_code == 200 and "/leaflet/leaflet.js" in page.text
    assert client.get("/leaflet/leaflet.js").status_code == 200
    assert client.get("/static/app.js").status_code == 200
    schema = client.get("/openapi.json").json()
    for path in ("/api/grid", "/api/plan", "/api/search", "/api/jobs/{job_id}",
                 "/api/jobs/{job_id}/export/{name}"):
        assert path in schema["paths"]
    docs = client.get("/docs").text
    assert "/api/plan" in docs and "<script" not in docs


def test_unknown_routes_and_jobs_are_404_json(client):
    assert client.get("/api/jobs/nope").status_code == 404
    assert "nope" in client.get("/api/jobs/nope").json()["error"]
    assert client.get("/no/such/page").json()["error"]
