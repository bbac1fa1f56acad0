"""Minimal controllers: zero force, constant force and linear state feedback with given gains."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import field_error
from .base import AbstractController


class ZeroForce(AbstractController):
    """No actuation: the open-loop plant."""

    name = "none"

    def initial_state(self) -> None:
        """No state."""
        return None

    def step(self, state, measurement, reference, t):
        """Always 0 N."""
        return 0.0, state


class ConstantForce(AbstractController):
    """A constant force ``force`` [N] on the cart."""

    name = "constant"

    def __init__(self, force: float = 0.0) -> None:
        if (
            isinstance(force, bool)
            or not isinstance(force, (int, float))
            or not math.isfinite(force)
        ):
            raise field_error("controller.force", force, "a finite force [N]")
        self.force = float(force)

    def initial_state(self) -> None:
        """No state."""
        return None

    def step(self, state, measurement, reference, t):
        """The constant force."""
        return self.force, state

    def describe(self) -> dict[str, Any]:
        """Settings."""
        return {"name": self.name, "force": self.force}


def check_gains(gains: Any, field: str = "controller.gains") -> np.ndarray:
    """Validate a state-feedback gain: four finite numbers [N/m, N·s/m, N/rad, N·s/rad]."""
    try:
        k = np.asarray(gains, dtype=float)
    except (TypeError, ValueError):
        raise field_error(
            field, gains, "four numbers [k_r, k_r_dot, k_theta, k_theta_dot]"
        ) from None
    if k.shape != (4,):
        raise field_error(field, gains, "four numbers [k_r, k_r_dot, k_theta, k_theta_dot]")
    if not np.all(np.isfinite(k)):
        raise field_error(field, gains, "finite gains")
    return k


class StateFeedback(AbstractController):
    """Linear state feedback ``u = −K (x̂ − x*) [+ τ*]`` (Eq. 11 in the paper's u_δ form).

    Parameters
    ----------
    gains : array_like, shape (4,)
        K in SI units [N/m, N·s/m, N/rad, N·s/rad].
    feedforward : bool
        Add the holding force τ* of the reference (MODEL.md §5 removes the gravity offset so).
    """

    name = "state-feedback"

    def __init__(self, gains: Any, feedforward: bool = False) -> None:
        self.gains = check_gains(gains)
        if not isinstance(feedforward, bool):
            raise field_error("controller.feedforward", feedforward, "true or false")
        self.feedforward = feedforward

    def initial_state(self) -> None:
        """No state."""
        return None

    def step(self, state, measurement, reference, t):
        """Feedback on the error from the reference's nominal state."""
        k = self.gains
        u = -(
            k[0] * (measurement[0] - reference[0])
            + k[1] * (measurement[1] - reference[1])
            + k[2] * (measurement[2] - reference[2])
            + k[3] * (measurement[3] - reference[3])
        )
        if self.feedforward:
            u += reference[4]
        return float(u), state

    def describe(self) -> dict[str, Any]:
        """Settings."""
        return {"name": self.name, "gains": self.gains.tolist(), "feedforward": self.feedforward}
