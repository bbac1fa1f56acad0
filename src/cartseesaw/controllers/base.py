"""The controller contract.

A controller threads its state explicitly, as diffrax's solvers do: ``initial_state()`` gives the
state, ``step(state, measurement, reference, t)`` returns ``(command, new_state)``. Nothing evolves
on ``self``, so one object can drive the simulator, the real-time runner and a Gymnasium baseline,
and a run can be replayed from any saved state.

- ``measurement``: the state estimate ``[r, r_dot, theta, theta_dot]`` (SI, shape (4,)).
- ``reference``: the reference row ``[r*, r_dot*, theta*, theta_dot*, tau*]`` (shape (5,)).
- ``command``: the force command on the cart [N].
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np


class AbstractController(abc.ABC):
    """Base of every controller. Concrete controllers are final: compose, don't subclass."""

    name: str = "controller"
    log_names: tuple[str, ...] = ()
    """Names of the per-sample values :meth:`log_values` reports (for the trace)."""

    @abc.abstractmethod
    def initial_state(self) -> Any:
        """The controller state at t = 0."""

    @abc.abstractmethod
    def step(
        self, state: Any, measurement: np.ndarray, reference: np.ndarray, t: float
    ) -> tuple[float, Any]:
        """Compute the force command [N] and the next state."""

    def log_values(self, state: Any) -> tuple[float, ...]:
        """Per-sample values to log, one per name in :attr:`log_names`."""
        return ()

    def describe(self) -> dict[str, Any]:
        """Settings that reproduce this controller (scenario data)."""
        return {"name": self.name}
