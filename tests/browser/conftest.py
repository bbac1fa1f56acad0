import pytest

from tests.browser.chromium import browser_gate


@pytest.fixture(scope="session", autouse=True)
def _chromium_present():
    """Under CARTSEESAW_REQUIRE_BROWSER=1, fail every browser test when Chromium is missing.

    Session-scoped, so it fails before the lab server starts. (Without the variable the test
    modules skip themselves at import, in one line: ``skip_module_without_chromium``.)
    """
    verdict, reason = browser_gate()
    if verdict == "fail":
        pytest.fail(reason, pytrace=False)
