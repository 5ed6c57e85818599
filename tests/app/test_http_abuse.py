"""The server under abuse, over HTTP against ``rocsafe-dbn serve`` on 127.0.0.1: every case
of the attack list answers a clear refusal at once, and the server stays small.

Each request has a timeout, and the server's memory is checked after the oversized requests
(the cases once grew it to 6.6-14.5 GB)."""

from __future__ import annotations

import json
import socket
import time

import httpx
import psutil
import pytest
from conftest import polygon_geometry
from live import serve, serve_in_thread, wait_job, wait_state

from rocsafe_dbn.app import AppSettings

TIMEOUT = httpx.Timeout(60.0)
# The server's own memory (not its workers') after every oversized request: far below the
# gigabytes the unchecked requests took.
MAX_RSS = 600 * 1024**2


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    with serve("--data-dir", str(data), "--jobs", "1", "--queue", "1") as served:
        served.data = data  # type: ignore[attr-defined]
        yield served


@pytest.fixture(scope="module")
def http(server):
    with httpx.Client(base_url=server.base, timeout=TIMEOUT) as client:
        yield client


@pytest.fixture(scope="module")
def points(http) -> dict:
    response = http.post("/api/grid", json={"polygon": polygon_geometry(), "spacing_m": [46, 50]})
    assert response.status_code == 200, response.text
    return response.json()


def jobs_folder(data, pid: int):
    """The server's own folder under its data folder (named by its pid)."""
    (folder,) = data.glob(f"{pid}-*")
    return folder


def refused(response: httpx.Response, field: str, words: str = "") -> dict:
    assert response.status_code == 422, response.text
    error = response.json()
    assert error["field"] == field, error
    assert words in error["error"], error
    return error


# --- 1. sizes checked before anything is built ---------------------------------------------------


@pytest.mark.parametrize(
    ("grid", "words"),
    [
        ({"rows": 1_000_000_000, "cols": 1_000_000_000}, "1000000000 x 1000000000"),
        ({"rows": 2000, "cols": 2000}, "4000000 cells"),
        ({"cells": [[r, c] for r in range(101) for c in range(100)]}, "10100 cells"),
    ],
)
def test_a_huge_search_grid_is_refused_at_once(http, server, grid, words):
    start = time.monotonic()
    error = refused(http.post("/api/search", json={"config": {"grid": grid}}), "config.grid", words)
    assert "at most 10000" in error["error"]
    assert server.rss() < MAX_RSS
    assert time.monotonic() - start < 30  # a generous bound: the unchecked request never answered


@pytest.mark.parametrize(
    ("config", "field"),
    [
        ({"run": {"runs": 100_001}}, "config.run.runs"),
        ({"run": {"max_steps": 10**9}}, "config.run.max_steps"),
        ({"run": {"seed": 2**70}}, "config.run.seed"),
        ({"search": {"agents": 10_000}}, "config.search.agents"),
        ({"search": {"targets": 10**6}}, "config.search.targets"),
        ({"model": {"particles": 10**9, "filter": "particle"}}, "config.model.particles"),
        ({"agent": [{}] * 1000}, "config.agent"),
    ],
)
def test_every_number_and_list_of_a_search_is_capped(http, config, field):
    refused(http.post("/api/search", json={"config": config}), field, "at most")


def test_a_search_over_the_memory_estimate_is_refused(http):
    # 10,000 cells x 2 agents x 1000 runs a block x 8 bytes x 4 copies = 0.6 GiB a block, with
    # the saccadic strategy's 10,000^2 x 24-byte tables (2.2 GiB): over the 2 GiB allowed.
    config = {"grid": {"rows": 100, "cols": 100}, "search": {"strategy": "saccadic", "agents": 2}}
    refused(http.post("/api/search", json={"config": config}), "config", "GiB")


# --- 2. plans: drones, points, memory --------------------------------------------------------------


def test_a_million_drones_are_refused(http, points, server):
    body = json.dumps({"points": points, "drones": [{}] * 1_000_000})  # 3 MB, under the body limit
    response = http.post("/api/plan", content=body, headers={"Content-Type": "application/json"})
    refused(response, "drones", "at most 50")
    refused(http.post("/api/plan", json={"points": points, "drones": [{}] * 10_000}), "drones", "at most 50")
    refused(http.post("/api/plan", json={"points": points, "drones": 51}), "drones", "50")
    assert server.rss() < MAX_RSS


