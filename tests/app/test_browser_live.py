"""The live page in a real headless Chromium (Debian's chromium and chromium-driver): start a
session, enter readings with the form and with the keys, and see the belief, the drones' next
cells and the decision change as the API computes them; reload from the address."""

from __future__ import annotations

import json

import httpx
import pytest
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
