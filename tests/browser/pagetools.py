"""Helpers of the browser tests: Chromium's flags and a lab page that collects console errors."""

import time

from tests.browser.chromium import chromium_path
from tests.labtools import ROOT

CHROMIUM = chromium_path()
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
ARTIFACTS = ROOT / "test-artifacts"
VIEWPORT = {"width": 1280, "height": 800}
"""A student's laptop: the front panel must fit it."""


class Page:
    """A lab page with its console errors collected."""

    def __init__(self, context, url):
        self.page = context.new_page()
        self.errors = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(url)
        self.wait("window.lab && window.lab.stats.telemetry > 5", timeout=30000)

    def js(self, expr, *args):
        return self.page.evaluate(expr, *args)

    def wait(self, expr, timeout=10000):
        """Poll a JS expression from outside: Playwright's wait_for_function needs eval, which the
        panel's Content-Security-Policy forbids (and should)."""
        deadline = time.monotonic() + timeout / 1000
        while not self.page.evaluate(expr):
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {expr}")
            self.page.wait_for_timeout(50)

    def shot(self, name):
        ARTIFACTS.mkdir(exist_ok=True)
        self.page.screenshot(path=str(ARTIFACTS / name))
