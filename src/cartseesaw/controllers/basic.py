"""Minimal controllers: zero force, constant force and linear state feedback with given gains."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import field_error
from ..layout import pack
from .base import AbstractKernelController
from .kernels import CONSTANT, FAMILY, LINEAR


class ZeroForce(AbstractKernelController):
    """No actuation: the open-loop plant. No state (an empty row)."""

    name = "none"
    family = FAMILY.none
    params = np.zeros((1, 1))
    state0 = np.zeros(0)


class ConstantForce(AbstractKernelController):
    """A constant force ``force`` [N] on the cart. No state."""

    name = "constant"
    family = FAMILY.constant

    def __init__(self, force: float = 0.0) -> None:
        if (
            isinstance(force, bool)
            or not isinstance(force, (int, float))
            or not math.isfinite(force)
        ):
            raise field_error("controller.force", force, "a finite force [N]")
        self.force = float(force)
        self.params = pack(CONSTANT, {"force": self.force}).reshape(1, -1)
        self.state0 = np.zeros(0)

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


class StateFeedback(AbstractKernelController):
    """Linear state feedback ``u = −K (x̂ − x*) [+ τ*]`` (Eq. 11 in the paper's u_δ form).

    The ``linear`` kernel with no saturation (u_max = ∞): the law of
    :class:`~cartseesaw.controllers.lqr.LinearFeedback`. No state.

    Parameters
    ----------
    gains : array_like, shape (4,)
        K in SI units [N/m, N·s/m, N/rad, N·s/rad].
    feedforward : bool
        Add the holding force τ* of the reference (docs/model.md §5 removes the gravity offset so).
    """

    name = "state-feedback"
    family = FAMILY.linear

    def __init__(self, gains: Any, feedforward: bool = False) -> None:
        self.gains = check_gains(gains)
        if not isinstance(feedforward, bool):
            raise field_error("controller.feedforward", feedforward, "true or false")
        self.feedforward = feedforward
        self.params = linear_params(self.gains, feedforward, math.inf)
        self.state0 = np.zeros(0)

    def describe(self) -> dict[str, Any]:
        """Settings."""
        return {"name": self.name, "gains": self.gains.tolist(), "feedforward": self.feedforward}


def linear_params(gains: Any, feedforward: bool, force_max: float) -> np.ndarray:
    """The parameter row of the ``linear`` kernel, shape (1, n)."""
    values = {"gains": gains, "feedforward": 1.0 if feedforward else 0.0, "force_max": force_max}
    return pack(LINEAR, values).reshape(1, -1)
