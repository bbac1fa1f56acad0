"""The fixed-rate runner: one controller sample per period, on absolute deadlines, safely.

Each period k, due at ``t0 + k·dt``:

1. wait for the deadline: sleep until ``spin`` seconds before it, then spin on the clock (a rig
   that paces the loop from its hardware sample clock is read instead);
2. read the rig and measure the lateness (wake time minus deadline);
3. check, in this order: e-stop (Ctrl-C, SIGTERM or a command), the watchdog (one sample later
   than ``max_lateness``, or more than ``max_late_periods`` late periods in a row), the limits
   (non-finite measurement, soft stroke and angle limits, supply pressure), a frozen sensor;
   any of these drives the rig to its safe state at once and ends the run;
4. apply the operator commands queued since the last sample (set point, gains, mode, disturbance);
5. update the estimator, step the controller (an exception or a non-finite command also trips the
   safe state), clip the command to the actuator's limit and write it;
6. record the sample and hand every ``telemetry_decimation``-th one to the telemetry thread.

A period that ends after the next deadline is an overrun; a deadline that passes entirely before
the loop gets to it is a missed period, skipped (except in lockstep), and the trace shows the gap.
Garbage collection is frozen and disabled while the loop runs.

The controller and estimator objects are the same as :func:`cartseesaw.sim.simulate` takes, and the
sample sequence is the same, so on the virtual rig a run that keeps its deadlines gives the
offline simulation's trace.
"""

from __future__ import annotations

import collections
import gc
import itertools
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers.base import AbstractController
from ..controllers.registry import make_controller
from ..disturbances import CHANNELS
from ..errors import ParameterError, check_number, field_error
from ..estimators import AbstractEstimator, estimator_names
from ..params import RigParams
from ..plant import CartSeesawPlant
from ..signals import ESTIMATE_NAMES, MEASUREMENT_NAMES, REFERENCE_NAMES, STATE_NAMES
from ..sim.result import SimResult
from ..timing import sample_count
from ..trajectories import N_REF, SetPoint
from ..units import BAR, DEG
from .base import AbstractRig, RigError

MIN_PERIOD = 1e-4
"""Shortest period the runner accepts [s] (0.1 ms)."""
LATENESS_BINS_US = (0, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000, math.inf)
"""Edges of the lateness histogram [µs]."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Limits:
    """Soft limits: crossing one puts the rig in its safe state.

    Attributes
    ----------
    stroke : float
        Largest measured |r| [m]; inside the 0.12 m hard stops.
    angle : float
        Largest measured |θ| [rad]; the seesaw tilts 2.76° at full stroke.
    min_supply_pressure, max_supply_pressure : float
        Allowed supply pressure, gauge [Pa], checked where the rig measures it.
    """

    stroke: float = 0.11
    angle: float = 8.0 * DEG
    min_supply_pressure: float = 4.0 * BAR
    max_supply_pressure: float = 7.0 * BAR

    def __post_init__(self) -> None:
        check_number("limits.stroke", self.stroke, "m")
        check_number("limits.angle", self.angle, "rad")
        check_number("limits.min_supply_pressure", self.min_supply_pressure, "Pa", inclusive=True)
        check_number("limits.max_supply_pressure", self.max_supply_pressure, "Pa")
        if self.max_supply_pressure <= self.min_supply_pressure:
            raise field_error(
                "limits.max_supply_pressure",
                self.max_supply_pressure,
                f"more than limits.min_supply_pressure ({self.min_supply_pressure:g} Pa)",
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class RunnerSettings:
    """Timing, watchdog and telemetry settings of the runner.

    Attributes
    ----------
    dt : float
        The period [s], at least :data:`MIN_PERIOD`.
    spin : float
        How long before each deadline the loop stops sleeping and spins [s].
    late_fraction : float
        A sample is late when its lateness exceeds this fraction of ``dt``.
    max_late_periods : int
        The watchdog trips after more late samples in a row than this.
    max_lateness : float
        The watchdog trips on one sample later than this [s].
    stuck_samples : int
        A channel that reads the same value this many samples in a row is frozen (checked only
        where the rig's sensors have noise; 0 turns the check off).
    telemetry_hz : float
        Batches per second sent to subscribers.
    telemetry_decimation : int
        Every n-th sample goes into the telemetry.
    start_delay : float
        Time from start to the first deadline [s].
    realtime_priority : int
        If > 0, run the loop thread under ``SCHED_FIFO`` at this priority (Linux; needs the
        privilege; refused quietly otherwise, and the metadata says so). 0 leaves it as it is.
    timer_slack : float
        The loop thread's timer slack while it runs [s] (Linux ``PR_SET_TIMERSLACK``; the
        default 50 µs of the kernel makes every sleep overshoot that much).
    """

    dt: float = 1e-3
    spin: float = 3e-4
    late_fraction: float = 0.5
    max_late_periods: int = 50
    max_lateness: float = 0.02
    stuck_samples: int = 200
    telemetry_hz: float = 50.0
    telemetry_decimation: int = 5
    start_delay: float = 0.02
    realtime_priority: int = 0
    timer_slack: float = 1e-6

    def __post_init__(self) -> None:
        dt = self.dt
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt):
            raise field_error("period", dt, f"a period >= {MIN_PERIOD * 1e3:g} ms")
        if dt < MIN_PERIOD - 1e-15:
            raise field_error(
                "period",
                f"{dt * 1e3:g} ms",
                f"a period >= {MIN_PERIOD * 1e3:g} ms",
                hint="the runner cannot keep shorter periods",
            )
        check_number("runner.spin", self.spin, "s", inclusive=True)
        check_number("runner.late_fraction", self.late_fraction, "1")
        check_number("runner.max_lateness", self.max_lateness, "s")
        check_number("runner.telemetry_hz", self.telemetry_hz, "Hz")
        check_number("runner.start_delay", self.start_delay, "s", inclusive=True)
        check_number("runner.timer_slack", self.timer_slack, "s", inclusive=True)
        for name in (
            "max_late_periods",
            "stuck_samples",
            "telemetry_decimation",
            "realtime_priority",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise field_error(f"runner.{name}", v, "an integer >= 0")
        if self.telemetry_decimation < 1:
            raise field_error("runner.telemetry_decimation", self.telemetry_decimation, ">= 1")


@dataclass(frozen=True)
class TelemetryBatch:
    """Samples for observers: ``rows`` (m, c) named by ``names``, and the runner's status."""

    names: tuple[str, ...]
    rows: np.ndarray
    status: dict[str, Any]


