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

from ..errors import field_error
from .kernels import kernel_logs, kernel_step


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


def _row(values: Any, n: int, field: str) -> np.ndarray:
    """``values`` as a float64 vector of at least ``n`` entries (no copy when it already is)."""
    if (
        type(values) is np.ndarray
        and values.dtype == np.float64
        and values.ndim == 1
        and values.flags.c_contiguous
    ):
        row = values
    else:
        row = np.ascontiguousarray(values, dtype=float).reshape(-1)
    if row.size < n:
        raise field_error(field, values, f"at least {n} numbers")
    return row


class AbstractKernelController(AbstractController):
    """A controller whose law is a kernel of :mod:`cartseesaw.controllers.kernels`.

    Subclasses set :attr:`family` (a code of ``kernels.FAMILY``), :attr:`params` (the parameter
    row, shape (1, n)) and :attr:`state0` (the initial state row). :meth:`step` and
    :meth:`log_values` call the kernel; the compiled engines call the same kernel on the same
    rows, so every engine computes the same command. The state is a float64 array, returned
    new by each step (the one given is never changed).
    """

    family: int = 0
    params: np.ndarray = np.zeros((1, 1))
    state0: np.ndarray = np.zeros(1)

    def initial_state(self) -> np.ndarray:
        """The kernel's state row at t = 0 (a copy)."""
        return self.state0.copy()

    def step(self, state, measurement, reference, t):
        """The law of the class docstring, evaluated by the family's kernel."""
        u, new = kernel_step(
            self.family,
            self.params,
            _row(state, self.state0.size, "controller state"),
            _row(measurement, 4, "measurement"),
            _row(reference, 5, "reference"),
            float(t),
        )
        return float(u), new

    def log_values(self, state) -> tuple[float, ...]:
        """The family's log values of ``state``, one per name in :attr:`log_names`."""
        if not self.log_names:
            return ()
        row = _row(state, self.state0.size, "controller state")
        return tuple(kernel_logs(self.family, self.params, row, len(self.log_names)).tolist())
