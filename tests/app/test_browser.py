"""The page in a real headless Chromium (Debian's chromium and chromium-driver).

One operator's session, in the order of the page: click a polygon, drag a vertex, grid
it, plan with two drones, search, download an export, reload the page from its address,
and see errors beside their fields. Every request the browser makes must go to the
local server. Screenshots are saved to ``tests/app/artifacts``.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
ARTIFACTS = Path(__file__).parent / "artifacts"
TIMEOUT_S = 120


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server():
    """``rocsafe-dbn serve`` on a free port, as an operator starts it."""
    port = _free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "rocsafe_dbn.cli.main", "serve", "--port", str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{base}/api/settings", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if process.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"the server did not start: {process.stdout.read() if process.stdout else ''}")
            time.sleep(0.2)
        yield base
    finally:
        process.terminate()
        process.wait(20)


@pytest.fixture(scope="module")
def browser():
    # Browser tests are part of the suite: a missing browser is a failure, never a skip.
    for binary in (CHROMIUM, CHROMEDRIVER):
        if not os.path.exists(binary):
            pytest.fail(f"{binary} is missing: apt-get install -y chromium chromium-driver")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    profile = tempfile.mkdtemp(prefix="rocsafe-chromium-")
    for argument in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                     "--disable-background-networking", "--disable-component-update", "--disable-sync",
                     "--window-size=1400,900", f"--user-data-dir={profile}"):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"performance": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.requested = []  # every URL the browser asked for, gathered by requests()
    requests(driver)  # the start-up page
    driver.requested.clear()
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def requests(driver) -> list[str]:
    """URLs requested since the last call (from Chrome's DevTools performance log)."""
    urls = []
    for entry in driver.get_log("performance"):
        message = json.loads(entry["message"])["message"]
        if message["method"] == "Network.requestWillBeSent":
            urls.append(message["params"]["request"]["url"])
    driver.requested.extend(urls)
    return urls


def assert_local_only(driver, base: str) -> None:
    requests(driver)
    local = urlsplit(base).netloc
    # Only network schemes reach a host (chrome://, data:, blob: are the browser's own).
    foreign = [u for u in driver.requested
               if urlsplit(u).scheme not in ("chrome", "data", "blob", "about") and urlsplit(u).netloc != local]
    assert not foreign, f"requests to other hosts: {foreign}"
    assert driver.requested, "the performance log recorded no request at all"


def until(driver, condition, what: str, timeout_s: float = TIMEOUT_S):
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(driver, timeout_s, poll_frequency=0.1).until(
        lambda d: condition(d), message=f"timed out waiting for {what}"
    )


def shot(driver, name: str) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    driver.save_screenshot(str(ARTIFACTS / f"{name}.png"))


def by_id(driver, element_id: str):
    from selenium.webdriver.common.by import By

    return driver.find_element(By.ID, element_id)


def count(driver, selector: str) -> int:
    from selenium.webdriver.common.by import By

    return len(driver.find_elements(By.CSS_SELECTOR, selector))


def fill(driver, element_id: str, value: str) -> None:
    element = by_id(driver, element_id)
    element.clear()
    element.send_keys(value)


def open_page(driver, url: str) -> None:
    driver.get(url)
    until(driver, lambda d: d.execute_script("return document.body.dataset.ready === 'true'"), "the page")


def test_operator_session(server, browser, tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    driver = browser
    open_page(driver, server + "/")
    # 1. scene: four clicks on the map, then drag the first vertex outwards.
    area_map = by_id(driver, "map")
    for dx, dy in [(-150, -90), (150, -90), (170, 100), (-140, 110)]:
        ActionChains(driver).move_to_element_with_offset(area_map, dx, dy).click().perform()
    until(driver, lambda d: "4 vertices, area" in by_id(d, "scene-info").text, "the scene's area")
    before = by_id(driver, "scene-info").text
    vertex = driver.find_elements(By.CSS_SELECTOR, ".vertex")[0]
    ActionChains(driver).drag_and_drop_by_offset(vertex, -40, -30).perform()
    until(driver, lambda d: by_id(d, "scene-info").text not in (before, "4 vertices"), "the new area")
    vertices = driver.execute_script("return state.vertices.map((p) => [p.lng, p.lat])")
    assert len(vertices) == 4
    shot(driver, "1-scene")

    # 2. grid: the points drawn are those the API makes of the page's polygon.
    fill(driver, "spacing-dy", "46")
    fill(driver, "spacing-dx", "50")
    by_id(driver, "btn-grid").click()
    until(driver, lambda d: "waypoints" in by_id(d, "grid-info").text, "the grid")
    polygon = {"type": "Polygon", "coordinates": [vertices + vertices[:1]]}
    expected = httpx.post(f"{server}/api/grid", json={"polygon": polygon, "spacing_m": [46, 50]}).json()
    n_points = len(expected["features"])
    assert count(driver, "path.waypoint") == n_points
    assert by_id(driver, "grid-info").text.startswith(f"{n_points} waypoints")
    shot(driver, "2-grid")

    # 4. plan with the two drones of the default fleet.
    assert count(driver, "#fleet tbody tr") == 2
    by_id(driver, "method").send_keys("nearest")
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: count(d, "path.route") == 2, "two routes on the map")
    assert count(driver, "path.route-0") == 1 and count(driver, "path.route-1") == 1
    assert count(driver, "#plan-table tbody tr") == 2
    job_id = driver.current_url.split("job=")[1]
    plan = httpx.get(f"{server}/api/jobs/{job_id}").json()
    assert plan["kind"] == "plan" and plan["state"] == "done"
    assert f"{plan['result']['longest_time_s']:.1f} s" in by_id(driver, "plan-summary").text
    shot(driver, "4-plan")

    # 5. a small search on the surveyed grid.
    fill(driver, "runs", "30")
    by_id(driver, "btn-search").click()
    until(driver, lambda d: count(d, "#search-table tbody tr") == 2, "the search results", 300)
    assert count(driver, "svg.ttd-histogram") == 2
    search_id = [p.split("=")[1] for p in urlsplit(driver.current_url).query.split("&")][1]
    search = httpx.get(f"{server}/api/jobs/{search_id}").json()
    assert count(driver, "rect.belief-cell") == len(search["view"]["cells"])
    assert count(driver, "circle.target") >= 1
    by_id(driver, "btn-play").click()
    until(driver, lambda d: int(by_id(d, "replay-step").get_attribute("value")) > 0, "the replay")
    shot(driver, "5-search")

    # 6. export: download the routes and compare with the API's file.
    driver.execute_cdp_cmd("Page.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(tmp_path)})
    driver.find_element(By.LINK_TEXT, "plan: routes.geojson").click()
    until(driver, lambda d: (tmp_path / "routes.geojson").exists(), "the download")
    until(driver, lambda d: (tmp_path / "routes.geojson").stat().st_size > 0, "the download's content")
    downloaded = json.loads((tmp_path / "routes.geojson").read_text())
    assert downloaded == httpx.get(f"{server}/api/jobs/{job_id}/export/routes.geojson").json()
    shot(driver, "6-exports")

    # The state survives a reload from the address.
    address = driver.current_url
    open_page(driver, address)
    until(driver, lambda d: count(d, "path.route") == 2, "the routes after the reload")
    assert count(driver, "path.waypoint") == n_points
    assert count(driver, "#search-table tbody tr") == 2
    assert by_id(driver, "runs").get_attribute("value") == "30"
    assert count(driver, ".vertex") == 4
    shot(driver, "7-reloaded")

    # The exported map opens offline-ready: its own copy of Leaflet, the routes drawn.
    driver.get(f"{server}/api/jobs/{job_id}/export/map.html")
    until(driver, lambda d: count(d, "#plan-data") == 1, "the exported map page")
    until(driver, lambda d: count(d, "path.leaflet-interactive") >= 2 + n_points, "the exported map's layers")
    assert count(driver, "script[src], link[href]") == 0
    shot(driver, "8-exported-map")
    assert_local_only(driver, server)


def test_errors_show_beside_their_fields(server, browser, tmp_path):
    driver = browser
    open_page(driver, server + "/")
    # A scene loaded from a GeoJSON file: the source's triangle.
    triangle = [[-9.0671226391, 53.2781933786], [-9.0610624609, 53.2782526061],
                [-9.06409255, 53.2803800539], [-9.0671226391, 53.2781933786]]
    path = tmp_path / "triangle.geojson"
    path.write_text(json.dumps({"type": "Feature", "properties": {},
                                "geometry": {"type": "Polygon", "coordinates": [triangle]}}))
    by_id(driver, "polygon-file").send_keys(str(path))
    until(driver, lambda d: "3 vertices, area" in by_id(d, "scene-info").text, "the loaded scene")

    fill(driver, "spacing-dy", "0")
    by_id(driver, "btn-grid").click()
    until(driver, lambda d: "spacing" in by_id(d, "err-spacing_m").text, "the spacing error")
    fill(driver, "spacing-dy", "23")
    by_id(driver, "btn-grid").click()
    until(driver, lambda d: by_id(d, "err-spacing_m").text == "" and "waypoints" in by_id(d, "grid-info").text,
          "the grid")

    speed = driver.find_element("css selector", "#fleet tbody tr input[name=speed_m_s]")
    speed.clear()
    speed.send_keys("fast")
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: "drones.0.speed_m_s" in by_id(d, "err-drones").text, "the drone error")

    fill(driver, "runs", "many")
    by_id(driver, "btn-search").click()
    until(driver, lambda d: "run.runs" in by_id(d, "err-config").text, "the configuration error")
    shot(driver, "9-errors")
    assert_local_only(driver, server)
