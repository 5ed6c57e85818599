"""The live page in a real headless Chromium (Debian's chromium and chromium-driver): start a
session, enter readings with the form and with the keys, and see the belief, the drones' next
cells and the decision change as the API computes them; reload from the address. A session on
surveyed lat/lon points draws all that on the Leaflet map instead, with the scale's colourbar."""

from __future__ import annotations

import json
import math

import httpx
import pytest
from conftest import polygon_geometry
from live import serve
from live_script import config, expected
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from test_browser import (
    assert_local_only,
    browser,
    by_id,
    console_errors,
    count,
    fill,
    open_page,
    shot,
    until,
)

__all__ = ["browser"]  # the fixture, imported from the page's own browser tests


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with serve("--data-dir", str(tmp_path_factory.mktemp("data"))) as served:
        yield served.base


def shown_p(driver) -> str:
    return by_id(driver, "live-p").text


def readings_shown(driver) -> int:
    return int(by_id(driver, "live-count").text)


def test_enter_readings_and_see_the_belief_and_decision_change(server, browser):
    driver = browser
    open_page(driver, server + "/")
    driver.find_element(By.ID, "link-live").click()
    until(driver, lambda d: d.execute_script("return document.body.dataset.ready === 'true'"), "the live page")
    console_errors(driver)
    fill(driver, "live-config", json.dumps(config(2)))
    fill(driver, "live-starts", "0,35")
    by_id(driver, "btn-live-start").click()
    until(driver, lambda d: by_id(d, "live-session").text.startswith("session "), "the session")
    session = driver.current_url.split("#", 1)[1]
    assert shown_p(driver) == "0.5000" and by_id(driver, "live-decision").text == "continue"
    assert count(driver, "rect.cell") == 36 and count(driver, "circle.drone") == 2
    assert count(driver, "path.next") == 2
    shot(driver, "live-1-start")

    # The form: drone 1 reads 1 at cell 14.
    by_id(driver, "reading-drone").send_keys("1")
    fill(driver, "reading-cell", "14")
    fill(driver, "reading-time", "1.5")
    by_id(driver, "reading-1").click()
    by_id(driver, "btn-reading").click()
    until(driver, lambda d: readings_shown(d) == 1, "the first reading")
    script = [(1, 14, 1, 1.5)]
    want = expected(script, 2)
    assert shown_p(driver) == f"{want[-1]['p_present']:.4f}" != "0.5000"
    # The belief drawn: cell 14 is now the most probable, outlined and darkest.
    best = driver.find_element(By.CSS_SELECTOR, "rect.best")
    assert best.get_attribute("data-cell") == "14"
    beliefs = [float(r.get_attribute("data-belief")) for r in driver.find_elements(By.CSS_SELECTOR, "rect.cell")]
    assert beliefs == pytest.approx(want[-1]["belief"][:-1].tolist(), abs=1e-12)
    next_cells = [int(m.get_attribute("data-cell")) for m in driver.find_elements(By.CSS_SELECTOR, "path.next")]
    assert next_cells == httpx.get(f"{server}/api/live/{session}").json()["state"]["next_cells"] == [14, 14]
    shot(driver, "live-2-form")

    # The keys: 1 for the chosen drone (still 1) at its next cell (14), until the test accepts presence.
    driver.find_element(By.TAG_NAME, "body").click()
    while by_id(driver, "live-decision").text == "continue":
        n = readings_shown(driver)
        assert n < 10, "no decision after ten readings of 1 at cell 14"
        driver.find_element(By.TAG_NAME, "body").send_keys("1")
        until(driver, lambda d, n=n: readings_shown(d) == n + 1, "the reading of the key")
        script.append((1, 14, 1, script[-1][3] + 1.0))
    want = expected(script, 2)
    assert want[-1]["decision"] == "present" and want[-2]["decision"] == "continue"
    assert shown_p(driver) == f"{want[-1]['p_present']:.4f}"
    assert by_id(driver, "live-found").text == "14"
    assert "present" in by_id(driver, "live-decision").get_attribute("class")
    log = httpx.get(f"{server}/api/live/{session}").json()["log"]
    assert [(e["drone"], e["cell"], e["reading"]) for e in log] == [r[:3] for r in script]
    assert count(driver, "#live-log tbody tr") == len(script)
    shot(driver, "live-3-decision")

    # d chooses the next drone; a bad cell is refused beside the form.
    driver.find_element(By.TAG_NAME, "body").send_keys("d")
    assert by_id(driver, "reading-drone").get_attribute("value") == "0"
    fill(driver, "reading-cell", "99")
    by_id(driver, "reading-cell").send_keys(Keys.ENTER)
    until(driver, lambda d: "outside 0..35" in by_id(d, "err-reading").text, "the refusal")
    assert readings_shown(driver) == len(script)

    # The address reopens the session.
    shown = shown_p(driver)
    open_page(driver, driver.current_url)
    until(driver, lambda d: readings_shown(d) == len(script), "the session after the reload")
    assert shown_p(driver) == shown and by_id(driver, "live-decision").text == "present"
    assert [e for e in console_errors(driver) if "422" not in e] == []
    assert_local_only(driver, server)


