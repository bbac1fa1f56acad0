"""State estimators: the controller's view of the state from the measured r and θ.

Contract: ``initial_state(x0)`` and ``step(state, y, u_prev, t) -> (x_hat, state)``, where ``y`` is
the measurement ``[r, θ]`` and ``u_prev`` the force applied over the last sample [N].

The simulator also offers ``ideal``: the measured positions with the true velocities, the paper's
full-state assumption. It exists only in simulation; a real rig has no true state to give.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .errors import field_error


class AbstractEstimator(abc.ABC):
    """Base of every estimator."""

    name: str = "estimator"

    @abc.abstractmethod
    def initial_state(self, x0: np.ndarray) -> Any:
        """The estimator state, given the best guess ``x0`` of the initial state."""

    @abc.abstractmethod
    def step(self, state: Any, y: np.ndarray, u_prev: float, t: float) -> tuple[np.ndarray, Any]:
        """Update with a new measurement; return the estimate (4,) and the next state."""


DIFFERENTIATOR_CUTOFF = 20.0
"""Default cut-off [Hz] of the filtered differentiator: ten times the seesaw mode (1.6 Hz)."""
KALMAN_FORCE_NOISE = 0.005
"""Default white force noise on the cart [N] for the Kalman filter (tuned on the pneumatic rig,
docs/pneumatic.md)."""
KALMAN_TORQUE_NOISE = 0.003
"""Default white torque noise on the seesaw [N·m] for the Kalman filter."""
KALMAN_BIAS_RATE = 0.1
"""Default random-walk rate [N/s] of the unexplained cart force (friction, actuator error)."""
MIN_MEASUREMENT_VARIANCE = 1e-12
"""Floor of the measurement variances, so ideal sensors still give a well-posed Riccati equation."""

EstimatorFactory = Callable[..., AbstractEstimator]
_ESTIMATORS: dict[str, EstimatorFactory] = {}
IDEAL = "ideal"


def register_estimator(name: str, factory: EstimatorFactory) -> None:
    """Register ``factory(model, dt)`` under ``name``."""
    _ESTIMATORS[name] = factory


def estimator_names() -> list[str]:
    """Registered estimator names, ``ideal`` first."""
    return [IDEAL, *_ESTIMATORS]


def make_estimator(name: str, model: Any, dt: float) -> AbstractEstimator | None:
    """Build the estimator ``name``; ``ideal`` returns None (the simulator passes the state)."""
    if name == IDEAL:
        return None
    if name not in _ESTIMATORS:
        raise field_error("estimator", name, f"one of {', '.join(estimator_names())}")
    return _ESTIMATORS[name](model, dt)


class FilteredDifferentiator(AbstractEstimator):
    """Positions as measured, velocities by a backward difference through a first-order low-pass.

    ``v_k = a v_{k−1} + (1 − a)(y_k − y_{k−1})/dt`` with ``a = exp(−2π f_c dt)``: the discrete
    first-order filter with the cut-off ``cutoff`` [Hz], exact for a ramp in steady state.

    Parameters
    ----------
    dt : float
        Sample period [s].
    cutoff : float
        Cut-off frequency [Hz] of the velocity filter.
    """

    name = "differentiator"

    def __init__(self, dt: float, cutoff: float = DIFFERENTIATOR_CUTOFF) -> None:
        if not (isinstance(cutoff, (int, float)) and math.isfinite(cutoff) and cutoff > 0):
            raise field_error("estimator.cutoff", cutoff, "a finite frequency > 0 [Hz]")
        self.dt = float(dt)
        self.cutoff = float(cutoff)
        self.a = math.exp(-2.0 * math.pi * self.cutoff * self.dt)

    def initial_state(self, x0: np.ndarray) -> tuple[float, float, float, float]:
        """(r_prev, theta_prev, r_dot, theta_dot), from the guess ``x0``."""
        x0 = np.asarray(x0, dtype=float)
        return (float(x0[0]), float(x0[2]), float(x0[1]), float(x0[3]))

    def step(self, state, y, u_prev, t):
        """Differentiate and filter."""
        r_prev, th_prev, v_r, v_th = state
        a, dt = self.a, self.dt
        v_r = a * v_r + (1.0 - a) * (y[0] - r_prev) / dt
        v_th = a * v_th + (1.0 - a) * (y[1] - th_prev) / dt
        x_hat = np.array([y[0], v_r, y[1], v_th])
        return x_hat, (float(y[0]), float(y[1]), v_r, v_th)


class SteadyStateKalman(AbstractEstimator):
    """Steady-state Kalman filter on the ZOH-discretised linear model, the applied force as input.

    Model: ``x_{k+1} = A_d x_k + B_d (u_k + d_k) + w_k``, ``d_{k+1} = d_k + w_d``,
    ``y_k = C x_k + v_k`` with C picking r and θ. (A_d, B_d) is the exact ZOH discretisation at
    ``dt`` of the linearisation at r* = 0 (A varies by less than 4 % over the stroke,
    docs/model.md §4). ``d`` is a slowly varying force on the cart that the input does not
    explain (friction, the adapter's force error, gravity offsets), a random walk of rate
    ``bias_rate`` [N/s]; without it the filter trusts the input force and lags whenever the cart
    sticks. The process noise is an unmodelled force ``force_noise`` [N] and torque
    ``torque_noise`` [N·m]; the measurement noise is the sensor noise plus the ADC quantum
    (variance q²/12). The gain is the stationary solution of the discrete Riccati equation.

    Each step predicts with the force applied over the last sample, then corrects with the new
    measurement; the estimate is the filtered (a posteriori) state. :attr:`force_bias` reads the
    estimated ``d`` out of a state.
    """

    name = "kalman"

    def __init__(
        self,
        model: Any,
        dt: float,
        force_noise: float = KALMAN_FORCE_NOISE,
        torque_noise: float = KALMAN_TORQUE_NOISE,
        bias_rate: float = KALMAN_BIAS_RATE,
    ) -> None:
        import scipy.linalg
        import scipy.signal

        for name, value in (
            ("force_noise", force_noise),
            ("torque_noise", torque_noise),
            ("bias_rate", bias_rate),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise field_error(f"estimator.{name}", value, "a finite number > 0")
        rig = model.rig
        a, b = model.plant.linearize(0.0)
        m, jj = rig.seesaw.cart_mass, rig.seesaw.seesaw_inertia
        g = np.array([[0.0, 0.0], [1.0 / m, 0.0], [0.0, 0.0], [0.0, 1.0 / jj]])
        ad, bd, *_ = scipy.signal.cont2discrete(
            (a, np.column_stack([b, g]), np.eye(4), np.zeros((4, 3))), dt, "zoh"
        )
        big_a = np.eye(5)
        big_a[:4, :4] = ad
        big_a[:4, 4] = bd[:, 0]
        noise_in = np.zeros((5, 3))
        noise_in[:4, :2] = bd[:, 1:]
        noise_in[4, 2] = 1.0
        qd = noise_in @ np.diag([force_noise**2 / dt, torque_noise**2 / dt, bias_rate**2 * dt])
        qd = qd @ noise_in.T
        c = np.zeros((2, 5))
        c[0, 0] = 1.0
        c[1, 2] = 1.0
        s = rig.sensors
        r_var = np.array(
            [
                s.position_noise_std**2 + s.position_quantum**2 / 12.0,
                s.angle_noise_std**2 + s.angle_quantum**2 / 12.0,
            ]
        )
        rr = np.diag(np.maximum(r_var, MIN_MEASUREMENT_VARIANCE))
        p = scipy.linalg.solve_discrete_are(big_a.T, c.T, qd, rr)
        self.gain = p @ c.T @ np.linalg.inv(c @ p @ c.T + rr)
        self.ad, self.bd, self.c = big_a, np.append(bd[:, 0], 0.0), c
        self.dt = float(dt)

    def initial_state(self, x0: np.ndarray) -> tuple[np.ndarray, bool]:
        """(estimate [r, r_dot, theta, theta_dot, d], whether it is the first sample)."""
        return np.append(np.asarray(x0, dtype=float), 0.0), True

    def step(self, state, y, u_prev, t):
        """Predict with ``u_prev`` (except at the first sample), then correct with ``y``."""
        x, first = state
        prior = x if first else self.ad @ x + self.bd * float(u_prev)
        post = prior + self.gain @ (np.asarray(y, dtype=float) - self.c @ prior)
        return post[:4].copy(), (post, False)

    @staticmethod
    def force_bias(state: tuple[np.ndarray, bool]) -> float:
        """The estimated unexplained force d [N] in a filter state."""
        return float(state[0][4])


register_estimator("differentiator", lambda model, dt: FilteredDifferentiator(dt))
register_estimator("kalman", lambda model, dt: SteadyStateKalman(model, dt))
