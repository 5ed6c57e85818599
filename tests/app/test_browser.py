"""The page in a real headless Chromium (Debian's chromium and chromium-driver).

One operator's session, in the order of the page: click a polygon, drag a vertex, grid
it, plan with two drones, search, download an export, reload the page from its address,
and see errors beside their fields. Then what the operator meets besides: the page's state
following the scene, the altitude, the routes' legend, arrows and sortie breaks, the belief
map's scale, drones and replay speed, the histograms' axes, plain messages, distinct
download names and polygon holes. Every request the browser makes must go to the local
server, and the browser's console must stay free of errors. Screenshots are saved to
``tests/app/artifacts``.
"""

from __future__ import annotations

import itertools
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
    options.set_capability("goog:loggingPrefs", {"performance": "ALL", "browser": "ALL"})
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


# --- what the operator meets besides (issue: state, altitude, legend, belief map, messages) ---

# The source's rectangle (lon, lat), closed, and a square hole in its middle.
RECTANGLE = [[-9.0671226391, 53.2781933786], [-9.067182416, 53.2803800539], [-9.0611222377, 53.2804392784],
             [-9.0610624609, 53.2782526061], [-9.0671226391, 53.2781933786]]
HOLE = [[-9.0652, 53.2788], [-9.0630, 53.2788], [-9.0630, 53.2798], [-9.0652, 53.2798], [-9.0652, 53.2788]]


def console_errors(driver) -> list[str]:
    """Errors the page logged to the browser's console since the last call (an SVG attribute
    refused, a script error), leaving out the 4xx answers the tests ask for on purpose."""
    return [e["message"] for e in driver.get_log("browser")
            if e["level"] == "SEVERE" and e.get("source") != "network"]


def load_polygon(driver, tmp_path, rings, name="scene.geojson") -> None:
    path = tmp_path / name
    path.write_text(json.dumps({"type": "Polygon", "coordinates": rings}))
    by_id(driver, "polygon-file").send_keys(str(path))
    until(driver, lambda d: "area" in by_id(d, "scene-info").text, "the loaded scene")


def grid_count(server: str, rings, spacing) -> int:
    """Waypoints the API makes of a polygon (the reference for what the page drew or sent)."""
    response = httpx.post(f"{server}/api/grid", json={"polygon": {"type": "Polygon", "coordinates": rings},
                                                       "spacing_m": spacing})
    assert response.status_code == 200, response.text
    return len(response.json()["features"])


def page_rings(driver) -> list:
    return driver.execute_script("return polygonGeometry().coordinates")


def plan_job(driver, server: str) -> dict:
    job_id = driver.execute_script("return state.plan && state.plan.id")
    assert job_id, "no plan on the page"
    return httpx.get(f"{server}/api/jobs/{job_id}").json()


def planned_waypoints(driver, server: str) -> int:
    return sum(len(r["waypoints"]) for r in plan_job(driver, server)["result"]["routes"])


def export_links(driver) -> list[str]:
    from selenium.webdriver.common.by import By

    return [a.text for a in driver.find_elements(By.CSS_SELECTOR, "#exports a")]


