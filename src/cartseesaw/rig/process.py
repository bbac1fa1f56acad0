"""The virtual rig in its own process, reached over a local socket as if over a wire.

:class:`ProcessRig` starts ``python -m cartseesaw.rig.process`` with one end of a Unix socket
pair and speaks a small binary protocol to it, so the runner's loop crosses a process boundary
every sample, as it would cross a bus to a real rig.

Protocol (little-endian, fixed size):

- request: one byte op code and four float64 arguments (33 bytes);
- ``READ`` is answered by :data:`N_REPLY` float64 values, ``SAFE`` by a 4-byte acknowledgement,
  ``STATUS`` by length-prefixed JSON; every other request is one-way, and the socket keeps them in
  order, so a write is in place before the next read.

The server has its own watchdog, like NI's: if no request arrives for ``watchdog_timeout`` seconds
after start, it puts the plant in the safe state. When its peer goes away it exits.
"""

from __future__ import annotations

import json
import math
import os
import select
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ..sensors import readings_flicker
from .base import AbstractRig, Reading, RigDisconnected, RigError
from .virtual import Fault

OP_START, OP_READ, OP_WRITE, OP_SAFE, OP_DIST, OP_CLOSE, OP_STATUS, OP_INJECT = range(8)
REQUEST = struct.Struct("<B4d")
N_STATE_MAX = 8
N_REPLY = 9 + N_STATE_MAX
REPLY = struct.Struct(f"<{N_REPLY}d")
LENGTH = struct.Struct("<I")
REPLY_TIMEOUT = 1.0
"""Seconds the client waits for a reply before it declares the rig lost."""
START_TIMEOUT = 60.0
"""Seconds the rig process may take to start (numba loads its cache)."""
WATCHDOG_TIMEOUT = 0.1
"""Seconds without a request after which the rig process enters the safe state by itself."""
FAULT_CODES = {
    "sensor_stuck": 0,
    "sensor_nan": 1,
    "valve_stuck": 2,
    "supply_lost": 3,
    "latency": 4,
    "rig_died": 5,
}


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise EOFError
        buf += chunk
    return bytes(buf)


