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
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers.base import AbstractController
from ..disturbances import CHANNELS
from ..errors import field_error
from ..estimators import AbstractEstimator, estimator_names
from ..params import RigParams
from ..plant import CartSeesawPlant
from ..signals import ESTIMATE_NAMES, MEASUREMENT_NAMES, REFERENCE_NAMES, STATE_NAMES
from ..sim.loop import SamplePath
from ..sim.result import SimResult
from ..timing import Timing, sample_count
from ..trajectories import N_REF, SetPoint
from ..units import BAR
from .base import AbstractRig, RigError
from .commands import validate_command
from .settings import (
    Limits,
    RunnerSettings,
    RunOutcome,
    TelemetryBatch,
    share_priority,
    timing_statistics,
    tune_thread,
)


@dataclass(frozen=True, slots=True)
class _RowIndex:
    """Where each signal of a sample's record goes (derived once from ``Runner.columns``)."""

    t: int
    state: int
    force: int
    force_cmd: int
    ref: int
    dist: int
    meas: int
    est: int
    act: int
    log: int
    force_rig: int
    lateness: int
    rig_step: int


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
        self.path = SamplePath(
            controller,
            Timing(dt=self.dt, delay_steps=self.delay_steps),
            estimator=estimator,
            force_limit=rig.force_limit,
        )
        col = {name: j for j, name in enumerate(self.columns)}
        self._ix = _RowIndex(
            t=col["t"],
            state=col[STATE_NAMES[0]],
            force=col["force"],
            force_cmd=col["force_cmd"],
            ref=col[REFERENCE_NAMES[0]],
            dist=col["tau_d"],
            meas=col[MEASUREMENT_NAMES[0]],
            est=col[ESTIMATE_NAMES[0]],
            act=col[ESTIMATE_NAMES[-1]] + 1,
            log=col[ESTIMATE_NAMES[-1]] + 1 + len(self.actuator_state_names),
            force_rig=col["force_rig"],
            lateness=col["lateness"],
            rig_step=col["rig_step"],
        )
        self._buffer = np.full(len(self.columns), np.nan)
        self._consecutive = 0  # late periods in a row
        self._stuck = [0, 0]  # samples each channel has read the same value
        self._prev_y = [math.nan, math.nan]
        self._ref_override: np.ndarray | None = None
        self._op_disturbance = [0.0, 0.0]
        self._t0 = math.nan

    @property
    def controller(self) -> AbstractController:
        """The controller running now (``gains`` and ``mode`` commands replace it)."""
        return self.path.controller

    @controller.setter
    def controller(self, controller: AbstractController) -> None:
        self.path.set_controller(controller)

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
        return validate_command(
            cmd,
            stroke=self.limits.stroke,
            plant=self.plant,
            rig=self.rig,
            rig_params=self.rig_params,
            controller_name=self.controller_name,
            controller_settings=self.controller_settings,
        )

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
        self.path.warm_up(self.refs[0])  # compile before the clock starts, not in sample 0
        try:
            self._state = "running"
            tele.start()
            restore_os = tune_thread(self.settings)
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
        """Pace the samples; each is read, checked, computed, written and recorded."""
        rig, dt, n, clock = self.rig, self.dt, self.n, self.clock
        st = self.settings
        late_limit = st.late_fraction * dt
        paces, lockstep = rig.paces_loop, rig.lockstep
        decim = st.telemetry_decimation
        recorder = self.recorder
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
                self._wait(deadline)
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
            self._max_lateness = max(self._max_lateness, lateness)
            if lateness > late_limit:
                self._consecutive += 1
                self._late_count += 1
            else:
                self._consecutive = 0
            if fault is None:
                fault = self._check(reading, k, lateness, overran)
            cmd, u_now = math.nan, 0.0
            if fault is None:
                cmd, u_now, fault = self._sample(reading, k, t)
            if fault is not None:
                self._trip(fault[0], fault[1], k, t)  # first the rig, then the bookkeeping
            values = self._row(reading, fault, t, cmd, u_now, lateness)
            table[i] = values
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
                self._consecutive += skipped
            k = next_k
        return i

    def _wait(self, deadline: float) -> None:
        """Sleep until ``spin`` seconds before the deadline, then spin on the clock."""
        clock = self.clock
        remaining = deadline - clock()
        if remaining > self.settings.spin:
            time.sleep(remaining - self.settings.spin)
        while clock() < deadline:
            pass

    def _check(
        self, reading: Any, k: int, lateness: float, overran: float
    ) -> tuple[str, str] | None:
        """The fault ladder, in its order: e-stop, watchdog, rig, limits, frozen sensors."""
        st, lim = self.settings, self.limits
        y0, y1 = float(reading.y[0]), float(reading.y[1])
        if self._estop is not None:
            return ("e-stop", self._estop)
        if self._stop_requested:
            return ("stop", self._stop_reason)
        if lateness > st.max_lateness:
            return (
                "watchdog",
                f"sample {k} was {lateness * 1e3:.3g} ms late (limit {st.max_lateness * 1e3:g} ms)",
            )
        if overran > st.max_lateness:
            return (
                "watchdog",
                f"the sample before {k} overran its period by {overran * 1e3:.3g} ms "
                f"(limit {st.max_lateness * 1e3:g} ms)",
            )
        if self._consecutive > st.max_late_periods:
            return ("watchdog", f"{self._consecutive} late periods in a row at sample {k}")
        if reading.safe:
            return ("rig", "the rig entered its safe state by itself (its own watchdog)")
        if not (math.isfinite(y0) and math.isfinite(y1)):
            return ("limit", f"non-finite measurement r = {y0!r}, theta = {y1!r}")
        if abs(y0) > lim.stroke:
            return ("limit", f"r = {y0 * 1e3:.2f} mm beyond ±{lim.stroke * 1e3:g} mm")
        if abs(y1) > lim.angle:
            return (
                "limit",
                f"theta = {math.degrees(y1):.3f} deg beyond ±{math.degrees(lim.angle):g} deg",
            )
        if self.rig.has_supply_pressure and not (
            lim.min_supply_pressure <= reading.supply_pressure <= lim.max_supply_pressure
        ):
            return (
                "limit",
                f"supply pressure {reading.supply_pressure / BAR:.3g} bar outside "
                f"[{lim.min_supply_pressure / BAR:g}, {lim.max_supply_pressure / BAR:g}] bar",
            )
        stuck_limit = st.stuck_samples if self.rig.channels_flicker else 0
        if stuck_limit:
            stuck, prev = self._stuck, self._prev_y
            stuck[0] = stuck[0] + 1 if y0 == prev[0] else 0
            stuck[1] = stuck[1] + 1 if y1 == prev[1] else 0
            prev[0], prev[1] = y0, y1
            if stuck[0] >= stuck_limit or stuck[1] >= stuck_limit:
                which = "r" if stuck[0] >= stuck_limit else "theta"
                return ("sensor", f"{which} frozen for {stuck_limit} samples")
        return None

    def _sample(self, reading: Any, k: int, t: float) -> tuple[float, float, Any]:
        """Commands, then the sample path: estimate, control, saturate and write the force.

        Returns (command [N], force written [N], fault or None).
        """
        path = self.path
        while self._commands:
            self._apply(self._commands.popleft(), k, t)
        ref = self._reference(k)
        path.y[0], path.y[1] = float(reading.y[0]), float(reading.y[1])
        try:
            if self.estimator is None:
                path.estimate(reading.truth, t)
            else:
                if path.e_state is None:
                    guess = self.initial_estimate
                    if guess is None:
                        guess = np.array([path.y[0], 0.0, path.y[1], 0.0])
                    path.start_estimator(guess)
                if math.isfinite(reading.force):
                    path.force_applied = reading.force
                path.estimate(None, t)
            cmd = path.control(ref, t)
        except Exception as exc:  # noqa: BLE001 - any controller failure is a fault
            return math.nan, 0.0, ("controller", f"{type(exc).__name__}: {exc}")
        if not math.isfinite(cmd):
            return cmd, 0.0, ("controller", f"non-finite command {cmd!r}")
        u_now = float(path.actuate(cmd, path.x_hat)[0])
        path.note_force(u_now)
        try:
            self.rig.write(u_now)
        except RigError as exc:
            return cmd, u_now, ("rig lost", str(exc))
        return cmd, u_now, None

    def _reference(self, k: int) -> np.ndarray:
        return self._ref_override if self._ref_override is not None else self.refs[k]

    def _row(
        self, reading: Any, fault: Any, t: float, cmd: float, u_now: float, lateness: float
    ) -> list[float]:
        """The record of one sample (columns :attr:`columns`), also when it tripped."""
        ix, row, x_hat = self._ix, self._buffer, self.path.x_hat
        row.fill(math.nan)
        row[ix.t] = t
        ok = fault is None
        if reading is None:
            row[ix.rig_step] = -1
        else:
            y0, y1 = float(reading.y[0]), float(reading.y[1])
            if self.rig.has_truth:
                row[ix.state : ix.state + 4] = reading.truth[:4]
                n_act = len(self.actuator_state_names)
                if n_act:
                    row[ix.act : ix.act + n_act] = reading.truth[4 : 4 + n_act]
            else:
                row[ix.state], row[ix.state + 2] = y0, y1  # [r, r_dot, theta, theta_dot]
                if ok:
                    row[ix.state + 1], row[ix.state + 3] = x_hat[1], x_hat[3]
            row[ix.force_rig] = reading.force
            row[ix.dist], row[ix.dist + 1] = reading.disturbance
            row[ix.meas], row[ix.meas + 1] = y0, y1
            row[ix.rig_step] = reading.step
            row[ix.force] = u_now
        row[ix.force_cmd] = cmd
        row[ix.ref : ix.ref + N_REF] = self._reference(self._k)
        if ok:
            row[ix.est : ix.est + 4] = x_hat
            logs = self.path.logs()[: len(self.log_names)]
            row[ix.log : ix.log + len(logs)] = logs
        row[ix.lateness] = lateness
        return row.tolist()

    def _apply(self, cmd: dict[str, Any], k: int, t: float) -> None:
        kind = cmd["type"]
        if kind == "setpoint":
            self._ref_override = cmd["_row"]
        elif kind in ("gains", "mode"):
            new = cmd["_controller"]
            self.path.set_controller(new)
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
