"""Re-planning on the page, in a real headless Chromium (as ``test_browser``): plan three
drones, click waypoints done on the map, tick a drone lost in the legend, re-plan, and see the
new routes drawn: none for the lost drone, every waypoint not done on exactly one route."""

from __future__ import annotations

import collections

import httpx
from test_browser import (  # noqa: F401  (the fixtures are used by name)
    RECTANGLE,
    assert_local_only,
    browser,
    by_id,
    console_errors,
    count,
    fill,
    load_polygon,
    open_page,
    plan_job,
    server,
    shot,
    until,
)


def test_mark_done_and_lost_then_replan(server, browser, tmp_path):  # noqa: F811
    from selenium.webdriver.common.by import By

    driver = browser
    open_page(driver, server + "/")
    console_errors(driver)
    load_polygon(driver, tmp_path, [RECTANGLE])
    fill(driver, "spacing-dy", "46")
    fill(driver, "spacing-dx", "50")
    by_id(driver, "btn-add-drone").click()
    assert count(driver, "#fleet tbody tr") == 3
    by_id(driver, "method").send_keys("nearest")
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: count(d, "path.route") == 3, "three routes")
    plan = plan_job(driver, server)
    assert by_id(driver, "replan").is_displayed()

    # Two waypoints of every route flown: clicked on the map (markers in index order).
    done = [w for r in plan["result"]["routes"] for w in r["waypoints"][1:3]]
    markers = driver.find_elements(By.CSS_SELECTOR, "path.waypoint")
    for w in done:
        markers[w].click()
    until(driver, lambda d: count(d, "path.waypoint.done") == len(done), "the done waypoints marked")
    # A click on a marked waypoint undoes it; a second click marks it again.
    markers[done[0]].click()
    until(driver, lambda d: count(d, "path.waypoint.done") == len(done) - 1, "one waypoint unmarked")
    markers[done[0]].click()
    until(driver, lambda d: count(d, "path.waypoint.done") == len(done), "the waypoint marked again")
    # The clicks marked waypoints: they added no vertex to the scene and kept the plan.
    assert count(driver, ".vertex") == 4
    assert driver.execute_script("return state.plan && state.plan.id") == plan["id"]

    driver.find_element(By.CSS_SELECTOR, "#route-legend input.lost[data-drone='1']").click()
    until(driver, lambda d: "lost: 1" in by_id(d, "replan-info").text, "drone 1 lost")
    assert f"{len(done)} waypoints marked done" in by_id(driver, "replan-info").text
    shot(driver, "21-replan-marked")

    by_id(driver, "btn-replan").click()
    until(driver, lambda d: d.execute_script("return state.plan && state.plan.kind") == "replan", "the re-plan")
    until(driver, lambda d: count(d, "path.route") == 2, "two routes")
    assert count(driver, "path.route-1") == 0
    assert count(driver, "path.route-0") == 1 and count(driver, "path.route-2") == 1
    replanned = plan_job(driver, server)
    assert replanned["state"] == "done"
    assert replanned["result"]["replan"]["lost"] == [1]
    assert sorted(replanned["result"]["replan"]["done"]) == sorted(done)

    # The routes drawn visit every waypoint not done exactly once, and no done one.
    points = {f["properties"]["index"]: f["geometry"]["coordinates"]
              for f in httpx.get(f"{server}/api/jobs/{plan['id']}/export/points.geojson").json()["features"]}
    drawn = driver.execute_script(
        "return routeLayer.getLayers().filter((l) => (l.options.className || '').startsWith('route '))"
        ".map((l) => [l.options.className, l.getLatLngs().flat().map((p) => [p.lng, p.lat])])")
    where = {(round(lon, 9), round(lat, 9)): w for w, (lon, lat) in points.items()}
    visits = collections.Counter(where[(round(lon, 9), round(lat, 9))] for _, path in drawn for lon, lat in path)
    assert {name for name, _ in drawn} == {"route route-0", "route route-2"}
    assert set(visits) == set(points) - set(done)
    assert set(visits.values()) == {1}
    # Every drone left was over its last done waypoint: a dotted flight home from there.
    for state in replanned["result"]["replan"]["drones"]:
        assert count(driver, f"path.home-{state['drone']}") == (1 if state["at"] else 0)
    assert "flight home" in by_id(driver, "route-legend").text
    # The waypoints done stay marked on the re-plan.
    assert count(driver, "path.waypoint.done") == len(done)
    assert "a re-plan" in by_id(driver, "plan-summary").text
    shot(driver, "22-replanned")

    # The address names the re-plan: a reload draws it again.
    open_page(driver, driver.current_url)
    until(driver, lambda d: count(d, "path.route") == 2, "the re-plan after the reload")
    assert count(driver, "path.route-1") == 0
    assert count(driver, "path.waypoint.done") == len(done)
    assert console_errors(driver) == []
    assert_local_only(driver, server)
