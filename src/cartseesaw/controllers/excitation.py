r"""Excitation for identification experiments on an unstable rig.

The rig cannot be identified open loop: its cart mode is a saddle (docs/model.md). A stabilising
controller therefore runs and an excitation is added to its force command, so the closed loop
stays near its set point while the command carries energy over the band of interest (0.1–10 Hz
around the 1.6 Hz seesaw mode):

- ``prbs``: a maximum-length pseudo-random binary sequence (9-bit LFSR, x⁹ + x⁵ + 1) of ±a held
  for ``bit_time``; flat spectrum up to about 0.44 / bit_time.
- ``chirp``: a·sin φ(t), a logarithmic sweep from ``f_start`` to ``f_stop`` over ``length``.
- ``pulse``: a single force pulse a for ``bit_time``, then nothing: the free oscillation of the
  lightly damped seesaw mode under the stabilising loop.
- ``none``: no added force (set-point staircases and static holds excite through the reference).

Each is active over [``start``, ``start`` + ``length``). :class:`ExcitedController` keeps the
:class:`~cartseesaw.controllers.base.AbstractController` contract: its state is the base
controller's state plus the last excitation (logged as ``excitation`` [N]), so one object runs in
``simulate``, in the real-time runner and in the web lab. It is registered as the controller
``excited`` (settings: ``base``, ``base_settings`` and the signal's), found by name but not listed
among the controller families: it has no compiled twin of its own, so runs with it take the
Python sample loop.

The **homing** run (:class:`HomingPlan`, :class:`HomingController`, registered as ``homing``)
calibrates the sensors as a real rig does at power-up: the stabilising controller moves the
cart slowly to ``margin`` short of the + end stop, an open-loop force then presses it against
the stop (the cart at a stop is a stable, static rig), and the readings of the last ``read``
seconds of the press are averaged; then the same, mirrored, at the − stop. The cart's true
position is ±``half_stroke`` (plus the stop's deflection under the same force, which cancels),
and the seesaw's static angles at the two stops are symmetric about its true zero, so the mean
of the two readings is each sensor's offset (:mod:`cartseesaw.identification.homing`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers.base import AbstractController
from ..errors import field_error

SIGNAL_KINDS = ("prbs", "chirp", "pulse", "none")
LFSR_BITS = 9
"""PRBS register length: period 2⁹ − 1 = 511 bits."""
EXCITED_DEFAULTS: dict[str, Any] = {
    "base": "lqr",
    "base_settings": {},
    "signal": "chirp",
    "amplitude": 0.2,
    "start": 1.0,
    "length": 20.0,
    "f_start": 0.1,
    "f_stop": 10.0,
    "bit_time": 0.05,
    "seed": 1,
}
"""Settings of the ``excited`` controller: the base controller and the signal's parameters."""


def prbs_bits(n: int, seed: int) -> np.ndarray:
    """``n`` bits (±1) of the maximum-length 9-bit LFSR x⁹ + x⁵ + 1, started from ``seed``."""
    state = (int(seed) % (2**LFSR_BITS - 1)) + 1
    out = np.empty(n)
    for i in range(n):
        bit = ((state >> 8) ^ (state >> 4)) & 1
        state = ((state << 1) | bit) & (2**LFSR_BITS - 1)
        out[i] = 1.0 if bit else -1.0
    return out


