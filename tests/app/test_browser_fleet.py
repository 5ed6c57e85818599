"""The search with the planned fleet on the page, in a real headless Chromium (as
``test_browser``): plan two drones (one with a battery and its own depot), search, and see the
search run in seconds (minutes and energy in the results table, as the API's result gives
them) and run 0's belief drawn on the map, one rectangle per surveyed cell at its place, with
a colourbar legend."""

from __future__ import annotations

import httpx
import pytest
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


def _table(driver) -> tuple[list[str], list[list[str]]]:
    return driver.execute_script("""
        const t = document.getElementById('search-table');
        return [[...t.tHead.rows[0].cells].map((c) => c.textContent),
                [...t.tBodies[0].rows].map((r) => [...r.cells].map((c) => c.textContent))];""")


def test_search_with_the_planned_fleet(server, browser, tmp_path):  # noqa: F811
    driver = browser
    open_page(driver, server + "/")
    console_errors(driver)
    load_polygon(driver, tmp_path, [RECTANGLE])
    fill(driver, "spacing-dy", "46")
    fill(driver, "spacing-dx", "50")
    # The second drone: faster, with a battery, half charged.
    second = driver.find_elements("css selector", "#fleet tbody tr")[1]
    for name, value in (("speed_m_s", "8"), ("flight_time_s", "400"), ("initial_charge", "0.5"),
                        ("recharge_time_s", "120")):
        box = second.find_element("css selector", f"input[name={name}]")
        box.clear()
        box.send_keys(value)
    by_id(driver, "method").send_keys("nearest")
    by_id(driver, "btn-plan").click()
    until(driver, lambda d: count(d, "path.route") == 2, "two routes")
    plan = plan_job(driver, server)
    assert plan["state"] == "done"
    assert "2 drones of the plan" in by_id(driver, "fleet-note").text
    assert not by_id(driver, "agents").is_enabled()

    fill(driver, "runs", "30")
    by_id(driver, "btn-search").click()
    until(driver, lambda d: count(d, "#search-table tbody tr") == 2, "the search results", 300)
    job = httpx.get(f"{server}/api/jobs/{driver.execute_script('return state.search.id')}").json()
    assert job["state"] == "done"
    config = job["params"]["config"]
    # The plan's fleet flew it: its speeds, battery and charge, at the plan's altitude.
    assert [(d["speed_m_s"], d["flight_time_s"], d["initial_charge"]) for d in config["drone"]] == \
        [(5.0, None, 1.0), (8.0, 400.0, 0.5)]
    assert {d["altitude_m"] for d in config["drone"]} == {plan["params"]["altitude_m"]}
    assert config["search"]["agents"] == 2

    header, rows = _table(driver)
    for column in ("mean readings", "mean time min", "SD time min", "air time min", "recharges",
                   "longest sortie min"):
        assert column in header
    results = {s["strategy"]: s for s in job["result"]["results"]}
    for row in rows:
        summary = results[row[0]]
        shown = dict(zip(header, row))
        # Minutes on the page are the API's seconds over 60, to the digit shown.
        assert float(shown["mean time min"]) == pytest.approx(summary["mean_time_s"] / 60, abs=0.051)
        assert float(shown["air time min"]) == pytest.approx(summary["mean_air_time_s"] / 60, abs=0.051)
        assert float(shown["longest sortie min"]) == pytest.approx(
            summary["max_sortie_air_time_s"] / 60, abs=0.051)
        assert float(shown["recharges"]) == pytest.approx(summary["mean_recharges"], abs=0.0051)
        assert float(shown["mean readings"]) == pytest.approx(summary["mean_ttd"], abs=0.0051)

    # The belief on the map: a rectangle per surveyed cell, over its waypoint, coloured as the
    # replay's first frame; the legend with its colourbar from 0 to the run's largest belief.
    view = job["view"]
    replay = view["replays"][0]
    n = len(view["cells"])
    until(driver, lambda d: count(d, "path.belief-map-cell") == n, "the belief on the map")
    assert by_id(driver, "belief-legend").is_displayed()
    ticks = driver.execute_script(
        "return [...document.querySelectorAll('#belief-map-colourbar .colourbar-tick')]"
        ".map((t) => Number(t.dataset.value))")
    assert ticks[0] == 0 and ticks[-1] == pytest.approx(replay["belief_max"], rel=1e-3)
    drawn = driver.execute_script("""
        const centre = (p) => { const b = p.getBoundingClientRect();
                                return [b.left + b.width / 2, b.top + b.height / 2]; };
        return [...document.querySelectorAll('path.belief-map-cell')].map((p) =>
          [Number(p.dataset.cell), Number(p.dataset.belief), ...centre(p)]).concat([
          [...document.querySelectorAll('path.waypoint')].map(centre)]);""")
    waypoints = drawn.pop()
    assert sorted(c for c, *_ in drawn) == list(range(n)) and len(waypoints) == n
    first = replay["belief"][0]
    for cell, belief, x, y in drawn:
        assert belief == first[cell]
        # Each rectangle is centred on its cell's waypoint (the search's cells are the
        # surveyed points, in their order), as the map draws it.
        wx, wy = waypoints[cell]
        assert abs(wx - x) <= 1.0 and abs(wy - y) <= 1.0
    assert count(driver, "path.belief-drone") == 2
    assert count(driver, "path.belief-target") >= 1
    # The replay moves the map's colours with the frames: the last frame's beliefs.
    last = len(replay["steps"]) - 1
    driver.execute_script(
        "const s = document.getElementById('replay-step'); s.value = arguments[0];"
        "s.dispatchEvent(new Event('input'));", last)
    beliefs = replay["belief"][last] if last < len(replay["belief"]) else httpx.get(
        f"{server}/api/jobs/{job['id']}/replays/0", params={"start": last, "count": 1}).json()["belief"][0]
    until(driver, lambda d: d.execute_script(
        "return [...document.querySelectorAll('path.belief-map-cell')].map((p) => Number(p.dataset.belief))")
        == [beliefs[c] for c, *_ in drawn], "the last frame on the map")
    assert "min" in by_id(driver, "replay-info").text
    shot(driver, "30-search-fleet")

    # Unticked, the search counts readings only (as before the fleet).
    by_id(driver, "use-fleet").click()
    assert "readings only" in by_id(driver, "fleet-note").text
    assert by_id(driver, "agents").is_enabled()
    assert console_errors(driver) == []
    assert_local_only(driver, server)
