"""Whether the browser tests can run here, and what to do when they cannot.

On a fresh machine without Chromium the browser tests skip with one line that says how to enable
them. CI sets :data:`REQUIRE_ENV` (``.ci/run`` does), which turns that skip into a failure, so a CI
machine that lost its Chromium cannot pass by skipping.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

DEFAULT_CHROMIUM = "/usr/bin/chromium"
"""Debian's Chromium, which Playwright drives (``executable_path``)."""
PATH_ENV = "CARTSEESAW_CHROMIUM"
"""Environment variable: another Chromium executable to use instead of :data:`DEFAULT_CHROMIUM`."""
REQUIRE_ENV = "CARTSEESAW_REQUIRE_BROWSER"
"""Environment variable: when set to 1, a missing Chromium fails the browser tests."""


def chromium_path(env: Mapping[str, str] = os.environ) -> str:
    """The Chromium executable the browser tests use."""
    return env.get(PATH_ENV) or DEFAULT_CHROMIUM


def browser_gate(env: Mapping[str, str] = os.environ) -> tuple[str, str]:
    """``("run", "")``, ``("skip", reason)`` or ``("fail", reason)`` for the browser tests."""
    path = chromium_path(env)
    if os.path.isfile(path) and os.access(path, os.X_OK):
        return "run", ""
    how = "apt-get install -y chromium" if path == DEFAULT_CHROMIUM else f"install it at {path}"
    if env.get(REQUIRE_ENV, "") not in ("", "0"):
        return "fail", f"{path} is missing and {REQUIRE_ENV}=1 requires the browser tests: {how}"
    return "skip", f"browser tests skipped: {path} is missing; enable them with: {how}"


def skip_module_without_chromium() -> None:
    """Skip the calling test module, in one line, when :func:`browser_gate` says skip.

    A module-level skip is reported once, not once per test, and happens before any fixture
    (the lab server) starts. A ``fail`` verdict is left to the ``conftest.py`` fixture, so that
    the rest of the suite still runs.
    """
    import pytest

    verdict, reason = browser_gate()
    if verdict == "skip":
        pytest.skip(reason, allow_module_level=True)