@dataclass(frozen=True)
class ExcitationSignal:
    """An added force [N] as a function of time (module docstring)."""

    kind: str = "chirp"
    amplitude: float = 0.2
    start: float = 1.0
    length: float = 20.0
    f_start: float = 0.1
    f_stop: float = 10.0
    bit_time: float = 0.05
    seed: int = 1

    def __post_init__(self) -> None:
        if self.kind not in SIGNAL_KINDS:
            raise field_error("signal", self.kind, f"one of {', '.join(SIGNAL_KINDS)}")
        for name, lo in (("amplitude", 0.0), ("start", 0.0)):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < lo:
                raise field_error(name, value, f"a finite number >= {lo:g}")
        for name in ("length", "f_start", "f_stop", "bit_time"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise field_error(name, value, "a finite number > 0")
        if self.f_stop <= self.f_start:
            raise field_error("f_stop", self.f_stop, f"a frequency above f_start = {self.f_start}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise field_error("seed", self.seed, "an integer >= 0")
        n_bits = int(math.ceil(self.length / self.bit_time)) + 1
        object.__setattr__(self, "_bits", prbs_bits(n_bits, self.seed))

    def value(self, t: float) -> float:
        """The added force [N] at time ``t`` [s]."""
        tau = t - self.start
        if self.kind == "none" or tau < 0.0 or tau >= self.length:
            return 0.0
        a = float(self.amplitude)
        if self.kind == "prbs":
            return a * float(self._bits[int(tau / self.bit_time)])  # type: ignore[attr-defined]
        if self.kind == "pulse":
            return a if tau < self.bit_time else 0.0
        rate = math.log(self.f_stop / self.f_start) / self.length
        phase = 2.0 * math.pi * self.f_start * math.expm1(rate * tau) / rate
        return a * math.sin(phase)

    def describe(self) -> dict[str, Any]:
        """The signal as settings of the ``excited`` controller."""
        return {
            "signal": self.kind,
            "amplitude": float(self.amplitude),
            "start": float(self.start),
            "length": float(self.length),
            "f_start": float(self.f_start),
            "f_stop": float(self.f_stop),
            "bit_time": float(self.bit_time),
            "seed": int(self.seed),
        }


class ExcitedController(AbstractController):
    """Any controller with an excitation added to its force command.

    Parameters
    ----------
    base : AbstractController
        The stabilising controller.
    signal : ExcitationSignal
        The added force.
    """

    name = "excited"

    def __init__(self, base: AbstractController, signal: ExcitationSignal) -> None:
        self.base = base
        self.signal = signal
        self.log_names = (*base.log_names, "excitation")

    def initial_state(self) -> tuple[Any, float]:
        """The base controller's initial state and no excitation yet."""
        return (self.base.initial_state(), 0.0)

    def step(
        self, state: tuple[Any, float], measurement: np.ndarray, reference: np.ndarray, t: float
    ) -> tuple[float, tuple[Any, float]]:
        """The base command plus the excitation at ``t`` [N], and the next state."""
        command, base_state = self.base.step(state[0], measurement, reference, t)
        extra = self.signal.value(t)
        return float(command) + extra, (base_state, extra)

    def log_values(self, state: tuple[Any, float]) -> tuple[float, ...]:
        """The base controller's logs, then the excitation of the last step [N]."""
        return (*self.base.log_values(state[0]), float(state[1]))

    def describe(self) -> dict[str, Any]:
        """Settings that rebuild this controller."""
        base = dict(self.base.describe())
        return {
            "name": self.name,
            "base": base.pop("name"),
            "base_settings": base,
            **self.signal.describe(),
        }


HOMING_DEFAULTS: dict[str, Any] = {
    "base": "mpc",
    "base_settings": {},
    "margin": 0.02,
    "settle": 2.0,
    "move": 3.0,
    "hold": 1.0,
    "press": 5.0,
    "read": 2.5,
    "ramp": 0.5,
    "press_force": 1.0,
}
"""Settings of the ``homing`` controller [m, s, N]: how far short of each stop the slow move
ends, the settle, move, hold, press and read times, the press force and its ramp time."""


@dataclass(frozen=True)
class HomingPlan:
    """The schedule of a homing run (module docstring), from the rig's ``half_stroke`` [m].

    Per side (+ first, then −): a transfer of ``move`` s from 0 to ±(half_stroke − margin),
    ``hold`` s there, ``press`` s of open-loop force ±``press_force`` (ramped over ``ramp`` s),
    a transfer back to 0 and ``settle`` s at rest; the run starts with ``settle`` s at 0.
    """

    half_stroke: float
    margin: float = 0.02
    settle: float = 2.0
    move: float = 3.0
    hold: float = 1.0
    press: float = 5.0
    read: float = 2.5
    ramp: float = 0.5
    press_force: float = 1.0

    def __post_init__(self) -> None:
        for name in ("margin", "settle", "move", "hold", "press", "read", "ramp", "press_force"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
                or value <= 0
            ):
                raise field_error(f"controller.{name}", value, "a finite number > 0")
        if self.margin >= 0.5 * self.half_stroke:
            raise field_error(
                "controller.margin", self.margin, f"< half the half stroke ({self.half_stroke} m)"
            )
        if self.read + self.ramp > self.press:
            raise field_error(
                "controller.read", self.read, f"read + ramp <= press = {self.press:g} s"
            )

    @property
    def cycle(self) -> float:
        """Length of one side's move out, hold, press, move back and settle [s]."""
        return 2.0 * self.move + self.hold + self.press + self.settle

    @property
    def duration(self) -> float:
        """The whole run [s]."""
        return self.settle + 2.0 * self.cycle

    @property
    def near(self) -> float:
        """Where each slow move ends, short of the stop [m]."""
        return self.half_stroke - self.margin

    def press_windows(self) -> tuple[tuple[float, float, float], ...]:
        """``(side, t_start, t_end)`` of each press, + side first."""
        out = []
        for i, side in enumerate((1.0, -1.0)):
            t0 = self.settle + i * self.cycle + self.move + self.hold
            out.append((side, t0, t0 + self.press))
        return tuple(out)

    def read_windows(self) -> tuple[tuple[float, float, float], ...]:
        """``(side, t_start, t_end)`` over which each stop's readings are averaged."""
        return tuple((side, t1 - self.read, t1) for side, _, t1 in self.press_windows())

    def points(self) -> tuple[tuple[float, float], ...]:
        """Set points ``(t, r)`` of the reference (a transfer sequence of ``move`` s)."""
        pts: list[tuple[float, float]] = [(0.0, 0.0)]
        for i, side in enumerate((1.0, -1.0)):
            a = self.settle + i * self.cycle
            pts += [(a, side * self.near), (a + self.move + self.hold + self.press, 0.0)]
        return tuple(pts)

    def press_force_at(self, t: float) -> tuple[float, float]:
        """``(side, force)`` at ``t``: the side pressed (0 outside a press) and the force [N]."""
        for side, t0, t1 in self.press_windows():
            if t0 <= t < t1:
                return side, side * self.press_force * min(1.0, (t - t0) / self.ramp)
        return 0.0, 0.0

    def describe(self) -> dict[str, float]:
        """The plan as settings of the ``homing`` controller (``half_stroke`` is the rig's)."""
        return {k: float(getattr(self, k)) for k in HOMING_DEFAULTS if hasattr(self, k)}


def homing_plan(rig: Any, settings: dict[str, Any]) -> HomingPlan:
    """The plan of ``homing`` controller ``settings`` on ``rig`` (unknown keys refused)."""
    known = {k: v for k, v in settings.items() if k not in ("name", "base", "base_settings")}
    fields = set(HOMING_DEFAULTS) - {"base", "base_settings"}
    for key in known:
        if key not in fields:
            raise field_error(
                f"controller.{key}", known[key], f"one of {', '.join(sorted(fields))}"
            )
    return HomingPlan(half_stroke=float(rig.seesaw.half_stroke), **known)


class HomingController(AbstractController):
    """A stabilising controller, with an open-loop press added in each press window.

    Outside a press the base controller tracks the reference (the plan's transfers). A press
    starts from the base's command averaged over the hold (time constant ``hold`` / 4), which
    already balances the cart's weight on the tilted rail and any bias of the force actuator,
    and adds ±``press_force`` over ``ramp`` seconds: the press is bumpless and pushes with the
    same net force on both sides. During a press the base state is held at its initial state,
    so an integrator does not wind up against the stop. Logs ``homing_side``: +1 or −1 while
    pressing against that stop, 0 otherwise.
    """

    name = "homing"

    def __init__(self, base: AbstractController, plan: HomingPlan) -> None:
        self.base = base
        self.plan = plan
        self.log_names = (*base.log_names, "homing_side")

    def initial_state(self) -> tuple[Any, float, float, float]:
        """The base controller's initial state, not pressing, no held command yet."""
        return (self.base.initial_state(), 0.0, 0.0, -math.inf)

    def step(
        self,
        state: tuple[Any, float, float, float],
        measurement: np.ndarray,
        reference: np.ndarray,
        t: float,
    ) -> tuple[float, tuple[Any, float, float, float]]:
        """The held command plus the press inside a press window, else the base command [N]."""
        base_state, _, held, t_last = state
        side, press = self.plan.press_force_at(t)
        if side:
            return held + press, (self.base.initial_state(), side, held, t)
        command, base_state = self.base.step(base_state, measurement, reference, t)
        step = t - t_last if math.isfinite(t_last) else math.inf
        weight = 1.0 - math.exp(-step / (0.25 * self.plan.hold))
        held += weight * (float(command) - held)
        return float(command), (base_state, 0.0, held, t)

    def log_values(self, state: tuple[Any, float, float, float]) -> tuple[float, ...]:
        """The base controller's logs, then the side pressed in the last step."""
        return (*self.base.log_values(state[0]), float(state[1]))

    def describe(self) -> dict[str, Any]:
        """Settings that rebuild this controller."""
        base = dict(self.base.describe())
        return {
            "name": self.name,
            "base": base.pop("name"),
            "base_settings": base,
            **self.plan.describe(),
        }


def _base_of(rig: Any, settings: dict[str, Any]) -> AbstractController:
    """The stabilising controller named by a wrapper's ``base`` and ``base_settings``."""
    from ..controllers.registry import make_controller

    base_name = settings.pop("base")
    if base_name in (ExcitedController.name, HomingController.name):
        raise field_error(
            "controller.base", base_name, f"a stabilising controller, not '{base_name}'"
        )
    base_settings = settings.pop("base_settings")
    if not isinstance(base_settings, dict):
        raise field_error("controller.base_settings", base_settings, "a table of settings")
    return make_controller(base_name, rig, base_settings)


def make_homing(rig: Any, **settings: Any) -> HomingController:
    """Factory of the registered ``homing`` controller."""
    base = _base_of(rig, settings)
    return HomingController(base, homing_plan(rig, settings))


def make_excited(rig: Any, **settings: Any) -> ExcitedController:
    """Factory of the registered ``excited`` controller."""
    base = _base_of(rig, settings)
    return ExcitedController(base, ExcitationSignal(kind=settings.pop("signal"), **settings))


def _register() -> None:
    from ..controllers.registry import register_controller

    register_controller(
        "excited",
        make_excited,
        EXCITED_DEFAULTS,
        "identification: a stabilising controller ('base') plus a PRBS, chirp or pulse force",
        listed=False,
    )
    register_controller(
        "homing",
        make_homing,
        HOMING_DEFAULTS,
        "calibration: press the cart against each end stop in turn, read the sensors' zeros",
        listed=False,
    )


_register()
