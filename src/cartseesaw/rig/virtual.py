"""The virtual rig: the simulator's plant, actuator and sensors advanced in wall-clock time.

Nothing here re-implements physics: :func:`cartseesaw.sim.model.advance` moves the plant over one
sample with the held input, and :func:`cartseesaw.sensors.measure` takes the measurement, exactly
as :func:`cartseesaw.sim.simulate` does. The plant lives on the sample grid t_k = k·dt. A read at
wall time w brings it to step k = floor((w - t0) / dt), so a loop that keeps its deadlines sees
the same samples as the offline simulation, and a loop that stalls finds the plant moved on with
the last command held, as a real plant would. In ``lockstep`` mode the plant advances one step per
read instead, whatever the clock: a deterministic replay.

Noise is drawn from ``default_rng(seed)`` in blocks of the same shape as the simulator's table, so
the same seed gives the same numbers.

Faults (:class:`Fault`) can be scheduled at a plant time or injected live.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..disturbances import Disturbance
from ..errors import field_error
from ..scenario import Scenario
from ..sensors import N_MEAS, N_NOISE, measure, readings_flicker
from ..sim.model import ACTUATOR, RigModel, advance, build_model
from ..sim.sample import ACT, WIRE, actuate, actuation_vector, estimate_ideal, initial_actuation
from ..timing import Timing, check_initial_state
from ..units import BAR
from .base import AbstractRig, Reading, RigDisconnected

FAULT_KINDS = (
    "sensor_stuck",
    "sensor_nan",
    "valve_stuck",
    "supply_lost",
    "latency",
    "rig_died",
)
"""Faults the virtual rig can inject (see :class:`Fault`)."""
SENSOR_CHANNELS = ("r", "theta")
NOMINAL_SUPPLY_GAUGE = 6.0 * BAR
"""Supply pressure the virtual rig reports while the supply is on [Pa gauge] (Sec. 2.1: 6 bar)."""
NOISE_BLOCK = 1024
"""Rows of standard normals drawn at a time."""
STEP_ALLOWANCE = 0.01
"""Fraction of a period a read may come early and still count as the next sample."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Fault:
    """A fault injected at plant time ``at`` [s].

    ``kind`` is one of :data:`FAULT_KINDS`:

    - ``sensor_stuck``: ``channel`` (``r`` or ``theta``) freezes at its current value;
    - ``sensor_nan``: ``channel`` reads NaN;
    - ``valve_stuck``: the actuator holds its input of then (on the pneumatic rig the valve and
      transducer voltages), or the input that commands ``value`` [N], and ignores commands;
    - ``supply_lost``: the supply pressure drops to zero, and with it the actuator's force;
    - ``latency``: the next read is delayed by ``value`` [s] (a latency spike);
    - ``rig_died``: the rig process exits without a word (``virtual-process`` only).
    """

    kind: str
    at: float = 0.0
    channel: str = "r"
    value: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise field_error("fault.kind", self.kind, f"one of {', '.join(FAULT_KINDS)}")
        if isinstance(self.at, bool) or not isinstance(self.at, (int, float)):
            raise field_error("fault.at", self.at, "a plant time >= 0 [s]")
        if not math.isfinite(self.at) or self.at < 0:
            raise field_error("fault.at", self.at, "a plant time >= 0 [s]")
        if self.channel not in SENSOR_CHANNELS:
            raise field_error("fault.channel", self.channel, "r or theta")
        if self.value is not None and not math.isfinite(self.value):
            raise field_error("fault.value", self.value, "a finite number")
        if self.kind == "latency" and (self.value is None or self.value <= 0):
            raise field_error("fault.value", self.value, "a latency spike > 0 [s]")

    def to_dict(self) -> dict[str, Any]:
        """The fault as plain data."""
        return {"kind": self.kind, "at": self.at, "channel": self.channel, "value": self.value}


def parse_fault(text: str) -> Fault:
    """Parse ``KIND[@T][:CHANNEL][=VALUE]``, e.g. ``sensor_nan@0.5:theta`` or ``latency@1=0.05``."""
    value: float | None = None
    body = text
    if "=" in body:
        body, raw = body.split("=", 1)
        try:
            value = float(raw)
        except ValueError:
            raise field_error("--fault", text, "KIND[@T][:CHANNEL][=VALUE]") from None
    channel = "r"
    if ":" in body:
        body, channel = body.split(":", 1)
    at = 0.0
    if "@" in body:
        body, raw = body.split("@", 1)
        try:
            at = float(raw)
        except ValueError:
            raise field_error("--fault", text, "KIND[@T][:CHANNEL][=VALUE], T in s") from None
    return Fault(kind=body, at=at, channel=channel, value=value)


