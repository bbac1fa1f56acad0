"""The lab's HTTP and websocket protocol, through starlette's TestClient (no browser)."""

import io
import json
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from cartseesaw.app.server import create_app
from cartseesaw.app.session import LabConfig
from tests.labtools import TestClient
from tests.unit.test_app_protocol import schema_messages


def resp_csp(c, sid, report):
    """The Content-Security-Policy of a session's report page."""
    resp = c.get(f"/api/sessions/{sid}/report/{report}")
    assert resp.status_code == 200
    csp = resp.headers["content-security-policy"]
    assert "default-src 'none'" in csp and "frame-ancestors 'none'" in csp
    return csp


def receive_until(ws, kind, limit=500):
    for _ in range(limit):
        msg = ws.receive_json()
        if msg["type"] == kind:
            return msg
    raise AssertionError(f"no {kind!r} message in {limit} messages")


@pytest.fixture
def client():
    with TestClient(create_app(LabConfig(max_sessions=3))) as c:
        yield c


def test_session_starts_with_config_then_streams_telemetry(client):
    with client.websocket_connect("/ws") as ws:
        cfg = ws.receive_json()
        assert cfg["type"] == "config" and len(cfg["session"]) >= 20
        first = receive_until(ws, "telemetry")
        later = [receive_until(ws, "telemetry") for _ in range(10)][-1]
        assert later["state"]["t"] > first["state"]["t"]
        assert set(later) >= {"t", "r", "theta", "force", "r_ref", "theta_ref", "tau_d", "state"}


def test_a_bad_message_gets_an_error_and_the_session_keeps_running(client):
    with client.websocket_connect("/ws") as ws:
        ws.receive_json()
        ws.send_text('{"type": "setpoint", "r_mm": "fifty"}')
        err = receive_until(ws, "error")
        assert err["field"] == "setpoint.r_mm" and "fifty" in err["message"]
        ws.send_text("{not json")
        assert "JSON" in receive_until(ws, "error")["message"]
        ws.send_bytes(b"\x00\x01")
        assert receive_until(ws, "error")["field"] == "message"
        ws.send_text(json.dumps({"type": "setpoint", "r_mm": 40}))
        for _ in range(200):
            msg = receive_until(ws, "telemetry")
            if msg["state"]["setpoint"] == pytest.approx(0.04):
                break
        else:
            raise AssertionError("the valid set point after the bad ones was not applied")


def test_the_session_limit_refuses_politely():
    with TestClient(create_app(LabConfig(max_sessions=1))) as c:
        with c.websocket_connect("/ws") as ws1:
            ws1.receive_json()
            with c.websocket_connect("/ws") as ws2:
                msg = ws2.receive_json()
                assert msg["type"] == "refused" and "try again" in msg["message"]
        with c.websocket_connect("/ws") as ws3:  # the first left: room again
            assert ws3.receive_json()["type"] == "config"


def test_floods_are_rate_limited(client):
    with client.websocket_connect("/ws") as ws:
        ws.receive_json()
        for _ in range(150):
            ws.send_text('{"type": "ping"}')
        err = receive_until(ws, "error", limit=2000)
        assert err["field"] == "rate" and "dropped" in err["message"]
        assert receive_until(ws, "telemetry")["state"]["running"]


def test_recording_downloads_only_from_its_own_session(client):
    with client.websocket_connect("/ws") as ws, client.websocket_connect("/ws") as other:
        sid = ws.receive_json()["session"]
        other_sid = other.receive_json()["session"]
        ws.send_text('{"type": "record", "action": "start"}')
        receive_until(ws, "recordings")
        for _ in range(10):
            receive_until(ws, "telemetry")
        ws.send_text('{"type": "record", "action": "stop"}')
        items = receive_until(ws, "recordings")["items"]
        assert items[0]["finished"] and items[0]["samples"] > 50
        resp = client.get(f"/api/sessions/{sid}/recordings/1.csv")
        assert resp.status_code == 200 and resp.headers["content-type"].startswith("text/csv")
        table = np.loadtxt(io.StringIO(resp.text), delimiter=",", skiprows=1)
        assert table.shape[0] == items[0]["samples"]
        assert client.get(f"/api/sessions/{other_sid}/recordings/1.csv").status_code == 404
        assert client.get(f"/api/sessions/{sid}/recordings/2.csv").status_code == 404
        overlay = client.get(f"/api/sessions/{sid}/recordings/1.json").json()
        assert overlay["t"][0] == 0.0 and len(overlay["r"]) == len(overlay["t"])
    # the session is gone with its websocket, and so are its recordings
    assert client.get(f"/api/sessions/{sid}/recordings/1.csv").status_code == 404


@pytest.mark.parametrize(
    "path",
    [
        "/static/../server.py",
        "/static/%2e%2e/server.py",
        "/static/..%2f..%2fpyproject.toml",
        "/api/sessions/../../etc/passwd",
        "/etc/passwd",
        "/docs",
        "/openapi.json",
    ],
)
def test_nothing_outside_the_front_end_is_served(client, path):
    resp = client.get(path)
    assert resp.status_code == 404 or "cartseesaw lab" in resp.text
    assert "import" not in resp.text and "root:" not in resp.text


def test_front_end_and_info_are_served(client):
    assert "cartseesaw lab" in client.get("/").text
    assert client.get("/static/app.js").status_code == 200
    info = client.get("/api/info").json()
    assert "state-feedback" in [c["name"] for c in info["controllers"]]
    assert "setpoint" in info["schema"]


