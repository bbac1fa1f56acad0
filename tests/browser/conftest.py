"""The browser tests' shared fixtures: the Chromium gate and one headless Chromium per module."""

import pytest

from tests.browser.chromium import browser_gate
from tests.browser.pagetools import CHROMIUM, CHROMIUM_ARGS


@pytest.fixture(scope="session", autouse=True)
def _chromium_present():
    """Under CARTSEESAW_REQUIRE_BROWSER=1, fail every browser test when Chromium is missing.

    Session-scoped, so it fails before the lab server starts. (Without the variable the test
    modules skip themselves at import, in one line: ``skip_module_without_chromium``.)
    """
    verdict, reason = browser_gate()
    if verdict == "fail":
        pytest.fail(reason, pytrace=False)


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()
