"""The front panel on a laptop and a desktop screen: layout, alarms, scope tools, live metrics,
and the classroom's student and teacher pages, in headless Chromium."""

import re

import pytest

from tests.browser.chromium import skip_module_without_chromium
from tests.browser.pagetools import ARTIFACTS, VIEWPORT, Page
from tests.labtools import lab_server

skip_module_without_chromium()

pytestmark = [pytest.mark.browser, pytest.mark.slow]

DESKTOP = {"width": 1920, "height": 1080}
PANEL_PARTS = ("#seesaw", "#chart-r", "#chart-theta", "#chart-force", "#ctl-apply", "#metrics")
"""What must be on screen together: the rig, the scopes and the controls."""


@pytest.fixture(scope="module")
def server():
    with lab_server("--max-sessions", "8") as url:
        yield url


def open_lab(browser, url, viewport=VIEWPORT):
    return Page(browser.new_context(viewport=viewport, accept_downloads=True), url)


def inside(box, viewport):
    return (
        box is not None
        and box["x"] >= 0
        and box["y"] >= 0
        and box["x"] + box["width"] <= viewport["width"] + 0.5
        and box["y"] + box["height"] <= viewport["height"] + 0.5
    )


@pytest.mark.parametrize("viewport", [VIEWPORT, DESKTOP], ids=["1280x800", "1920x1080"])
def test_scopes_rig_and_controls_are_visible_together(browser, server, viewport):
    lab = open_lab(browser, server, viewport)
    try:
        boxes = {sel: lab.page.locator(sel).bounding_box() for sel in PANEL_PARTS}
        assert all(inside(b, viewport) for b in boxes.values()), boxes
        assert lab.js("document.scrollingElement.scrollHeight") <= viewport["height"]
        before = lab.page.locator("#chart-r").bounding_box()
        lab.page.click("#ctl-apply")
        lab.page.wait_for_timeout(500)
        assert lab.page.locator("#chart-r").bounding_box() == before  # Apply scrolls nothing
        lab.page.locator("#sp-slider").fill("60")
        lab.page.wait_for_timeout(1200)
        name = f"lab-{viewport['width']}x{viewport['height']}.png"
        ARTIFACTS.mkdir(exist_ok=True)
        lab.page.screenshot(path=str(ARTIFACTS / name))
        lab.page.click("[data-tab=design]")
        lab.wait("lab.design !== null")
        for sel in ("#polemap", "#preview", "#des-apply"):  # the Design view fits the height
            assert inside(lab.page.locator(sel).bounding_box(), viewport), sel
        lab.page.wait_for_timeout(300)
        lab.page.screenshot(path=str(ARTIFACTS / name.replace("lab-", "lab-design-")))
        assert lab.errors == []
    finally:
        lab.page.context.close()


def test_an_end_stop_hit_lights_its_lamp_and_the_badge(browser, server):
    lab = open_lab(browser, server)
    try:
        lab.page.click("[data-tab=disturb]")
        lab.page.fill("#dist-torque", "0.5")
        lab.page.click("#dist-pulse")
        lab.wait("document.getElementById('alarm-end_stop').classList.contains('lit')", 5000)
        assert "END STOP" in lab.page.locator("#runstate").inner_text()
        assert lab.js("lab.alarms.counts.end_stop") >= 1
        ARTIFACTS.mkdir(exist_ok=True)
        lab.page.screenshot(path=str(ARTIFACTS / "lab-alarm.png"))
    finally:
        lab.page.context.close()


