"""State estimators: the controller's view of the state from the measured r and θ.

Contract: ``initial_state(x0)`` and ``step(state, y, u_prev, t) -> (x_hat, state)``, where ``y`` is
the measurement ``[r, θ]`` and ``u_prev`` the force applied over the last sample [N].

The simulator also offers ``ideal``: the measured positions with the true velocities, the paper's
full-state assumption. It exists only in simulation; a real rig has no true state to give.
"""

from __future__ import annotations

import abc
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
