"""The browser tests skip on a machine without Chromium, and fail instead when CI requires them."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.browser.chromium import DEFAULT_CHROMIUM, PATH_ENV, REQUIRE_ENV, browser_gate

ROOT = Path(__file__).resolve().parents[2]


def test_present_chromium_runs(tmp_path):
    exe = tmp_path / "chromium"
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    assert browser_gate({PATH_ENV: str(exe), REQUIRE_ENV: "1"}) == ("run", "")


def test_missing_chromium_skips_with_the_install_command():
    verdict, reason = browser_gate({PATH_ENV: "/nonexistent/chromium"})
    assert verdict == "skip"
    assert "/nonexistent/chromium is missing" in reason
    if not os.path.exists(DEFAULT_CHROMIUM):
        verdict, reason = browser_gate({})
        assert verdict == "skip" and "apt-get install -y chromium" in reason


def test_a_file_that_is_not_executable_does_not_count(tmp_path):
    exe = tmp_path / "chromium"
    exe.write_text("not a program")
    assert browser_gate({PATH_ENV: str(exe)})[0] == "skip"


def test_ci_variable_turns_the_skip_into_a_failure():
    verdict, reason = browser_gate({PATH_ENV: "/nonexistent/chromium", REQUIRE_ENV: "1"})
    assert verdict == "fail" and REQUIRE_ENV in reason
    assert browser_gate({PATH_ENV: "/nonexistent/chromium", REQUIRE_ENV: "0"})[0] == "skip"


ALONGSIDE = "tests/unit/test_browser_gate.py::test_present_chromium_runs"
"""A test that passes, run beside the browser tests: the whole suite passes when they skip."""


def _pytest_browser(env_extra):
    env = {**os.environ, PATH_ENV: "/nonexistent/chromium", **env_extra}
    if REQUIRE_ENV not in env_extra:
        env.pop(REQUIRE_ENV, None)
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "tests/browser",
            ALONGSIDE,
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.slow
def test_the_browser_suite_skips_with_one_line_then_fails_under_ci():
    skipped = _pytest_browser({})
    assert skipped.returncode == 0, skipped.stdout + skipped.stderr
    lines = [ln for ln in skipped.stdout.splitlines() if ln.startswith("SKIPPED")]
    assert len(lines) == 1, skipped.stdout
    assert "enable them with: install it at /nonexistent/chromium" in lines[0]
    failed = _pytest_browser({REQUIRE_ENV: "1"})
    assert failed.returncode == 1, failed.stdout + failed.stderr
    assert f"{REQUIRE_ENV}=1 requires the browser tests" in failed.stdout