def test_state_follows_the_scene(server, browser, tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    driver = browser
    open_page(driver, server + "/")
    console_errors(driver)
    load_polygon(driver, tmp_path, [RECTANGLE])
    fill(driver, "spacing-dy", "46")
    fill(driver, "spacing-dx", "50")
    by_id(driver, "btn-grid").click()
    until(driver, lambda d: count(d, "path.waypoint") > 0, "the grid")
    by_id(driver, "method").send_keys("nearest")
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: count(d, "path.route") == 2, "the routes")
    assert any(t.startswith("plan: ") for t in export_links(driver))

    # Clear: the grid, the routes, the plan's table and its export links go; so does the address.
    by_id(driver, "btn-clear-scene").click()
    assert count(driver, "path.waypoint") == 0 and count(driver, "path.route") == 0
    assert count(driver, "#plan-table tr") == 0 and export_links(driver) == []
    assert "job=" not in driver.current_url
    assert "grid it again" in by_id(driver, "grid-info").text
    assert by_id(driver, "route-legend").get_attribute("hidden") is not None

    # Plan on a scene with no grid grids it first, and says so; the routes cover that grid.
    load_polygon(driver, tmp_path, [RECTANGLE])
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: count(d, "path.route") == 2, "the routes after a re-grid")
    assert "Gridded the scene first" in by_id(driver, "plan-note").text
    rectangle_points = grid_count(server, [RECTANGLE], [46, 50])
    assert count(driver, "path.waypoint") == rectangle_points
    assert planned_waypoints(driver, server) == rectangle_points

    # Dragging a vertex outwards: the old grid and routes go, and Plan plans the new scene's grid.
    vertex = driver.find_elements(By.CSS_SELECTOR, ".vertex")[0]
    ActionChains(driver).drag_and_drop_by_offset(vertex, -60, 40).perform()
    until(driver, lambda d: count(d, "path.waypoint") == 0 and count(d, "path.route") == 0, "the stale grid dropped")
    assert export_links(driver) == []
    rings = page_rings(driver)
    dragged_points = grid_count(server, rings, [46, 50])
    assert dragged_points != rectangle_points, "the drag must change the grid for this test to mean anything"
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: count(d, "path.route") == 2, "the routes of the new scene")
    assert planned_waypoints(driver, server) == dragged_points
    assert count(driver, "path.waypoint") == dragged_points

    # A spacing typed but not gridded: Plan grids at the spacing shown.
    fill(driver, "spacing-dx", "100")
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: "spacing changed" in by_id(d, "plan-note").text, "the re-grid note")
    coarse = grid_count(server, rings, [46, 100])
    until(driver, lambda d: count(d, "path.route") == 2 and planned_waypoints(d, server) == coarse,
          "the routes of the coarser grid")

    # Editing the scene while a plan runs: its routes are of the old grid and are not drawn.
    by_id(driver, "method").send_keys("solver")
    fill(driver, "time-limit", "3")
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: "running" in by_id(d, "plan-status").text or "queued" in by_id(d, "plan-status").text,
          "the plan job")
    ActionChains(driver).move_to_element_with_offset(by_id(driver, "map"), -380, 300).click().perform()
    until(driver, lambda d: "grid changed while this plan ran" in by_id(d, "err-plan").text, "the stale result refused")
    assert count(driver, "path.route") == 0 and export_links(driver) == []
    shot(driver, "10-scene-state")
    assert console_errors(driver) == []
    assert_local_only(driver, server)


def mercator_angle(a, b) -> float:
    """Screen angle (degrees, clockwise from east, y down) of the leg a -> b ([lon, lat]) on
    a Web Mercator map: x = lon, y = ln tan(pi/4 + lat/2), both in radians."""
    import math

    def y(lat):
        return math.log(math.tan(math.pi / 4 + math.radians(lat) / 2))

    return math.degrees(math.atan2(-(y(b[1]) - y(a[1])), math.radians(b[0] - a[0])))


