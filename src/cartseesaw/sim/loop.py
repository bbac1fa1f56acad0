"""The sample path for loops written in Python: the interpreted engine, the lab and the runner.

:class:`SamplePath` holds one rollout's controller, estimator and command-path state and runs a
sample's arithmetic with the functions of :mod:`cartseesaw.sim.sample`, the ones the compiled
rollout runs. A caller supplies the measurement (simulated or read from a rig), calls
:meth:`SamplePath.estimate`, :meth:`SamplePath.control` and :meth:`SamplePath.actuate`, and does
its own pacing, faults and I/O around them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..controllers.base import AbstractController
from ..errors import ParameterError
from ..estimators import AbstractEstimator
from ..sensors import N_MEAS, SENSORS
from ..timing import Timing
from .model import RigModel
from .sample import (
    ACT,
    WIRE,
    actuate_sample,
    actuation_vector,
    estimate_ideal,
    initial_actuation,
)


class SamplePath:
    """measure → estimate → control → saturate → force adapter → delay line, for one rollout.

    Parameters
    ----------
    controller : AbstractController
        Any object with the controller contract.
    timing : Timing
        The sample period and the computation delay.
    model : RigModel or None
        The simulated rig (its actuator decides the command path); None for a rig that takes a
        force command (the real-time runner's rigs), with the ideal actuator's path.
    estimator : AbstractEstimator or None
        None is the ``ideal`` estimator: measured positions, true velocities.
    force_limit : float or None
        The actuator's force limit [N]; None takes the model's.

    Attributes
    ----------
    y : ndarray (2,)
        The measurement buffer [r, θ] the caller fills (or :func:`~cartseesaw.sensors.measure`
        writes) before :meth:`estimate`.
    x_hat : ndarray (4,)
        The last estimate.
    u : ndarray (nu,)
        The actuator input of this sample (the force [N], or the valve and transducer volts).
    """

    def __init__(
        self,
        controller: AbstractController,
        timing: Timing,
        *,
        model: RigModel | None = None,
        estimator: AbstractEstimator | None = None,
        force_limit: float | None = None,
    ) -> None:
        self.pw = actuation_vector(model, timing, force_limit)
        self.ps = model.ps if model is not None else np.zeros(SENSORS.size)
        self.adapter_vector = np.ascontiguousarray(self.pw[WIRE.adapter :])
        self.pneumatic = bool(self.pw[WIRE.pneumatic])
        self.use_pressure = bool(self.pw[WIRE.use_pressure])
        self.dt = timing.dt
        self.controller = controller
        self.estimator = estimator
        self.y = np.zeros(N_MEAS)
        self.x_hat = np.zeros(4)
        self.u = np.zeros(model.nu if model is not None else 1)
        self.nx = model.nx if model is not None else 4
        self._work = np.zeros(8)
        self._no_pressure_noise = np.zeros(2)
        self.reset()

    def reset(self, x_guess: Any = None) -> None:
        """Back to t = 0: the controller's initial state, the estimator started at ``x_guess``."""
        self.act = initial_actuation(self.pw)
        self.u[:] = self.act[ACT.pending : ACT.pending + self.u.size]
        self.c_state = self.controller.initial_state()
        self.e_state = None
        if x_guess is not None:
            self.start_estimator(x_guess)
        self.force_applied = 0.0

    def warm_up(self, reference: np.ndarray) -> None:
        """One sample on a resting rig, then back to t = 0 (:meth:`reset`).

        numba compiles (or loads from its cache) the estimator, controller and actuator kernels
        on first use; a real-time loop calls this before its clock starts, so its first sample
        is not seconds late on a fresh install.
        """
        rest = np.zeros(4)
        self.y[:] = 0.0
        if self.estimator is not None:
            self.start_estimator(rest)
        self.estimate(rest if self.estimator is None else None, 0.0)
        self.control(reference, 0.0)
        self.actuate(0.0, np.zeros(self.nx))
        self.reset()

    def set_controller(self, controller: AbstractController) -> None:
        """Swap the controller; its state restarts unless the new one is of the same class."""
        if type(controller) is not type(self.controller):
            self.c_state = controller.initial_state()
        self.controller = controller

    def start_estimator(self, x_guess: Any) -> None:
        """Start the estimator at ``x_guess`` [r, ṙ, θ, θ̇] (a real rig's first reading)."""
        if self.estimator is not None:
            self.e_state = self.estimator.initial_state(np.asarray(x_guess, dtype=float))

    def estimate(self, x_true: np.ndarray | None, t: float) -> np.ndarray:
        """Update :attr:`x_hat` from :attr:`y` (and, for ``ideal``, the true velocities)."""
        if self.estimator is None:
            estimate_ideal(self.y, x_true, self.x_hat)
        else:
            self.x_hat, self.e_state = self.estimator.step(
                self.e_state, self.y, self.force_applied, t
            )
        return self.x_hat

    def control(self, reference: np.ndarray, t: float) -> float:
        """The controller's force command [N] for this sample (the state moves on)."""
        cmd, self.c_state = self.controller.step(self.c_state, self.x_hat, reference, t)
        return float(cmd)

    def actuate(self, cmd: float, x_true: np.ndarray, p_noise: np.ndarray | None = None) -> Any:
        """Saturate, adapter and delay line: the actuator input :attr:`u` of this sample.

        ``x_true`` gives the chamber pressures the pressure sensors read (with the noise row
        ``p_noise``) on a pneumatic rig with pressure sensors; otherwise it is unused.
        """
        noise = self._no_pressure_noise if p_noise is None else p_noise
        actuate_sample(
            cmd,
            self.x_hat[0],
            self.x_hat[1],
            x_true,
            noise,
            self.ps,
            self.pw,
            self.adapter_vector,
            self.act,
            self.u,
            self._work,
        )
        return self.u

    def note_force(self, force: float) -> None:
        """Record the force [N] this sample applied, for the estimator's next step.

        On the pneumatic rig the estimator gets the adapter's model force instead, its best
        knowledge of the applied force without pressure sensors.
        """
        self.force_applied = float(self.act[ACT.force_model]) if self.pneumatic else force

    def adapter_logs(self) -> tuple[float, float, float]:
        """The adapter's logs of this sample (``ForceAdapter.log_names``), NaN before any."""
        a = self.act
        return (float(a[ACT.p_a_used]), float(a[ACT.p_b_used]), float(a[ACT.force_model]))

    def logs(self) -> tuple[float, ...]:
        """The controller's log values of its current state."""
        if not self.controller.log_names:
            return ()
        return tuple(self.controller.log_values(self.c_state))


def check_command(cmd: float, name: str, t: float) -> None:
    """Raise if a controller returned a non-finite force command."""
    if not math.isfinite(cmd):
        raise ParameterError(
            f"controller '{name}' returned a non-finite force command {cmd!r} at t = {t:g} s"
        )