def test_too_many_points_for_the_planner_are_refused_before_reading_them(http, server):
    # A 3 m grid of the rectangle: about 10,000 points, the case that took a 3.4 GB worker.
    dense = http.post("/api/grid", json={"polygon": polygon_geometry(), "spacing_m": [3, 3]}).json()
    n = len(dense["features"])
    assert n > 9000
    error = refused(http.post("/api/plan", json={"points": dense, "drones": 2}), "points", "GiB")
    # 40 bytes per pair of the n waypoints and 3 depots: the estimate the message gives.
    assert f"{40 * (n + 3) ** 2 / 1024**3:.3g} GiB" in error["error"]
    assert server.rss() < MAX_RSS


# --- 3. the queue, jobs on disk, cancellation, workers that die with the server ------------------------


def test_the_queue_is_bounded_and_a_cancelled_job_is_freed_at_once(http, points, server):
    long = {"points": points, "drones": 2, "method": "solver", "time_limit_s": 120.0}
    first = http.post("/api/plan", json=long).json()["job"]  # runs (one slot)
    second = http.post("/api/plan", json=long).json()["job"]  # waits (one queue place)
    full = http.post("/api/plan", json=long)
    assert full.status_code == 429, full.text
    assert full.headers["retry-after"] and "retry" in full.json()["error"]
    wait_state(http, server.base, first, "running")
    root = jobs_folder(server.data, server.process.pid)
    folder = root / first
    assert (folder / "request.json").exists()
    for job_id in (second, first):
        assert http.delete(f"/api/jobs/{job_id}").json()["state"] == "cancelled"
        # Freed at once: only the small parameters file is left of it.
        assert sorted(p.name for p in (root / job_id).iterdir()) == ["params.json"]
    # A place is free again.
    quick = http.post("/api/plan", json={"points": points, "drones": 1, "method": "nearest"})
    assert quick.status_code == 202
    done = wait_job(http, server.base, quick.json()["job"])
    assert done["state"] == "done" and done["result"]["routes"]
    # The result is on disk, read back for every GET.
    on_disk = json.loads((root / done["id"] / "result.json").read_text())
    assert on_disk == done["result"]


def test_kill_9_of_the_server_stops_its_workers_and_the_next_start_cleans_its_folder(points, tmp_path):
    long = {"points": points, "drones": 2, "method": "solver", "time_limit_s": 300.0}
    with serve("--data-dir", str(tmp_path)) as served:
        job = httpx.post(f"{served.base}/api/plan", json=long, timeout=TIMEOUT).json()["job"]
        with httpx.Client(timeout=TIMEOUT) as client:
            wait_state(client, served.base, job, "running")
        family = served.children()
        assert family, "the job runs in a process of its own"
        folder = jobs_folder(tmp_path, served.process.pid)
        served.process.kill()
        served.process.wait()
        _, alive = psutil.wait_procs(family, timeout=20)
        assert not alive, f"processes outlived the server: {[p.pid for p in alive]}"
    with serve("--data-dir", str(tmp_path)) as again:
        assert not folder.exists()
        assert jobs_folder(tmp_path, again.process.pid).is_dir()


# --- 4. slow clients -----------------------------------------------------------------------------------


