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


def make_excited(rig: Any, **settings: Any) -> ExcitedController:
    """Factory of the registered ``excited`` controller."""
    from ..controllers.registry import make_controller

    base_name = settings.pop("base")
    if base_name == ExcitedController.name:
        raise field_error("controller.base", base_name, "a stabilising controller, not 'excited'")
    base_settings = settings.pop("base_settings")
    if not isinstance(base_settings, dict):
        raise field_error("controller.base_settings", base_settings, "a table of settings")
    base = make_controller(base_name, rig, base_settings)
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


_register()
