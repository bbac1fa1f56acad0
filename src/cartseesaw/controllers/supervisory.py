r"""The paper's supervisory integral (Eq. 12), literally, and an improved smooth variant.

Eq. (12): ``u = u_δ + I*·u_s`` with ``u_s = k_I ∫ x_δ dt`` and ``I* = 1`` when ``|x| ≥ M_x``.
The paper leaves open which signal is integrated and with which sign (docs/model.md §5):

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
loop. Their laws are the ``paper_supervisory`` and ``smooth_supervisory`` kernels of
:mod:`cartseesaw.controllers.kernels`, which every engine runs.
"""

from __future__ import annotations

import math
from typing import Any

from ..errors import check_number, field_error
from ..layout import pack
from ..params import RigParams
from ..signals import Signal, register_signal
from .base import AbstractKernelController
from .kernels import FAMILY, PAPER, PAPER_STATE, SMOOTH, SMOOTH_STATE
from .lqr import (
    DEFAULT_DT,
    DEFAULT_Q,
    DEFAULT_R,
    PAPER_GAINS,
    FeedbackDesign,
    analyze_gains,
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


class PaperSupervisory(AbstractKernelController):
    """Eq. (12) implemented literally: LQR plus an integral switched by I* on |r − r*| ≥ M_x.

    Each sample the integral z = ∫(r − r*) dt grows by h·(r − r*) (h the time since the last
    sample, 0 at the first), I* is 1 while |r − r*| ≥ M_x (``band``) and 0 otherwise, and the
    command is sat(−K (x̂ − x*) + I*·(−k_I z)) at ±u_max. No feedforward and no anti-windup: the
    paper has neither. State ``[z, t_prev, I*]`` (:data:`~cartseesaw.controllers.kernels
    .PAPER_STATE`), initially ``[0, NaN, 0]``. Logs ``mode`` (I*) and ``integral_force`` (−k_I z,
    what the supervisor adds when it acts).
    """

    log_names = ("mode", "integral_force")
    family = FAMILY.paper_supervisory

    def __init__(
        self, design: FeedbackDesign, *, k_i: float, band: float, force_max: float
    ) -> None:
        self.design = design
        self.k = design.gains
        self.k_i = check_number("controller.k_i", k_i, "N/(m*s)")
        self.band = check_number("controller.band", band, "m")
        self.force_max = float(force_max)
        self.name = "paper-supervisory"
        values = {"gains": self.k, "k_i": self.k_i, "band": self.band, "force_max": self.force_max}
        self.params = pack(PAPER, values).reshape(1, -1)
        self.state0 = pack(PAPER_STATE, {"integral": 0.0, "t_prev": math.nan, "mode": 0.0})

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

Integrating r − r* needs dv/dt = −k_I e (more force when the cart lags, docs/model.md §5). A
positive force bias moves the cart right and tips the seesaw clockwise (θ decreases), so
integrating θ − θ* needs the opposite sign."""


class SmoothSupervisory(AbstractKernelController):
    """LQR + τ* feedforward + a smoothly blended, anti-windup integral (bumpless).

    The supervisor's blend σ = σ_band · σ_time ∈ [0, 1] sets the rate of integration:

    - σ_band, conditional integration: 1 within ``band_in`` of the target, 0 beyond
      ``band_out``, a C¹ smoothstep w²(3 − 2w) between. Far from the target the integral is
      frozen.
    - σ_time, bumpless transfer on set-point changes: whenever r* changes (and at the first
      sample) the integral is held for ``hold_time`` seconds, while the feedback does the move,
      then blended back in over ``blend_time`` seconds by a smoothstep in time. The integral
      is never reset: with τ* fed forward it holds only the disturbance estimate, which a new
      set point does not change.

    The integral force v [N] grows at s·k_I·σ·e (e the error of the integrated channel, r or θ,
    s its sign in :data:`INTEGRATE_CHANNELS`), with anti-windup: a rate that would push further
    into the last sample's saturation is dropped, back-calculation bleeds (u_sat − u)/
    ``tracking_time`` only toward zero and never through it, and v alone stays within ±u_max
    (:func:`~cartseesaw.controllers.kernels.integrate_with_anti_windup`). The command is
    sat(−K (x̂ − x*) + τ* + v). With an unlimited actuator only the blend acts.

    State ``[v, t_prev, σ, u_sat − u, r*_prev, t_change]``
    (:data:`~cartseesaw.controllers.kernels.SMOOTH_STATE`), initially ``[0, NaN, 0, 0, NaN, 0]``.
    Logs ``mode`` (σ) and ``integral_force`` (v).
    """

    log_names = ("mode", "integral_force")
    family = FAMILY.smooth_supervisory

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
        self.k_i = check_number("controller.k_i", k_i, "N/(m*s) or N/(rad*s)", inclusive=True)
        self.band_in = check_number("controller.band_in", band_in, "m", inclusive=True)
        self.band_out = check_number("controller.band_out", band_out, "m")
        if self.band_out <= self.band_in:
            raise field_error(
                "controller.band_out", band_out, f"a bound > band_in = {self.band_in:g} m"
            )
        self.tracking_time = check_number("controller.tracking_time", tracking_time, "s")
        self.hold_time = check_number("controller.hold_time", hold_time, "s", inclusive=True)
        self.blend_time = check_number("controller.blend_time", blend_time, "s")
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
        values = {
            "gains": self.k,
            "k_i": self.k_i,
            "band_in": self.band_in,
            "band_out": self.band_out,
            "tracking_time": self.tracking_time,
            "hold_time": self.hold_time,
            "blend_time": self.blend_time,
            "channel": float(self.channel),
            "sign": self.sign,
            "feedforward": 1.0 if feedforward else 0.0,
            "force_max": self.force_max,
        }
        self.params = pack(SMOOTH, values).reshape(1, -1)
        state = dict.fromkeys(SMOOTH_STATE.names, 0.0)
        state.update(t_prev=math.nan, r_ref_prev=math.nan)
        self.state0 = pack(SMOOTH_STATE, state)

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
