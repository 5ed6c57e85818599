"""A bounded load test of ``rocsafe-dbn serve`` on 127.0.0.1: 20 clients at once, each making
20 grids and 5 plans and cancelling one plan mid-way; no error, and the server's memory back
within 20 % of where it was before the load once the jobs are over."""

from __future__ import annotations

import gc
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from conftest import polygon_geometry
from live import serve, wait_job

CLIENTS = 20
GRIDS = 20
PLANS = 5
CANCELLED = 2  # each client's third plan is cancelled as soon as it is accepted

# Spacings of the client's grids (a few sizes, so the answers differ).
SPACINGS = [(40 + k % 4 * 5, 45 + k % 3 * 5) for k in range(GRIDS)]


def _client(base: str, index: int, errors: list[str], lock: threading.Lock) -> int:
    done = 0
    with httpx.Client(base_url=base, timeout=httpx.Timeout(120.0)) as http:
        def fail(what: str, response: httpx.Response) -> None:
            with lock:
                errors.append(f"client {index}: {what}: {response.status_code} {response.text[:200]}")

        points = None
        for dy, dx in SPACINGS:
            response = http.post("/api/grid", json={"polygon": polygon_geometry(), "spacing_m": [dy, dx]})
            if response.status_code != 200:
                fail("grid", response)
                continue
            points = response.json()
            done += 1
        if points is None:
            return done
        for plan in range(PLANS):
            method = "solver" if plan == CANCELLED else "nearest"
            body = {"points": points, "drones": 1 + plan % 2, "method": method, "time_limit_s": 30.0}
            response = http.post("/api/plan", json=body)
            if response.status_code != 202:
                fail("plan", response)
                continue
            job_id = response.json()["job"]
            if plan == CANCELLED:
                time.sleep(0.2)  # queued or running: either is cancelled mid-way
                cancelled = http.delete(f"/api/jobs/{job_id}")
                if cancelled.status_code != 200 or cancelled.json()["state"] != "cancelled":
                    fail("cancel", cancelled)
                continue
            job = wait_job(http, base, job_id, timeout_s=300)
            if job["state"] != "done" or not job["result"]["routes"]:
                with lock:
                    errors.append(f"client {index}: plan {job_id} {job['state']}: {job['error']}")
            else:
                done += 1
    return done


@pytest.mark.slow
def test_twenty_clients_of_grids_and_plans_with_cancels(tmp_path):
    with serve("--data-dir", str(tmp_path)) as served:
        base = served.base
        # Warm up what every request path allocates once (imports, the thread pool, a job).
        with ThreadPoolExecutor(CLIENTS) as pool:
            list(pool.map(lambda _: httpx.post(f"{base}/api/grid", timeout=60, json={
                "polygon": polygon_geometry(), "spacing_m": [46, 50]}).status_code, range(CLIENTS)))
        with httpx.Client(base_url=base, timeout=60) as http:
            points = http.post("/api/grid", json={"polygon": polygon_geometry(), "spacing_m": [46, 50]}).json()
            warm = http.post("/api/plan", json={"points": points, "drones": 1, "method": "nearest"}).json()
            assert wait_job(http, base, warm["job"])["state"] == "done"
        gc.collect()
        time.sleep(1.0)
        before = served.rss()

        errors: list[str] = []
        lock = threading.Lock()
        with ThreadPoolExecutor(CLIENTS) as pool:
            counts = list(pool.map(lambda k: _client(base, k, errors, lock), range(CLIENTS)))
        assert not errors, "\n".join(errors[:20])
        # Every grid and every plan that was not cancelled answered.
        assert counts == [GRIDS + PLANS - 1] * CLIENTS

        with httpx.Client(base_url=base, timeout=60) as http:
            listed = http.get("/api/jobs").json()
            states = [j["state"] for j in listed]
            assert states.count("cancelled") == CLIENTS and states.count("done") == CLIENTS * (PLANS - 1) + 1
            assert http.get("/api/settings").status_code == 200
        time.sleep(1.0)
        after = served.rss()
        print(f"server RSS {before / 2**20:.0f} MiB before the load, {after / 2**20:.0f} MiB after")
        assert after <= 1.2 * before, f"RSS {before / 2**20:.0f} MiB before, {after / 2**20:.0f} MiB after"
        # No worker is left once the jobs are over: the workers are the fork server's
        # children, and it has none left (the server's own children are the fork server and
        # multiprocessing's resource tracker).
        family = [p for p in served.children() if p.is_running()]
        assert all(p.ppid() == served.process.pid for p in family), family