class TelemetryQueue:
    """A subscriber that keeps the newest ``maxsize`` batches for a consumer in another thread.

    ``runner.subscribe(q)`` (or ``session.subscribe(q)``), then ``q.get(timeout)`` from the
    consumer. When the consumer falls behind, the oldest batch is dropped, never the loop's time,
    and :attr:`dropped` counts them.
    """

    def __init__(self, maxsize: int = 100) -> None:
        self._items: collections.deque[TelemetryBatch] = collections.deque(maxlen=maxsize)
        self._ready = threading.Condition()
        self.dropped = 0

    def __call__(self, batch: TelemetryBatch) -> None:
        """Accept a batch (called from the telemetry thread)."""
        with self._ready:
            if len(self._items) == self._items.maxlen:
                self.dropped += 1
            self._items.append(batch)
            self._ready.notify()

    def get(self, timeout: float | None = None) -> TelemetryBatch | None:
        """The oldest kept batch, waiting up to ``timeout`` s; None if none came."""
        with self._ready:
            if not self._items:
                self._ready.wait(timeout)
            return self._items.popleft() if self._items else None


@dataclass
class RunOutcome:
    """How a live run went."""

    status: str
    result: SimResult
    timing: dict[str, Any]
    events: list[dict[str, Any]]
    commands: list[dict[str, Any]]
    fault: dict[str, Any] | None = None
    rig_status: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether the run completed its duration."""
        return self.status == "ok"


COMMAND_TYPES = ("setpoint", "gains", "mode", "disturbance", "estop", "stop", "fault")
"""Operator commands :meth:`Runner.post_command` accepts."""


class Runner:
    """Run a controller against a rig in real time.

    Parameters
    ----------
    rig : AbstractRig
        An open rig (the caller owns it; use it as a context manager).
    controller : AbstractController
        Any object with the controller contract.
    rig_params : RigParams
        The rig's parameters: the set-point equilibria and controller rebuilds use them.
    controller_name, controller_settings
        How ``controller`` was made, so ``gains`` and ``mode`` commands can rebuild it.
    reference : SetPoint or SetPointSequence
        The scheduled reference.
    duration : float
        Run time [s].
    settings : RunnerSettings
        Period, watchdog and telemetry.
    limits : Limits
        Soft limits.
    estimator : AbstractEstimator or None
        None is ``ideal``, allowed only on a rig that knows its true state.
    delay_steps : int
        A one-sample computation delay, as in the simulator.
    recorder : LiveRecorder or None
        Where samples and events go as the run goes.
    initial_estimate : array_like, shape (4,), or None
        The estimator's initial guess; None takes the first measurement with zero velocities.
    clock : callable
        The monotonic clock.
    """

    def __init__(
        self,
        rig: AbstractRig,
        controller: AbstractController,
        *,
        rig_params: RigParams,
        controller_name: str | None = None,
        controller_settings: Mapping[str, Any] | None = None,
        reference: Any = None,
        duration: float = 10.0,
        settings: RunnerSettings | None = None,
        limits: Limits | None = None,
        estimator: AbstractEstimator | None = None,
        delay_steps: int = 0,
        recorder: Any = None,
        initial_estimate: Any = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.rig = rig
        self.settings = settings or RunnerSettings()
        self.limits = limits or Limits()
        self.dt = self.settings.dt
        if estimator is None and not rig.has_truth:
            raise field_error(
                "estimator",
                "ideal",
                f"a real estimator: the {rig.name} rig has no true state to give "
                f"(registered: {', '.join(estimator_names()[1:]) or 'none'})",
            )
        self.n = sample_count(duration, self.dt)
        self.duration = float(duration)
        self.rig_params = rig_params
        self.plant = CartSeesawPlant(rig_params.seesaw)
        self.controller = controller
        self.controller_name = controller_name or controller.name
        self.controller_settings = dict(controller_settings or {})
        self.estimator = estimator
        self.delay_steps = int(delay_steps)
        self.recorder = recorder
        self.initial_estimate = None
        if initial_estimate is not None:
            self.initial_estimate = np.asarray(initial_estimate, dtype=float)
        self.clock = clock
        reference = reference if reference is not None else SetPoint(0.0)
        self.refs = reference.evaluate(np.arange(self.n + 1) * self.dt, self.plant)
        self.log_names = tuple(controller.log_names)
        n_act = 0
        if rig.has_truth:
            probe = getattr(rig, "model", None)
            n_act = len(probe.actuator_state_names) if probe is not None else 0
        self.actuator_state_names: tuple[str, ...] = ()
        if n_act:
            self.actuator_state_names = tuple(probe.actuator_state_names)
        self.columns = (
            "t",
            *STATE_NAMES,
            "force",
            "force_cmd",
            *REFERENCE_NAMES,
            "tau_d",
            "cart_push",
            *MEASUREMENT_NAMES,
            *ESTIMATE_NAMES,
            *self.actuator_state_names,
            *self.log_names,
            "force_rig",
            "lateness",
            "rig_step",
        )
        self._commands: collections.deque[dict[str, Any]] = collections.deque()
        self._command_log: list[dict[str, Any]] = []
        self._events: list[dict[str, Any]] = []
        self._ids = itertools.count(1)
        self._estop: str | None = None
        self._stop_requested = False
        self._stop_reason = ""
        self._subscribers: list[Callable[[TelemetryBatch], None]] = []
        self._telemetry: collections.deque[list[float]] = collections.deque()
        self._state = "idle"
        self._k = 0
        self._late_count = 0
        self._max_lateness = 0.0
        self._overruns = 0
        self._missed = 0
        self._fault: dict[str, Any] | None = None
        self._ref_override: np.ndarray | None = None
        self._op_disturbance = [0.0, 0.0]
        self._t0 = math.nan

    # -- observers and operators ---------------------------------------------------------------

    def subscribe(self, callback: Callable[[TelemetryBatch], None]) -> Callable[[], None]:
        """Call ``callback(batch)`` from the telemetry thread; returns the unsubscribe function.

        Observers only observe: the batch holds copies. A callback must return quickly (hand the
        batch to another thread or an event loop); one that raises is unsubscribed.
        """
        self._subscribers.append(callback)

        def unsubscribe() -> None:
            if callback in self._subscribers:
                self._subscribers.remove(callback)

        return unsubscribe

    def post_command(self, command: Mapping[str, Any]) -> int:
        """Queue an operator command; it is applied at the next sample boundary.

        Commands (SI units):

        - ``{"type": "setpoint", "r": 0.05}``
        - ``{"type": "gains", "settings": {"gains": [...]}}``: new settings of the controller;
        - ``{"type": "mode", "controller": "state-feedback", "settings": {...}}``: switch;
        - ``{"type": "disturbance", "channel": "load_torque", "value": 0.02}``: from now on;
        - ``{"type": "estop", "reason": "..."}``, ``{"type": "stop"}``;
        - ``{"type": "fault", "kind": ..., "channel": ..., "value": ...}`` (virtual rigs).

        Returns the command's id. A malformed command raises :class:`ParameterError` here, in the
        caller's thread, and never reaches the loop.
        """
        cmd = self._validate(dict(command))
        cmd["id"] = next(self._ids)  # atomic under the GIL: any thread may post
        cmd["posted_wall"] = time.time()
        self._commands.append(cmd)
        return int(cmd["id"])

    def status(self) -> dict[str, Any]:
        """A snapshot of the loop for people and observers."""
        return {
            "state": self._state,
            "k": self._k,
            "t": self._k * self.dt,
            "duration": self.duration,
            "late_periods": self._late_count,
            "max_lateness": self._max_lateness,
            "overruns": self._overruns,
            "missed": self._missed,
            "fault": self._fault,
            "controller": self.controller_name,
        }

    def _validate(self, cmd: dict[str, Any]) -> dict[str, Any]:
        kind = cmd.get("type")
        if kind not in COMMAND_TYPES:
            raise field_error("command.type", kind, f"one of {', '.join(COMMAND_TYPES)}")
        if kind == "setpoint":
            r = cmd.get("r")
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r):
                raise field_error("command.r", r, "a finite cart position [m]")
            if abs(r) >= self.limits.stroke:
                raise field_error("command.r", r, f"|r| < {self.limits.stroke:g} m (soft limit)")
            row = SetPoint(float(r)).evaluate(np.zeros(1), self.plant)[0]
            return {"type": kind, "r": float(r), "_row": row}
        if kind in ("gains", "mode"):
            name = cmd.get("controller", self.controller_name) if kind == "mode" else None
            name = name or self.controller_name
            settings = cmd.get("settings", {})
            if not isinstance(settings, Mapping):
                raise field_error("command.settings", settings, "a table of controller settings")
            merged = {**self.controller_settings, **settings} if kind == "gains" else settings
            controller = make_controller(name, self.rig_params, merged)
            out = {"type": kind, "controller": name, "settings": dict(merged)}
            return {**out, "_controller": controller}
        if kind == "disturbance":
            channel, value = cmd.get("channel"), cmd.get("value")
            if channel not in CHANNELS:
                raise field_error("command.channel", channel, f"one of {', '.join(CHANNELS)}")
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                raise field_error("command.value", value, "a finite number [N*m or N]")
            return {"type": kind, "channel": channel, "value": float(value)}
        if kind == "fault":
            from .virtual import Fault

            if not hasattr(self.rig, "inject"):
                raise field_error("command.type", kind, f"a command the {self.rig.name} rig takes")
            fault = Fault(
                kind=cmd.get("kind"), channel=cmd.get("channel", "r"), value=cmd.get("value")
            )
            return {"type": kind, **fault.to_dict(), "_fault": fault}
        return {"type": kind, "reason": str(cmd.get("reason", "operator"))}

    # -- the loop ------------------------------------------------------------------------------

    def run(self) -> RunOutcome:
        """Run to the end of the duration or to the safe state; always leaves the rig safe."""
        handlers = self._install_signal_handlers()
        switch = sys.getswitchinterval()
        tele = threading.Thread(target=self._telemetry_loop, name="telemetry", daemon=True)
        lat = np.full(self.n + 1, np.nan)
        exec_time = np.full(self.n + 1, np.nan)
        table = np.full((self.n + 1, len(self.columns)), np.nan)
        rows = 0
        try:
            self._state = "running"
            tele.start()
            restore_os = _tune_thread(self.settings)
            self._event({"event": "os", **restore_os["applied"]})
            sys.setswitchinterval(min(switch, self.dt / 5))
            gc.collect()
            gc.freeze()
            gc.disable()
            rows = self._loop(lat, exec_time, table)
        finally:
            gc.enable()
            gc.unfreeze()
            sys.setswitchinterval(switch)
            if "restore_os" in locals():
                restore_os["restore"]()
            try:
                self.rig.safe_state()
            except RigError:
                pass
            self._state = "safe" if self._fault else "done"
            tele.join(timeout=2)
            self._restore_signal_handlers(handlers)
        timing = timing_statistics(lat[:rows], exec_time[:rows], self.dt, self.settings)
        timing.update(overruns=self._overruns, missed_periods=self._missed)
        status = "ok"
        if self._fault is not None and self._fault["kind"] == "stop":
            status = f"stopped by the operator: {self._fault['detail']}"
        elif self._fault is not None:
            status = f"safe state: {self._fault['kind']}: {self._fault['detail']}"
        result = self._result(table[:rows], status)
        self._event({"event": "end", "status": status, "rows": rows})
        return RunOutcome(
            status=status,
            result=result,
            timing=timing,
            events=list(self._events),
            commands=list(self._command_log),
            fault=self._fault,
            rig_status=self.rig.status(),
        )

    def _loop(self, lat: np.ndarray, exec_time: np.ndarray, table: np.ndarray) -> int:
        rig, dt, n, clock = self.rig, self.dt, self.n, self.clock
        st, lim = self.settings, self.limits
        spin, sleep = st.spin, time.sleep
        late_limit = st.late_fraction * dt
        paces, lockstep = rig.paces_loop, rig.lockstep
        check_supply, check_stuck = rig.has_supply_pressure, rig.channels_flicker
        stuck_limit = st.stuck_samples if check_stuck else 0
        force_limit = rig.force_limit
        has_truth = rig.has_truth
        decim = st.telemetry_decimation
        recorder = self.recorder
        isfinite = math.isfinite
        n_log = len(self.log_names)
        n_act = len(self.actuator_state_names)
        controller = self.controller
        c_state = controller.initial_state()
        estimator = self.estimator
        e_state = None
        x_hat = np.zeros(4)
        pending = 0.0
        u_prev = 0.0
        consecutive = 0
        stuck = [0, 0]
        prev_y = [math.nan, math.nan]
        row = np.full(len(self.columns), np.nan)
        i_force = 5
        i_ref = 7
        i_dist = i_ref + N_REF
        i_meas = i_dist + 2
        i_est = i_meas + 2
        i_act = i_est + 4
        i_log = i_act + n_act
        i_rig = i_log + n_log
        i_lat = i_rig + 1
        first_estimate = True
        overran = 0.0

        t0 = clock() + st.start_delay
        self._t0 = t0
        rig.start(t0)
        self._event({"event": "start", "t0_monotonic": t0, "wall": time.time()})
        k = 0
        i = 0
        while k <= n:
            deadline = t0 + k * dt
            if not paces:
                remaining = deadline - clock()
                if remaining > spin:
                    sleep(remaining - spin)
                while clock() < deadline:
                    pass
                wake = clock()
            self._k = k
            t = k * dt
            fault: tuple[str, str] | None = None
            try:
                reading = rig.read()
            except RigError as exc:
                reading = None
                fault = ("rig lost", str(exc))
            if paces:
                wake = clock()
                if i == 0:  # the hardware's first tick defines the time origin
                    t0 = deadline = wake
                    self._t0 = t0
            lateness = wake - deadline
            lat[i] = lateness
            if lateness > self._max_lateness:
                self._max_lateness = lateness
            if lateness > late_limit:
                consecutive += 1
                self._late_count += 1
            else:
                consecutive = 0
            y0 = y1 = math.nan
            if fault is None:
                y0, y1 = float(reading.y[0]), float(reading.y[1])
                if self._estop is not None:
                    fault = ("e-stop", self._estop)
                elif self._stop_requested:
                    fault = ("stop", self._stop_reason)
                elif lateness > st.max_lateness:
                    fault = (
                        "watchdog",
                        f"sample {k} was {lateness * 1e3:.3g} ms late "
                        f"(limit {st.max_lateness * 1e3:g} ms)",
                    )
                elif overran > st.max_lateness:
                    fault = (
                        "watchdog",
                        f"the sample before {k} overran its period by {overran * 1e3:.3g} ms "
                        f"(limit {st.max_lateness * 1e3:g} ms)",
                    )
                elif consecutive > st.max_late_periods:
                    fault = ("watchdog", f"{consecutive} late periods in a row at sample {k}")
                elif reading.safe:
                    fault = ("rig", "the rig entered its safe state by itself (its own watchdog)")
                elif not (isfinite(y0) and isfinite(y1)):
                    fault = ("limit", f"non-finite measurement r = {y0!r}, theta = {y1!r}")
                elif abs(y0) > lim.stroke:
                    fault = ("limit", f"r = {y0 * 1e3:.2f} mm beyond ±{lim.stroke * 1e3:g} mm")
                elif abs(y1) > lim.angle:
                    fault = (
                        "limit",
                        f"theta = {math.degrees(y1):.3f} deg beyond "
                        f"±{math.degrees(lim.angle):g} deg",
                    )
                elif check_supply and not (
                    lim.min_supply_pressure <= reading.supply_pressure <= lim.max_supply_pressure
                ):
                    fault = (
                        "limit",
                        f"supply pressure {reading.supply_pressure / BAR:.3g} bar outside "
                        f"[{lim.min_supply_pressure / BAR:g}, "
                        f"{lim.max_supply_pressure / BAR:g}] bar",
                    )
                elif stuck_limit:
                    stuck[0] = stuck[0] + 1 if y0 == prev_y[0] else 0
                    stuck[1] = stuck[1] + 1 if y1 == prev_y[1] else 0
                    prev_y[0], prev_y[1] = y0, y1
                    if stuck[0] >= stuck_limit or stuck[1] >= stuck_limit:
                        which = "r" if stuck[0] >= stuck_limit else "theta"
                        fault = ("sensor", f"{which} frozen for {stuck_limit} samples")
            cmd = math.nan
            u_now = 0.0
            if fault is None:
                while self._commands:
                    c_state = self._apply(self._commands.popleft(), k, t, c_state)
                    controller = self.controller
                ref = self._ref_override if self._ref_override is not None else self.refs[k]
                try:
                    if estimator is None:
                        truth = reading.truth
                        x_hat[0], x_hat[1], x_hat[2], x_hat[3] = y0, truth[1], y1, truth[3]
                    else:
                        if first_estimate:
                            guess = self.initial_estimate
                            if guess is None:
                                guess = np.array([y0, 0.0, y1, 0.0])
                            e_state = estimator.initial_state(guess)
                            first_estimate = False
                        if isfinite(reading.force):
                            u_prev = reading.force
                        x_hat, e_state = estimator.step(e_state, reading.y, u_prev, t)
                    cmd, c_state = controller.step(c_state, x_hat, ref, t)
                    cmd = float(cmd)
                except Exception as exc:  # noqa: BLE001 - any controller failure is a fault
                    fault = ("controller", f"{type(exc).__name__}: {exc}")
                if fault is None and not isfinite(cmd):
                    fault = ("controller", f"non-finite command {cmd!r}")
                if fault is None:
                    u_now = min(max(cmd, -force_limit), force_limit)
                    if self.delay_steps:
                        u_now, pending = pending, u_now
                    u_prev = u_now
                    try:
                        rig.write(u_now)
                    except RigError as exc:
                        fault = ("rig lost", str(exc))
            if fault is not None:
                self._trip(fault[0], fault[1], k, t)  # first the rig, then the bookkeeping
            # The record of this sample, also when it tripped the safe state.
            row[0] = t
            if reading is None:
                row[1:5] = math.nan
                row[i_meas : i_meas + 2] = math.nan
                row[i_rig] = math.nan
                row[i_dist : i_dist + 2] = math.nan
                row[-1] = -1
            else:
                if has_truth:
                    tr = reading.truth
                    row[1], row[2], row[3], row[4] = tr[0], tr[1], tr[2], tr[3]
                    if n_act:
                        row[i_act : i_act + n_act] = tr[4 : 4 + n_act]
                elif fault is None:
                    row[1], row[2], row[3], row[4] = y0, x_hat[1], y1, x_hat[3]
                else:
                    row[1], row[2], row[3], row[4] = y0, math.nan, y1, math.nan
                row[i_rig] = reading.force
                row[i_dist], row[i_dist + 1] = reading.disturbance
                row[i_meas], row[i_meas + 1] = y0, y1
                row[-1] = reading.step
            row[6] = cmd
            row[i_force] = u_now if fault is None or reading is not None else math.nan
            ref = self._ref_override if self._ref_override is not None else self.refs[k]
            row[i_ref : i_ref + N_REF] = ref
            row[i_est : i_est + 4] = x_hat if fault is None else math.nan
            if n_log:
                if fault is None:
                    row[i_log : i_log + n_log] = controller.log_values(c_state)[:n_log]
                else:
                    row[i_log : i_log + n_log] = math.nan
            row[i_lat] = lateness
            table[i] = row
            values = row.tolist()
            if recorder is not None:
                recorder.append(values)
            if k % decim == 0:
                self._telemetry.append(values)
            i += 1
            if fault is not None:
                return i
            done = clock()
            exec_time[i - 1] = done - wake
            overran = done - (deadline + dt)
            if overran > 0:
                self._overruns += 1
            next_k = k + 1
            if not lockstep and not paces:
                next_k = max(k + 1, int((done - t0) / dt))
            skipped = next_k - k - 1
            if skipped:
                self._missed += skipped
                self._late_count += skipped
                consecutive += skipped
            k = next_k
        return i

    def _apply(self, cmd: dict[str, Any], k: int, t: float, c_state: Any) -> Any:
        kind = cmd["type"]
        if kind == "setpoint":
            self._ref_override = cmd["_row"]
        elif kind in ("gains", "mode"):
            new = cmd["_controller"]
            if type(new) is not type(self.controller):
                c_state = new.initial_state()
            self.controller = new
            self.controller_name = cmd["controller"]
            self.controller_settings = dict(cmd["settings"])
        elif kind == "disturbance":
            index = CHANNELS.index(cmd["channel"])
            self._op_disturbance[index] = cmd["value"]
            try:
                self.rig.set_disturbance(*self._op_disturbance)
            except RigError as exc:
                cmd = {**cmd, "rejected": str(exc)}
        elif kind == "estop":
            self._estop = f"command: {cmd['reason']}"
        elif kind == "stop":
            self._stop_reason = cmd["reason"]
            self._stop_requested = True
        elif kind == "fault":
            self.rig.inject(cmd["_fault"])
        record = {key: v for key, v in cmd.items() if not key.startswith("_")}
        record.update(applied_k=k, applied_t=t, applied_wall=time.time())
        self._command_log.append(record)
        self._event({"event": "command", **record})
        return c_state

    def _trip(self, kind: str, detail: str, k: int, t: float) -> None:
        detected = self.clock()
        error = None
        try:
            self.rig.safe_state()
        except RigError as exc:
            error = str(exc)
        safe = self.clock()
        self._state = "safe"
        self._fault = {
            "kind": kind,
            "detail": detail,
            "k": k,
            "t": t,
            "detected_step": int(math.floor((detected - self._t0) / self.dt)),
            "safe_step": int(math.floor((safe - self._t0) / self.dt)),
            "safe_latency_s": safe - detected,
        }
        if error:
            self._fault["safe_state_error"] = error
        self._event({"event": "safe_state", **self._fault, "wall": time.time()})

    def _event(self, record: dict[str, Any]) -> None:
        self._events.append(record)
        if self.recorder is not None:
            self.recorder.event(record)

    def _result(self, table: np.ndarray, status: str) -> SimResult:
        col = {name: j for j, name in enumerate(self.columns)}
        n_act = len(self.actuator_state_names)
        i_act = col[ESTIMATE_NAMES[-1]] + 1

        def cols(names: tuple[str, ...]) -> np.ndarray:
            return table[:, [col[nm] for nm in names]] if names else np.zeros((len(table), 0))

        return SimResult(
            time=table[:, 0].copy(),
            states=cols(STATE_NAMES),
            actuator_states=table[:, i_act : i_act + n_act].copy(),
            force=table[:, col["force"]].copy(),
            force_cmd=table[:, col["force_cmd"]].copy(),
            inputs=np.zeros((len(table), 0)),
            reference=cols(REFERENCE_NAMES),
            disturbance=cols(("tau_d", "cart_push")),
            measurements=cols(MEASUREMENT_NAMES),
            estimates=cols(ESTIMATE_NAMES),
            controller_log={nm: table[:, col[nm]].copy() for nm in self.log_names},
            actuator_state_names=self.actuator_state_names,
            status=status,
            params=self.rig_params,
            info={
                "rig": self.rig_params.name,
                "runtime_rig": self.rig.name,
                "controller": self.controller.describe(),
                "estimator": getattr(self.estimator, "name", "ideal"),
                "dt": self.dt,
                "half_stroke": self.rig_params.seesaw.half_stroke,
                "lateness": table[:, col["lateness"]].copy(),
                "rig_step": table[:, col["rig_step"]].copy(),
            },
        )

    # -- threads and signals -------------------------------------------------------------------

    def _telemetry_loop(self) -> None:
        share_priority(self.settings.realtime_priority)
        period = 1.0 / self.settings.telemetry_hz
        names = self.columns
        while True:
            running = self._state == "running"
            time.sleep(period)
            if not self._telemetry and not running:
                self._publish(names, [])
                return
            batch = []
            while self._telemetry:
                batch.append(self._telemetry.popleft())
            self._publish(names, batch)

    def _publish(self, names: tuple[str, ...], batch: list[list[float]]) -> None:
        if not self._subscribers:
            return
        rows = np.array(batch) if batch else np.zeros((0, len(names)))
        message = TelemetryBatch(names=names, rows=rows, status=self.status())
        for callback in list(self._subscribers):
            try:
                callback(message)
            except Exception:  # noqa: BLE001 - an observer must never stop the loop
                self._subscribers.remove(callback)

    def _install_signal_handlers(self) -> dict[int, Any]:
        if threading.current_thread() is not threading.main_thread():
            return {}
        old = {}

        def handler(signum: int, frame: Any) -> None:
            self._estop = signal.Signals(signum).name

        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, handler)
        return old

    def _restore_signal_handlers(self, old: dict[int, Any]) -> None:
        for sig, h in old.items():
            signal.signal(sig, h)


def share_priority(priority: int) -> None:
    """Give a helper thread of the loop ``SCHED_FIFO`` just below the loop's ``priority``.

    A helper thread that holds the GIL must not be preempted by other processes while the loop
    waits for it (priority inversion), so it runs real-time too, one level lower.
    """
    import os

    if priority > 0 and hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(max(1, priority - 1)))
        except OSError:
            pass


PR_SET_TIMERSLACK = 29
PR_GET_TIMERSLACK = 30


def _tune_thread(settings: RunnerSettings) -> dict[str, Any]:
    """Best-effort OS tuning of the calling thread; returns what was applied and an undo."""
    import os

    applied: dict[str, Any] = {"timer_slack_s": None, "realtime_priority": 0}
    undo: list[Callable[[], None]] = []
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            old = libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)
            ns = max(1, int(settings.timer_slack * 1e9))
            if old >= 0 and libc.prctl(PR_SET_TIMERSLACK, ns, 0, 0, 0) == 0:
                applied["timer_slack_s"] = ns * 1e-9
                undo.append(lambda: libc.prctl(PR_SET_TIMERSLACK, old, 0, 0, 0))
        except (OSError, AttributeError):
            pass
        if settings.realtime_priority > 0:
            try:
                old_policy = os.sched_getscheduler(0)
                old_param = os.sched_getparam(0)
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(settings.realtime_priority))
                applied["realtime_priority"] = settings.realtime_priority
                undo.append(lambda: os.sched_setscheduler(0, old_policy, old_param))
            except (OSError, AttributeError) as exc:
                applied["realtime_priority_refused"] = str(exc)

    def restore() -> None:
        for fn in reversed(undo):
            try:
                fn()
            except OSError:
                pass

    return {"applied": applied, "restore": restore}


def timing_statistics(
    lateness: np.ndarray, exec_time: np.ndarray, dt: float, settings: RunnerSettings
) -> dict[str, Any]:
    """Lateness percentiles, the histogram and the execution time of a run [s]."""
    lat = lateness[np.isfinite(lateness)]
    ex = exec_time[np.isfinite(exec_time)]
    edges = np.array(LATENESS_BINS_US) * 1e-6
    counts, _ = np.histogram(lat, bins=edges) if lat.size else (np.zeros(edges.size - 1), None)
    below = int(np.count_nonzero(lat < 0))

    def pct(a: np.ndarray, q: float) -> float:
        return float(np.percentile(a, q)) if a.size else math.nan

    return {
        "period_s": dt,
        "samples": int(lat.size),
        "lateness_p50_s": pct(lat, 50),
        "lateness_p90_s": pct(lat, 90),
        "lateness_p99_s": pct(lat, 99),
        "lateness_p999_s": pct(lat, 99.9),
        "lateness_max_s": float(lat.max()) if lat.size else math.nan,
        "lateness_mean_s": float(lat.mean()) if lat.size else math.nan,
        "late_periods": int(np.count_nonzero(lat > settings.late_fraction * dt)),
        "late_threshold_s": settings.late_fraction * dt,
        "exec_p50_s": pct(ex, 50),
        "exec_p99_s": pct(ex, 99),
        "exec_max_s": float(ex.max()) if ex.size else math.nan,
        "histogram_us": {
            "edges": [e if math.isfinite(e) else "inf" for e in LATENESS_BINS_US],
            "counts": [int(c) for c in counts],
            "below_zero": below,
        },
    }


def check_estimator(name: str) -> None:
    """Reject an unknown estimator name early."""
    if name not in estimator_names():
        raise ParameterError(f"estimator: got {name!r}, expected one of {estimator_names()}")
