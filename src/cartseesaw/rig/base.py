"""The :class:`AbstractRig` interface every rig implements, and the reading it returns.

A rig reads its sensors (raw and calibrated), takes a force command for the cart, and can be put
in its safe state. The safe state removes the actuator's force: on the ideal rig a zero force, on
the pneumatic rig the valves to their safe voltages and the supply dumped. It latches: once in the
safe state, a rig ignores commands until it is closed.

Use a rig as a context manager. Leaving the ``with`` block by an exception drives it to the safe
state first, then closes it; a normal exit just closes it (which also leaves it safe).
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import CartSeesawError


class RigError(CartSeesawError, RuntimeError):
    """A rig failed: it cannot be opened, read or written."""


class RigDisconnected(RigError):
    """The rig stopped answering: its process died, or it did not reply in time."""


@dataclass(slots=True)
class Reading:
    """One sample of a rig.

    Attributes
    ----------
    y : ndarray, shape (2,)
        Calibrated measurement [r, theta] in SI units [m, rad].
    raw : ndarray, shape (2,)
        The same channels before calibration (volts on the NI rig; SI on the virtual rig, whose
        calibration is the identity).
    supply_pressure : float
        Measured supply pressure, gauge [Pa]; NaN where the rig has no such channel.
    force : float
        The force the actuator applies [N]: known on the virtual rig, the last commanded force
        elsewhere.
    truth : ndarray or None
        The full true state (virtual rigs only): ``[r, r_dot, theta, theta_dot, ...]``.
    disturbance : ndarray, shape (2,)
        Load torque [N·m] and cart force [N] acting now (virtual rigs; the operator's software
        disturbance elsewhere).
    step : int
        The rig's own sample index (plant time / dt on the virtual rig), -1 where unknown.
    safe : bool
        Whether the rig is in its safe state.
    """

    y: np.ndarray
    raw: np.ndarray
    supply_pressure: float = math.nan
    force: float = math.nan
    truth: np.ndarray | None = None
    disturbance: np.ndarray = field(default_factory=lambda: np.zeros(2))
    step: int = -1
    safe: bool = False


class AbstractRig(abc.ABC):
    """A rig the real-time runner can drive.

    Attributes
    ----------
    name : str
        ``virtual``, ``virtual-process`` or ``nidaq``.
    has_truth : bool
        Whether readings carry the true state (then the ``ideal`` estimator is allowed).
    paces_loop : bool
        Whether :meth:`read` blocks until the next hardware sample clock, so the runner must not
        sleep itself.
    lockstep : bool
        Whether the rig advances exactly one sample per read, whatever the clock (deterministic
        replay); the runner then never skips a missed deadline.
    channels_flicker : bool
        Whether measurement noise makes a frozen channel detectable (the stuck-sensor check runs
        only then).
    has_supply_pressure : bool
        Whether readings carry a supply pressure.
    force_limit : float
        Saturation of the force command [N] (inf when unlimited).
    """

    name: str = "rig"
    has_truth: bool = False
    paces_loop: bool = False
    lockstep: bool = False
    channels_flicker: bool = False
    has_supply_pressure: bool = False
    force_limit: float = math.inf

    @abc.abstractmethod
    def start(self, t0: float) -> None:
        """Begin sampling; sample k is due at ``t0 + k·dt`` on :func:`time.monotonic`."""

    @abc.abstractmethod
    def read(self) -> Reading:
        """Take one sample."""

    @abc.abstractmethod
    def write(self, force: float) -> None:
        """Command the force on the cart [N], held until the next write."""

    def set_disturbance(self, load_torque: float, cart_force: float) -> None:
        """Apply an operator disturbance from now on: load torque [N·m], cart force [N]."""
        raise RigError(f"the {self.name} rig cannot apply a disturbance")

    @abc.abstractmethod
    def safe_state(self) -> None:
        """Drive the rig to its safe state (latched until close)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the rig, leaving it in its safe state. Safe to call twice."""

    def status(self) -> dict[str, Any]:
        """Rig-side facts for the record (e.g. when the safe state was entered)."""
        return {}

    def describe(self) -> dict[str, Any]:
        """Settings that identify this rig (run metadata)."""
        return {"rig": self.name}

    def __enter__(self) -> AbstractRig:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        try:
            if exc_type is not None:
                try:
                    self.safe_state()
                except Exception:  # noqa: BLE001 - the original exception matters more
                    pass
        finally:
            self.close()
