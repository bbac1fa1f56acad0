r"""The paper's supervisory integral (Eq. 12), literally, and an improved smooth variant.

Eq. (12): ``u = u_δ + I*·u_s`` with ``u_s = k_I ∫ x_δ dt`` and ``I* = 1`` when ``|x| ≥ M_x``.
The paper leaves open which signal is integrated and with which sign (MODEL.md §5):

- ``paper-supervisory`` (:class:`PaperSupervisory`) integrates the cart-position error
  ``r − r*`` with the **stabilising negative sign**, ``u_s = −k_I ∫ (r − r*) dt`` (the printed
  "+" makes the loop unstable), always accumulates the integral (Eq. 12 defines u_s on its own)
  and applies it only while ``|r − r*| ≥ M_x``. With the printed gains and k_I = 1 it is a
  faithful reading, and so it keeps the flaws: it cannot bring the error below M_x, it chatters
  at the band edge, and its integral winds up.
- ``supervisory-smooth`` (:class:`SmoothSupervisory`) is the fix. A designed LQR with τ*
  feedforward does the main work. The integral is held in force units and always applied, so no
  mode change or set-point change can make the command jump (bumpless transfer). The supervisor
  is a smooth blend σ ∈ [0, 1] (the paper's "gradually switches to the supervisory mode") that
  sets the *rate* of integration: σ = 1 near the target and fades smoothly to 0 far from it, so
  the integrator is frozen during large transients (conditional integration). When the actuator
  saturates, back-calculation bleeds the integral and integration that would push further into
  the limit is stopped.

Both controllers measure the integration step ``h = t − t_prev`` from the sample times they are
given (0 at the first sample), so they run unchanged at any sample period and on a real-time
loop. State and arithmetic are plain floats, documented per class for the compiled twins.
"""

from __future__ import annotations

import math
from typing import Any

from ..errors import field_error
from ..params import RigParams
from ..signals import Signal, register_signal
from .base import AbstractController
from .lqr import (
    DEFAULT_DT,
    DEFAULT_Q,
    DEFAULT_R,
    PAPER_GAINS,
    FeedbackDesign,
    analyze_gains,
    as_floats,
    design_lqr,
    force_bound,
    require_stable,
)

register_signal(Signal("mode", "", "supervisor mode (1 = integral acting)", "", 1.0))
register_signal(Signal("integral_force", "N", "integral force", "N", 1.0))

PAPER_K_I = 1.0
"""k_I of Sec. 5 [N/(m·s)]: 'its control gain is set to k_I = 1'."""
PAPER_BAND = 0.002
"""M_x [m]: the paper gives none; 2 mm is about 1 % of the stroke (an assumed choice)."""