def test_scope_tools_freeze_window_cursors_and_tilt(browser, server):
    lab = open_lab(browser, server)
    try:
        lab.page.locator("#sp-slider").fill("110")
        lab.page.select_option("#scope-window", "2")
        lab.page.wait_for_timeout(700)
        assert lab.js("lab.charts.r.geom.win") == 2
        lab.page.click("#scope-freeze")
        lab.page.wait_for_timeout(200)
        frozen = lab.js("document.getElementById('chart-r').toDataURL()")
        lab.page.wait_for_timeout(800)
        assert lab.js("document.getElementById('chart-r').toDataURL()") == frozen
        # two cursors: the readout's Δt is the time between the clicks
        lab.page.check("#scope-cursors")
        box = lab.page.locator("#chart-r").bounding_box()
        g = lab.js("lab.charts.r.geom")
        plot = g["w"] - g["L"] - g["R"]
        xa, xb = box["x"] + g["L"] + 0.2 * plot, box["x"] + g["L"] + 0.7 * plot
        lab.page.mouse.click(xa, box["y"] + box["height"] / 2)
        lab.page.mouse.click(xb, box["y"] + box["height"] / 2)
        text = lab.page.locator("#cursor-readout").inner_text()
        dt = float(re.search(r"Δt = ([0-9.]+) s", text).group(1))
        assert dt == pytest.approx(0.5 * g["win"], abs=0.01)
        assert "Δr " in text and "[mm]" in text
        lab.page.click("#scope-freeze")
        lab.page.wait_for_timeout(300)
        assert lab.js("document.getElementById('chart-r').toDataURL()") != frozen
        # τ_d has its own axis, on the right of the force scope
        assert lab.js("lab.charts.force.opts.series.map((s) => s.axis || 'left')") == [
            "left",
            "left",
            "right",
        ]
        # the ×10 tilt drawing stays above the floor at the end of the stroke
        lab.page.select_option("#tilt-scale", "10")
        lab.wait("Math.abs(lab.last.theta) > 0.04", 5000)  # about 2.6 deg at 110 mm
        lab.page.wait_for_timeout(100)
        assert lab.js("lab.seesaw.lowest < lab.seesaw.floorY")
        assert lab.errors == []
    finally:
        lab.page.context.close()


def test_live_step_metrics_follow_a_set_point_change(browser, server):
    lab = open_lab(browser, server)
    try:
        lab.page.locator("#sp-slider").fill("40")
        lab.wait("lab.metrics && typeof lab.metrics.r.settling_time === 'number'", 10000)
        m = lab.js("lab.metrics")
        assert m["to"] == pytest.approx(0.04) and m["from"] == 0.0
        shown = lab.page.locator("#m-r-settling_time").inner_text()
        assert shown == f"{m['r']['settling_time']:.3f} s"
        assert lab.page.locator("#m-r-overshoot").inner_text().endswith("%")
        assert "→ +40 mm" in lab.page.locator("#step-desc").inner_text()
    finally:
        lab.page.context.close()


def test_a_classroom_student_joins_by_link_and_the_teacher_stops_and_steers_them(browser, tmp_path):
    log = tmp_path / "lab.log"
    with lab_server("--classroom", "--max-sessions", "4", log=log) as url:
        text = log.read_text()
        join_url = re.search(r"students join at (\S+)", text).group(1)
        teacher_url = re.search(r"teacher's page \(keep this link private\): (\S+)", text).group(1)
        context = browser.new_context(viewport=VIEWPORT)
        try:
            page = context.new_page()
            page.goto(url)  # the bare address, without the class code: not admitted
            page.locator("#refused").wait_for(state="visible", timeout=10000)
            assert "join the class" in page.locator("#refused").inner_text().lower()
            student = Page(context, join_url)
            assert student.js("location.search") == ""  # the code left the address bar
            teacher = context.new_page()
            teacher.goto(teacher_url)
            teacher.locator("#rows tr").first.wait_for(timeout=10000)
            assert teacher.locator("#qr").evaluate("(img) => img.naturalWidth") > 0
            assert teacher.locator("#join-url").inner_text() == join_url
            ARTIFACTS.mkdir(exist_ok=True)
            teacher.screenshot(path=str(ARTIFACTS / "lab-teacher.png"))
            teacher.click("#rows button[data-action=estop]")
            student.wait("lab.state.estop === true", 5000)
            teacher.click("#rows button[data-action=reset]")
            student.wait("lab.state.estop === false", 5000)
            teacher.fill("#bc-points", "30, -30")
            teacher.click("#bc-send")
            student.wait("lab.state.sequence === 'teacher'", 5000)
            student.wait("Math.abs(lab.state.setpoint - 0.03) < 1e-9", 5000)
            assert student.errors == []
        finally:
            context.close()