def test_altitude_legend_arrows_and_sortie_breaks(server, browser, tmp_path):
    import csv
    import io
    import zipfile

    from selenium.webdriver.common.by import By

    driver = browser
    open_page(driver, server + "/")
    console_errors(driver)
    load_polygon(driver, tmp_path, [RECTANGLE])
    fill(driver, "spacing-dy", "46")
    fill(driver, "spacing-dx", "50")
    # Batteries too small for one flight over half the grid: each drone flies several sorties.
    for row in driver.find_elements(By.CSS_SELECTOR, "#fleet tbody tr"):
        for name, value in (("flight_time_s", "300"), ("recharge_time_s", "60")):
            box = row.find_element(By.CSS_SELECTOR, f"input[name={name}]")
            box.clear()
            box.send_keys(value)
    by_id(driver, "method").send_keys("nearest")
    fill(driver, "altitude", "45")
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: count(d, "path.route") == 2, "the routes")
    plan = plan_job(driver, server)
    assert plan["params"]["altitude_m"] == 45

    # The exported waypoint files fly at the altitude typed (QGC WPL 110: altitude is column 11).
    wpl = zipfile.ZipFile(io.BytesIO(httpx.get(f"{server}/api/jobs/{plan['id']}/export/wpl.zip").content))
    altitudes = set()
    for name in wpl.namelist():
        for line in wpl.read(name).decode().splitlines()[1:]:
            fields = line.split("\t")
            if fields[0] != "0" and fields[3] == "16":  # MAV_CMD_NAV_WAYPOINT (item 0 is home)
                altitudes.add(float(fields[10]))
    assert altitudes == {45.0}

    # The legend: one line per drone, in the colour of its route.
    legend = by_id(driver, "route-legend")
    assert legend.is_displayed()
    swatches = driver.execute_script(
        "return [...document.querySelectorAll('#route-legend .swatch')].map((s) => getComputedStyle(s).backgroundColor)")
    for d in (0, 1):
        assert f"drone {d}:" in legend.text
        stroke = driver.find_element(By.CSS_SELECTOR, f"path.route-{d}").get_attribute("stroke")
        rgb = tuple(int(stroke[i:i + 2], 16) for i in (1, 3, 5))
        assert swatches[d] == f"rgb({rgb[0]}, {rgb[1]}, {rgb[2]})"
    for words in ("direction of flight", "to and from the depot", "back to recharge"):
        assert words in legend.text

    # Arrows: one per leg, in flying order, pointing from each stop to the next of routes.csv.
    rows = list(csv.DictReader(io.StringIO(httpx.get(f"{server}/api/jobs/{plan['id']}/export/routes.csv").text)))
    sorties: dict[tuple[int, int], list] = {}
    for r in sorted(rows, key=lambda r: (int(r["drone"]), int(r["sortie"]), int(r["step"]))):
        sorties.setdefault((int(r["drone"]), int(r["sortie"])), []).append(r)
    arrows = driver.execute_script(
        "return [...document.querySelectorAll('.arrow')].map((a) => [Number(a.dataset.drone), Number(a.dataset.angle)])")
    breaks = driver.execute_script(
        "return [...document.querySelectorAll('.sortie-break')].map((b) => [Number(b.dataset.drone),"
        " Number(b.dataset.lat), Number(b.dataset.lon)])")
    several = 0
    for d in (0, 1):
        stops = [[(float(r["lon"]), float(r["lat"])) for r in sorties[key]] for key in sorted(sorties) if key[0] == d]
        expected = [mercator_angle(a, b) for path in stops for a, b in itertools.pairwise(path)]
        got = [angle for drone, angle in arrows if drone == d]
        assert len(got) == len(expected)
        for g, e in zip(got, expected):
            assert abs((g - e + 180) % 360 - 180) < 0.05
        # A sortie break where each sortie but the last ends (its last waypoint before the depot).
        ends = [(path[-2][1], path[-2][0]) for path in stops[:-1]]
        marks = [(lat, lon) for drone, lat, lon in breaks if drone == d]
        # (pytest.approx takes no nested sequences: compare the flattened coordinates.)
        assert len(marks) == len(ends)
        assert [x for mark in marks for x in mark] == pytest.approx(
            [x for end in ends for x in end], abs=1e-9)
        several += len(stops) > 1
    assert several, "the batteries must force a second sortie for this test to mean anything"
    assert driver.find_element(By.CSS_SELECTOR, "path.transit-0").get_attribute("stroke-dasharray")
    shot(driver, "11-routes-legend")
    assert console_errors(driver) == []
    assert_local_only(driver, server)


