"""The teacher's view of a classroom lab.

It shows the join link and its QR code and every session live, with an e-stop, a reset and a
set-point broadcast for any or all of them.

``GET /teacher`` serves the page (``static/teacher.html``); it reads the teacher's key from the
URL fragment (``/teacher#key=...``, never sent in a request line) and opens ``WS /ws/teacher``
with it. Twice a second the server sends ``sessions``: per session its label (S1, S2, ...), the
student's label, controller, set point, run state, alarms and real-time factor, never its secret
id. The teacher sends ``{"type": "estop" | "reset", "session": "S3" | "all"}`` and
``{"type": "broadcast", "points_mm": [...], "hold_s": 5}`` (every session steps through the set
points from now, ``hold_s`` apart).
"""

from __future__ import annotations

import asyncio
import json
import math
from typing import Any

from fastapi import FastAPI, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse

from ..units import MM
from .access import STATIC_DIR, Classroom, dumps, same_origin
from .protocol import SETPOINT_LIMIT_MM, Field, ProtocolError, _check

TEACHER_HZ = 2.0
"""Updates of the session list per second."""
MAX_BROADCAST_POINTS = 16
TEACHER_SCHEMA: dict[str, dict[str, Field]] = {
    "estop": {"session": Field("name")},
    "reset": {"session": Field("name")},
    "broadcast": {
        "points_mm": Field("numbers", lo=-SETPOINT_LIMIT_MM, hi=SETPOINT_LIMIT_MM),
        "hold_s": Field("number", required=False, lo=0.5, hi=60.0),
    },
}
"""The teacher's messages (the length of ``points_mm`` is checked separately: 1 to 16)."""


def qr_svg(url: str) -> str | None:
    """The QR code of ``url`` as an SVG data URI, or None without the optional ``segno``."""
    try:
        import segno
    except ImportError:
        return None
    return segno.make(url, error="m").svg_data_uri(scale=6, dark="#0b1017", light="#ffffff")


def parse_teacher(raw: str) -> dict[str, Any]:
    """Validate one message from the teacher's page."""
    try:
        data = json.loads(raw)
    except ValueError:
        raise ProtocolError("message: got text that is not JSON, expected a JSON object") from None
    if not isinstance(data, dict) or data.get("type") not in TEACHER_SCHEMA:
        raise ProtocolError(f"type: expected one of {', '.join(TEACHER_SCHEMA)}", "type")
    kind = data["type"]
    fields = TEACHER_SCHEMA[kind]
    out: dict[str, Any] = {"type": kind}
    for key, value in data.items():
        if key == "type":
            continue
        if key not in fields:
            raise ProtocolError(f"{kind}: got the unknown field {key!r}", str(key))
        spec = fields[key]
        if key == "points_mm":
            n = len(value) if isinstance(value, list) else 0
            if not 1 <= n <= MAX_BROADCAST_POINTS:
                raise ProtocolError(
                    f"broadcast.points_mm: got {n} points, expected 1 to {MAX_BROADCAST_POINTS}",
                    key,
                )
            spec = Field("numbers", lo=spec.lo, hi=spec.hi, length=n)
        out[key] = _check(f"{kind}.{key}", value, spec)
    for key, spec in fields.items():
        if spec.required and key not in out:
            raise ProtocolError(f"{kind}.{key}: missing, expected {spec.describe()}", key)
    return out


def session_rows(manager: Any) -> list[dict[str, Any]]:
    """What the teacher sees of each session (no secret ids)."""
    rows = []
    for sid, session in list(manager.sessions.items()):
        extras = manager.extras.get(sid)
        if extras is None:
            continue
        state = session.state()
        rtf = extras.meter.value
        rows.append(
            {
                "session": extras.label,
                "student": extras.owner.label if extras.owner is not None else "",
                "controller": session.controller_name,
                "rig": session.rig_name,
                "setpoint_mm": session.setpoint / MM,
                "r_mm": float(session.x[0]) / MM,
                "t": state["t"],
                "state": "estop" if session.estop else "paused" if session.paused else "running",
                "status": session.status,
                "alarms": list(extras.alarm_state.get("active", [])),
                "rtf": rtf if rtf is not None and math.isfinite(rtf) else None,
                "sequence": state["sequence"],
            }
        )
    return rows


def apply_teacher(manager: Any, msg: dict[str, Any]) -> str:
    """Apply a validated teacher message; return what was done, in words."""
    by_label = {e.label: manager.sessions[sid] for sid, e in manager.extras.items()}
    if msg["type"] in ("estop", "reset"):
        label = msg["session"]
        targets = list(by_label.values()) if label == "all" else [by_label.get(label)]
        if targets == [None]:
            raise ProtocolError(f"{msg['type']}.session: got {label!r}, no such session", "session")
        for s in targets:
            if msg["type"] == "estop":
                s.emergency_stop("e-stop by the teacher")
            else:
                s.reset()
        return f"{msg['type']}: {label}"
    hold = msg.get("hold_s", 5.0)
    points = tuple((i * hold, v * MM) for i, v in enumerate(msg["points_mm"]))
    for s in by_label.values():
        if not s.estop:
            s.start_sequence(points)
            s.sequence_name = "teacher"
    return f"broadcast: {len(points)} set points, {hold:g} s apart, to {len(by_label)} sessions"


def add_teacher_routes(app: FastAPI, manager: Any, classroom: Classroom) -> None:
    """Add ``GET /teacher`` and ``WS /ws/teacher`` to the lab's app."""

    @app.get("/teacher", include_in_schema=False)
    async def teacher_page() -> FileResponse:
        return FileResponse(STATIC_DIR / "teacher.html", headers={"Cache-Control": "no-store"})

    @app.websocket("/ws/teacher")
    async def teacher_ws(ws: WebSocket) -> None:
        host = ws.headers.get("host")
        if not manager.access.host_ok(host) or not same_origin(ws.headers.get("origin"), host):
            await ws.close(code=1008, reason="refused")
            return
        if not classroom.is_teacher(ws.query_params.get("key")):
            await ws.close(code=1008, reason="the teacher's key is wrong")
            return
        await ws.accept()
        scheme = "https" if ws.url.scheme == "wss" else "http"
        base = manager.access.public_url or f"{scheme}://{host}/"
        join_url = f"{base}?class={classroom.code}"
        await ws.send_text(
            dumps(
                {
                    "type": "class",
                    "code": classroom.code,
                    "join_url": join_url,
                    "qr": qr_svg(join_url),
                    "max_sessions": manager.config.max_sessions,
                    "sessions_per_student": classroom.sessions_per_token,
                }
            )
        )

        async def push() -> None:
            while True:
                await ws.send_text(
                    dumps(
                        {
                            "type": "sessions",
                            "items": session_rows(manager),
                            "students": len(classroom.students),
                        }
                    )
                )
                await asyncio.sleep(1.0 / TEACHER_HZ)

        pusher = asyncio.create_task(push())
        try:
            while True:
                message = await ws.receive()
                if message["type"] == "websocket.disconnect":
                    return
                try:
                    msg = parse_teacher(message.get("text") or "")
                    reply = {"type": "event", "message": apply_teacher(manager, msg)}
                except ProtocolError as exc:
                    reply = {"type": "error", "field": exc.field, "message": str(exc)}
                await ws.send_text(dumps(reply))
        except (WebSocketDisconnect, ConnectionError, RuntimeError):
            return
        finally:
            pusher.cancel()
