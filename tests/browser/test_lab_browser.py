"""The web lab in real headless Chromium (Debian's /usr/bin/chromium through Playwright)."""

import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.browser.chromium import skip_module_without_chromium
from tests.browser.pagetools import VIEWPORT, Page
from tests.labtools import ROOT, lab_server
from tests.tolerances import LAB_MIN_REDRAW_RATE, LAB_MIN_UPDATE_RATE, LAB_RESPONSE_THETA_DEG

pytestmark = [pytest.mark.browser, pytest.mark.slow]
skip_module_without_chromium()


@pytest.fixture(scope="module")
def server():
    with lab_server("--max-sessions", "6") as url:
        yield url


@pytest.fixture
def lab(browser, server):
    context = browser.new_context(viewport=VIEWPORT, accept_downloads=True)
    page = Page(context, server)
    yield page
    context.close()


def test_page_loads_without_console_errors(lab):
    lab.page.wait_for_timeout(2000)
    lab.page.locator("#sp-slider").fill("60")
    lab.page.wait_for_timeout(3000)
    lab.shot("lab.png")
    assert lab.errors == []
    assert lab.page.locator("#runstate").inner_text() == "RUNNING"
    assert lab.page.locator("#conn").inner_text() == "connected"


def test_charts_receive_at_least_40_updates_per_second(lab):
    start = lab.js("[performance.now(), lab.stats.telemetry, lab.stats.redraws]")
    lab.page.wait_for_timeout(5000)
    end = lab.js("[performance.now(), lab.stats.telemetry, lab.stats.redraws]")
    seconds = (end[0] - start[0]) / 1000
    assert (end[1] - start[1]) / seconds >= LAB_MIN_UPDATE_RATE
    assert (end[2] - start[2]) / seconds >= LAB_MIN_REDRAW_RATE


def test_the_disturbance_button_produces_a_response(lab):
    lab.page.wait_for_timeout(500)
    n0 = lab.js("lab.trace.t.length")
    lab.page.click("[data-tab=disturb]")
    lab.page.fill("#dist-torque", "0.3")
    lab.page.click("#dist-step")
    lab.page.wait_for_timeout(2000)
    trace = lab.js("({theta: lab.trace.theta, tau: lab.trace.tau_d})")
    before = np.array(trace["theta"][:n0])
    after = np.array(trace["theta"][n0:])
    assert max(trace["tau"][n0:]) == pytest.approx(0.3)
    deviation = np.max(np.abs(after - before[-50:].mean()))
    assert np.degrees(deviation) > LAB_RESPONSE_THETA_DEG
    lab.shot("lab-disturbance.png")


def test_editing_q_shows_the_cli_design_lqr_gain(lab):
    lab.page.fill("#q0", "50")
    lab.page.fill("#q2", "20")
    lab.wait("lab.lqr && lab.lqr.q[0] === 50 && lab.lqr.q[2] === 20", timeout=10000)
    shown = [float(lab.page.get_attribute(f"#k{i}", "data-value")) for i in range(4)]
    cli = subprocess.run(
        [sys.executable, "-m", "cartseesaw", "design", "lqr", "--q", "50,1,20,100", "--r", "1"]
        + ["--json"],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
        timeout=120,
    )
    assert shown == json.loads(cli.stdout)["K"]
    lab.page.click("[data-tab=design]")
    lab.wait("lab.design !== null", timeout=10000)
    lab.page.wait_for_timeout(800)
    lab.shot("lab-design.png")


def test_estop_stops_the_rig(lab):
    lab.page.locator("#sp-slider").fill("50")
    lab.page.wait_for_timeout(1000)
    lab.page.click("#btn-estop")
    lab.wait("lab.state.estop === true", timeout=5000)
    t_stop = lab.js("lab.state.t")
    lab.page.wait_for_timeout(1000)
    trace = lab.js("({t: lab.trace.t, f: lab.trace.force, c: lab.trace.force_cmd})")
    t = np.array(trace["t"])
    later = t > t_stop
    assert later.sum() > 100
    assert np.all(np.array(trace["f"])[later] == 0.0)
    assert np.all(np.array(trace["c"])[later] == 0.0)
    assert lab.page.locator("#runstate").inner_text().startswith("E-STOP")  # + alarms, if any
    lab.shot("lab-estop.png")
    lab.page.click("#btn-reset")
    lab.wait("lab.state.estop === false", timeout=5000)