class ProcessRig(AbstractRig):
    """A :class:`~cartseesaw.rig.virtual.VirtualRig` running in a child process.

    Parameters
    ----------
    scenario : Scenario
        The scenario whose rig, plant, initial state, seed and disturbances the child simulates.
    faults : iterable of Fault
        Faults scheduled in the child.
    lockstep : bool
        Advance one sample per read (deterministic replay).
    watchdog_timeout : float
        Silence [s] after which the child enters the safe state by itself.
    realtime_priority : int
        If > 0, the child asks for ``SCHED_FIFO`` at this priority (as the runner's loop may), so
        it answers promptly on a busy machine; refused quietly without the privilege.
    spin : float
        If > 0, the child sleeps between samples only until ``spin`` seconds before the next
        read is due, then polls the socket, so it is awake when the read comes (costs CPU).
    """

    name = "virtual-process"
    has_truth = True
    has_supply_pressure = True

    def __init__(
        self,
        scenario: Any,
        *,
        faults: Iterable[Fault] = (),
        lockstep: bool = False,
        watchdog_timeout: float = WATCHDOG_TIMEOUT,
        realtime_priority: int = 0,
        spin: float = 0.0,
    ) -> None:
        from ..sim.model import build_model

        self.lockstep = bool(lockstep)
        model = build_model(scenario.rig(), scenario.plant, scenario.linearize_at)
        self._n_state = model.nx
        if self._n_state > N_STATE_MAX:
            raise RigError(f"a {self._n_state}-state rig does not fit the wire format")
        self.force_limit = float(model.rig.actuator.force_limit)
        self.channels_flicker = readings_flicker(model.rig.sensors)
        self._faults = list(faults)
        self._closed = False
        self._broken = False
        self._last_status: dict[str, Any] = {}
        config = {
            "scenario": scenario.to_dict(),
            "faults": [f.to_dict() for f in self._faults],
            "lockstep": self.lockstep,
            "watchdog_timeout": float(watchdog_timeout),
            "realtime_priority": int(realtime_priority),
            "spin": float(spin),
        }
        parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        src = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ)
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "cartseesaw.rig.process", str(child.fileno())],
                pass_fds=(child.fileno(),),
                env=env,
            )
        except OSError as exc:
            parent.close()
            child.close()
            raise RigError(f"cannot start the virtual rig process: {exc}") from None
        child.close()
        self._sock = parent
        try:
            payload = json.dumps(config).encode()
            parent.sendall(LENGTH.pack(len(payload)) + payload)
            parent.settimeout(START_TIMEOUT)
            ready = _recv_exact(parent, LENGTH.size)
            if LENGTH.unpack(ready)[0] != 0:
                n = LENGTH.unpack(ready)[0]
                message = _recv_exact(parent, n).decode()
                raise RigError(f"the virtual rig process refused its configuration: {message}")
            parent.settimeout(REPLY_TIMEOUT)
        except BaseException as exc:
            self._kill()
            if isinstance(exc, (EOFError, OSError)):
                raise RigError(
                    f"the virtual rig process did not start (exit code {self._proc.poll()})"
                ) from None
            raise

    # -- the interface ---------------------------------------------------------------------

    def start(self, t0: float) -> None:
        """Send the time origin to the child."""
        self._send(OP_START, t0)

    def read(self) -> Reading:
        """One round trip: the child advances its plant to now and measures it."""
        self._send(OP_READ)
        try:
            data = _recv_exact(self._sock, REPLY.size)
        except (EOFError, ConnectionError):
            raise RigDisconnected(self._lost("closed the connection")) from None
        except TimeoutError:
            self._broken = True  # a late reply may still come: never read it as another answer
            raise RigDisconnected(
                self._lost(f"did not reply within {REPLY_TIMEOUT * 1e3:.0f} ms")
            ) from None
        v = REPLY.unpack(data)
        return Reading(
            y=np.array(v[0:2]),
            raw=np.array(v[0:2]),
            supply_pressure=v[2],
            force=v[3],
            disturbance=np.array(v[4:6]),
            step=int(v[6]),
            safe=bool(v[7]),
            truth=np.array(v[9 : 9 + self._n_state]),
        )

    def write(self, force: float) -> None:
        """Send the force command (one-way)."""
        self._send(OP_WRITE, force)

    def set_disturbance(self, load_torque: float, cart_force: float) -> None:
        """Send an operator disturbance (one-way)."""
        self._send(OP_DIST, load_torque, cart_force)

    def inject(self, fault: Fault) -> None:
        """Activate ``fault`` in the child now."""
        value = math.nan if fault.value is None else fault.value
        channel = 0.0 if fault.channel == "r" else 1.0
        self._send(OP_INJECT, FAULT_CODES[fault.kind], channel, value)

    def safe_state(self) -> None:
        """Put the child in the safe state and wait for its acknowledgement.

        The child's own watchdog backs this up. A child that is gone or does not answer within
        :data:`REPLY_TIMEOUT` is left to it.
        """
        try:
            self._send(OP_SAFE)
            if not self._broken:
                _recv_exact(self._sock, LENGTH.size)
        except (RigDisconnected, EOFError, OSError):
            self._broken = True

    def status(self) -> dict[str, Any]:
        """The child's plant step, safe-state entry and active faults (last known if it died)."""
        if self._closed or self._broken or self._proc.poll() is not None:
            return {**self._last_status, "exit_code": self._proc.poll()}
        try:
            self._send(OP_STATUS)
            n = LENGTH.unpack(_recv_exact(self._sock, LENGTH.size))[0]
            self._last_status = json.loads(_recv_exact(self._sock, n))
        except (RigDisconnected, EOFError, OSError):
            pass
        return dict(self._last_status)

    def close(self) -> None:
        """Put the child in the safe state, let it exit, and reap it."""
        if self._closed:
            return
        self.status()
        self._closed = True
        try:
            self._send(OP_CLOSE)
        except RigDisconnected:
            pass
        try:
            self._proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._sock.close()

    def describe(self) -> dict[str, Any]:
        """Rig settings for the run metadata."""
        return {
            "rig": self.name,
            "lockstep": self.lockstep,
            "pid": self._proc.pid,
            "faults": [f.to_dict() for f in self._faults],
        }

    # -- internals ---------------------------------------------------------------------------

    def _send(self, op: int, a: float = 0.0, b: float = 0.0, c: float = 0.0) -> None:
        try:
            self._sock.sendall(REQUEST.pack(op, a, b, c, 0.0))
        except OSError:
            raise RigDisconnected(self._lost("closed the connection")) from None

    def _lost(self, what: str) -> str:
        code = self._proc.poll()
        died = f", and exited with code {code}" if code is not None else ""
        return f"the virtual rig process (pid {self._proc.pid}) {what}{died}"

    def _kill(self) -> None:
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait()
        self._sock.close()
        self._closed = True


