"""Who may reach the lab: the Host check, security headers, the experiment cap, classroom tokens.

Everything runs in-process through starlette's TestClient, which speaks as 127.0.0.1: nothing
binds any address.
"""

import json
import sys

import pytest
from starlette.websockets import WebSocketDisconnect

from cartseesaw.app import experiments
from cartseesaw.app.access import Access, Classroom
from cartseesaw.app.server import create_app
from cartseesaw.app.session import LabConfig
from tests.integration.test_lab_server import receive_until
from tests.labtools import TestClient

TTL = 60.0
"""Join-token lifetime in these tests [s of the fake clock]."""


class FakeClock:
    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


def refused_code(client, url, **kwargs):
    """The close code of a websocket the server refuses before accepting it."""
    with pytest.raises(WebSocketDisconnect) as exc:
        with client.websocket_connect(url, **kwargs) as ws:
            ws.receive_json()
    return exc.value.code


# -- the Host check (DNS rebinding) and the headers ---------------------------------------------
def test_a_foreign_host_name_is_refused_on_http_and_websocket():
    with TestClient(create_app(LabConfig(max_sessions=2))) as c:
        evil = {"host": "evil.example:8050"}
        assert c.get("/api/info", headers=evil).status_code == 421
        assert c.get("/", headers=evil).status_code == 421
        code = refused_code(
            c, "/ws", headers={**evil, "origin": "http://evil.example:8050"}
        )  # matching Origin: it passed the same-origin check before
        assert code == 1008
        assert c.get("/api/info").status_code == 200
        assert c.get("/api/info", headers={"host": "localhost:8050"}).status_code == 200


def test_every_answer_has_a_csp_and_no_referrer():
    with TestClient(create_app(LabConfig(max_sessions=2))) as c:
        panel = c.get("/", headers={"host": "127.0.0.1:8050"})
        csp = panel.headers["content-security-policy"]
        connect = next(d for d in csp.split(";") if "connect-src" in d).split()
        assert connect == ["connect-src", "'self'", "ws://127.0.0.1:8050", "wss://127.0.0.1:8050"]
        for path in ("/api/info", "/api/stats", "/api/mode", "/api/sessions/x/recordings/1.csv"):
            resp = c.get(path)
            assert resp.headers["content-security-policy"].startswith("default-src 'none'"), path
            assert resp.headers["referrer-policy"] == "no-referrer"
        assert panel.headers["referrer-policy"] == "no-referrer"


def test_experiment_children_are_capped_server_wide_and_the_rest_queue(monkeypatch):
    # A stand-in child that takes a while: what is tested is the queue, not the experiments.
    monkeypatch.setattr(
        experiments.ExperimentJob,
        "command",
        lambda self: [sys.executable, "-c", "import time; time.sleep(1.0)"],
    )
    app = create_app(LabConfig(max_sessions=3), Access(experiment_slots=1))
    with TestClient(app) as c, c.websocket_connect("/ws") as one, c.websocket_connect("/ws") as two:
        one.receive_json()
        two.receive_json()
        one.send_text('{"type": "experiments", "action": "run"}')
        receive_until(one, "experiments")
        running = receive_until(one, "experiments")
        assert running["state"] == "running"
        two.send_text('{"type": "experiments", "action": "run"}')
        assert receive_until(two, "experiments")["state"] == "queued"
        jobs = [s.experiments for s in app.state.manager.sessions.values()]
        assert sum(j.proc is not None for j in jobs) == 1  # one child at a time
        assert receive_until(one, "experiments", limit=2000)["state"] == "failed"  # no report
        assert receive_until(two, "experiments", limit=2000)["state"] == "running"


# -- classroom -----------------------------------------------------------------------------------
@pytest.fixture
def clock():
    return FakeClock()


@pytest.fixture
def classroom(clock):
    return Classroom(
        30.0,
        60.0,
        code="class-code",
        teacher_key="the-teachers-key",
        token_ttl=TTL,
        sessions_per_token=1,
        clock=clock,
    )


@pytest.fixture
def client(classroom):
    app = create_app(LabConfig(max_sessions=6), Access(classroom=classroom))
    with TestClient(app) as c:
        yield c


def join(client, code="class-code"):
    resp = client.post("/api/join", json={"code": code})
    return resp.json()["token"] if resp.status_code == 200 else resp.status_code


def test_the_class_code_gives_tokens_and_wrong_codes_get_none(client):
    assert client.get("/api/mode").json() == {"classroom": True}
    assert join(client, "guess") == 403
    assert join(client, "") == 403
    one, two = join(client), join(client)
    assert isinstance(one, str) and len(one) > 20 and one != two


