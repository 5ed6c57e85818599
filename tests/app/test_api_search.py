"""Search jobs: results equal to ``rocsafe-dbn simulate --json`` on the same configuration,
the exports, the page's view (histograms, replayed belief), cancellation, bad input."""

from __future__ import annotations

import dataclasses
import json

import pytest
from conftest import wait, wait_for_state

from rocsafe_dbn.cli.main import main

CONFIG = {
    "search": {"strategy": ["saccadic", "random"]},
    "sensor": {"fpr": 0.1, "fnr": 0.1},
    "model": {"fpr": 0.1, "fnr": 0.1},
    "run": {"runs": 60, "block_size": 20, "seed": 3},
}


@pytest.fixture(scope="module")
def coarse_points(client):
    from conftest import polygon_geometry

    response = client.post("/api/grid", json={"polygon": polygon_geometry(), "spacing_m": [46, 50]})
    return response.json()


@pytest.fixture(scope="module")
def search_job(client, coarse_points):
    response = client.post("/api/search", json={"config": CONFIG, "points": coarse_points})
    assert response.status_code == 202, response.text
    job = wait(client, response.json()["job"])
    assert job["state"] == "done", job["error"]
    return job


def _grid_section(points: dict) -> str:
    """The ``[grid]`` of the surveyed grid, written from the points file itself."""
    from rocsafe_dbn.simulation.config import GridConfig

    if "cells" in {f.name for f in dataclasses.fields(GridConfig)}:
        cells = [[f["properties"]["row"], f["properties"]["col"]] for f in points["features"]]
        return f"[grid]\ncells = {json.dumps(cells)}\n"
    rows, cols = points["lattice_shape"]
    return f"[grid]\nrows = {rows}\ncols = {cols}\n"


def test_search_equals_the_cli_on_the_same_configuration(search_job, coarse_points, tmp_path, capsys):
    toml = tmp_path / "search.toml"
    toml.write_text(
        _grid_section(coarse_points)
        + '[search]\nstrategy = ["saccadic", "random"]\n[sensor]\nfpr = 0.1\nfnr = 0.1\n'
        "[model]\nfpr = 0.1\nfnr = 0.1\n[run]\nruns = 60\nblock_size = 20\nseed = 3\n"
    )
    capsys.readouterr()
    assert main(["simulate", str(toml), "--json", "--no-store"]) == 0
    assert search_job["result"] == json.loads(capsys.readouterr().out)


def test_search_exports_reproduce_the_run(client, search_job, tmp_path, capsys):
    job_id = search_job["id"]
    assert client.get(f"/api/jobs/{job_id}/export/results.json").json() == search_job["result"]
    assert client.get(f"/api/jobs/{job_id}/export/points.geojson").status_code == 200
    exported = tmp_path / "exported.toml"
    exported.write_text(client.get(f"/api/jobs/{job_id}/export/search.toml").text)
    capsys.readouterr()
    assert main(["simulate", str(exported), "--json", "--no-store"]) == 0
    assert json.loads(capsys.readouterr().out) == search_job["result"]


def test_search_view_histograms_and_replay(search_job, coarse_points):
    view = search_job["view"]
    runs = {s["strategy"]: s["runs"] for s in search_job["result"]["results"]}
    assert {h["strategy"] for h in view["histograms"]} == set(runs)
    for h in view["histograms"]:
        assert sum(h["counts"]) == runs[h["strategy"]]
        assert len(h["edges"]) == len(h["counts"]) + 1
    # Wald's bounds on the posterior odds, as beliefs in presence: A/(1+A), B/(1+B).
    alpha, beta = 0.1, 0.15
    upper = (1 - beta) / alpha
    lower = beta / (1 - alpha)
    assert view["thresholds"]["upper"] == pytest.approx(upper / (1 + upper))
    assert view["thresholds"]["lower"] == pytest.approx(lower / (1 + lower))
    n_cells = len(view["cells"])
    rows, cols = coarse_points["lattice_shape"]
    assert n_cells in (rows * cols, len(coarse_points["features"]))
    assert {r["strategy"] for r in view["replays"]} == set(runs)
    for replay in view["replays"]:
        assert all(len(frame) == n_cells for frame in replay["belief"])
        for frame, presence in zip(replay["belief"], replay["presence"]):
            assert sum(frame) == pytest.approx(presence, rel=1e-3, abs=1e-6)
        assert replay["steps"] == sorted(replay["steps"]) and replay["steps"][-1] == replay["ttd"]
        final = replay["presence"][-1]
        decided = final >= view["thresholds"]["upper"] - 1e-9 or final <= view["thresholds"]["lower"] + 1e-9
        assert decided
        assert all(0 <= t < n_cells for t in replay["targets"])


def test_a_long_search_is_cancelled(client):
    body = {"config": {"search": {"strategy": "random"}, "run": {"runs": 100_000, "block_size": 500}}}
    job_id = client.post("/api/search", json=body).json()["job"]
    wait_for_state(client, job_id, "running")
    job = client.delete(f"/api/jobs/{job_id}").json()
    assert job["state"] == "cancelled" and job["result"] is None


@pytest.mark.parametrize(
    ("body", "field", "words"),
    [
        ({"config": {"gird": {}}}, "config", "unknown section [gird]"),
        ({"config": {"run": {"runz": 5}}}, "config", "unknown key 'runz'"),
        ({"config": {"run": {"runs": "many"}}}, "config", "run.runs must be an integer"),
        ({"config": {"search": {"strategy": "telepathy"}}}, "config", "allowed"),
        ({"config": {"model": {"fpr": 1.5}}}, "config", "model.fpr"),
        ({"config": {"run": {"runs": 10_000_000}}}, "config.run.runs", "at most"),
        ({"config": {"grid": {"rows": 200, "cols": 200}}}, "config.grid", "at most"),
        ({"config": []}, "config", "valid dictionary"),
        ({"config": {}, "colour": 1}, "colour", "unknown field"),
    ],
)
def test_bad_search_requests_are_422_naming_the_field(client, body, field, words):
    response = client.post("/api/search", json=body)
    assert response.status_code == 422, response.text
    error = response.json()
    assert error["field"] == field, error
    assert words in error["error"]


def test_a_search_the_scenario_refuses_is_422_before_any_job(client):
    # Valid key by key, but the occupancy method's per-cell map has no motion model: the
    # scenario builder refuses it, and the server must say so now rather than queue a job
    # that fails later.
    before = client.get("/api/jobs").json()
    body = {"config": {"search": {"method": "occupancy"}, "world": {"motion": "random_walk"}}}
    response = client.post("/api/search", json=body)
    assert response.status_code == 422, response.text
    assert response.json()["field"] == "config"
    assert "needs a static target" in response.json()["error"]
    assert client.get("/api/jobs").json() == before


def test_points_and_a_grid_of_its_own_conflict(client, coarse_points):
    body = {"config": {"grid": {"rows": 3, "cols": 3}}, "points": coarse_points}
    response = client.post("/api/search", json=body)
    assert response.status_code == 422
    assert response.json()["field"] == "config.grid"
