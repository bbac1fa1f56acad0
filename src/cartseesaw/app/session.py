"""One lab session: a virtual rig, its controller and the operator's commands.

The session advances the same 1 ms sampled-data loop as :func:`cartseesaw.sim.simulate` (sample
the sensors, step the controller, hold the force while RK4 advances the rig), but open-ended and
in batches: the server calls :meth:`LabSession.advance` every 20 ms with the number of samples
that wall-clock time says are due, so simulated time runs at real time and each batch becomes one
telemetry message. The physics is the package's own (``build_model``, ``advance``, ``measure``);
this module only composes it and adds the operator's commands (set point, disturbances, pause,
e-stop, recording).

Why not a 1 kHz thread per session (the real-time runner's model): ten sessions would be ten
Python threads waking every millisecond on two cores, contending for the GIL. Batches of 20
samples cost about 0.1 ms each, so ten sessions fit in a few per cent of one core.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers.force_adapter import ForceAdapter
from ..controllers.registry import controller_names, controller_spec, make_controller
from ..errors import CartSeesawError
from ..params import RigParams, preset, preset_names, with_overrides
from ..plain import plain
from ..sensors import measure
from ..sim.loop import SamplePath
from ..sim.model import ACTUATOR, build_model, cart_force
from ..sim.sample import WIRE, advance_sample
from ..timing import MAX_ABS_ANGLE, Timing
from ..units import DEG, MM
from .protocol import TORQUE_LIMIT, ProtocolError

RIGS = {"ideal": "paper", "pneumatic": "pneumatic"}
"""Lab rig name -> parameter preset."""
LAB_NOISE = {"position_noise_std": 0.05 * MM, "angle_noise_std": 0.01 * DEG}
"""Sensor noise when the operator turns noise on and the preset has none: about one 12-bit ADC
count over the 240 mm potentiometer, and a comparable angle noise."""
PUSH_FORCE = 2.0
"""Default push on the cart [N] ("push the cart")."""
PUSH_DURATION = 0.1
"""Default push length [s]."""


@functools.cache
def fig11_sequence() -> tuple[tuple[tuple[float, float], ...], str]:
    """The Fig. 11 set points ((t [s], r [m]), ...) and summary, from the ``fig11`` experiment."""
    from ..experiments import load_experiment

    spec = load_experiment("fig11")
    return tuple(spec.scenario.reference.points), spec.summary


DEFAULT_CONTROLLERS = (("lqr-ff", {}), ("state-feedback", {"feedforward": True}))
"""First registered wins: the controller a new session starts with."""
N_MECH_STATES = 4
"""[r, r_dot, theta, theta_dot] come first in the full rig state."""
SEQUENCE_TIME_TOLERANCE = 1e-12
"""A set-point change due at t counts as due at a sample time within this [s] (float sums)."""
STREAMED_ACTUATOR_STATES = ("p_a", "p_b")
"""Actuator states streamed to the panel (recordings keep all of them)."""


@dataclass
class LabConfig:
    """Server-wide settings of the lab."""

    max_sessions: int = 12
    """Sessions beyond this are refused politely."""
    telemetry_hz: float = 50.0
    """Telemetry messages per second and session."""
    decimation: int = 5
    """Every n-th 1 ms sample is streamed (5: 200 samples/s); recordings keep every sample."""
    rate_limit_per_s: float = 30.0
    """Sustained operator messages per second per session; above it messages are dropped."""
    rate_burst: float = 60.0
    """Burst allowance of the rate limit."""
    max_record_s: float = 60.0
    """Longest recording [s]; recording stops itself there."""
    max_recordings: int = 4
    """Recordings kept per session (oldest dropped)."""
    default_rig: str = "ideal"
    """Rig a new session starts on."""
    experiments: bool = True
    """Whether the panel may run the paper's experiments (``cartseesaw reproduce``)."""
    experiments_only: tuple[str, ...] = ()
    """Experiments the lab's button runs (empty: all of ``cartseesaw reproduce``)."""
    dt: float = 1e-3
    """Sample period [s]."""
    n_sub: int = 4
    """RK4 sub-steps per sample (0.25 ms: the seesaw mode is 10 rad/s, so RK4 error ~1e-12)."""

    def __post_init__(self) -> None:
        from ..errors import field_error

        if not isinstance(self.max_sessions, int) or self.max_sessions < 1:
            raise field_error("max_sessions", self.max_sessions, "an integer >= 1")
        if self.default_rig not in RIGS:
            raise field_error("rig", self.default_rig, f"one of {', '.join(RIGS)}")


