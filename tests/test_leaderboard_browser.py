"""The built leaderboard page in a real headless Chromium: rows render, and clicking a header sorts them."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from leaderboard.render import render_html
from test_leaderboard import _entry

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run")


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install -e '.[test]')")
    from selenium.common.exceptions import WebDriverException
    from selenium.webdriver.chrome.service import Service

    binary = CHROMIUM if CHROMIUM.exists() else shutil.which("chromium")
    driver_path = CHROMEDRIVER if CHROMEDRIVER.exists() else shutil.which("chromedriver")
    if not binary or not driver_path:
        pytest.skip("no headless browser: Debian's chromium and chromium-driver are not installed "
                    "(apt-get install chromium chromium-driver; .ci/run does this)")
    options = webdriver.ChromeOptions()
    options.binary_location = str(binary)
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}")
    try:
        driver = webdriver.Chrome(service=Service(str(driver_path)), options=options)
    except WebDriverException as e:
        pytest.skip(f"chromium is installed but would not start headless: {e.msg}")
    driver.set_page_load_timeout(30)
    yield driver
    driver.quit()


@pytest.fixture
def page(tmp_path):
    entries = [_entry("alpha", 0.40, 0.70), _entry("bravo", 0.80, 0.60, timing={"unit": "patches", "patches_per_s": 9.0}),
               _entry("charlie", 0.60, 0.90), _entry("delta", 0.60, 0.50, timing={"unit": "patches", "patches_per_s": 12.5})]
    path = tmp_path / "index.html"
    path.write_text(render_html(entries), encoding="utf-8")
    return path


def _column(driver, key: str) -> list[str]:
    from selenium.webdriver.common.by import By

    table = driver.find_element(By.CSS_SELECTOR, "table.board")
    headers = [th.get_attribute("data-key") for th in table.find_elements(By.CSS_SELECTOR, "thead th")]
    index = headers.index(key)
    return [row.find_elements(By.TAG_NAME, "td")[index].text for row in table.find_elements(By.CSS_SELECTOR, "tbody tr")]


def test_rows_render_in_rank_order(browser, page):
    browser.get(page.as_uri())
    assert _column(browser, "name") == ["bravo", "charlie", "delta", "alpha"]
    assert _column(browser, "ap_vec") == ["0.800", "0.600", "0.600", "0.400"]
    assert _column(browser, "fps") == ["9.0", "–", "12.5", "–"]


def test_clicking_a_header_sorts_and_clicking_again_reverses(browser, page):
    from selenium.webdriver.common.by import By

    browser.get(page.as_uri())
    header = browser.find_element(By.CSS_SELECTOR, 'th[data-key="ap_kp"]')
    header.click()
    assert _column(browser, "ap_kp") == ["0.500", "0.600", "0.700", "0.900"]
    assert header.get_attribute("aria-sort") == "ascending"
    header.click()
    assert _column(browser, "ap_kp") == ["0.900", "0.700", "0.600", "0.500"]
    assert header.get_attribute("aria-sort") == "descending"

    browser.find_element(By.CSS_SELECTOR, 'th[data-key="name"]').click()
    assert _column(browser, "name") == ["alpha", "bravo", "charlie", "delta"]
    browser.find_element(By.CSS_SELECTOR, 'th[data-key="fps"]').click()
    assert _column(browser, "fps") == ["9.0", "12.5", "–", "–"]  # numeric order; entries without a rate last
    browser.find_element(By.CSS_SELECTOR, 'th[data-key="fps"]').click()
    assert _column(browser, "fps") == ["12.5", "9.0", "–", "–"]
