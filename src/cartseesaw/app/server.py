"""The lab's web server: FastAPI, one websocket per browser session, static front end.

Routes
------
``GET /``                                    the panel (``static/index.html``)
``GET /static/...``                          the front end, from the package only
``GET /api/mode``                            whether this is a classroom (public)
``POST /api/join``                           classroom: a class code in, a join token out
``GET /api/info``                            rigs, controllers and their settings, limits, schema
``WS  /ws``                                  one session: telemetry out, commands in
``GET /teacher``, ``WS /ws/teacher``         classroom: the teacher's view (``classroom.py``)
``GET /api/sessions/{sid}/recordings/{id}.csv``   a recording of that session, as trace.csv
``GET /api/sessions/{sid}/recordings/{id}.json``  the same, decimated, for the overlay chart

Nothing else is served: the static folder is the package's own, and a recording is reachable only
with its session's secret id (and, in a classroom, the join token that opened the session). Every
request must name this server in its Host header (``access.py``). See ``docs/lab.md`` for the
message protocol.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import secrets
import threading
import time
from typing import Any

from fastapi import FastAPI, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, JSONResponse, PlainTextResponse, Response
from fastapi.staticfiles import StaticFiles

from ..controllers.registry import controller_names, controller_spec
from ..errors import CartSeesawError
from ..plain import plain
from ..units import MM
from . import design, experiments
from .access import (
    REFERRER_POLICY,
    STATIC_DIR,
    Access,
    Student,
    TokenBucket,
    csp_for,
    dumps,
    same_origin,
)
from .alarms import Alarms, RealTimeMeter
from .labels import check_lab_settings, settings_labels
from .protocol import SCHEMA, ProtocolError, parse_message
from .recording import recording_csv, recording_result
from .session import (
    LabConfig,
    LabSession,
    available_rigs,
)
from .stepmetrics import StepTracker
from .supervisor import supervisor_command

OVERLAY_POINTS = 2000
"""Points per signal of a recording sent for the overlay chart."""
MAX_TICK_BACKLOG = 50
"""Ticks (1 s) a late stream catches up on, so a short stall keeps 50 messages/s on average."""
ERROR_INTERVAL = 1.0
"""At most one rate-limit error per this many seconds [s]."""


DISCONNECTED = (WebSocketDisconnect, ConnectionError)
"""What a send to a browser that has gone raises (uvicorn's sans-io websockets raise the first)."""


class SessionExtras:
    """What the server keeps beside a session: its owner, label, alarms, meters and step scorer."""

    def __init__(self, session: LabSession, label: str, owner: Student | None) -> None:
        self.label = label
        self.owner = owner
        self.alarms = Alarms()
        self.meter = RealTimeMeter()
        self.steps = StepTracker(session.rig.seesaw)
        self.alarm_state: dict[str, Any] = {"active": [], "counts": {}, "rtf": None}
        self.metrics: dict[str, Any] | None = None
        self.recording_id: int | None = None


class SessionManager:
    """The running sessions, bounded by ``config.max_sessions``."""

    def __init__(self, config: LabConfig, access: Access) -> None:
        self.config = config
        self.access = access
        self.sessions: dict[str, LabSession] = {}
        self.extras: dict[str, SessionExtras] = {}
        self.opened = 0
        self._slots: asyncio.Semaphore | None = None

    @property
    def experiment_slots(self) -> asyncio.Semaphore:
        """The cap on experiment children, all sessions together (made in the event loop)."""
        if self._slots is None:
            self._slots = asyncio.Semaphore(self.access.experiment_slots)
        return self._slots

    def open(self, owner: Student | None = None) -> LabSession | None:
        """A new session, or None when the lab is full."""
        if len(self.sessions) >= self.config.max_sessions:
            return None
        sid = secrets.token_urlsafe(18)
        session = LabSession(sid, self.config, seed=secrets.randbits(32))
        self.sessions[sid] = session
        self.opened += 1
        self.extras[sid] = SessionExtras(session, f"S{self.opened}", owner)
        if owner is not None:
            owner.sessions.add(sid)
        return session

    def owned(self, sid: str, student: Student | None) -> LabSession | None:
        """Session ``sid`` if ``student`` may reach it (outside a classroom: anyone with the id)."""
        session = self.sessions.get(sid)
        if session is None:
            return None
        if self.access.classroom is not None and (
            student is None or self.extras[sid].owner is not student
        ):
            return None
        return session

    async def close(self, session: LabSession) -> None:
        """Forget a session, its recordings and its experiment report."""
        self.sessions.pop(session.id, None)
        extras = self.extras.pop(session.id, None)
        if extras is not None and extras.owner is not None:
            extras.owner.sessions.discard(session.id)
        if session.experiments is not None:
            await session.experiments.aclose()


def controller_catalogue() -> list[dict[str, Any]]:
    """Every registered controller with its default settings and summary."""
    out = []
    for name in controller_names():
        spec = controller_spec(name)
        out.append({"name": name, "summary": spec.summary, "settings": plain(dict(spec.settings))})
    return out


def request_token(request: Request | WebSocket) -> str | None:
    """A join token from the ``token`` query parameter or the ``X-Lab-Token`` header."""
    return request.query_params.get("token") or request.headers.get("x-lab-token")


def create_app(config: LabConfig | None = None, access: Access | None = None) -> FastAPI:
    """Build the lab application.

    ``access`` holds the accepted Host names, the classroom (tokens) and the experiment cap;
    the default answers to loopback names only and has no classroom.
    """
    config = config or LabConfig()
    access = access or Access()
    app = FastAPI(title="cartseesaw lab", docs_url=None, redoc_url=None, openapi_url=None)
    manager = SessionManager(config, access)
    app.state.manager = manager
    app.state.config = config
    app.state.access = access
    classroom = access.classroom
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    def student_of(request: Request) -> Student | None:
        """The request's token holder; in a classroom, no valid token is a 401."""
        if classroom is None:
            return None
        student = classroom.student(request_token(request))
        if student is None:
            raise HTTPException(status_code=401, detail="a valid join token is needed")
        return student

    def teacher_or_student(request: Request) -> None:
        if classroom is not None and not classroom.is_teacher(request_token(request)):
            student_of(request)

    @app.get("/api/mode")
    async def mode() -> JSONResponse:
        return JSONResponse({"classroom": classroom is not None})

    @app.post("/api/join")
    async def join(request: Request) -> JSONResponse:
        if classroom is None:
            raise HTTPException(status_code=404, detail="this lab is not a classroom")
        if not classroom.join_bucket.take():
            raise HTTPException(status_code=429, detail="too many joins; try again in a moment")
        try:
            body = await request.json()
        except ValueError:
            body = None
        code = body.get("code") if isinstance(body, dict) else None
        student = classroom.join(code)
        if student is None:
            raise HTTPException(status_code=403, detail="wrong class code (or the class is full)")
        return JSONResponse(
            {"token": student.token, "label": student.label, "expires_in": classroom.token_ttl},
            headers={"Cache-Control": "no-store"},
        )

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-store"})

    @app.get("/favicon.ico", include_in_schema=False)
    async def favicon() -> Response:
        return FileResponse(STATIC_DIR / "favicon.svg", media_type="image/svg+xml")

    @app.get("/api/stats")
    async def stats(request: Request) -> JSONResponse:
        if classroom is not None and not classroom.is_teacher(request_token(request)):
            raise HTTPException(status_code=401, detail="the teacher's key is needed")
        now = time.monotonic()
        return JSONResponse(
            {
                "sessions": [
                    {
                        "messages_sent": s.messages_sent,
                        "uptime": now - s.opened,
                        "t": s.t,
                        "samples": s.samples_total,
                        "label": manager.extras[s.id].label if s.id in manager.extras else "",
                        "rtf": manager.extras[s.id].meter.value if s.id in manager.extras else None,
                    }
                    for s in manager.sessions.values()
                ]
            }
        )

    @app.get("/api/info")
    async def info(request: Request) -> JSONResponse:
        from .. import __version__

        teacher_or_student(request)
        return JSONResponse(
            plain(
                {
                    "version": __version__,
                    "rigs": available_rigs(),
                    "controllers": controller_catalogue(),
                    "labels": settings_labels(),
                    "loop_dt": config.dt,
                    "max_record_s": config.max_record_s,
                    "classroom": classroom is not None,
                    "sessions": len(manager.sessions),
                    "max_sessions": config.max_sessions,
                    "telemetry_hz": config.telemetry_hz,
                    "experiments": config.experiments,
                    "schema": {
                        kind: {
                            name: {"kind": f.kind, "required": f.required, "accepts": f.describe()}
                            for name, f in fields.items()
                        }
                        for kind, fields in SCHEMA.items()
                    },
                }
            )
        )

    def _recording(request: Request, sid: str, rec_id: int):
        session = manager.owned(sid, student_of(request))
        rec = session.find_recording(rec_id) if session is not None else None
        if rec is None:
            raise HTTPException(status_code=404, detail="no such recording in this session")
        return session, rec

    @app.get("/api/sessions/{sid}/recordings/{rec_id}.csv")
    async def recording_download(request: Request, sid: str, rec_id: int) -> Response:
        session, rec = _recording(request, sid, rec_id)
        text = await asyncio.to_thread(recording_csv, rec, session)
        return Response(
            text,
            media_type="text/csv",
            headers={
                "Content-Disposition": f'attachment; filename="lab-run-{rec.id}.csv"',
                "Cache-Control": "no-store",
            },
        )

    @app.get("/api/sessions/{sid}/recordings/{rec_id}.json")
    async def recording_overlay(request: Request, sid: str, rec_id: int) -> JSONResponse:
        session, rec = _recording(request, sid, rec_id)
        result = recording_result(rec, session)
        n = result.time.size
        step = max(1, math.ceil(n / OVERLAY_POINTS))
        t0 = float(result.time[0]) if n else 0.0
        body = {
            **rec.summary(),
            "t": (result.time[::step] - t0).tolist(),
            "r": result.states[::step, 0].tolist(),
            "theta": result.states[::step, 2].tolist(),
            "force": result.force[::step].tolist(),
            "r_ref": result.reference[::step, 0].tolist(),
        }
        return JSONResponse(plain(body), headers={"Cache-Control": "no-store"})

    @app.get("/api/sessions/{sid}/report/{path:path}")
    async def report_file(request: Request, sid: str, path: str) -> FileResponse:
        session = manager.owned(sid, student_of(request))
        job = session.experiments if session is not None else None
        found = job.file(path) if job is not None else None
        if found is None:
            raise HTTPException(status_code=404, detail="no such report file in this session")
        return FileResponse(found, headers={"Cache-Control": "no-store"})

    @app.middleware("http")
    async def security_headers(request, call_next):
        host = request.headers.get("host")
        if not access.host_ok(host):
            # DNS rebinding: a foreign name pointed at this machine. Refuse before routing.
            response: Response = PlainTextResponse(
                "421 Misdirected Request: this lab does not answer to that Host name",
                status_code=421,
            )
        else:
            response = await call_next(request)
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["Referrer-Policy"] = REFERRER_POLICY
        response.headers["Content-Security-Policy"] = csp_for(request.url.path, host or "")
        return response

    if classroom is not None:
        from .classroom import add_teacher_routes

        add_teacher_routes(app, manager, classroom)

    @app.websocket("/ws")
    async def websocket_endpoint(ws: WebSocket) -> None:
        if not access.host_ok(ws.headers.get("host")):
            await ws.close(code=1008, reason="unknown Host name refused")
            return
        if not same_origin(ws.headers.get("origin"), ws.headers.get("host")):
            # Browsers let any web page open a websocket to 127.0.0.1; only the lab's own page
            # (or a non-browser client, which sends no Origin) may drive a rig.
            await ws.close(code=1008, reason="cross-origin connection refused")
            return
        student = None
        if classroom is not None:
            student = classroom.student(request_token(ws))
            if student is None:
                await ws.close(code=1008, reason="join token refused: wrong or expired")
                return
            if len(student.sessions) >= classroom.sessions_per_token:
                await ws.close(code=1013, reason="this join token has all its sessions open")
                return
        await ws.accept()
        session = manager.open(student)
        if session is None:
            await ws.send_text(
                dumps(
                    {
                        "type": "refused",
                        "message": (
                            f"The lab is full: {config.max_sessions} sessions are running, "
                            "which is its limit. Please try again in a few minutes."
                        ),
                    }
                )
            )
            await ws.close(code=1013, reason="session limit reached")
            return
        try:
            await _serve(ws, session, manager, student)
        except DISCONNECTED:
            pass  # the browser left in the middle of a reply: nothing to report
        finally:
            await manager.close(session)

    return app


async def _serve(
    ws: WebSocket, session: LabSession, manager: SessionManager, student: Student | None
) -> None:
    lock = asyncio.Lock()
    config = manager.config
    extras = manager.extras[session.id]
    gone = False

    async def send(obj: dict[str, Any]) -> None:
        nonlocal gone
        if gone:
            return
        if obj.get("type") == "config":  # the running controller's K, shown beside the designer's
            k = design.controller_gains(session.controller)
            obj = {**obj, "gains": k.tolist() if k is not None else None}
        try:
            text = dumps(obj)
        except ValueError:  # a NaN log value or an infinite limit: send null instead
            text = dumps(plain(obj))
        try:
            async with lock:
                await ws.send_text(text)
        except (*DISCONNECTED, RuntimeError):  # closed while sending: the reader ends the session
            gone = True
            return
        session.messages_sent += 1

    session.notify = send
    await send(session.describe())
    ticker = asyncio.create_task(_tick(session, extras, config, send))
    bucket = student.bucket if student is not None else None
    try:
        await _read(ws, session, config, send, bucket, lambda: gone, manager.experiment_slots)
    finally:
        ticker.cancel()
        if session.design_task is not None:
            session.design_task.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await ticker


def saturation_limit(session: LabSession) -> float:
    """The force bound a command saturates at: the controller's own or the rig's, the smaller."""
    own = getattr(session.controller, "force_max", math.inf)
    return min(session.force_limit, own if isinstance(own, float) else math.inf)


async def _observe(session: LabSession, extras: SessionExtras, batch: dict[str, Any], send) -> None:
    """Alarms, the real-time factor, step metrics and the 60 s auto-stop, from one batch.

    Observers only: they read the telemetry ``advance`` returned and never touch the loop.
    """
    extras.alarm_state = extras.alarms.update(
        batch,
        session.half_stroke,
        saturation_limit(session),
        session.pneumatic,
        extras.meter.value,
    )
    batch["alarms"] = extras.alarm_state
    metrics = extras.steps.observe(batch)
    if metrics is not None:
        extras.metrics = metrics
        await send(metrics)
    rec_id = batch["state"]["recording"]
    if extras.recording_id is not None and rec_id is None:
        # The recording ended inside the loop (its length limit) or by a command; tell the panel.
        rec = session.find_recording(extras.recording_id)
        if rec is not None and rec.count * session.timing.dt >= session.config.max_record_s:
            await send(
                {
                    "type": "event",
                    "kind": "recording_limit",
                    "message": (
                        f"recording run {rec.id} stopped at its {session.config.max_record_s:g} s "
                        "limit; its CSV is ready"
                    ),
                }
            )
        await send({"type": "recordings", "items": [r.summary() for r in session.recordings]})
    extras.recording_id = rec_id


async def _tick(session: LabSession, extras: SessionExtras, config: LabConfig, send) -> None:
    """Advance the session in wall-clock time and stream one telemetry batch per tick.

    Every tick advances exactly one period of samples (20 at 50 Hz and 1 ms), so simulated time
    is ticks × period. A tick that comes late is followed at once by the ones it missed: after a
    short stall of the server the stream catches up and keeps its rate on average. A stall longer
    than :data:`MAX_TICK_BACKLOG` ticks is skipped; simulated time then falls behind wall time.
    """
    loop = asyncio.get_running_loop()
    period = 1.0 / config.telemetry_hz
    per_tick = max(1, round(period / session.timing.dt))
    next_tick = loop.time() + period
    while True:
        await asyncio.sleep(max(0.0, next_tick - loop.time()))
        next_tick += period
        now = loop.time()
        if now - next_tick > MAX_TICK_BACKLOG * period:
            next_tick = now + period
        running = not session.paused
        samples_before = session.samples_total
        try:
            batch = session.advance(per_tick)
        except Exception as exc:  # a controller that raises: safe state, tell the operator
            session.emergency_stop(f"the controller failed: {exc}".splitlines()[0])
            session.paused = True
            batch = session.advance(0)
            await send({"type": "error", "field": "controller", "message": session.status})
        extras.meter.tick(
            loop.time(),
            (session.samples_total - samples_before) * session.timing.dt,
            running and not session.paused,
        )
        await _observe(session, extras, batch, send)
        await send(batch)


async def _read(
    ws: WebSocket,
    session: LabSession,
    config: LabConfig,
    send,
    bucket: TokenBucket | None,
    gone=lambda: False,
    slots: asyncio.Semaphore | None = None,
) -> None:
    bucket = bucket or TokenBucket(config.rate_limit_per_s, config.rate_burst)
    last_limit_error = -math.inf
    dropped = 0
    while not gone():  # a browser that left gets no more work done for it
        try:
            message = await ws.receive()
        except WebSocketDisconnect:
            return
        if message["type"] == "websocket.disconnect":
            return
        if not bucket.take():
            dropped += 1
            now = time.monotonic()
            if now - last_limit_error >= ERROR_INTERVAL:
                last_limit_error = now
                await send(
                    {
                        "type": "error",
                        "field": "rate",
                        "message": (
                            f"too many messages: at most {config.rate_limit_per_s:g} per second; "
                            f"{dropped} dropped so far"
                        ),
                    }
                )
            continue
        raw = message.get("text")
        if raw is None:
            await send(
                {"type": "error", "field": "message", "message": "message: expected JSON text"}
            )
            continue
        try:
            msg = parse_message(raw)
            reply = await handle(session, msg, slots)
        except ProtocolError as exc:
            await send({"type": "error", "field": exc.field, "message": str(exc)})
            continue
        except (CartSeesawError, ValueError, TypeError, ArithmeticError) as exc:
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            await send({"type": "error", "field": error_field(text), "message": text})
            continue
        for item in reply:
            await send(item)


def error_field(text: str) -> str:
    """The field a one-line error names (``controller.q: got ...`` -> ``controller.q``)."""
    head, sep, _ = text.partition(": got ")
    if sep and head and all(c.isalnum() or c in "._-" for c in head):
        return head
    return ""


DESIGN_WORKERS = threading.BoundedSemaphore(2)
"""Design previews computed at once, all sessions together (each is a 5 s simulation)."""


def _limited(fn, *args):
    with DESIGN_WORKERS:
        return fn(*args)


def _design_call(session: LabSession, msg: dict[str, Any]):
    if msg["type"] == "lqr":
        return design.lqr_view, (session.rig, msg["q"], msg["r"], msg.get("r_mm", 0.0) * MM)
    return design.design_view, (
        session.rig,
        msg["name"],
        check_lab_settings(msg["name"], msg.get("settings") or {}, session.timing.dt),
        msg.get("r_mm", 0.0) * MM,
        msg.get("step_mm", 50.0) * MM,
    )


def _start_design(session: LabSession, msg: dict[str, Any]) -> None:
    """Compute a design reply in the background; while one runs, only the latest request waits.

    The reader keeps reading meanwhile, so an e-stop is never queued behind a preview.
    """
    pending = session.design_pending
    pending[msg["type"]] = msg
    if session.design_task is None or session.design_task.done():
        session.design_task = asyncio.create_task(_design_worker(session))


async def _design_worker(session: LabSession) -> None:
    pending = session.design_pending
    while pending:
        kind = next(iter(pending))
        msg = pending.pop(kind)
        try:
            fn, args = _design_call(session, msg)
            reply = await asyncio.to_thread(_limited, fn, *args)
        except (CartSeesawError, ValueError, TypeError, ArithmeticError) as exc:
            text = str(exc).splitlines()[0]
            reply = {"type": "error", "field": error_field(text) or kind, "message": text}
            reply["source"] = kind  # the panel highlights the field but does not repeat Apply's
        if session.notify is not None:
            await session.notify(reply)


async def handle(
    session: LabSession, msg: dict[str, Any], slots: asyncio.Semaphore | None = None
) -> list[dict[str, Any]]:
    """Apply one validated message to the session; return the replies to send.

    ``slots`` caps the experiment children of the whole server (see ``Access``).
    """
    kind = msg["type"]
    if kind == "ping":
        return [{"type": "pong", "state": session.state()}]
    if kind == "setpoint":
        session.set_setpoint(msg["r_mm"] * MM)
        return []
    if kind == "controller":
        settings = check_lab_settings(msg["name"], msg.get("settings") or {}, session.timing.dt)
        session.set_controller(msg["name"], settings)
        return [session.describe()]
    if kind in ("design", "lqr"):
        _start_design(session, msg)
        return []
    if kind == "disturb":
        duration = msg.get("duration_ms")
        session.disturb(msg["kind"], msg.get("value"), duration * 1e-3 if duration else None)
        return [{"type": "event", "message": f"disturbance: {msg['kind']}"}]
    if kind == "supervisor":
        return [supervisor_command(session, msg)]
    if kind == "rig":
        session.set_rig(msg.get("name"), msg.get("noise"))
        return [session.describe()]
    if kind == "run":
        session.run_action(msg["action"])
        return [{"type": "event", "message": f"run: {msg['action']}", "state": session.state()}]
    if kind == "sequence":
        if msg["name"] == "stop":
            session.stop_sequence()
        else:
            session.start_sequence()
        return [{"type": "event", "message": f"sequence: {msg['name']}"}]
    if kind == "record":
        if msg["action"] == "start":
            if session.recording is not None:
                raise ProtocolError(
                    f"record.action: got 'start' while run {session.recording.id} is recording, "
                    "expected 'stop' first",
                    "action",
                )
            session.start_recording()
        else:
            session.stop_recording()
        return [
            {"type": "recordings", "items": [r.summary() for r in session.recordings]},
        ]
    if kind == "experiments":
        if not session.config.experiments:
            raise ProtocolError("experiments.action: this lab runs no experiments", "action")
        if session.experiments is None:
            session.experiments = experiments.ExperimentJob(session.config.experiments_only)
        if msg["action"] == "run":
            session.experiments.start(session.notify, slots)
        return [session.experiments.status()]
    raise ProtocolError(f"type: got {kind!r}, expected a known message type", "type")