class VirtualRig(AbstractRig):
    """The simulated rig driven in real time.

    Parameters
    ----------
    model : RigModel
        The composed rig (:func:`cartseesaw.sim.model.build_model`).
    x0 : array_like, shape (4,)
        Initial mechanical state (SI).
    dt : float
        Sample period [s].
    n_sub : int
        RK4 sub-steps per sample.
    seed : int or None
        Measurement-noise seed (as in :func:`cartseesaw.sim.simulate`).
    disturbance : Disturbance
        The scheduled load torque and cart force.
    faults : iterable of Fault
        Faults scheduled at plant times.
    lockstep : bool
        Advance one sample per read instead of following the clock.
    clock : callable
        The wall clock [s]; :func:`time.monotonic` unless testing.
    """

    name = "virtual"
    has_truth = True
    has_supply_pressure = True

    def __init__(
        self,
        model: RigModel,
        *,
        x0: Any = (0.0, 0.0, 0.0, 0.0),
        dt: float = 1e-3,
        n_sub: int = 10,
        seed: int | None = 0,
        disturbance: Disturbance | None = None,
        faults: Iterable[Fault] = (),
        lockstep: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.model = model
        self.dt = float(dt)
        self.n_sub = int(n_sub)
        self.seed = seed
        self.lockstep = bool(lockstep)
        self.clock = clock
        self.force_limit = float(model.pa[ACTUATOR.force_limit])
        self.channels_flicker = readings_flicker(model.rig.sensors)
        self._x = model.initial_state(check_initial_state(x0, model.rig.seesaw.half_stroke))
        self._k = 0
        # The command path behind write(force): the ideal actuator holds the force; the
        # pneumatic rig's force adapter and tube delay line turn it into the valve and
        # transducer voltages, as in simulate (the runner saturates and delays the force).
        self._pw = actuation_vector(model, Timing(dt=self.dt, n_sub=self.n_sub))
        self._q = np.ascontiguousarray(self._pw[WIRE.adapter :])
        self._act = initial_actuation(self._pw)
        self._u = self._act[ACT.pending : ACT.pending + model.nu].copy()
        self._x_hat = np.zeros(4)
        self._work = np.zeros(8)
        self._rng = np.random.default_rng(seed)
        self._noise = np.empty((0, N_NOISE))
        self._noise_base = 0
        self._dist_times, self._dist_values = (disturbance or Disturbance()).schedule()
        self._faults = sorted(faults, key=lambda f: f.at)
        self._active: dict[str, Fault] = {}
        self._stuck_values: dict[str, float] = {}
        self._stuck_input: np.ndarray | None = None
        self._t0: float | None = None
        self._started = False
        self._reads = 0
        self._safe = False
        self._safe_at_step: int | None = None
        self._safe_at_wall: float | None = None
        self._closed = False
        self._y = np.zeros(N_MEAS)
        self._warm_up()

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, *, faults: Iterable[Fault] = (), lockstep: bool = False
    ) -> VirtualRig:
        """The virtual rig of a scenario: its rig, plant, initial state, seed and disturbances."""
        model = build_model(scenario.rig(), scenario.plant, scenario.linearize_at)
        return cls(
            model,
            x0=scenario.x0,
            dt=scenario.timing.dt,
            n_sub=scenario.timing.n_sub,
            seed=scenario.seed,
            disturbance=scenario.disturbance,
            faults=faults,
            lockstep=lockstep,
        )

    # -- the interface ---------------------------------------------------------------------

    def start(self, t0: float) -> None:
        """Fix the time origin: sample k is due at ``t0 + k·dt``."""
        self._t0 = float(t0)
        self._started = True

    def read(self) -> Reading:
        """Bring the plant to the current sample and measure it."""
        if not self._started:
            self.start(self.clock())
        if self.lockstep:
            target = self._reads
        else:
            target = int(math.floor((self.clock() - self._t0) / self.dt + STEP_ALLOWANCE))
        self._reads += 1
        while self._k < target:
            self._x = advance(
                self._x,
                self._effective_input(),
                self._k * self.dt,
                self.dt,
                self.n_sub,
                self.model.pp,
                self.model.pa,
                self._dist_times,
                self._dist_values,
            )
            self._k += 1
            self._apply_due_faults()
        self._apply_due_faults()
        if "latency" in self._active:
            fault = self._active.pop("latency")
            time.sleep(float(fault.value))
        if "rig_died" in self._active:
            self._die()
        return self._reading()

    def write(self, force: float) -> None:
        """Hold ``force`` [N] from now on (ignored in the safe state or with a stuck valve)."""
        if self._safe:
            return
        self._command(float(force), self._act, self._u)

    def _command(self, force: float, act: np.ndarray, u: np.ndarray) -> None:
        """The actuator input ``u`` for a force command [N] (the adapter's state ``act``)."""
        if not self.model.is_pneumatic:
            u[0] = force
            return
        x_hat = self._x_hat
        estimate_ideal(self._y, self._x, x_hat)
        actuate(force, x_hat[0], x_hat[1], self._x, np.zeros(2), self.model.ps, self._pw,
                self._q, act, u, self._work)  # fmt: skip

    def set_disturbance(self, load_torque: float, cart_force: float) -> None:
        """Replace the disturbance from the current plant time on."""
        t = self._k * self.dt
        keep = self._dist_times < t
        times = np.append(self._dist_times[keep], t)
        values = np.vstack([self._dist_values[keep], [[load_torque, cart_force]]])
        self._dist_times, self._dist_values = times, values

    def safe_state(self) -> None:
        """Remove the actuator's force: the supply is dumped, so a stuck valve pushes no more."""
        if not self._safe:
            self._safe = True
            self._u[:] = 0.0
            now = self.clock()
            self._safe_at_wall = now
            if self._t0 is not None and not self.lockstep:
                self._safe_at_step = int(math.floor((now - self._t0) / self.dt + STEP_ALLOWANCE))
            else:
                self._safe_at_step = self._k

    def close(self) -> None:
        """Leave the rig safe."""
        if not self._closed:
            self.safe_state()
            self._closed = True

    def status(self) -> dict[str, Any]:
        """Plant step, safe-state entry and active faults."""
        return {
            "step": self._k,
            "safe": self._safe,
            "safe_at_step": self._safe_at_step,
            "safe_at_wall": self._safe_at_wall,
            "active_faults": sorted(self._active),
        }

    def describe(self) -> dict[str, Any]:
        """Rig settings for the run metadata."""
        return {
            "rig": self.name,
            "preset": self.model.rig.name,
            "plant": self.model.plant_kind,
            "lockstep": self.lockstep,
            "faults": [f.to_dict() for f in self._faults],
        }

    def _warm_up(self) -> None:
        """Compile (or load from numba's cache) the physics before any clock starts."""
        advance(
            self._x,
            self._u,
            0.0,
            self.dt,
            1,
            self.model.pp,
            self.model.pa,
            self._dist_times,
            self._dist_values,
        )
        measure(self._x, np.zeros(N_NOISE), self.model.ps, np.zeros(N_MEAS))
        self.model.force_from(self._x, self._u)
        self._command(0.0, self._act.copy(), self._u.copy())
        self._noise_row(0)
        self._reading()

    # -- fault injection ---------------------------------------------------------------------

    def inject(self, fault: Fault) -> None:
        """Activate ``fault`` now, whatever its ``at``."""
        self._activate(fault)

    def _apply_due_faults(self) -> None:
        t = self._k * self.dt
        while self._faults and self._faults[0].at <= t + 0.5 * self.dt:
            self._activate(self._faults.pop(0))

    def _activate(self, fault: Fault) -> None:
        if fault.kind == "sensor_stuck":
            index = SENSOR_CHANNELS.index(fault.channel)
            self._stuck_values[fault.channel] = float(self._y[index])
        if fault.kind == "valve_stuck":
            # the valve holds its input now, or the input that gives the force ``value``
            stuck = self._u.copy()
            if fault.value is not None:
                self._command(float(fault.value), self._act.copy(), stuck)
            self._stuck_input = stuck
        self._active[fault.kind] = fault

    def _die(self) -> None:
        raise RigDisconnected("the virtual rig died (injected fault rig_died)")

    def _effective_input(self) -> np.ndarray:
        if self._safe or "supply_lost" in self._active:
            return np.zeros_like(self._u)
        if self._stuck_input is not None:
            return self._stuck_input
        return self._u

    def _noise_row(self, k: int) -> np.ndarray:
        while k >= self._noise_base + self._noise.shape[0]:
            self._noise_base += self._noise.shape[0]
            self._noise = self._rng.standard_normal((NOISE_BLOCK, N_NOISE))
        return self._noise[k - self._noise_base]

    def _reading(self) -> Reading:
        y = self._y
        measure(self._x, self._noise_row(self._k), self.model.ps, y)
        for channel, value in self._stuck_values.items():
            y[SENSOR_CHANNELS.index(channel)] = value
        if "sensor_nan" in self._active:
            y[SENSOR_CHANNELS.index(self._active["sensor_nan"].channel)] = math.nan
        u = self._effective_input()
        supply = 0.0 if "supply_lost" in self._active else NOMINAL_SUPPLY_GAUGE
        t = self._k * self.dt
        i = int(np.searchsorted(self._dist_times, t, side="right")) - 1
        return Reading(
            y=y.copy(),
            raw=y.copy(),
            supply_pressure=supply,
            force=float(self.model.force_from(self._x, u)),
            truth=self._x.copy(),
            disturbance=self._dist_values[max(i, 0)].copy(),
            step=self._k,
            safe=self._safe,
        )