POLL_GRACE = 0.002
"""Seconds past the due time the child keeps polling before it blocks on the socket again."""


def _wait_readable(poller: Any, due: float, spin: float) -> None:
    """Sleep until ``spin`` before ``due``, then poll without blocking until a request is there.

    The child is then already running when the runner's read arrives, so it does not pay the
    wake-up latency of a sleeping process (hundreds of µs on a busy virtual machine).
    """
    now = time.monotonic()
    if due - spin > now:
        time.sleep(due - spin - now)
    limit = due + POLL_GRACE
    while time.monotonic() < limit:
        if poller.poll(0):
            return


def serve(fd: int) -> int:
    """The child's main loop: answer requests until the peer closes or asks to close."""
    from ..errors import CartSeesawError
    from ..scenario import scenario_from_dict
    from .virtual import VirtualRig

    sock = socket.socket(fileno=fd)
    n = LENGTH.unpack(_recv_exact(sock, LENGTH.size))[0]
    config = json.loads(_recv_exact(sock, n))
    try:
        scenario = scenario_from_dict(config["scenario"])
        faults = [Fault(**f) for f in config["faults"]]
        rig = VirtualRig.from_scenario(scenario, faults=faults, lockstep=config["lockstep"])
    except CartSeesawError as exc:
        message = str(exc).encode()
        sock.sendall(LENGTH.pack(len(message)) + message)
        return 2
    nx = rig.model.nx
    priority = int(config.get("realtime_priority", 0))
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, AttributeError):
            pass
    sock.sendall(LENGTH.pack(0))
    watchdog = float(config["watchdog_timeout"])
    spin = float(config.get("spin", 0.0))
    poller = select.poll()
    poller.register(sock, select.POLLIN)
    due: float | None = None
    started = False
    reply = [0.0] * N_REPLY
    kinds = {code: kind for kind, code in FAULT_CODES.items()}
    while True:
        if due is not None:
            _wait_readable(poller, due, spin)
            due = None
        try:
            data = _recv_exact(sock, REQUEST.size)
        except TimeoutError:
            rig.safe_state()  # the runner went quiet: our own watchdog
            sock.settimeout(None)
            continue
        except (EOFError, ConnectionError):
            rig.close()
            return 0
        op, a, b, c, _ = REQUEST.unpack(data)
        if op == OP_READ:
            try:
                r = rig.read()
            except RigDisconnected:
                os._exit(3)  # the injected death: no goodbye, no flush
            reply[0], reply[1] = r.y
            reply[2], reply[3] = r.supply_pressure, r.force
            reply[4], reply[5] = r.disturbance
            reply[6], reply[7] = float(r.step), float(r.safe)
            reply[9 : 9 + nx] = r.truth.tolist()
            sock.sendall(REPLY.pack(*reply))
        elif op == OP_WRITE:
            rig.write(a)
            if spin > 0 and started and not rig.lockstep:
                due = rig._t0 + (rig._k + 1) * rig.dt
        elif op == OP_START:
            rig.start(a)
            started = True
            sock.settimeout(watchdog)
        elif op == OP_SAFE:
            rig.safe_state()
            sock.sendall(LENGTH.pack(0))
        elif op == OP_DIST:
            rig.set_disturbance(a, b)
        elif op == OP_INJECT:
            channel = "r" if b == 0.0 else "theta"
            value = None if math.isnan(c) else c
            rig.inject(Fault(kind=kinds[int(a)], channel=channel, value=value))
        elif op == OP_STATUS:
            payload = json.dumps(rig.status()).encode()
            sock.sendall(LENGTH.pack(len(payload)) + payload)
        elif op == OP_CLOSE:
            rig.close()
            return 0
        if not started:
            sock.settimeout(None)


def _main(fd: int) -> int:
    """Run :func:`serve` as a child process: its parent owns the terminal and the signals.

    Ctrl-C reaches the whole process group, but stopping is the parent's decision (it e-stops and
    then closes this rig), so the child ignores SIGINT. A parent that dies or gives up mid-request
    closes the socket: the child then ends quietly, without a traceback on the shared terminal.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return serve(fd)
    except (EOFError, ConnectionError):
        return 0


if __name__ == "__main__":
    sys.exit(_main(int(sys.argv[1])))
