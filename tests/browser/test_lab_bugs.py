"""The bugs of issue #13, each reproduced in headless Chromium as a student would meet it.

Every test here failed on the lab before its fix (the steps are the issue's).
"""

import pytest

from tests.browser.chromium import skip_module_without_chromium
from tests.browser.pagetools import VIEWPORT, Page
from tests.labtools import lab_server

skip_module_without_chromium()

pytestmark = [pytest.mark.browser, pytest.mark.slow]

RECORD_LIMIT_S = 2
"""The server's recording limit in these tests [s] (60 s in class; the path is the same)."""


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    log = tmp_path_factory.mktemp("lab") / "lab.log"
    with lab_server("--max-sessions", "8", "--max-record-s", str(RECORD_LIMIT_S), log=log) as url:
        yield url, log


@pytest.fixture
def lab(browser, server):
    context = browser.new_context(viewport=VIEWPORT, accept_downloads=True)
    page = Page(context, server[0])
    yield page
    assert page.errors == []
    context.close()


def choose_controller(lab, name):
    lab.page.select_option("#ctl-select", name)
    lab.page.locator("#ctl-settings [data-key=force_limit]").wait_for(timeout=5000)


def test_bug1_the_recording_limit_stops_the_run_and_says_so(lab):
    lab.page.click("[data-tab=record]")
    lab.page.click("#rec-start")
    lab.wait("lab.state.recording !== null", timeout=5000)
    lab.wait("lab.recordingLimit !== null && lab.recordingLimit !== undefined", timeout=10000)
    assert f"{RECORD_LIMIT_S} s limit" in lab.page.locator("#rec-status").inner_text()
    assert "limit" in lab.page.locator(".msg").last.inner_text()
    lab.page.locator("a[data-download]").first.wait_for(timeout=3000)  # the CSV link is there
    assert lab.js("lab.recordings[0].finished") is True
    assert not lab.page.locator("#rec-start").is_disabled()


def test_bug2_an_emptied_force_limit_is_unlimited_again(lab):
    choose_controller(lab, "lqr")
    field = lab.page.locator("#ctl-settings [data-key=force_limit]")
    field.fill("0.5")
    lab.page.click("#ctl-apply")
    lab.wait("lab.config.controller === 'lqr' && lab.config.settings.force_limit === 0.5")
    field = lab.page.locator("#ctl-settings [data-key=force_limit]")  # redrawn from the config
    field.fill("")
    lab.page.click("#ctl-apply")
    lab.wait("lab.config.settings.force_limit === null")
    assert lab.page.locator(".msg.error").count() == 0


def test_bug3_a_discrete_lqr_runs_at_the_loop_period_or_is_refused(lab):
    choose_controller(lab, "lqr")
    lab.page.check("#ctl-settings [data-key=discrete]")
    dt = lab.page.locator("#ctl-settings [data-key=dt]")
    assert dt.input_value() == "1"  # shown in ms
    dt.fill("500")
    lab.page.click("#ctl-apply")
    lab.page.locator(".msg.error").first.wait_for(timeout=5000)
    text = lab.page.locator(".msg.error").first.inner_text()
    assert "controller.dt: got 0.5" in text and "loop period 0.001 s" in text
    assert lab.js("lab.config.controller") == "lqr-ff"  # the running controller stayed
    assert "invalid" in (dt.get_attribute("class") or "")
    dt.fill("1")
    lab.page.click("#ctl-apply")
    lab.wait("lab.config.controller === 'lqr' && lab.config.settings.discrete === true")
    lab.page.locator("#sp-slider").fill("40")
    lab.wait("Math.abs(lab.last.r - 0.04) < 0.002 && Math.abs(lab.last.r_ref - 0.04) < 1e-9", 15000)


def test_bug4_one_range_table_empty_fields_and_errors_shown_once_on_their_field(lab):
    # The controller factory now refuses what the designer refuses.
    lab.js("lab.ws.send(JSON.stringify({type: 'controller', name: 'lqr', settings: {r: 1e-12}}))")
    lab.wait("lab.errors.some((e) => e.startsWith('r: got 1e-12'))", timeout=5000)
    lab.js(
        "lab.ws.send(JSON.stringify({type: 'controller', name: 'lqr', "
        "settings: {q: [1e300, 1, 1, 1]}}))"
    )
    lab.wait("lab.errors.some((e) => e.startsWith('q: got') && e.includes('at most 1e+08'))")
    # An empty designer field is an error, not a weight of 0.
    lab.page.fill("#q0", "")
    lab.page.wait_for_timeout(600)
    assert "invalid" in lab.page.get_attribute("#q0", "class")
    assert lab.js("lab.lqr.q[0]") == 100
    lab.page.fill("#q0", "100")
    # A bad setting: one error message (not one from the preview and one from Apply), and the
    # field is marked.
    lab.page.locator(".msg").evaluate_all("(els) => els.forEach((e) => e.remove())")
    choose_controller(lab, "lqr")
    lab.page.fill("#ctl-settings [data-key=r]", "2e-12")
    lab.page.click("#ctl-apply")
    lab.page.locator(".msg.error").first.wait_for(timeout=5000)
    lab.page.wait_for_timeout(1500)
    assert lab.page.locator(".msg.error").count() == 1
    assert "invalid" in lab.page.get_attribute("#ctl-settings [data-key=r]", "class")


def test_bug5_record_while_recording_and_escape_in_a_field(lab):
    lab.page.click("[data-tab=record]")
    lab.page.click("#rec-start")
    lab.wait("lab.state.recording !== null", timeout=5000)
    assert lab.page.locator("#rec-start").is_disabled()
    lab.js("lab.ws.send(JSON.stringify({type: 'record', action: 'start'}))")
    lab.wait("lab.errors.some((e) => e.includes(\"expected 'stop' first\"))", timeout=5000)
    assert lab.js("lab.recordings.length") == 1
    # Esc cancels an edit; it does not e-stop the rig.
    lab.page.click("[data-tab=control]")
    q0 = lab.page.locator("#q0")
    q0.click()
    q0.press("End")
    q0.type("5")
    q0.press("Escape")
    lab.page.wait_for_timeout(800)
    assert lab.js("lab.state.estop") is False
    assert q0.input_value() == "100"
    lab.page.keyboard.press("Space")  # the field has lost the focus: Space is the e-stop
    lab.wait("lab.state.estop === true", timeout=5000)


def test_bug6_a_client_leaving_mid_reply_leaves_no_traceback_in_the_log(browser, server):
    url, log = server
    context = browser.new_context(viewport=VIEWPORT)
    page = Page(context, url)
    for _ in range(2):  # 40 commands, then close the socket while the server still answers
        page.js(
            "lab.refused = true; for (let i = 0; i < 40; i++) lab.ws.send(JSON.stringify("
            "{type: 'controller', name: i % 2 ? 'lqr' : 'lqr-ff'})); lab.ws.close();"
            "lab.refused = false; setTimeout(connect, 300);"
        )
        page.wait("lab.ws.readyState === 1 && lab.config !== null", timeout=10000)
    context.close()
    later = Page(browser.new_context(viewport=VIEWPORT), url)  # the server still serves
    later.page.wait_for_timeout(800)
    later.page.context.close()
    text = log.read_text()
    assert "Traceback" not in text and "WebSocketDisconnect" not in text, text[-2000:]