def test_slow_headers_and_slow_bodies_are_cut_off(monkeypatch):
    from rocsafe_dbn.cli import serve as serve_module

    monkeypatch.setattr(serve_module, "HEADER_TIMEOUT_S", 1.0)
    settings = AppSettings(body_timeout_s=1.0, data_dir=None)
    with serve_in_thread(settings, limit_concurrency=8) as base:
        port = int(base.rsplit(":", 1)[1])
        # Headers that never end: the connection is closed after the header timeout.
        with socket.create_connection(("127.0.0.1", port), timeout=20) as slow:
            slow.sendall(b"GET /api/settings HTTP/1.1\r\nHost: localhost\r\nX-Slow: ")
            start = time.monotonic()
            assert slow.recv(1024) == b""  # closed, no answer
            assert time.monotonic() - start < 15
        # A body that trickles: 408 after the body timeout.
        with socket.create_connection(("127.0.0.1", port), timeout=20) as slow:
            slow.sendall(b"POST /api/scene HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
                         b"Content-Length: 1000\r\n\r\n{\"polygon\": ")
            answer = slow.recv(4096)
            assert answer.startswith(b"HTTP/1.1 408"), answer
        # Headers larger than h11's limit: refused, not buffered.
        with socket.create_connection(("127.0.0.1", port), timeout=20) as big:
            big.sendall(b"GET / HTTP/1.1\r\nHost: localhost\r\nX-Big: " + b"x" * 200_000 + b"\r\n\r\n")
            assert big.recv(4096).startswith(b"HTTP/1.1 4")
        # More connections than the limit at once: the extra ones are answered 503 (uvicorn
        # counts the new connection too: 7 held and this one make the limit of 8).
        held = [socket.create_connection(("127.0.0.1", port), timeout=20) for _ in range(7)]
        try:
            for sock in held:
                sock.sendall(b"POST /api/scene HTTP/1.1\r\nHost: localhost\r\nContent-Length: 100\r\n\r\n{")
            time.sleep(0.3)
            answer = httpx.get(f"{base}/api/settings", timeout=TIMEOUT)
            assert answer.status_code == 503
        finally:
            for sock in held:
                sock.close()
        time.sleep(1.5)
        assert httpx.get(f"{base}/api/settings", timeout=TIMEOUT).status_code == 200


# --- 5. token and Host --------------------------------------------------------------------------------------


def test_a_loopback_server_answers_only_to_loopback_host_names(http):
    assert http.get("/api/settings", headers={"Host": "evil.example"}).status_code == 400
    assert http.get("/api/settings", headers={"Host": "evil.example:8765"}).json()["field"] == "host"
    for name in ("localhost", "127.0.0.1", "[::1]:8765"):
        assert http.get("/api/settings", headers={"Host": name}).status_code == 200, name


def test_a_token_is_required_on_every_request_when_set(tmp_path):
    with serve("--token", "s3cret-token", "--data-dir", str(tmp_path)) as served:
        assert served.url.endswith("/?token=s3cret-token")
        base = served.base
        for path in ("/", "/api/settings", "/static/app.js", "/docs", "/api/jobs"):
            assert httpx.get(base + path, timeout=TIMEOUT).status_code == 401, path
        wrong = httpx.get(f"{base}/api/settings?token=guess", timeout=TIMEOUT)
        assert wrong.status_code == 401 and wrong.json()["field"] == "token"
        assert httpx.post(f"{base}/api/scene", json={"polygon": polygon_geometry()},
                          timeout=TIMEOUT).status_code == 401
        with httpx.Client(timeout=TIMEOUT) as browser:  # keeps the cookie, as the page does
            page = browser.get(served.url)
            assert page.status_code == 200 and "set-cookie" in page.headers
            assert "HttpOnly" in page.headers["set-cookie"]
            assert browser.get(served.url.split("?")[0] + "api/settings").status_code == 200
        header = {"Authorization": "token s3cret-token"}
        assert httpx.get(f"{base}/api/settings", headers=header, timeout=TIMEOUT).status_code == 200


def test_bound_to_every_address_a_token_is_generated_and_required(tmp_path):
    with serve("--host", "0.0.0.0", "--data-dir", str(tmp_path)) as served:
        assert "?token=" in served.url
        token = served.url.split("?token=")[1]
        assert len(token) >= 24
        assert httpx.get(f"{served.base}/api/settings", timeout=TIMEOUT).status_code == 401
        ok = httpx.get(f"{served.base}/api/settings", params={"token": token}, timeout=TIMEOUT)
        assert ok.status_code == 200
        # Any Host name (the machine's address on the network), the token being the guard.
        assert httpx.get(f"{served.base}/api/settings", params={"token": token},
                         headers={"Host": "192.0.2.7:8765"}, timeout=TIMEOUT).status_code == 200
    with serve("--host", "0.0.0.0", "--no-token", "--data-dir", str(tmp_path)) as open_server:
        assert "?token=" not in open_server.url
        assert httpx.get(f"{open_server.base}/api/settings", timeout=TIMEOUT).status_code == 200
        assert "warning: --no-token" in open_server.stderr  # printed before the address


# --- 6. no file a client names is opened ------------------------------------------------------------------------