def test_design_and_lqr_replies(client):
    with client.websocket_connect("/ws") as ws:
        ws.receive_json()
        ws.send_text(json.dumps({"type": "lqr", "q": [100, 1, 10, 100], "r": 1}))
        lqr = receive_until(ws, "lqr")
        assert len(lqr["gains"]) == 4 and all(p[0] < 0 for p in lqr["closed_loop"])
        ws.send_text(
            json.dumps({"type": "design", "name": "state-feedback", "settings": {}, "step_mm": 30})
        )
        des = receive_until(ws, "design")
        assert des["stable"] is True and des["preview"]["status"] == "ok"
        assert des["gains"] == [6.73, 2.23, -0.38, -0.16]


@pytest.fixture(scope="module")
def fuzz_ws():
    app = create_app(
        LabConfig(max_sessions=2, rate_limit_per_s=1e6, rate_burst=1e6, experiments=False)
    )
    with TestClient(app) as c, c.websocket_connect("/ws") as ws:
        ws.receive_json()
        yield ws


@given(msg=schema_messages())
@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
def test_fuzzed_messages_never_break_the_session(fuzz_ws, msg):
    try:
        raw = json.dumps(msg)
    except ValueError:
        return
    fuzz_ws.send_text(raw)
    fuzz_ws.send_text('{"type": "ping"}')
    for _ in range(500):
        reply = fuzz_ws.receive_json()
        if reply["type"] == "error":
            assert reply["message"] and "\n" not in reply["message"]
        if reply["type"] == "pong":
            break
    else:
        raise AssertionError("the session stopped answering")
    fuzz_ws.send_text('{"type": "run", "action": "reset"}')


@pytest.mark.slow
def test_experiments_run_and_their_report_is_served_to_that_session_only():
    app = create_app(LabConfig(max_sessions=3, experiments_only=("fig9",)))
    with (
        TestClient(app) as c,
        c.websocket_connect("/ws") as ws,
        c.websocket_connect("/ws") as other,
    ):
        sid = ws.receive_json()["session"]
        other_sid = other.receive_json()["session"]
        assert c.get("/api/info").json()["experiments"] is True
        ws.send_text('{"type": "experiments", "action": "run"}')
        assert receive_until(ws, "experiments")["state"] in ("queued", "running")
        assert c.get(f"/api/sessions/{sid}/report/report.html").status_code == 404
        done = receive_until(ws, "experiments", limit=50 * 300)
        if done["state"] == "running":  # the queue's "now running" message
            done = receive_until(ws, "experiments", limit=50 * 300)
        assert done["state"] == "done", done["message"]
        assert "script-src" not in resp_csp(c, sid, done["report"])
        resp = c.get(f"/api/sessions/{sid}/report/{done['report']}")
        assert resp.status_code == 200 and "fig9" in resp.text
        assert c.get(f"/api/sessions/{other_sid}/report/report.html").status_code == 404
        assert c.get(f"/api/sessions/{sid}/report/../meta.json").status_code == 404
        folder = app.state.manager.sessions[sid].experiments.folder
    assert not folder.exists()  # deleted with the session


def test_a_controller_that_raises_trips_the_estop_and_the_session_survives(client):
    with client.websocket_connect("/ws") as ws:
        ws.receive_json()
        session = next(iter(client.app.state.manager.sessions.values()))

        class Broken:
            name = "broken"
            log_names = ()

            def initial_state(self):
                return None

            def step(self, state, measurement, reference, t):
                raise RuntimeError("sensor bus fault")

            def log_values(self, state):
                return ()

        session.controller = Broken()
        err = receive_until(ws, "error")
        assert err["field"] == "controller" and "sensor bus fault" in err["message"]
        state = receive_until(ws, "telemetry")["state"]
        assert state["estop"] and not state["running"]
        ws.send_text('{"type": "controller", "name": "lqr-ff"}')
        ws.send_text('{"type": "run", "action": "reset"}')
        for _ in range(100):
            state = receive_until(ws, "telemetry")["state"]
            if state["running"]:
                break
        assert state["running"]


def test_a_running_experiments_job_ends_with_its_session():
    app = create_app(LabConfig(max_sessions=2, experiments_only=("fig9",)))
    with TestClient(app) as c:
        with c.websocket_connect("/ws") as ws:
            sid = ws.receive_json()["session"]
            ws.send_text('{"type": "experiments", "action": "run"}')
            assert receive_until(ws, "experiments")["state"] in ("queued", "running")
            job = app.state.manager.sessions[sid].experiments
            for _ in range(200):
                if job.proc is not None:
                    break
                time.sleep(0.01)
        for _ in range(200):
            if not job.folder.exists():
                break
            time.sleep(0.05)
        assert job.proc.returncode is not None and not job.folder.exists()


def test_a_cross_origin_page_cannot_open_a_session(client):
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect) as exc:
        with client.websocket_connect("/ws", headers={"origin": "http://evil.example"}) as ws:
            ws.receive_json()
    assert exc.value.code == 1008
    with client.websocket_connect("/ws", headers={"origin": "http://127.0.0.1"}) as ws:
        assert ws.receive_json()["type"] == "config"


def test_the_panel_has_a_strict_content_security_policy(client):
    csp = client.get("/").headers["content-security-policy"]
    assert "script-src 'self'" in csp and "frame-ancestors 'none'" in csp