def luminance(rgb: str) -> float:
    r, g, b = (int(v) for v in rgb[rgb.index("(") + 1:-1].split(","))
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def show_frame(driver, frame: int) -> None:
    driver.execute_script("const s = $('replay-step'); s.value = arguments[0]; s.dispatchEvent(new Event('input'))",
                          frame)


def replay_beliefs(server: str, job_id: str, index: int, replay: dict) -> list:
    """Every frame of a replay: those sent with the job, and the others page by page where the
    server pages replays (``frames`` is then their count)."""
    beliefs = list(replay["belief"])
    total = replay["frames"] if isinstance(replay.get("frames"), int) else len(beliefs)
    while len(beliefs) < total:
        page = httpx.get(f"{server}/api/jobs/{job_id}/replays/{index}", params={"start": len(beliefs)}).json()
        assert page["belief"], page
        beliefs.extend(page["belief"])
    return beliefs


def test_belief_map_scale_drones_speed_and_histograms(server, browser):
    from selenium.webdriver.support.ui import Select

    driver = browser
    open_page(driver, server + "/")  # no scene: the 10 x 10 grid
    console_errors(driver)
    fill(driver, "agents", "2")
    fill(driver, "runs", "30")
    by_id(driver, "btn-search").click()
    until(driver, lambda d: count(d, "#search-table tbody tr") == 2, "the search results", 300)
    job = httpx.get(f"{server}/api/jobs/{driver.execute_script('return state.search.id')}").json()
    view = job["view"]
    replay = view["replays"][0]
    beliefs = replay_beliefs(server, job["id"], 0, replay)
    rows = max(r for r, _ in view["cells"]) + 1
    top = max(max(frame) for frame in beliefs)

    # The colourbar runs from 0 to the largest belief of the whole run (of every step, where a
    # long run's frames are thinned: at least that of the frames kept).
    ticks = driver.execute_script(
        "return [...document.querySelectorAll('#belief-colourbar .colourbar-tick')].map((t) => Number(t.dataset.value))")
    assert ticks[0] == 0 and ticks[-1] == pytest.approx(replay.get("belief_max", top), rel=1e-3)
    assert ticks[-1] >= top * (1 - 1e-3)

    last = len(replay["steps"]) - 1
    colours: dict[float, str] = {}
    darkest = {}
    for frame in (0, last // 2, last):
        show_frame(driver, frame)
        cells = driver.execute_script(
            "return [...document.querySelectorAll('rect.belief-cell')].map((r) => [Number(r.dataset.belief),"
            " r.getAttribute('fill')])")
        assert [b for b, _ in cells] == beliefs[frame]
        for belief, fill_colour in cells:
            # One scale for every frame: a belief has the same colour whenever it occurs.
            assert colours.setdefault(belief, fill_colour) == fill_colour
        darkest[frame] = min(luminance(f) for _, f in cells)
        # The drones, each inside the square of its cell at that step.
        drones = driver.execute_script(
            "return [...document.querySelectorAll('circle.drone')].map((c) => [Number(c.getAttribute('cx')),"
            " Number(c.getAttribute('cy'))])")
        assert len(drones) == 2
        for (cx, cy), cell in zip(drones, replay["positions"][frame]):
            r, c = view["cells"][cell]
            assert c <= cx <= c + 1 and rows - 1 - r <= cy <= rows - r
    # More belief, darker; the first step (a near-uniform belief) is not drawn as a peak.
    ordered = sorted(colours)
    assert all(luminance(colours[a]) >= luminance(colours[b]) for a, b in itertools.pairwise(ordered))
    assert darkest[0] > darkest[last]

    # The replay speed: playing at 10 steps/s, pausing stops it; at 5000 it runs to the end.
    show_frame(driver, 0)
    Select(by_id(driver, "replay-speed")).select_by_value("10")
    by_id(driver, "btn-play").click()
    until(driver, lambda d: int(by_id(d, "replay-step").get_attribute("value")) > 0, "the replay moving")
    by_id(driver, "btn-play").click()
    paused = by_id(driver, "replay-step").get_attribute("value")
    time.sleep(0.5)
    assert by_id(driver, "replay-step").get_attribute("value") == paused
    assert by_id(driver, "btn-play").text == "Play"
    Select(by_id(driver, "replay-speed")).select_by_value("5000")
    by_id(driver, "btn-play").click()
    until(driver, lambda d: by_id(d, "replay-step").get_attribute("value") == str(last)
          and by_id(d, "btn-play").text == "Play", "the replay at its end")

    # Histograms: bars as tall as their counts on a y axis from 0, no negative heights.
    histograms = driver.execute_script("""
        return [...document.querySelectorAll('svg.ttd-histogram')].map((svg) => ({
          bars: [...svg.querySelectorAll('rect')].map((r) => [Number(r.dataset.count), Number(r.getAttribute('height'))]),
          yTicks: [...svg.querySelectorAll('text.y-tick')].map((t) => [Number(t.textContent), Number(t.getAttribute('y'))]),
          xTicks: svg.querySelectorAll('text.x-tick').length}))""")
    assert len(histograms) == len(view["histograms"]) == 2
    for drawn, data in zip(histograms, view["histograms"]):
        assert [c for c, _ in drawn["bars"]] == [c for c in data["counts"] if c > 0]
        assert all(h > 0 for _, h in drawn["bars"])
        per_run = {round(h / c, 6) for c, h in drawn["bars"]}
        assert len(per_run) == 1  # heights proportional to counts
        values = [v for v, _ in drawn["yTicks"]]
        assert values[0] == 0 and values == sorted(values) and values[-1] >= max(data["counts"])
        # The tick labelled v sits as far above the 0 tick as a bar of v runs is tall.
        base = drawn["yTicks"][0][1]
        for v, y in drawn["yTicks"][1:]:
            assert base - y == pytest.approx(v * per_run.copy().pop(), abs=0.01)
        assert drawn["xTicks"] >= 2
    shot(driver, "12-belief-map")
    assert console_errors(driver) == []
    assert_local_only(driver, server)


def test_messages_download_names_and_holes(server, browser, tmp_path):
    from selenium.webdriver.common.by import By

    driver = browser
    open_page(driver, server + "/")
    console_errors(driver)
    # Grid with no polygon says so.
    by_id(driver, "btn-grid").click()
    until(driver, lambda d: by_id(d, "err-polygon").text != "", "the no-polygon message")
    assert "Draw a polygon first" in by_id(driver, "err-polygon").text
    assert "exterior ring" not in by_id(driver, "err-polygon").text

    # A spacing wider than the scene: one waypoint, and a warning.
    load_polygon(driver, tmp_path, [RECTANGLE])
    fill(driver, "spacing-dy", "100000")
    fill(driver, "spacing-dx", "100000")
    by_id(driver, "btn-grid").click()
    until(driver, lambda d: "1 waypoint on" in by_id(d, "grid-info").text, "the one-waypoint grid")
    assert "Only 1 waypoint" in by_id(driver, "grid-warning").text

    # An error of one section goes with an action in another.
    fill(driver, "spacing-dy", "0")
    by_id(driver, "btn-grid").click()
    until(driver, lambda d: "spacing" in by_id(d, "err-spacing_m").text, "the spacing error")
    by_id(driver, "btn-add-drone").click()
    assert by_id(driver, "err-spacing_m").text == ""
    speed = driver.find_element(By.CSS_SELECTOR, "#fleet tbody tr input[name=speed_m_s]")
    speed.clear()
    speed.send_keys("fast")
    fill(driver, "spacing-dy", "46")
    fill(driver, "spacing-dx", "50")
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: "drones.0.speed_m_s" in by_id(d, "err-drones").text, "the drone error")
    by_id(driver, "btn-grid").click()
    until(driver, lambda d: by_id(d, "err-drones").text == "" and "waypoints" in by_id(d, "grid-info").text,
          "the drone error cleared by the grid")
    speed.clear()
    speed.send_keys("5")
    for button in driver.find_elements(By.CSS_SELECTOR, "#fleet tbody tr button[title='remove this drone']")[2:]:
        button.click()

    # A plan and a search both export points.geojson: saved under distinct names.
    by_id(driver, "method").send_keys("nearest")
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: count(d, "path.route") == 2, "the routes")
    fill(driver, "runs", "20")
    by_id(driver, "btn-search").click()
    until(driver, lambda d: count(d, "#search-table tbody tr") == 2, "the search results", 300)
    names = driver.execute_script("return [...document.querySelectorAll('#exports a')].map((a) => a.download)")
    assert len(names) == len(set(names)) and "points.geojson" in names and "search-points.geojson" in names
    driver.execute_cdp_cmd("Page.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(tmp_path)})
    for text, name in (("plan: points.geojson", "points.geojson"),
                       ("search: search-points.geojson", "search-points.geojson")):
        # Chrome holds back a page's second download (it asks first): one per page load.
        open_page(driver, driver.current_url)
        until(driver, lambda d: count(d, "#exports a") > 0, "the export links")
        driver.find_element(By.LINK_TEXT, text).click()
        until(driver, lambda d, n=name: (tmp_path / n).exists() and (tmp_path / n).stat().st_size > 0, name)
    plan_id = driver.execute_script("return state.plan.id")
    search_id = driver.execute_script("return state.search.id")
    assert json.loads((tmp_path / "points.geojson").read_text()) == \
        httpx.get(f"{server}/api/jobs/{plan_id}/export/points.geojson").json()
    assert json.loads((tmp_path / "search-points.geojson").read_text()) == \
        httpx.get(f"{server}/api/jobs/{search_id}/export/points.geojson").json()
    assert console_errors(driver) == []

    # A polygon with a hole: measured, gridded and planned with it, drawn with it, kept on reload.
    load_polygon(driver, tmp_path, [RECTANGLE, HOLE], "holed.geojson")
    until(driver, lambda d: "vertices, area" in by_id(d, "scene-info").text, "the holed scene's area")
    full = httpx.post(f"{server}/api/scene", json={"polygon": {"type": "Polygon", "coordinates": [RECTANGLE]}}).json()
    holed = httpx.post(f"{server}/api/scene",
                       json={"polygon": {"type": "Polygon", "coordinates": [RECTANGLE, HOLE]}}).json()
    assert holed["area_m2"] < full["area_m2"]
    until(driver, lambda d: f"({round(holed['area_m2'])} m²)" in by_id(d, "scene-info").text, "the holed area")
    assert page_rings(driver) == [RECTANGLE, HOLE]
    scene_path = driver.find_element(By.CSS_SELECTOR, "path.scene").get_attribute("d")
    assert scene_path.count("M") == 2  # the exterior and the hole, one sub-path each
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: count(d, "path.route") == 2, "the routes around the hole")
    holed_points = grid_count(server, [RECTANGLE, HOLE], [46, 50])
    assert holed_points < grid_count(server, [RECTANGLE], [46, 50])
    assert count(driver, "path.waypoint") == holed_points
    plan = plan_job(driver, server)
    exported = httpx.get(f"{server}/api/jobs/{plan['id']}/export/polygon.geojson").json()
    assert len(exported["geometry"]["coordinates"]) == 2
    open_page(driver, driver.current_url)
    until(driver, lambda d: count(d, "path.route") == 2, "the routes after the reload")
    assert driver.find_element(By.CSS_SELECTOR, "path.scene").get_attribute("d").count("M") == 2
    assert len(page_rings(driver)) == 2
    shot(driver, "13-messages-holes")
    assert console_errors(driver) == []
    assert_local_only(driver, server)