def test_tokens_are_refused_when_missing_wrong_or_expired(client, clock):
    assert client.get("/api/info").status_code == 401
    assert client.get("/api/info?token=not-a-token").status_code == 401
    assert client.get("/api/info", headers={"x-lab-token": "the-teachers-key"}).status_code == 200
    assert refused_code(client, "/ws") == 1008
    assert refused_code(client, "/ws?token=not-a-token") == 1008
    token = join(client)
    assert client.get(f"/api/info?token={token}").status_code == 200
    with client.websocket_connect(f"/ws?token={token}") as ws:
        assert ws.receive_json()["type"] == "config"
    clock.now += TTL + 1
    assert client.get(f"/api/info?token={token}").status_code == 401
    assert refused_code(client, f"/ws?token={token}") == 1008


def test_a_token_cannot_open_another_session_or_reach_anothers_recordings(client):
    alice, bob = join(client), join(client)
    with (
        client.websocket_connect(f"/ws?token={alice}") as a,
        client.websocket_connect(f"/ws?token={bob}") as b,
    ):
        sid_a = a.receive_json()["session"]
        sid_b = b.receive_json()["session"]
        # Replayed for another session: the token already holds its one session.
        assert refused_code(client, f"/ws?token={alice}") == 1013
        a.send_text('{"type": "record", "action": "start"}')
        receive_until(a, "recordings")
        a.send_text('{"type": "setpoint", "r_mm": 30}')
        receive_until(a, "telemetry")
        a.send_text('{"type": "record", "action": "stop"}')
        rec = receive_until(a, "recordings")["items"][0]
        csv = f"/api/sessions/{sid_a}/recordings/{rec['id']}.csv"
        assert client.get(f"{csv}?token={alice}").status_code == 200
        assert client.get(f"{csv}?token={bob}").status_code == 404  # Bob's token, Alice's id
        assert client.get(csv).status_code == 401
        json_url = f"/api/sessions/{sid_a}/recordings/{rec['id']}.json?token={bob}"
        assert client.get(json_url).status_code == 404
        # Bob's commands reach Bob's rig only.
        b.send_text('{"type": "run", "action": "estop"}')
        assert receive_until(b, "event")["state"]["estop"]
        state_a = receive_until(a, "telemetry")["state"]
        assert not state_a["estop"] and state_a["setpoint"] == pytest.approx(0.03)
        assert sid_a != sid_b


def test_the_rate_limit_is_per_token():
    classroom = Classroom(30.0, 60.0, code="c", sessions_per_token=2)
    app = create_app(LabConfig(max_sessions=4), Access(classroom=classroom))
    with TestClient(app) as c:
        token = c.post("/api/join", json={"code": "c"}).json()["token"]
        with (
            c.websocket_connect(f"/ws?token={token}") as one,
            c.websocket_connect(f"/ws?token={token}") as two,
        ):
            one.receive_json()
            two.receive_json()
            for _ in range(40):  # 80 in all: over the burst of 60 only together
                one.send_text('{"type": "ping"}')
                two.send_text('{"type": "ping"}')
            errors = []
            for ws in (one, two):
                for _ in range(400):
                    msg = ws.receive_json()
                    if msg["type"] == "error":
                        errors.append(msg["field"])
                        break
            assert "rate" in errors


def test_the_teacher_sees_every_session_and_can_estop_reset_and_broadcast(client):
    assert refused_code(client, "/ws/teacher?key=wrong") == 1008
    alice, bob = join(client), join(client)
    with (
        client.websocket_connect(f"/ws?token={alice}") as a,
        client.websocket_connect(f"/ws?token={bob}") as b,
        client.websocket_connect("/ws/teacher?key=the-teachers-key") as t,
    ):
        a.receive_json()
        b.receive_json()
        cls = t.receive_json()
        assert cls["type"] == "class" and cls["join_url"].endswith("?class=class-code")
        assert cls["qr"] is None or cls["qr"].startswith("data:image/svg+xml")
        rows = receive_until(t, "sessions")["items"]
        assert sorted(r["student"] for r in rows) == ["student 1", "student 2"]
        assert all("session" in r and len(r["session"]) < 6 for r in rows)  # labels, not ids
        assert not any(s in json.dumps(rows) for s in client.app.state.manager.sessions)
        first = rows[0]["session"]
        t.send_text(json.dumps({"type": "estop", "session": first}))
        assert "estop" in receive_until(t, "event")["message"]
        rows = receive_until(t, "sessions")["items"]
        assert [r["state"] for r in rows if r["session"] == first] == ["estop"]
        t.send_text(json.dumps({"type": "reset", "session": "all"}))
        receive_until(t, "event")
        t.send_text(json.dumps({"type": "broadcast", "points_mm": [40, -20], "hold_s": 2}))
        assert "2 set points" in receive_until(t, "event")["message"]
        for ws in (a, b):  # telemetry sent before the broadcast may still be queued
            for _ in range(200):
                state = receive_until(ws, "telemetry")["state"]
                if state["sequence"] == "teacher":
                    break
            assert state["sequence"] == "teacher" and not state["estop"]
            assert state["setpoint"] == pytest.approx(0.04)
        t.send_text(json.dumps({"type": "broadcast", "points_mm": [500]}))
        assert receive_until(t, "error")["field"] == "broadcast.points_mm"