def _positive(name: str, value: Any, unit: str, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise field_error(name, value, f"a finite number {'>=' if allow_zero else '>'} 0 [{unit}]")
    if value < 0 or (value == 0 and not allow_zero):
        raise field_error(name, value, f"a finite number {'>=' if allow_zero else '>'} 0 [{unit}]")
    return float(value)


def integrate_with_anti_windup(
    v: float, h: float, rate: float, excess: float, tracking_time: float, u_max: float
) -> float:
    """Advance an integral force ``v`` [N] by one step ``h`` [s] with anti-windup.

    Conditional integration drops a ``rate`` [N/s] that would push further into the saturation
    ``excess`` (u_sat − u of the last sample, [N]); back-calculation bleeds ``excess /
    tracking_time`` only toward zero and never through it; the result is clamped to ±u_max.
    The compiled twins (sim/compiled.py) follow this arithmetic exactly.
    """
    if excess * rate < 0.0:
        rate = 0.0
    bleed = excess / tracking_time
    if bleed * v >= 0.0:
        bleed = 0.0
    v_new = v + h * (rate + bleed)
    if bleed != 0.0 and v_new * v < 0.0:
        v_new = 0.0
    return min(max(v_new, -u_max), u_max)


class PaperSupervisory(AbstractController):
    """Eq. (12) implemented literally: LQR plus an integral switched by I* on |r − r*| ≥ M_x.

    State ``(z, t_prev, mode)``: the integral z = ∫(r − r*) dt [m·s], the previous sample time
    [s] (NaN before the first sample) and the last I* (0.0 or 1.0). Initial state
    ``(0.0, nan, 0.0)``. Per sample, exactly in this order::

        e = x0 - ref0
        h = 0.0 if isnan(t_prev) else t - t_prev
        z = z + h * e
        mode = 1.0 if abs(e) >= band else 0.0
        u = -(k0*(x0 - ref0) + k1*(x1 - ref1) + k2*(x2 - ref2) + k3*(x3 - ref3))
        u = u + mode * (-k_i * z)
        u = min(max(u, -u_max), u_max)
        state = (z, t, mode)

    No feedforward and no anti-windup: the paper has neither. Logs ``mode`` (I*) and
    ``integral_force`` (−k_I z, what the supervisor adds when it acts).
    """

    log_names = ("mode", "integral_force")

    def __init__(
        self, design: FeedbackDesign, *, k_i: float, band: float, force_max: float
    ) -> None:
        self.design = design
        self.k = design.gains
        self.k_i = _positive("controller.k_i", k_i, "N/(m*s)")
        self.band = _positive("controller.band", band, "m")
        self.force_max = float(force_max)
        self.name = "paper-supervisory"

    def initial_state(self) -> tuple[float, float, float]:
        """(z, t_prev, mode) = (0, NaN, 0)."""
        return (0.0, math.nan, 0.0)

    def step(self, state, measurement, reference, t):
        """The law of the class docstring."""
        x0, x1, x2, x3 = as_floats(measurement, 4)
        ref0, ref1, ref2, ref3, ref4 = as_floats(reference, 5)
        z, t_prev, _ = state
        k0, k1, k2, k3 = self.k
        e = x0 - ref0
        h = 0.0 if math.isnan(t_prev) else t - t_prev
        z = z + h * e
        mode = 1.0 if abs(e) >= self.band else 0.0
        u = -(k0 * (x0 - ref0) + k1 * (x1 - ref1) + k2 * (x2 - ref2) + k3 * (x3 - ref3))
        u = u + mode * (-self.k_i * z)
        u_max = self.force_max
        return float(min(max(u, -u_max), u_max)), (float(z), float(t), mode)

    def log_values(self, state):
        """(I*, −k_I z)."""
        return (state[2], -self.k_i * state[0])

    def describe(self) -> dict[str, Any]:
        """Settings."""
        return {
            "name": self.name,
            "gains": list(self.k),
            "k_i": self.k_i,
            "band": self.band,
            "force_max": self.force_max,
            "design": self.design.to_dict(),
        }


INTEGRATE_CHANNELS = {"r": (0, -1.0), "theta": (2, 1.0)}
"""Integrated error -> (index in x, sign of dv/dt per unit error).

Integrating r − r* needs dv/dt = −k_I e (more force when the cart lags, MODEL.md §5). A positive
force bias moves the cart right and tips the seesaw clockwise (θ decreases), so integrating
θ − θ* needs the opposite sign."""


class SmoothSupervisory(AbstractController):
    """LQR + τ* feedforward + a smoothly blended, anti-windup integral (bumpless).

    The supervisor's blend σ = σ_band · σ_time ∈ [0, 1] sets the rate of integration:

    - σ_band, conditional integration: 1 within ``band_in`` of the target, 0 beyond
      ``band_out``, a C¹ smoothstep between. Far from the target the integral is frozen.
    - σ_time, bumpless transfer on set-point changes: whenever r* changes (and at the first
      sample) the integral is held for ``hold_time`` seconds, while the feedback does the move,
      then blended back in over ``blend_time`` seconds by a smoothstep in time. The integral
      is never reset: with τ* fed forward it holds only the disturbance estimate, which a new
      set point does not change.

    State ``(v, t_prev, sigma, excess, r_ref_prev, t_change)``: the integral force v [N], the
    previous sample time [s] (NaN before the first), the last σ, the last saturation excess
    ``u_sat − u`` [N], the last r* [m] (NaN before the first) and the time of the last set-point
    change [s]. Initial state ``(0.0, nan, 0.0, 0.0, nan, 0.0)``. Per sample, exactly in this
    order (``c, s`` = index and sign of the integrated error, ``(0, -1.0)`` for r, ``(2, +1.0)``
    for θ)::

        if isnan(r_ref_prev) or ref0 != r_ref_prev: t_change = t
        e_r = x0 - ref0
        a = abs(e_r)
        if a <= band_in:    s_band = 1.0
        elif a >= band_out: s_band = 0.0
        else:
            w = (band_out - a) / (band_out - band_in)
            s_band = w * w * (3.0 - 2.0 * w)
        w = (t - t_change - hold_time) / blend_time
        if w <= 0.0:   s_time = 0.0
        elif w >= 1.0: s_time = 1.0
        else:          s_time = w * w * (3.0 - 2.0 * w)
        sigma = s_band * s_time
        e = x[c] - ref[c]
        h = 0.0 if isnan(t_prev) else t - t_prev
        rate = s * k_i * sigma * e
        if excess * rate < 0.0: rate = 0.0        # conditional integration at the limit
        bleed = excess / tracking_time             # back-calculation ...
        if bleed * v >= 0.0: bleed = 0.0           # ... only of an integral pushing into the limit
        v_new = v + h * (rate + bleed)
        if bleed != 0.0 and v_new * v < 0.0: v_new = 0.0   # ... and never past zero
        v = min(max(v_new, -u_max), u_max)         # the integral alone stays within the limit
        u = -(k0*(x0 - ref0) + k1*(x1 - ref1) + k2*(x2 - ref2) + k3*(x3 - ref3))
        if feedforward: u = u + ref4
        u = u + v
        u_sat = min(max(u, -u_max), u_max)
        state = (v, t, sigma, u_sat - u, ref0, t_change)

    With an unlimited actuator ``excess`` stays 0 and only the blend acts. Logs ``mode`` (σ) and
    ``integral_force`` (v).
    """

    log_names = ("mode", "integral_force")

    def __init__(
        self,
        design: FeedbackDesign,
        *,
        k_i: float,
        band_in: float,
        band_out: float,
        tracking_time: float,
        hold_time: float,
        blend_time: float,
        integrate: str,
        feedforward: bool,
        force_max: float,
    ) -> None:
        self.design = design
        self.k = design.gains
        self.k_i = _positive("controller.k_i", k_i, "N/(m*s) or N/(rad*s)", allow_zero=True)
        self.band_in = _positive("controller.band_in", band_in, "m", allow_zero=True)
        self.band_out = _positive("controller.band_out", band_out, "m")
        if self.band_out <= self.band_in:
            raise field_error(
                "controller.band_out", band_out, f"a bound > band_in = {self.band_in:g} m"
            )
        self.tracking_time = _positive("controller.tracking_time", tracking_time, "s")
        self.hold_time = _positive("controller.hold_time", hold_time, "s", allow_zero=True)
        self.blend_time = _positive("controller.blend_time", blend_time, "s")
        if integrate not in INTEGRATE_CHANNELS:
            raise field_error(
                "controller.integrate", integrate, f"one of {', '.join(INTEGRATE_CHANNELS)}"
            )
        self.integrate = integrate
        self.channel, self.sign = INTEGRATE_CHANNELS[integrate]
        if not isinstance(feedforward, bool):
            raise field_error("controller.feedforward", feedforward, "true or false")
        self.feedforward = feedforward
        self.force_max = float(force_max)
        self.name = "supervisory-smooth"

    def initial_state(self) -> tuple[float, float, float, float, float, float]:
        """(v, t_prev, sigma, excess, r_ref_prev, t_change) = (0, NaN, 0, 0, NaN, 0)."""
        return (0.0, math.nan, 0.0, 0.0, math.nan, 0.0)

    def step(self, state, measurement, reference, t):
        """The law of the class docstring."""
        x0, x1, x2, x3 = as_floats(measurement, 4)
        ref0, ref1, ref2, ref3, ref4 = as_floats(reference, 5)
        v, t_prev, _, excess, r_ref_prev, t_change = state
        k0, k1, k2, k3 = self.k
        if math.isnan(r_ref_prev) or ref0 != r_ref_prev:
            t_change = t
        e_r = x0 - ref0
        a = abs(e_r)
        if a <= self.band_in:
            s_band = 1.0
        elif a >= self.band_out:
            s_band = 0.0
        else:
            w = (self.band_out - a) / (self.band_out - self.band_in)
            s_band = w * w * (3.0 - 2.0 * w)
        w = (t - t_change - self.hold_time) / self.blend_time
        if w <= 0.0:
            s_time = 0.0
        elif w >= 1.0:
            s_time = 1.0
        else:
            s_time = w * w * (3.0 - 2.0 * w)
        sigma = s_band * s_time
        e = x0 - ref0 if self.channel == 0 else x2 - ref2
        h = 0.0 if math.isnan(t_prev) else t - t_prev
        rate = self.sign * self.k_i * sigma * e
        u_max = self.force_max
        v = integrate_with_anti_windup(v, h, rate, excess, self.tracking_time, u_max)
        u = -(k0 * (x0 - ref0) + k1 * (x1 - ref1) + k2 * (x2 - ref2) + k3 * (x3 - ref3))
        if self.feedforward:
            u = u + ref4
        u = u + v
        u_sat = min(max(u, -u_max), u_max)
        new_state = (
            float(v),
            float(t),
            float(sigma),
            float(u_sat - u),
            ref0,
            float(t_change),
        )
        return float(u_sat), new_state

    def log_values(self, state):
        """(σ, v)."""
        return (state[2], state[0])

    def describe(self) -> dict[str, Any]:
        """Settings."""
        return {
            "name": self.name,
            "gains": list(self.k),
            "k_i": self.k_i,
            "band_in": self.band_in,
            "band_out": self.band_out,
            "tracking_time": self.tracking_time,
            "hold_time": self.hold_time,
            "blend_time": self.blend_time,
            "integrate": self.integrate,
            "feedforward": self.feedforward,
            "force_max": self.force_max,
            "design": self.design.to_dict(),
        }


def _make_paper(rig: RigParams, gains: Any, k_i: Any, band: Any, force_limit: Any):
    design = require_stable(
        analyze_gains(rig, gains, field_name="controller.gains"), "controller.gains"
    )
    return PaperSupervisory(design, k_i=k_i, band=band, force_max=force_bound(rig, force_limit))


def _make_smooth(
    rig: RigParams,
    q: Any,
    r: Any,
    at: Any,
    discrete: Any,
    dt: Any,
    k_i: Any,
    band_in: Any,
    band_out: Any,
    tracking_time: Any,
    hold_time: Any,
    blend_time: Any,
    integrate: Any,
    feedforward: Any,
    force_limit: Any,
):
    design = design_lqr(rig, q, r, r_star=at, discrete=discrete, dt=dt)
    return SmoothSupervisory(
        design,
        k_i=k_i,
        band_in=band_in,
        band_out=band_out,
        tracking_time=tracking_time,
        hold_time=hold_time,
        blend_time=blend_time,
        integrate=integrate,
        feedforward=feedforward,
        force_max=force_bound(rig, force_limit),
    )


SMOOTH_SETTINGS: dict[str, Any] = {
    "q": list(DEFAULT_Q),
    "r": DEFAULT_R,
    "at": 0.0,
    "discrete": False,
    "dt": DEFAULT_DT,
    "k_i": 10.0,
    "band_in": 0.02,
    "band_out": 0.05,
    "tracking_time": 0.05,
    "hold_time": 2.0,
    "blend_time": 2.0,
    "integrate": "r",
    "feedforward": True,
    "force_limit": math.inf,
}
"""Defaults of ``supervisory-smooth``: the ``lqr`` design; k_I = 10 N/(m·s) keeps every
closed-loop pole at ζ >= 0.28; full integration within 20 mm of the target, none beyond 50 mm;
held for 2 s after a set-point change (the ``lqr`` loop settles in about 1.7 s), then blended
back in over 2 s."""


def _register() -> None:
    from .registry import register_controller

    register_controller(
        "paper-supervisory",
        _make_paper,
        {"gains": list(PAPER_GAINS), "k_i": PAPER_K_I, "band": PAPER_BAND, "force_limit": math.inf},
        "the paper's Eq. (12) literally: printed gains + integral of r - r* (k_I = 1) "
        "switched on while |r - r*| >= M_x",
    )
    register_controller(
        "supervisory-smooth",
        _make_smooth,
        dict(SMOOTH_SETTINGS),
        "LQR + tau* + smoothly blended integral with conditional integration, "
        "back-calculation and bumpless transfer",
    )


_register()
