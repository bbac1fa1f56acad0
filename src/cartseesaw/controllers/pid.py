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

from ..errors import field_error
from ..params import RigParams
from .base import AbstractController
from .lqr import STABILITY_MARGIN, analyze_gains, as_floats, force_bound, require_stable
from .supervisory import _positive, integrate_with_anti_windup


class PositionPID(AbstractController):
    """PID on r with back-calculation anti-windup and optional τ* feedforward.

    State ``(v, t_prev, excess)``: integral force v [N], previous sample time [s] (NaN before
    the first) and the last saturation excess ``u_sat − u`` [N]. Initial ``(0.0, nan, 0.0)``.
    Per sample, exactly in this order::

        e = x0 - ref0
        h = 0.0 if isnan(t_prev) else t - t_prev
        rate = -k_i * e
        if excess * rate < 0.0: rate = 0.0
        bleed = excess / tracking_time
        if bleed * v >= 0.0: bleed = 0.0
        v_new = v + h * (rate + bleed)
        if bleed != 0.0 and v_new * v < 0.0: v_new = 0.0
        v = min(max(v_new, -u_max), u_max)
        u = -(k_p * e + k_d * (x1 - ref1))
        if feedforward: u = u + ref4
        u = u + v
        u_sat = min(max(u, -u_max), u_max)
        state = (v, t, u_sat - u)

    Logs ``integral_force`` (v).
    """

    log_names = ("integral_force",)
    name = "pid"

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
        self.kp = _positive("controller.kp", kp, "N/m")
        self.ki = _positive("controller.ki", ki, "N/(m*s)", allow_zero=True)
        self.kd = _positive("controller.kd", kd, "N*s/m", allow_zero=True)
        self.tracking_time = _positive("controller.tracking_time", tracking_time, "s")
        if not isinstance(feedforward, bool):
            raise field_error("controller.feedforward", feedforward, "true or false")
        self.feedforward = feedforward
        self.force_max = float(force_max)
        self.design = design

    def initial_state(self) -> tuple[float, float, float]:
        """(v, t_prev, excess) = (0, NaN, 0)."""
        return (0.0, math.nan, 0.0)

    def step(self, state, measurement, reference, t):
        """The law of the class docstring."""
        x0, x1, x2, x3 = as_floats(measurement, 4)
        ref0, ref1, ref2, ref3, ref4 = as_floats(reference, 5)
        v, t_prev, excess = state
        e = x0 - ref0
        h = 0.0 if math.isnan(t_prev) else t - t_prev
        rate = -self.ki * e
        u_max = self.force_max
        v = integrate_with_anti_windup(v, h, rate, excess, self.tracking_time, u_max)
        u = -(self.kp * e + self.kd * (x1 - ref1))
        if self.feedforward:
            u = u + ref4
        u = u + v
        u_sat = min(max(u, -u_max), u_max)
        return float(u_sat), (float(v), float(t), float(u_sat - u))

    def log_values(self, state):
        """(v,)."""
        return (state[0],)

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
    _positive("controller.kp", kp, "N/m")
    _positive("controller.kd", kd, "N*s/m", allow_zero=True)
    design = require_stable(
        analyze_gains(rig, [kp, kd, 0.0, 0.0], field_name="controller.kp,kd"), "controller.kp,kd"
    )
    _positive("controller.ki", ki, "N/(m*s)", allow_zero=True)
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
