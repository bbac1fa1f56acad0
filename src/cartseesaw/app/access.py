"""Who may talk to the lab: the Host check, the security headers and classroom join tokens.

- **Host check (DNS rebinding).** A web page on ``evil.example`` whose name an attacker points at
  127.0.0.1 would be "same origin" with itself while talking to the lab. Every request and
  websocket therefore carries a ``Host`` whose name must be one the server is bound to
  (:func:`allowed_hosts`); anything else gets 421 (HTTP) or close code 1008 (websocket).
- **Headers.** Every response has a Content-Security-Policy (the panel's own files; API and
  report answers may load nothing or only their inline styles and images), ``Referrer-Policy:
  no-referrer`` (join tokens live in URLs) and ``X-Content-Type-Options: nosniff``. The panel's
  ``connect-src`` names its own host only, for ws: and wss:.
- **Classroom.** ``cartseesaw lab --classroom`` gives the class one code, shown on the teacher's
  page as a URL and a QR code. A student's page exchanges it for a personal join token
  (:meth:`Classroom.join`); every websocket and API call then carries the token, which expires
  after ``token_ttl``, opens at most ``sessions_per_token`` sessions, shares one rate limit, and
  reaches only its own sessions' recordings. The teacher's page uses a separate secret key.
"""

from __future__ import annotations

import math
import secrets
import socket
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

STATIC_DIR = Path(__file__).parent / "static"
"""The panel's static files (HTML, JS, CSS), shipped with the package."""


def same_origin(origin: str | None, host: str | None) -> bool:
    """Whether a websocket's Origin header is the server's own (or absent: not a browser)."""
    if origin is None:
        return True
    if host is None:
        return False
    parts = urlsplit(origin)
    return parts.scheme in ("http", "https") and parts.netloc.lower() == host.lower()


def dumps(obj: Any) -> str:
    """A message as compact JSON (no NaN: callers pass it through ``plain`` first)."""
    import json

    return json.dumps(obj, allow_nan=False, separators=(",", ":"))


LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
"""Names of this machine that are always accepted in ``Host``."""
WILDCARD_BINDS = ("0.0.0.0", "::", "")
TOKEN_TTL = 8 * 3600.0
"""A student's join token lasts this long [s] (a school day)."""
SESSIONS_PER_TOKEN = 2
"""Sessions (browser tabs) one join token may hold open at once."""
MAX_STUDENTS = 100
"""Join tokens a class hands out in all (each join is one more)."""
JOIN_RATE, JOIN_BURST = 2.0, 40.0
"""Joins per second for the whole server (a class joining at once fits in the burst)."""


def host_name(host_header: str | None) -> str | None:
    """The name part of a Host header (no port, no brackets), lower case; None if malformed."""
    if not host_header:
        return None
    try:
        parts = urlsplit("//" + host_header)
        name = parts.hostname
        _ = parts.port  # raises ValueError for a bad port
    except ValueError:
        return None
    return name.lower() if name else None


def allowed_hosts(bind_host: str, extra: Iterable[str] = ()) -> frozenset[str]:
    """Host names a server bound to ``bind_host`` answers to.

    Loopback names always; the bound address itself; on a wildcard bind (0.0.0.0, ::) this
    machine's host name and its addresses; and the ``extra`` names given with ``--allow-host``.
    """
    names = {*LOOPBACK_NAMES, *(e.lower() for e in extra)}
    if bind_host in WILDCARD_BINDS:
        hostname = socket.gethostname()
        names.add(hostname.lower())
        try:
            for info in socket.getaddrinfo(hostname, None):
                names.add(str(info[4][0]).lower())
        except OSError:
            pass
    else:
        names.add(bind_host.strip("[]").lower())
    return frozenset(names)


def panel_csp(host: str) -> str:
    """The panel's Content-Security-Policy: own files only; websockets to its own host only."""
    return (
        "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
        f"connect-src 'self' ws://{host} wss://{host}; frame-ancestors 'none'; "
        "base-uri 'none'; form-action 'none'"
    )