# The page's colour scale, written out from its description in docs/howto/live-search.md: the
# main page's five stops (white to dark red) spread evenly over log10(belief) from the decade at
# or below 0.1 / cells (the bottom, white) up to 1 (dark red), each channel rounded to an integer.
STOPS = [(255, 255, 255), (252, 187, 161), (251, 106, 74), (203, 24, 29), (103, 0, 13)]


def decade_below(cells: int) -> int:
    return math.floor(math.log10(0.1 / cells))


def colour(belief: float, cells: int) -> str:
    bottom = decade_below(cells)
    t = 0.0 if belief <= 0 else min(1.0, max(0.0, (math.log10(belief) - bottom) / -bottom)) * (len(STOPS) - 1)
    i = min(len(STOPS) - 2, math.floor(t))
    mix = [math.floor(a + (b - a) * (t - i) + 0.5) for a, b in zip(STOPS[i], STOPS[i + 1])]
    return f"rgb({mix[0]}, {mix[1]}, {mix[2]})"


def centre(element) -> tuple[float, float]:
    box = element.rect
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2


def inside(point: tuple[float, float], element) -> bool:
    box = element.rect
    return box["x"] <= point[0] <= box["x"] + box["width"] and box["y"] <= point[1] <= box["y"] + box["height"]


def test_a_session_on_points_draws_the_belief_on_the_tile_map(server, browser, tmp_path):
    driver = browser
    points = httpx.post(f"{server}/api/grid", json={"polygon": polygon_geometry(), "spacing_m": [46, 50]}).json()
    n = len(points["features"])
    path = tmp_path / "points.geojson"
    path.write_text(json.dumps(points))
    open_page(driver, server + "/live")
    console_errors(driver)
    fill(driver, "live-config", json.dumps({"search": {"strategy": ["saccadic"], "agents": 2}}))
    fill(driver, "live-starts", f"0,{n - 1}")
    by_id(driver, "live-points").send_keys(str(path))
    by_id(driver, "btn-live-start").click()
    until(driver, lambda d: by_id(d, "live-session").text.startswith("session "), "the session")
    session = driver.current_url.split("#", 1)[1]
    until(driver, lambda d: count(d, "#live-tiles path.belief-cell") == n, "the cells on the map")
    assert by_id(driver, "live-tiles").is_displayed() and not by_id(driver, "live-map").is_displayed()

    # The colourbar sits on the map, a tick at each decade from the bottom of the scale to 1.
    ticks = driver.find_elements(By.CSS_SELECTOR, "#live-tiles .leaflet-control-container #live-colourbar text.colourbar-tick")
    assert [t.text for t in ticks] == [f"1e{e}" for e in range(decade_below(n), 0)] + ["1"]

    def drawn() -> dict:
        """The API's state, checked against the map: every cell's colour, each drone's dot and
        next-waypoint cross over the cells the API names, the decision in its box."""
        state = httpx.get(f"{server}/api/live/{session}").json()["state"]
        cells = {int(c.get_attribute("data-cell")): c
                 for c in driver.find_elements(By.CSS_SELECTOR, "#live-tiles path.belief-cell")}
        assert sorted(cells) == list(range(n))
        assert [cells[i].get_attribute("fill") for i in range(n)] == [colour(b, n) for b in state["belief"][:n]]
        best = driver.find_element(By.CSS_SELECTOR, "#live-tiles path.belief-cell.best")
        assert best.get_attribute("data-cell") == str(state["most_probable_cell"])
        crosses = driver.find_elements(By.CSS_SELECTOR, "#live-tiles .next-waypoint")
        dots = driver.find_elements(By.CSS_SELECTOR, "#live-tiles path.drone")
        assert len(crosses) == len(dots) == count(driver, "#live-tiles path.to-next") == 2
        for d, (cross, dot) in enumerate(zip(crosses, dots)):
            assert inside(centre(cross), cells[state["next_cells"][d]])
            assert inside(centre(dot), cells[state["positions"][d]])
        box = by_id(driver, "map-decision").text
        assert box == f"decision: {state['decision']} · P(present) {state['p_present']:.4f}"
        return state

    before = drawn()
    fills = [c.get_attribute("fill") for c in driver.find_elements(By.CSS_SELECTOR, "#live-tiles path.belief-cell")]
    shot(driver, "live-map-1-start")

    # Drone 0 reads 1 at waypoint 3 (the form), then once more at its next waypoint (the key).
    fill(driver, "reading-cell", "3")
    by_id(driver, "reading-1").click()
    by_id(driver, "btn-reading").click()
    until(driver, lambda d: readings_shown(d) == 1, "the first reading")
    after = drawn()
    # A 1 at waypoint 3 makes it the most probable cell, which saccadic re-reads (the API's test).
    assert after["next_cells"][0] == 3 != before["next_cells"][0]
    assert [c.get_attribute("fill") for c in driver.find_elements(
        By.CSS_SELECTOR, "#live-tiles path.belief-cell")] != fills
    driver.find_element(By.TAG_NAME, "body").click()
    driver.find_element(By.TAG_NAME, "body").send_keys("1")
    until(driver, lambda d: readings_shown(d) == 2, "the reading of the key")
    again = drawn()
    assert again["p_present"] > after["p_present"] > before["p_present"]
    shot(driver, "live-map-2-readings")
    assert console_errors(driver) == []
    assert_local_only(driver, server)
