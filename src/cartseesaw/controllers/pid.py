r"""A PID on the cart position: the classical baseline.

It measures only the cart: ``u = −k_p (r − r*) − k_d (ṙ − ṙ*) + v`` with the integral force
``v = −k_I ∫ (r − r*) dt``, the derivative taken on the (estimated) velocity, so a set-point step
gives no derivative kick. With the default gains the closed loop is stable, but the seesaw mode
keeps ζ ≈ 0.013: a position-only loop cannot damp the seesaw (its zeros ±j√(k/J) sit next to the
seesaw poles), which is why the paper feeds back θ and θ̇ too.

Saturation at the force bound with the same anti-windup as ``supervisory-smooth``: integration
that pushes further into the limit stops, and back-calculation bleeds the integral.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import check_number, field_error
from ..layout import pack
from ..params import RigParams
from .base import AbstractKernelController
from .kernels import FAMILY, PID, PID_STATE
from .lqr import STABILITY_MARGIN, analyze_gains, force_bound, require_stable


class PositionPID(AbstractKernelController):
    """PID on r with back-calculation anti-windup and optional τ* feedforward.

    The command is sat(−k_p e − k_d (ṙ − ṙ*) [+ τ*] + v) at ±u_max, e = r − r*, where the
    integral force v [N] grows at −k_I e with the anti-windup of ``supervisory-smooth``
    (:func:`~cartseesaw.controllers.kernels.integrate_with_anti_windup`). State
    ``[v, t_prev, u_sat − u]`` (:data:`~cartseesaw.controllers.kernels.PID_STATE`), initially
    ``[0, NaN, 0]``. Logs ``integral_force`` (v).
    """

    log_names = ("integral_force",)
    name = "pid"
    family = FAMILY.pid

    def __init__(
        self,
        *,
        kp: float,
        ki: float,
        kd: float,
        tracking_time: float,
        feedforward: bool,
        force_max: float,
        design: Any = None,
    ) -> None:
        self.kp = check_number("controller.kp", kp, "N/m")
        self.ki = check_number("controller.ki", ki, "N/(m*s)", inclusive=True)
        self.kd = check_number("controller.kd", kd, "N*s/m", inclusive=True)
        self.tracking_time = check_number("controller.tracking_time", tracking_time, "s")
        if not isinstance(feedforward, bool):
            raise field_error("controller.feedforward", feedforward, "true or false")
        self.feedforward = feedforward
        self.force_max = float(force_max)
        self.design = design
        values = {
            "kp": self.kp,
            "ki": self.ki,
            "kd": self.kd,
            "tracking_time": self.tracking_time,
            "feedforward": 1.0 if feedforward else 0.0,
            "force_max": self.force_max,
        }
        self.params = pack(PID, values).reshape(1, -1)
        self.state0 = pack(PID_STATE, {"integral_force": 0.0, "t_prev": math.nan, "excess": 0.0})

    def describe(self) -> dict[str, Any]:
        """Settings."""
        out = {
            "name": self.name,
            "kp": self.kp,
            "ki": self.ki,
            "kd": self.kd,
            "tracking_time": self.tracking_time,
            "feedforward": self.feedforward,
            "force_max": self.force_max,
        }
        if self.design is not None:
            out["design_pd"] = self.design.to_dict()
        return out


def _make_pid(rig: RigParams, kp, ki, kd, tracking_time, feedforward, force_limit):
    check_number("controller.kp", kp, "N/m")
    check_number("controller.kd", kd, "N*s/m", inclusive=True)
    design = require_stable(
        analyze_gains(rig, [kp, kd, 0.0, 0.0], field_name="controller.kp,kd"), "controller.kp,kd"
    )
    check_number("controller.ki", ki, "N/(m*s)", inclusive=True)
    a5 = np.zeros((5, 5))
    a5[:4, :4] = design.a - design.b @ design.K.reshape(1, 4)
    a5[:4, 4] = design.b[:, 0]
    a5[4, 0] = -ki
    worst = max(np.linalg.eigvals(a5), key=lambda p: p.real)
    if ki > 0 and worst.real >= -STABILITY_MARGIN:
        raise field_error(
            "controller.ki",
            ki,
            f"an integral gain that keeps the loop stable (pole {worst.real:+.4g}"
            f"{worst.imag:+.4g}j with kp = {kp:g}, kd = {kd:g})",
        )
    return PositionPID(
        kp=kp,
        ki=ki,
        kd=kd,
        tracking_time=tracking_time,
        feedforward=feedforward,
        force_max=force_bound(rig, force_limit),
        design=design,
    )


def _register() -> None:
    from .registry import register_controller

    register_controller(
        "pid",
        _make_pid,
        {
            "kp": 20.0,
            "ki": 20.0,
            "kd": 5.0,
            "tracking_time": 0.05,
            "feedforward": False,
            "force_limit": math.inf,
        },
        "PID on the cart position only (kp 20, ki 20, kd 5): the classical baseline",
    )


_register()