@pytest.mark.parametrize("section", ["model", "world"])
def test_model_and_world_file_paths_are_refused_alike_whether_they_exist_or_not(http, section):
    answers = []
    for path in ("/etc/hostname", "/proc/self/environ", "../../etc/hostname", "/no/such/file.json"):
        response = http.post("/api/search", json={"config": {section: {"file": path}}})
        refused(response, f"config.{section}.file", "opens no file")
        answers.append(response.json())
    assert all(a == answers[0] for a in answers)  # nothing tells which files exist


def test_a_declared_model_is_uploaded_as_json_and_runs(http, server, tmp_path, capsys):
    from rocsafe_dbn.cli.main import main
    from rocsafe_dbn.models.builders import search_model

    model = search_model(3, 3, 0.2, 0.15)
    model.save(tmp_path / "model.json")
    document = json.loads((tmp_path / "model.json").read_text())
    config = {"grid": {"rows": 3, "cols": 3}, "run": {"runs": 30, "block_size": 10, "seed": 1}}
    response = http.post("/api/search", json={"config": config, "model": document})
    assert response.status_code == 202, response.text
    job = wait_job(http, server.base, response.json()["job"])
    assert job["state"] == "done", job["error"]
    assert "model.json" in job["exports"] and job["params"]["config"]["model"]["file"] == "model.json"
    # The exported configuration names the exported model beside it and reproduces the result.
    (tmp_path / "search.toml").write_text(http.get(f"/api/jobs/{job['id']}/export/search.toml").text)
    (tmp_path / "model.json").write_bytes(http.get(f"/api/jobs/{job['id']}/export/model.json").content)
    capsys.readouterr()
    assert main(["simulate", str(tmp_path / "search.toml"), "--json", "--no-store"]) == 0
    assert json.loads(capsys.readouterr().out) == job["result"]
    # A malformed model is a 422 naming the field.
    refused(http.post("/api/search", json={"config": config, "model": {"variables": 3}}), "model")


# --- 7. drone files, seeds, flight times -----------------------------------------------------------------------


def test_a_deeply_nested_drone_file_is_422(http, server):
    deep = "x = " + "[" * 100_000 + "]" * 100_000 + "\n"
    refused(http.post("/api/drones", json={"toml": deep}), "toml")
    nested_tables = "x = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n"
    refused(http.post("/api/drones", json={"toml": nested_tables}), "toml")
    assert http.get("/api/settings").status_code == 200


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"seed": 2**70}, "seed", "less than or equal to"),
        ({"seed": -1}, "seed", "greater than or equal to 0"),
        ({"drones": [{"flight_time_s": 1}]}, "drones", "raise flight_time_s"),
        ({"drones": [{"flight_time_s": 1.0}]}, "drones", "raise flight_time_s"),
        ({"drones": [{"flight_time_s": 0.0}]}, "drones.0.flight_time_s", "greater than 0"),
        ({"time_limit_s": 1e9}, "time_limit_s", "less than or equal to 3600"),
    ],
)
def test_plan_numbers_are_checked_before_the_job_starts(http, points, change, field, words):
    refused(http.post("/api/plan", json={"points": points, "drones": 1, **change}), field, words)


def test_the_largest_seed_plans(http, points, server):
    body = {"points": points, "drones": 2, "method": "solver", "time_limit_s": 0.5, "seed": 2**63 - 1}
    response = http.post("/api/plan", json=body)
    assert response.status_code == 202, response.text
    assert wait_job(http, server.base, response.json()["job"])["state"] == "done"


def test_sigterm_stops_the_server_and_its_jobs(points, tmp_path):
    long = {"points": points, "drones": 2, "method": "solver", "time_limit_s": 300.0}
    with serve("--data-dir", str(tmp_path)) as served:
        with httpx.Client(base_url=served.base, timeout=TIMEOUT) as http:
            job = http.post("/api/plan", json=long).json()["job"]
            wait_state(http, served.base, job, "running")
            refused(http.post("/api/search", json={"config": {"grid": {"rows": 10**9, "cols": 10**9}}}),
                    "config.grid")
        family = served.children()
        folder = jobs_folder(tmp_path, served.process.pid)
        served.process.terminate()
        # The unchecked server ignored SIGTERM; uvicorn stops, then dies of the signal it caught.
        assert served.process.wait(60) in (0, -15)
        _, alive = psutil.wait_procs(family, timeout=20)
        assert not alive
        assert not folder.exists()  # the stop was clean: the job manager removed its files