@functools.cache
def available_rigs() -> list[str]:
    """Lab rigs whose preset exists and builds in this install."""
    out = []
    for name, preset_name in RIGS.items():
        if preset_name not in preset_names():
            continue
        try:
            build_model(preset(preset_name))
        except CartSeesawError:
            continue
        out.append(name)
    return out


def default_controller() -> tuple[str, dict[str, Any]]:
    """The first registered of :data:`DEFAULT_CONTROLLERS`."""
    names = controller_names()
    for name, settings in DEFAULT_CONTROLLERS:
        if name in names:
            return name, dict(settings)
    return "none", {}


def rig_params(rig: str, noise: bool) -> RigParams:
    """The parameters of lab rig ``rig``, with or without sensor noise."""
    params = preset(RIGS[rig])
    s = params.sensors
    if noise and s.position_noise_std == 0.0 and s.angle_noise_std == 0.0:
        params = with_overrides(params, LAB_NOISE)
    if not noise:
        params = with_overrides(
            params,
            {"position_noise_std": 0.0, "angle_noise_std": 0.0, "pressure_noise_std": 0.0},
        )
    return params


RECORD_BLOCK = 4096
"""Rows per storage block of a recording (blocks are allocated as the recording grows)."""


@dataclass
class Recording:
    """A recorded stretch of a session, every 1 ms sample, in float64 blocks."""

    id: int
    log_names: tuple[str, ...]
    actuator_state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    controller: str
    rig: str
    finished: bool = False
    blocks: list[np.ndarray] = field(default_factory=list)
    count: int = 0

    @property
    def width(self) -> int:
        """Values per row (t, states, forces, inputs, reference, disturbance, y, x̂, logs)."""
        na, nu, nl = len(self.actuator_state_names), len(self.input_names), len(self.log_names)
        return 1 + 4 + na + 2 + nu + 5 + 2 + 2 + 4 + nl

    def append(self, row: tuple[float, ...]) -> None:
        """Store one row."""
        i = self.count % RECORD_BLOCK
        if i == 0:
            self.blocks.append(np.empty((RECORD_BLOCK, self.width)))
        self.blocks[-1][i] = row
        self.count += 1

    def table(self) -> np.ndarray:
        """All rows, shape (count, width)."""
        if not self.blocks:
            return np.zeros((0, self.width))
        return np.concatenate(self.blocks)[: self.count]

    def _time(self, k: int) -> float:
        return float(self.blocks[k // RECORD_BLOCK][k % RECORD_BLOCK, 0])

    @property
    def duration(self) -> float:
        """Recorded time [s]."""
        return self._time(self.count - 1) - self._time(0) if self.count > 1 else 0.0

    def summary(self) -> dict[str, Any]:
        """What the recordings list shows."""
        return {
            "id": self.id,
            "controller": self.controller,
            "rig": self.rig,
            "duration": self.duration,
            "t_start": self._time(0) if self.count else None,  # session time of the CSV's t = 0
            "samples": self.count,
            "finished": self.finished,
        }


class LabSession:
    """One operator's virtual rig.

    Parameters
    ----------
    session_id : str
        The session's secret token (it names the session's recordings in URLs).
    config : LabConfig
        Server settings.
    seed : int or None
        Seed of the sensor noise.
    """

    def __init__(self, session_id: str, config: LabConfig, seed: int | None = None) -> None:
        self.id = session_id
        self.config = config
        self.timing = Timing(dt=config.dt, n_sub=config.n_sub)
        self.rng = np.random.default_rng(seed)
        self.rig_name = config.default_rig
        self.noise = False
        self.controller_name, self.controller_settings = default_controller()
        self.pre_supervisor: tuple[str, dict[str, Any]] | None = None
        self.experiments: Any = None  # an app.experiments.ExperimentJob once asked for
        self.notify: Any = None  # the server's send coroutine, for messages outside a reply
        self.design_pending: dict[str, dict[str, Any]] = {}  # latest design request per type
        self.design_task: Any = None
        self.recordings: list[Recording] = []
        self.recording: Recording | None = None
        self._next_recording_id = 1
        self.opened = time.monotonic()
        self.messages_sent = 0
        self.samples_total = 0
        self.status = "ok"
        self._build_rig()
        self.reset()

    # -- configuration ------------------------------------------------------------------------
    def _build_rig(self) -> None:
        self.rig = rig_params(self.rig_name, self.noise)
        self.model = build_model(self.rig)
        self.plant = self.model.plant
        self.half_stroke = self.rig.seesaw.half_stroke
        self.force_limit = float(self.model.pa[ACTUATOR.force_limit])
        controller = make_controller(self.controller_name, self.rig, self.controller_settings)
        self._log_names = tuple(controller.log_names)
        # The sample path of simulate(): force -> adapter -> valve voltages -> tube delay line.
        self.path = SamplePath(controller, self.timing, model=self.model)
        self.pneumatic = self.model.is_pneumatic
        self.use_pressure = bool(self.rig.sensors.pressure_sensors)
        self.friction_on = bool(self.rig.friction.enabled)
        self._work = tuple(np.empty(self.model.nx) for _ in range(5))
        names = self.model.actuator_state_names
        picked = [i for i, n in enumerate(names) if n in STREAMED_ACTUATOR_STATES]
        self._streamed = tuple(N_MECH_STATES + i for i in picked)  # indices into the full state
        self._streamed_names = tuple(names[i] for i in picked)

    def reset(self) -> None:
        """Back to the start: cart at rest at the pivot, set point 0, no disturbance, t = 0."""
        self.k = 0
        self.x = self.model.initial_state(np.zeros(4))
        self.path.reset()
        self.paused = False
        self.estop = False
        self.status = "ok"
        self.setpoint = 0.0
        self.ref_row = self._reference_row(0.0)
        self.sequence: list[tuple[float, np.ndarray]] = []
        self.sequence_name = ""
        self.torque_step = 0.0
        self.pulses: list[tuple[int, float, float]] = []  # (channel, end time, value)
        self.dist_times = np.zeros(1)
        self.dist_values = np.zeros((1, 2))
        self._dist_now = (0.0, 0.0)
        # The actuator's safe state: zero force, or both valves venting the chambers.
        self.exhaust = np.zeros(self.model.nu)
        if self.pneumatic:
            self.exhaust[2] = self.path.pw[WIRE.v_reg]
        self.force = 0.0
        self.force_cmd = 0.0
        self._zero_noise = np.zeros(2)
        if self.recording is not None:
            self.stop_recording()

    @property
    def controller(self) -> Any:
        """The controller running now."""
        return self.path.controller

    @controller.setter
    def controller(self, controller: Any) -> None:
        self.path.controller = controller
        self.path.c_state = controller.initial_state()

    @property
    def c_state(self) -> Any:
        """The controller's state."""
        return self.path.c_state

    @property
    def u(self) -> np.ndarray:
        """The actuator input of the last sample."""
        return self.path.u

    @property
    def y(self) -> np.ndarray:
        """The last measurement [r, θ]."""
        return self.path.y

    @property
    def t(self) -> float:
        """Simulated time of the next sample [s]."""
        return self.k * self.timing.dt

    def _reference_row(self, r: float) -> np.ndarray:
        eq = self.plant.equilibrium(r)
        return np.array([eq.r, 0.0, eq.theta, 0.0, eq.tau])

    def set_controller(self, name: str, settings: dict[str, Any] | None) -> None:
        """Switch to controller ``name``; a bad name or setting leaves the old one running."""
        if name not in controller_names():
            raise ProtocolError(
                f"controller.name: got {name!r}, expected one of {', '.join(controller_names())}",
                "name",
            )
        settings = dict(settings or {})
        controller = make_controller(name, self.rig, settings)
        self.controller_name, self.controller_settings = name, settings
        self.controller = controller
        self._log_names = tuple(controller.log_names)

    def set_rig(self, name: str | None, noise: bool | None) -> None:
        """Switch the rig or the sensor noise; the run resets.

        The pneumatic rig comes with its preset's sensor noise on unless ``noise`` says otherwise.
        """
        if name is not None:
            rigs = available_rigs()
            if name not in rigs:
                raise ProtocolError(
                    f"rig.name: got {name!r}, expected one of {', '.join(rigs)}", "name"
                )
            if name != self.rig_name and noise is None:
                noise = name == "pneumatic"
            self.rig_name = name
        if noise is not None:
            self.noise = noise
        if self.recording is not None:
            self.stop_recording()
        self._build_rig()
        self.reset()

    def set_setpoint(self, r: float) -> None:
        """Hold the cart at ``r`` [m]; stops a running sequence."""
        if not abs(r) < self.half_stroke:
            raise ProtocolError(f"setpoint.r_mm: got {r / MM:g}, expected inside the stroke")
        self.sequence = []
        self.sequence_name = ""
        self.setpoint = r
        self.ref_row = self._reference_row(r)

    def start_sequence(self, points: tuple[tuple[float, float], ...] | None = None) -> None:
        """Step through set points ((t [s], r [m]), ...) from now; default: the Fig. 11 run."""
        if points is None:
            points = fig11_sequence()[0]
        t0 = self.t
        self.sequence = [(t0 + t, self._reference_row(r)) for t, r in points]
        self.sequence_name = "fig11"

    def stop_sequence(self) -> None:
        """Stop the sequence, holding the current set point."""
        self.sequence = []
        self.sequence_name = ""

    def disturb(self, kind: str, value: float | None, duration: float | None) -> None:
        """Inject a load-torque step or pulse [N·m], push the cart [N], or clear them."""
        if kind == "clear":
            self.torque_step = 0.0
            self.pulses = []
            return
        if kind == "push":
            v = PUSH_FORCE if value is None else value
            d = PUSH_DURATION if duration is None else duration
            self.pulses.append((1, self.t + d, v))
            return
        v = 0.2 if value is None else value
        if abs(v) > TORQUE_LIMIT:
            raise ProtocolError(
                f"disturb.value: got {v:g}, expected a load torque in "
                f"[{-TORQUE_LIMIT:g}, {TORQUE_LIMIT:g}] N·m",
                "value",
            )
        if kind == "torque_step":
            self.torque_step = v
        else:
            self.pulses.append((0, self.t + (0.5 if duration is None else duration), v))

    def run_action(self, action: str) -> None:
        """Pause, resume, reset or e-stop."""
        if action == "pause":
            self.paused = True
        elif action == "resume":
            if self.estop:
                raise ProtocolError(
                    "run.action: got 'resume' while the e-stop is latched, expected 'reset' first",
                    "action",
                )
            self.paused = False
        elif action == "reset":
            self.reset()
        elif action == "estop":
            self.emergency_stop("e-stop pressed")

    def emergency_stop(self, why: str) -> None:
        """Latch the e-stop: the actuator's safe state from now on, the controller stops.

        The ideal actuator gives zero force; the pneumatic one exhausts both chambers (both
        valves at 0 V), so its force decays to zero as the chambers vent.
        """
        self.estop = True
        self.status = why
        self.path.u[:] = self.exhaust
        self.force_cmd = 0.0

    # -- recording ----------------------------------------------------------------------------
    def start_recording(self) -> Recording:
        """Start recording every sample (stops a running recording first)."""
        if self.recording is not None:
            self.stop_recording()
        rec = Recording(
            id=self._next_recording_id,
            log_names=self._record_log_names(),
            actuator_state_names=self.model.actuator_state_names,
            input_names=self.model.input_names,
            controller=self.controller_name,
            rig=self.rig_name,
        )
        self._next_recording_id += 1
        self.recording = rec
        self.recordings.append(rec)
        while len(self.recordings) > self.config.max_recordings:
            self.recordings.pop(0)
        return rec

    def _record_log_names(self) -> tuple[str, ...]:
        """Log columns in simulate()'s order: controller, adapter, friction."""
        names = list(self._log_names)
        if self.pneumatic:
            names += [n for n in ForceAdapter.log_names if n not in names]
        if self.friction_on and "friction" not in names:
            names.append("friction")
        return tuple(names)

    def stop_recording(self) -> Recording | None:
        """Stop recording; the recording stays available for download."""
        rec = self.recording
        if rec is not None:
            rec.finished = True
        self.recording = None
        return rec

    def find_recording(self, rec_id: int) -> Recording | None:
        """A recording of this session by id."""
        return next((r for r in self.recordings if r.id == rec_id), None)

    # -- the loop -----------------------------------------------------------------------------
    def _disturbance_at(self, t: float) -> tuple[float, float]:
        tau_d, push = self.torque_step, 0.0
        if self.pulses:
            self.pulses = [p for p in self.pulses if p[1] > t]
            for channel, _, value in self.pulses:
                if channel == 0:
                    tau_d += value
                else:
                    push += value
        return tau_d, push

    def advance(self, n: int) -> dict[str, Any]:
        """Advance ``n`` samples (unless paused) and return the telemetry of the batch.

        Each sample is :func:`cartseesaw.sim.simulate`'s, in the same order (a test checks the
        two bit for bit): measure, step the controller, saturate, [pneumatic: adapter and tube
        delay], record row k, advance the rig over [t_k, t_k+1).

        Returns
        -------
        dict
            Lists of every ``decimation``-th sample's signals (SI) and the session state.
        """
        names = (
            "t",
            "r",
            "r_dot",
            "theta",
            "theta_dot",
            "force",
            "force_cmd",
            "r_ref",
            "theta_ref",
            "tau_d",
            "cart_push",
            *self._streamed_names,
            *self._log_names,
        )
        out: dict[str, list[float]] = {name: [] for name in names}
        columns = list(out.values())
        if self.paused:
            n = 0
        dt, n_sub = self.timing.dt, self.timing.n_sub
        dec = self.config.decimation
        noise = self.rng.standard_normal((n, 2)) if self.noise and n else None
        p_noise = (
            self.rng.standard_normal((n, 2)) if self.noise and self.use_pressure and n else None
        )
        pp, pa, ps = self.model.pp, self.model.pa, self.model.ps
        path = self.path
        streamed = self._streamed
        zero = self._zero_noise
        y = path.y
        dist_values = self.dist_values
        k1, k2, k3, k4, xs = self._work
        for i in range(n):
            t = self.k * dt
            while self.sequence and self.sequence[0][0] <= t + SEQUENCE_TIME_TOLERANCE:
                self.ref_row = self.sequence.pop(0)[1]
                self.setpoint = float(self.ref_row[0])
                if not self.sequence:
                    self.sequence_name = ""
            tau_d, push = self._disturbance_at(t)
            if tau_d != self._dist_now[0] or push != self._dist_now[1]:
                dist_values[0, 0], dist_values[0, 1] = tau_d, push
                self._dist_now = (tau_d, push)
            x = self.x
            measure(x, noise[i] if noise is not None else zero, ps, y, t)
            x_hat = path.estimate(x, t)
            cmd = 0.0
            if not self.estop:
                cmd = path.control(self.ref_row, t)
                if not math.isfinite(cmd):
                    self.emergency_stop(f"controller returned a non-finite force at t = {t:g} s")
                    cmd = 0.0
            self.force_cmd = cmd
            if self.estop:
                path.u[:] = self.exhaust
            else:
                path.actuate(cmd, x, p_noise[i] if p_noise is not None else None)
            self.force = cart_force(x, path.u, pa)
            logs = path.logs() if self._log_names else ()
            if self.recording is not None:
                self._record(t, x, x_hat, tau_d, push, logs)
            if self.k % dec == 0:
                vals = (
                    t,
                    x[0],
                    x[1],
                    x[2],
                    x[3],
                    self.force,
                    cmd,
                    self.ref_row[0],
                    self.ref_row[2],
                    tau_d,
                    push,
                    *(x[j] for j in streamed),
                    *logs,
                )
                for lst, v in zip(columns, vals, strict=True):
                    lst.append(float(v))
            x_next = x.copy()
            advance_sample(
                x_next, path.u, self.force, t, dt, n_sub, pp, pa, self.dist_times, dist_values,
                k1, k2, k3, k4, xs,
            )  # fmt: skip
            self.k += 1
            self.samples_total += 1
            if not math.isfinite(x_next.sum()):  # NaN and inf propagate through the sum
                self.emergency_stop(f"the simulation diverged at t = {t + dt:.3f} s; reset")
                self.paused = True
                break
            self.x = x_next
            if abs(x_next[2]) >= MAX_ABS_ANGLE:
                self.emergency_stop(f"the seesaw fell over at t = {t + dt:.3f} s; reset")
                self.paused = True
                break
        return {"type": "telemetry", **out, "state": self.state()}

    def _record(self, t, x, x_hat, tau_d, push, logs) -> None:
        rec = self.recording
        if rec is None:
            return
        values = dict(zip(self._log_names, logs, strict=True))
        if self.pneumatic:
            values.update(zip(ForceAdapter.log_names, self.path.adapter_logs(), strict=True))
        if self.friction_on:
            values["friction"] = self.model.friction_from(x)[0]
        n_act = len(rec.actuator_state_names)
        rec.append(
            (
                t,
                *x[:4],
                *x[4 : 4 + n_act],
                self.force,
                self.force_cmd,
                *self.u[: len(rec.input_names)],
                *self.ref_row,
                tau_d,
                push,
                *self.y,
                *x_hat,
                *(values.get(name, math.nan) for name in rec.log_names),
            )
        )
        if rec.count * self.timing.dt >= self.config.max_record_s:
            self.stop_recording()

    def state(self) -> dict[str, Any]:
        """The session state the panel shows."""
        rec = self.recording
        return {
            "t": self.t,
            "running": not self.paused and not self.estop,
            "paused": self.paused,
            "estop": self.estop,
            "status": self.status,
            "rig": self.rig_name,
            "noise": self.noise,
            "controller": self.controller_name,
            "setpoint": self.setpoint,
            "sequence": self.sequence_name,
            "torque_step": self.torque_step,
            "recording": rec.id if rec is not None else None,
            "recording_s": rec.duration if rec is not None else 0.0,
        }

    def describe(self) -> dict[str, Any]:
        """Everything the panel needs after a (re)configuration."""
        spec = controller_spec(self.controller_name)
        return {
            "type": "config",
            "session": self.id,
            "rig": self.rig_name,
            "rigs": available_rigs(),
            "noise": self.noise,
            "controller": self.controller_name,
            "settings": plain({**spec.settings, **self.controller_settings}),
            "half_stroke": self.half_stroke,
            "force_limit": self.force_limit if math.isfinite(self.force_limit) else None,
            "actuator_states": list(self._streamed_names),
            "logs": list(self._log_names),
            "recordings": [r.summary() for r in self.recordings],
            "fig11": fig11_sequence()[1],
            "seesaw": {
                "length": 0.566,
                "thickness": 0.018,
                "cart_mass": self.rig.seesaw.cart_mass,
            },
            "state": self.state(),
        }
