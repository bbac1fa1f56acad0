"""The lab's web server: FastAPI, one websocket per browser session, static front end.

Routes
------
``GET /``                                    the panel (``static/index.html``)
``GET /static/...``                          the front end, from the package only
``GET /api/info``                            rigs, controllers and their settings, limits, schema
``WS  /ws``                                  one session: telemetry out, commands in
``GET /api/sessions/{sid}/recordings/{id}.csv``   a recording of that session, as trace.csv
``GET /api/sessions/{sid}/recordings/{id}.json``  the same, decimated, for the overlay chart

Nothing else is served: the static folder is the package's own, and a recording is reachable only
with its session's secret id. See ``docs/lab.md`` for the message protocol.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import secrets
import threading
import time
from pathlib import Path
from typing import Any

from fastapi import FastAPI, HTTPException, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from ..controllers.registry import controller_names, controller_spec
from ..errors import CartSeesawError
from ..plain import plain
from ..units import MM
from . import design, experiments
from .protocol import SCHEMA, ProtocolError, parse_message
from .session import (
    LabConfig,
    LabSession,
    available_rigs,
    recording_csv,
    recording_result,
)

STATIC_DIR = Path(__file__).parent / "static"
OVERLAY_POINTS = 2000
"""Points per signal of a recording sent for the overlay chart."""
MAX_TICK_BACKLOG = 50
"""Ticks (1 s) a late stream catches up on, so a short stall keeps 50 messages/s on average."""
ERROR_INTERVAL = 1.0
"""At most one rate-limit error per this many seconds [s]."""


PANEL_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self' ws: wss:; frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
)
"""Content-Security-Policy of the panel: its own files only, no inline code, no framing."""


def same_origin(origin: str | None, host: str | None) -> bool:
    """Whether a websocket's Origin header is the server's own (or absent: not a browser)."""
    if origin is None:
        return True
    if host is None:
        return False
    from urllib.parse import urlsplit

    parts = urlsplit(origin)
    return parts.scheme in ("http", "https") and parts.netloc.lower() == host.lower()


class TokenBucket:
    """A rate limit: ``rate`` tokens per second, at most ``burst`` saved up."""

    def __init__(self, rate: float, burst: float) -> None:
        self.rate, self.burst = rate, burst
        self.tokens = burst
        self.last = time.monotonic()

    def take(self) -> bool:
        """Whether one more message is allowed now."""
        now = time.monotonic()
        self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class SessionManager:
    """The running sessions, bounded by ``config.max_sessions``."""

    def __init__(self, config: LabConfig) -> None:
        self.config = config
        self.sessions: dict[str, LabSession] = {}

    def open(self) -> LabSession | None:
        """A new session, or None when the lab is full."""
        if len(self.sessions) >= self.config.max_sessions:
            return None
        sid = secrets.token_urlsafe(18)
        session = LabSession(sid, self.config, seed=secrets.randbits(32))
        self.sessions[sid] = session
        return session

    async def close(self, session: LabSession) -> None:
        """Forget a session, its recordings and its experiment report."""
        self.sessions.pop(session.id, None)
        if session.experiments is not None:
            await session.experiments.aclose()


def _dumps(obj: Any) -> str:
    return json.dumps(obj, allow_nan=False, separators=(",", ":"))


def controller_catalogue() -> list[dict[str, Any]]:
    """Every registered controller with its default settings and summary."""
    out = []
    for name in controller_names():
        spec = controller_spec(name)
        out.append({"name": name, "summary": spec.summary, "settings": plain(dict(spec.settings))})
    return out


def create_app(config: LabConfig | None = None) -> FastAPI:
    """Build the lab application."""
    config = config or LabConfig()
    app = FastAPI(title="cartseesaw lab", docs_url=None, redoc_url=None, openapi_url=None)
    manager = SessionManager(config)
    app.state.manager = manager
    app.state.config = config
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-store"})

    @app.get("/favicon.ico", include_in_schema=False)
    async def favicon() -> Response:
        return FileResponse(STATIC_DIR / "favicon.svg", media_type="image/svg+xml")

    @app.get("/api/stats")
    async def stats() -> JSONResponse:
        now = time.monotonic()
        return JSONResponse(
            {
                "sessions": [
                    {
                        "messages_sent": s.messages_sent,
                        "uptime": now - s.opened,
                        "t": s.t,
                        "samples": s.samples_total,
                    }
                    for s in manager.sessions.values()
                ]
            }
        )

    @app.get("/api/info")
    async def info() -> JSONResponse:
        from .. import __version__

        return JSONResponse(
            plain(
                {
                    "version": __version__,
                    "rigs": available_rigs(),
                    "controllers": controller_catalogue(),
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

    def _recording(sid: str, rec_id: int):
        session = manager.sessions.get(sid)
        rec = session.find_recording(rec_id) if session is not None else None
        if rec is None:
            raise HTTPException(status_code=404, detail="no such recording in this session")
        return session, rec

    @app.get("/api/sessions/{sid}/recordings/{rec_id}.csv")
    async def recording_download(sid: str, rec_id: int) -> Response:
        session, rec = _recording(sid, rec_id)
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
    async def recording_overlay(sid: str, rec_id: int) -> JSONResponse:
        session, rec = _recording(sid, rec_id)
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
    async def report_file(sid: str, path: str) -> FileResponse:
        session = manager.sessions.get(sid)
        job = session.experiments if session is not None else None
        found = job.file(path) if job is not None else None
        if found is None:
            raise HTTPException(status_code=404, detail="no such report file in this session")
        return FileResponse(found, headers={"Cache-Control": "no-store"})

    @app.middleware("http")
    async def security_headers(request, call_next):
        response = await call_next(request)
        response.headers["X-Content-Type-Options"] = "nosniff"
        if request.url.path == "/" or request.url.path.startswith("/static/"):
            response.headers["Content-Security-Policy"] = PANEL_CSP
        return response

    @app.websocket("/ws")
    async def websocket_endpoint(ws: WebSocket) -> None:
        if not same_origin(ws.headers.get("origin"), ws.headers.get("host")):
            # Browsers let any web page open a websocket to 127.0.0.1; only the lab's own page
            # (or a non-browser client, which sends no Origin) may drive a rig.
            await ws.close(code=1008, reason="cross-origin connection refused")
            return
        await ws.accept()
        session = manager.open()
        if session is None:
            await ws.send_text(
                _dumps(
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
            await _serve(ws, session, config)
        finally:
            await manager.close(session)

    return app


async def _serve(ws: WebSocket, session: LabSession, config: LabConfig) -> None:
    lock = asyncio.Lock()

    async def send(obj: dict[str, Any]) -> None:
        try:
            text = _dumps(obj)
        except ValueError:  # a NaN log value or an infinite limit: send null instead
            text = _dumps(plain(obj))
        async with lock:
            await ws.send_text(text)
        session.messages_sent += 1

    session.notify = send
    await send(session.describe())
    ticker = asyncio.create_task(_tick(session, config, send))
    try:
        await _read(ws, session, config, send)
    finally:
        ticker.cancel()
        if session.design_task is not None:
            session.design_task.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await ticker


async def _tick(session: LabSession, config: LabConfig, send) -> None:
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
        try:
            batch = session.advance(per_tick)
        except Exception as exc:  # a controller that raises: safe state, tell the operator
            session.emergency_stop(f"the controller failed: {exc}".splitlines()[0])
            session.paused = True
            batch = session.advance(0)
            await send({"type": "error", "field": "controller", "message": session.status})
        await send(batch)


async def _read(ws: WebSocket, session: LabSession, config: LabConfig, send) -> None:
    bucket = TokenBucket(config.rate_limit_per_s, config.rate_burst)
    last_limit_error = -math.inf
    dropped = 0
    while True:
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
            reply = await handle(session, msg)
        except ProtocolError as exc:
            await send({"type": "error", "field": exc.field, "message": str(exc)})
            continue
        except (CartSeesawError, ValueError, TypeError, ArithmeticError) as exc:
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            await send({"type": "error", "field": "", "message": text})
            continue
        for item in reply:
            await send(item)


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
        msg.get("settings") or {},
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
        fn, args = _design_call(session, msg)
        try:
            reply = await asyncio.to_thread(_limited, fn, *args)
        except (CartSeesawError, ValueError, TypeError, ArithmeticError) as exc:
            reply = {"type": "error", "field": kind, "message": str(exc).splitlines()[0]}
        if session.notify is not None:
            await session.notify(reply)


async def handle(session: LabSession, msg: dict[str, Any]) -> list[dict[str, Any]]:
    """Apply one validated message to the session; return the replies to send."""
    kind = msg["type"]
    if kind == "ping":
        return [{"type": "pong", "state": session.state()}]
    if kind == "setpoint":
        session.set_setpoint(msg["r_mm"] * MM)
        return []
    if kind == "controller":
        session.set_controller(msg["name"], msg.get("settings"))
        return [session.describe()]
    if kind in ("design", "lqr"):
        _start_design(session, msg)
        return []
    if kind == "disturb":
        duration = msg.get("duration_ms")
        session.disturb(msg["kind"], msg.get("value"), duration * 1e-3 if duration else None)
        return [{"type": "event", "message": f"disturbance: {msg['kind']}"}]
    if kind == "supervisor":
        return [_supervisor(session, msg)]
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
            session.experiments.start(session.notify)
        return [session.experiments.status()]
    raise ProtocolError(f"type: got {kind!r}, expected a known message type", "type")


SUPERVISORS = {"paper": "paper-supervisory", "smooth": "supervisory-smooth"}
"""Supervisor variant -> controller: Eq. (12) literally, or the improved smooth blend."""
LQR_FAMILY = ("lqr", "lqr-ff", "supervisory-smooth")
"""Controllers whose LQR weights (q, r, at) carry over into the smooth supervisor."""


def _supervisor(session: LabSession, msg: dict[str, Any]) -> dict[str, Any]:
    """Toggle the supervisory integral, with M_x and k_I.

    On: the ``paper`` variant runs ``paper-supervisory`` (band M_x, k_I, the printed gains); the
    ``smooth`` variant runs ``supervisory-smooth`` with full integration inside M_x, fading out
    by 2.5 M_x, and the current LQR weights. Off: back to the controller that ran before.
    """
    from .session import default_controller

    current = session.controller_name
    if not msg["enabled"]:
        previous = getattr(session, "pre_supervisor", None) or default_controller()
        session.set_controller(*previous)
        session.pre_supervisor = None
        return session.describe()
    variant = msg.get("variant", "smooth")
    name = SUPERVISORS[variant]
    if name not in controller_names():
        raise ProtocolError(
            f"supervisor.variant: got {variant!r}, but '{name}' is not in this build", "variant"
        )
    base = dict(session.controller_settings)
    band = msg.get("band_mm", 2.0 if variant == "paper" else 20.0) * MM
    settings: dict[str, Any] = {}
    if variant == "paper":
        settings = {"band": band, "k_i": msg.get("k_i", 1.0)}
        if "gains" in base:
            settings["gains"] = base["gains"]
    else:
        settings = {
            "band_in": band,
            "band_out": max(2.5 * band, band + 1e-3),
            "k_i": msg.get("k_i", 10.0),
        }
        if current in LQR_FAMILY:
            settings.update({k: base[k] for k in ("q", "r", "at") if k in base})
    if current not in SUPERVISORS.values():
        session.pre_supervisor = (current, dict(session.controller_settings))
    session.set_controller(name, settings)
    return session.describe()
