"""Fixtures of the app tests: an in-process client, the source's scenes as GeoJSON."""

from __future__ import annotations

import time

import pytest
from fastapi.testclient import TestClient

from rocsafe_dbn.app import AppSettings, create_app

# The source's rectangle (lat, lon), the survey (docs/survey.md): 160 waypoints at 23 m x 25 m.
RECTANGLE = [
    (53.2781933786, -9.0671226391),
    (53.2803800539, -9.067182416),
    (53.2804392784, -9.0611222377),
    (53.2782526061, -9.0610624609),
]

# Small limits, so that the limit tests need no large bodies.
BODY_LIMIT = 200_000
POINT_LIMIT = 5_000


def polygon_geometry(latlon=RECTANGLE) -> dict:
    """A closed GeoJSON Polygon ([lon, lat]) of (lat, lon) vertices."""
    ring = [[lon, lat] for lat, lon in latlon]
    return {"type": "Polygon", "coordinates": [ring + ring[:1]]}


@pytest.fixture(scope="module")
def client():
    settings = AppSettings(max_body_bytes=BODY_LIMIT, max_points=POINT_LIMIT, max_running=2)
    # The server answers to loopback Host names only (TestClient says "testserver" by default).
    with TestClient(create_app(settings), base_url="http://localhost") as test_client:
        yield test_client


@pytest.fixture(scope="module")
def points(client) -> dict:
    response = client.post("/api/grid", json={"polygon": polygon_geometry(), "spacing_m": [23, 25]})
    assert response.status_code == 200, response.text
    return response.json()


def wait(client: TestClient, job_id: str, timeout_s: float = 180.0) -> dict:
    """Poll a job until it has finished; its document (fails the test on a timeout)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job = client.get(f"/api/jobs/{job_id}").json()
        if job["state"] in ("done", "failed", "cancelled"):
            return job
        time.sleep(0.1)
    pytest.fail(f"job {job_id} did not finish within {timeout_s} s")


def wait_for_state(client: TestClient, job_id: str, state: str, timeout_s: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job = client.get(f"/api/jobs/{job_id}").json()
        if job["state"] == state:
            return job
        time.sleep(0.05)
    pytest.fail(f"job {job_id} never reached {state!r}")