API_CSP = "default-src 'none'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
"""API answers (JSON, CSV) load nothing and are never framed."""
REPORT_CSP = (
    "default-src 'none'; img-src 'self' data:; style-src 'unsafe-inline'; "
    "frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
)
"""The experiments report: its inline stylesheet and data: figures; no script at all."""
REFERRER_POLICY = "no-referrer"


def csp_for(path: str, host: str) -> str:
    """The Content-Security-Policy of a response to ``path``."""
    if "/report/" in path:
        return REPORT_CSP
    if path.startswith("/api/"):
        return API_CSP
    return panel_csp(host)


class TokenBucket:
    """A rate limit: ``rate`` tokens per second, at most ``burst`` saved up."""

    def __init__(self, rate: float, burst: float, clock: Callable[[], float] = time.monotonic):
        self.rate, self.burst, self.clock = rate, burst, clock
        self.tokens = burst
        self.last = clock()

    def take(self) -> bool:
        """Whether one more message is allowed now."""
        now = self.clock()
        self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


@dataclass
class Student:
    """One join token: who holds it, until when, its open sessions and its rate limit."""

    token: str
    label: str
    expires: float
    bucket: TokenBucket
    sessions: set[str] = field(default_factory=set)


class Classroom:
    """A class on one lab server: the class code, the teacher's key and the students' tokens.

    Parameters
    ----------
    rate, burst : float
        The operator-message rate limit, applied per token (all its sessions together).
    token_ttl : float
        Lifetime of a join token [s].
    sessions_per_token : int
        Sessions one token may hold open at once.
    clock : callable
        Monotonic clock [s] (tests pass a fake one).
    """

    def __init__(
        self,
        rate: float,
        burst: float,
        *,
        token_ttl: float = TOKEN_TTL,
        sessions_per_token: int = SESSIONS_PER_TOKEN,
        max_students: int = MAX_STUDENTS,
        code: str | None = None,
        teacher_key: str | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.code = code or secrets.token_urlsafe(6)
        self.teacher_key = teacher_key or secrets.token_urlsafe(24)
        self.rate, self.burst = rate, burst
        self.token_ttl = token_ttl
        self.sessions_per_token = sessions_per_token
        self.max_students = max_students
        self.clock = clock
        self.students: dict[str, Student] = {}
        self.joined = 0
        self.join_bucket = TokenBucket(JOIN_RATE, JOIN_BURST, clock)

    def join(self, code: object) -> Student | None:
        """A new join token for ``code``; None if the code is wrong or the class is full."""
        if not isinstance(code, str) or not secrets.compare_digest(code, self.code):
            return None
        if self.joined >= self.max_students:
            return None
        self.joined += 1
        token = secrets.token_urlsafe(24)
        student = Student(
            token,
            f"student {self.joined}",
            self.clock() + self.token_ttl,
            TokenBucket(self.rate, self.burst, self.clock),
        )
        self.students[token] = student
        return student

    def student(self, token: object) -> Student | None:
        """The holder of a valid, unexpired ``token``, else None."""
        if not isinstance(token, str) or not token:
            return None
        found = None
        for known, student in self.students.items():  # compare every one: constant time
            if secrets.compare_digest(known, token):
                found = student
        if found is None or self.clock() >= found.expires:
            return None
        return found

    def is_teacher(self, key: object) -> bool:
        """Whether ``key`` is the teacher's key."""
        return isinstance(key, str) and secrets.compare_digest(key, self.teacher_key)

    def expire_all(self) -> None:
        """End every token now (tests; the end of a class)."""
        for s in self.students.values():
            s.expires = -math.inf


@dataclass
class Access:
    """The server's access rules: accepted Host names, the classroom (if any), experiment slots."""

    hosts: frozenset[str] = frozenset(LOOPBACK_NAMES)
    classroom: Classroom | None = None
    public_url: str | None = None
    """The URL students open (``http://ADDR:PORT/``), for the join link; None: the teacher's."""
    experiment_slots: int = 1
    """Experiment runs (child processes of ``cartseesaw reproduce``) at once, all sessions
    together; further runs queue. Each takes about 200 MB and one core."""

    def host_ok(self, host_header: str | None) -> bool:
        """Whether a request's Host header names this server."""
        name = host_name(host_header)
        return name is not None and name in self.hosts