def test_downloaded_csv_parses_and_matches_the_run(lab):
    lab.page.click("[data-tab=record]")
    lab.page.click("#rec-start")
    lab.page.locator("#sp-slider").fill("-40")
    lab.page.wait_for_timeout(2000)
    lab.page.click("#rec-stop")
    link = lab.page.locator("a[data-download]").first
    link.wait_for(timeout=5000)
    with lab.page.expect_download() as info:
        link.click()
    text = Path(info.value.path()).read_text()
    header = text.splitlines()[0].split(",")
    assert header[:6] == ["t [s]", "r [m]", "r_dot [m/s]", "theta [rad]", "theta_dot [rad/s]"] + [
        "force [N]"
    ]
    assert "force_ref [N]" in header and not any(h.startswith("tau_ref") for h in header)
    table = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
    assert table.shape[0] > 1500
    csv_t = table[:, 0]
    assert csv_t[0] == 0.0 and np.all(np.diff(csv_t) > 0)
    # t runs from 0 at the recording's start; the list says when that was in session time.
    t0 = lab.js("lab.recordings.find((r) => r.finished).t_start")
    trace = lab.js("({t: lab.trace.t, r: lab.trace.r, force: lab.trace.force})")
    t = np.array(trace["t"])
    r_col = table[:, header.index("r [m]")]
    k = np.rint((t - t0) / 1e-3).astype(int)
    inside = (k >= 0) & (k < table.shape[0])
    np.testing.assert_allclose(csv_t[k[inside]] + t0, t[inside], rtol=0, atol=1e-9)
    assert inside.sum() > 200
    np.testing.assert_array_equal(r_col[k[inside]], np.array(trace["r"])[inside])
    np.testing.assert_array_equal(
        table[k[inside], header.index("force [N]")], np.array(trace["force"])[inside]
    )
    lab.page.locator("input[data-rec]").first.check()
    lab.page.wait_for_timeout(500)
    lab.shot("lab-record.png")


def test_two_tabs_have_independent_sessions(browser, server):
    context = browser.new_context(viewport=VIEWPORT)
    try:
        one, two = Page(context, server), Page(context, server)
        assert one.js("lab.config.session") != two.js("lab.config.session")
        one.page.locator("#sp-slider").fill("80")
        two.page.click("#btn-estop")
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if one.js("lab.state.setpoint") == pytest.approx(0.08) and two.js("lab.state.estop"):
                break
            one.page.wait_for_timeout(100)
        assert one.js("lab.state.setpoint") == pytest.approx(0.08)
        assert not one.js("lab.state.estop")
        assert two.js("lab.state.setpoint") == 0.0
        assert two.js("lab.state.estop")
        assert one.errors == [] and two.errors == []
    finally:
        context.close()


def test_a_bad_value_shows_an_error_and_the_session_keeps_running(lab):
    lab.js("lab.ws.send(JSON.stringify({type: 'setpoint', r_mm: 1e9}))")
    lab.page.locator(".msg.error").first.wait_for(timeout=5000)
    assert "setpoint.r_mm" in lab.page.locator(".msg.error").first.inner_text()
    n = lab.js("lab.stats.telemetry")
    lab.page.wait_for_timeout(500)
    assert lab.js("lab.stats.telemetry") > n + 10


def test_clicking_on_the_beam_moves_the_set_point_there(lab):
    box = lab.page.locator("#seesaw").bounding_box()
    # The beam is drawn 566 mm long over 86 % of the canvas width, centred on the pivot.
    x_mm = 60.0
    px_per_mm = 0.86 * box["width"] / 566.0
    lab.page.mouse.click(box["x"] + box["width"] / 2 + x_mm * px_per_mm, box["y"] + 60)
    tol_mm = 1.0 / px_per_mm + 1.0  # a pixel of the drawing, and the set point's 1 mm steps
    lab.wait(f"Math.abs(lab.state.setpoint - 0.06) < {tol_mm * 1e-3}", timeout=5000)
    shown = float(lab.page.locator("#sp-value").inner_text().split()[0])
    assert abs(shown - x_mm) <= tol_mm


def test_the_space_bar_is_the_keyboard_estop(lab):
    lab.page.locator("#btn-pause").focus()
    lab.page.keyboard.press("Space")
    lab.wait("lab.state.estop === true", timeout=5000)
