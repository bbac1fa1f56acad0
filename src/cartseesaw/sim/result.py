"""The :class:`SimResult` value object."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..signals import ESTIMATE_NAMES, MEASUREMENT_NAMES, REFERENCE_NAMES, STATE_NAMES, unit_of

TRACE_HEAD = ("t", "r", "r_dot", "theta", "theta_dot", "force")
"""The first columns of every ``trace.csv``."""


@dataclass(frozen=True, eq=False)
class SimResult:
    """A simulated (or recorded) run, one row per controller sample.

    Row k is the sample at t_k = k·dt: the true state at t_k, the measurement and estimate taken
    then, and the command computed then. The force row k is the actuator force at t_k.

    Attributes
    ----------
    time : ndarray, shape (n,)
        Sample times [s].
    states : ndarray, shape (n, 4)
        True mechanical state [r, r_dot, theta, theta_dot] (SI).
    actuator_states : ndarray, shape (n, na)
        Actuator states, named by ``actuator_state_names``.
    force : ndarray, shape (n,)
        Actuator force on the cart [N].
    force_cmd : ndarray, shape (n,)
        The controller's force command [N].
    inputs : ndarray, shape (n, nu)
        Actuator inputs, named by ``input_names`` (empty for the ideal actuator).
    reference : ndarray, shape (n, 5)
        [r*, r_dot*, theta*, theta_dot*, tau*].
    disturbance : ndarray, shape (n, 2)
        Load torque [N·m] and external cart force [N] at t_k.
    measurements : ndarray, shape (n, 2)
        Measured [r, theta].
    estimates : ndarray, shape (n, 4)
        The state estimate the controller acted on.
    controller_log : dict of str to ndarray
        Per-sample values the controller reports (e.g. the supervisor's mode).
    params : RigParams
        The rig the run used.
    status : str
        ``ok``, or why the run stopped early (the remaining rows are NaN).
    info : dict
        The scenario, controller and estimator descriptions, dt, n_sub, delay and seed.
    """

    time: np.ndarray
    states: np.ndarray
    actuator_states: np.ndarray
    force: np.ndarray
    force_cmd: np.ndarray
    inputs: np.ndarray
    reference: np.ndarray
    disturbance: np.ndarray
    measurements: np.ndarray
    estimates: np.ndarray
    controller_log: dict[str, np.ndarray]
    actuator_state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    status: str = "ok"
    params: Any = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def dt(self) -> float:
        """Sample period [s]."""
        return float(self.time[1] - self.time[0]) if self.time.size > 1 else float("nan")

    @property
    def ok(self) -> bool:
        """Whether the run completed."""
        return self.status == "ok"

    def columns(self) -> dict[str, np.ndarray]:
        """Every signal by name, in trace order (``t, r, r_dot, theta, theta_dot, force`` first)."""
        cols: dict[str, np.ndarray] = {"t": self.time}
        for i, name in enumerate(STATE_NAMES):
            cols[name] = self.states[:, i]
        cols["force"] = self.force
        cols["force_cmd"] = self.force_cmd
        for i, name in enumerate(REFERENCE_NAMES):
            cols[name] = self.reference[:, i]
        cols["tau_d"] = self.disturbance[:, 0]
        cols["cart_push"] = self.disturbance[:, 1]
        for i, name in enumerate(MEASUREMENT_NAMES):
            cols[name] = self.measurements[:, i]
        for i, name in enumerate(ESTIMATE_NAMES):
            cols[name] = self.estimates[:, i]
        for i, name in enumerate(self.actuator_state_names):
            cols[name] = self.actuator_states[:, i]
        for i, name in enumerate(self.input_names):
            cols[name] = self.inputs[:, i]
        for name, values in self.controller_log.items():
            cols[name] = values
        return cols

    def signal(self, name: str) -> np.ndarray:
        """One signal by name (see :meth:`columns`)."""
        cols = self.columns()
        if name not in cols:
            raise KeyError(f"no signal '{name}'; signals: {', '.join(cols)}")
        return cols[name]

    def units(self) -> dict[str, str]:
        """SI unit of each column."""
        return {name: unit_of(name) for name in self.columns()}
