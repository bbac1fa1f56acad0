r"""The controller laws, each written once as a numba kernel.

Every built-in controller family is one kernel over explicit arrays: ``params`` its parameters and
``state`` its state, both with one row per rollout, and ``i`` the row. The Python classes
(:class:`~cartseesaw.controllers.base.AbstractKernelController`) call the kernel through
:func:`kernel_step`; the compiled engine, the lane-batched fast kernel, the real-time runner and
the web lab reach the same arithmetic, so their commands agree bit for bit.

A kernel ``step_<family>(params, state, i, r, r_dot, theta, theta_dot, ref, t) -> force`` reads the
estimate (four scalars), the reference row ``ref = [r*, ṙ*, θ*, θ̇*, τ*]`` and the sample time
``t`` [s], updates ``state[i]`` in place and returns the force command [N].
:func:`controller_logs` writes a family's log values, which are functions of its state. The laws in
words are in each class's docstring (``linear``: :class:`~cartseesaw.controllers.lqr
.LinearFeedback`; ``paper_supervisory`` and ``smooth_supervisory``:
:mod:`~cartseesaw.controllers.supervisory`; ``pid``: :mod:`~cartseesaw.controllers.pid`).

Adding a family: declare its parameter and state layouts, write its ``step_`` kernel, give it a
code in :data:`FAMILY` and a branch in :func:`controller_step` and :func:`controller_logs`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..layout import declare

FAMILY = declare(
    "ControllerFamily",
    "none",
    "constant",
    "linear",
    "paper_supervisory",
    "smooth_supervisory",
    "pid",
)
"""Codes of the controller families (``FAMILY.linear`` is the code of linear state feedback)."""

CONSTANT = declare("ConstantParams", "force")
LINEAR = declare("LinearParams", ("gains", 4), "feedforward", "force_max")
"""Gains K [N/m, N·s/m, N/rad, N·s/rad], τ* feedforward (1.0 or 0.0), saturation u_max [N]."""
PAPER = declare("PaperParams", ("gains", 4), "k_i", "band", "force_max")
"""Gains K, k_I [N/(m·s)], the band M_x [m] and u_max [N]."""
PAPER_STATE = declare("PaperState", "integral", "t_prev", "mode")
"""∫(r − r*) dt [m·s], the previous sample time [s] (NaN before the first), the last I*."""
SMOOTH = declare(
    "SmoothParams",
    ("gains", 4),
    "k_i",
    "band_in",
    "band_out",
    "tracking_time",
    "hold_time",
    "blend_time",
    "channel",
    "sign",
    "feedforward",
    "force_max",
)
"""Gains K, k_I, bands [m], times [s], the integrated channel (0: r, 2: θ) and its sign,
τ* feedforward (1.0 or 0.0) and u_max [N]."""
SMOOTH_STATE = declare(
    "SmoothState", "integral_force", "t_prev", "sigma", "excess", "r_ref_prev", "t_change"
)
"""v [N], the previous sample time [s], σ, the last u_sat − u [N], the last r* [m] (NaN
before the first) and the time of the last set-point change [s]."""
PID = declare("PidParams", "kp", "ki", "kd", "tracking_time", "feedforward", "force_max")
PID_STATE = declare("PidState", "integral_force", "t_prev", "excess")


@njit(cache=True, inline="always")
def _saturate(u, u_max):
    return min(max(u, -u_max), u_max)


@njit(cache=True, inline="always")
def _feedback(params, i, r, r_dot, theta, theta_dot, ref):
    # u_δ = −K (x̂ − x*), the four terms in this order.
    g = LINEAR.gains
    return -(
        params[i, g] * (r - ref[0])
        + params[i, g + 1] * (r_dot - ref[1])
        + params[i, g + 2] * (theta - ref[2])
        + params[i, g + 3] * (theta_dot - ref[3])
    )


@njit(cache=True, inline="always")
def _smoothstep(w):
    return w * w * (3.0 - 2.0 * w)


@njit(cache=True, inline="always")
def integrate_with_anti_windup(v, h, rate, excess, tracking_time, u_max):
    """Advance an integral force ``v`` [N] by one step ``h`` [s] with anti-windup.

    Conditional integration drops a ``rate`` [N/s] that would push further into the saturation
    ``excess`` (u_sat − u of the last sample, [N]); back-calculation bleeds ``excess /
    tracking_time`` only toward zero and never through it; the result is clamped to ±u_max.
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


@njit(cache=True, inline="always")
def step_constant(params, state, i, r, r_dot, theta, theta_dot, ref, t):
    """The constant force."""
    return params[i, CONSTANT.force]


@njit(cache=True, inline="always")
def step_linear(params, state, i, r, r_dot, theta, theta_dot, ref, t):
    """U = sat(−K (x̂ − x*) [+ τ*])."""
    u = _feedback(params, i, r, r_dot, theta, theta_dot, ref)
    if params[i, LINEAR.feedforward] != 0.0:
        u = u + ref[4]
    return _saturate(u, params[i, LINEAR.force_max])


@njit(cache=True, inline="always")
def step_paper_supervisory(params, state, i, r, r_dot, theta, theta_dot, ref, t):
    """Eq. (12): u = sat(u_δ + I*·(−k_I ∫(r − r*) dt)), I* = 1 while |r − r*| ≥ M_x."""
    e = r - ref[0]
    t_prev = state[i, PAPER_STATE.t_prev]
    h = 0.0 if math.isnan(t_prev) else t - t_prev
    z = state[i, PAPER_STATE.integral] + h * e
    mode = 1.0 if abs(e) >= params[i, PAPER.band] else 0.0
    u = _feedback(params, i, r, r_dot, theta, theta_dot, ref)
    u = u + mode * (-params[i, PAPER.k_i] * z)
    state[i, PAPER_STATE.integral] = z
    state[i, PAPER_STATE.t_prev] = t
    state[i, PAPER_STATE.mode] = mode
    return _saturate(u, params[i, PAPER.force_max])


@njit(cache=True, inline="always")
def step_smooth_supervisory(params, state, i, r, r_dot, theta, theta_dot, ref, t):
    """LQR + τ* + an integral whose rate is blended by σ = σ_band·σ_time, with anti-windup."""
    st = SMOOTH_STATE
    t_change = state[i, st.t_change]
    r_ref_prev = state[i, st.r_ref_prev]
    if math.isnan(r_ref_prev) or ref[0] != r_ref_prev:
        t_change = t
    a = abs(r - ref[0])
    band_in = params[i, SMOOTH.band_in]
    band_out = params[i, SMOOTH.band_out]
    if a <= band_in:
        s_band = 1.0
    elif a >= band_out:
        s_band = 0.0
    else:
        s_band = _smoothstep((band_out - a) / (band_out - band_in))
    w = (t - t_change - params[i, SMOOTH.hold_time]) / params[i, SMOOTH.blend_time]
    if w <= 0.0:
        s_time = 0.0
    elif w >= 1.0:
        s_time = 1.0
    else:
        s_time = _smoothstep(w)
    sigma = s_band * s_time
    e = r - ref[0] if params[i, SMOOTH.channel] == 0.0 else theta - ref[2]
    t_prev = state[i, st.t_prev]
    h = 0.0 if math.isnan(t_prev) else t - t_prev
    rate = params[i, SMOOTH.sign] * params[i, SMOOTH.k_i] * sigma * e
    u_max = params[i, SMOOTH.force_max]
    v = integrate_with_anti_windup(
        state[i, st.integral_force],
        h,
        rate,
        state[i, st.excess],
        params[i, SMOOTH.tracking_time],
        u_max,
    )
    u = _feedback(params, i, r, r_dot, theta, theta_dot, ref)
    if params[i, SMOOTH.feedforward] != 0.0:
        u = u + ref[4]
    u = u + v
    u_sat = _saturate(u, u_max)
    state[i, st.integral_force] = v
    state[i, st.t_prev] = t
    state[i, st.sigma] = sigma
    state[i, st.excess] = u_sat - u
    state[i, st.r_ref_prev] = ref[0]
    state[i, st.t_change] = t_change
    return u_sat


@njit(cache=True, inline="always")
def step_pid(params, state, i, r, r_dot, theta, theta_dot, ref, t):
    """U = sat(−k_p e − k_d (ṙ − ṙ*) [+ τ*] + v), v the anti-windup integral of −k_I e."""
    e = r - ref[0]
    t_prev = state[i, PID_STATE.t_prev]
    h = 0.0 if math.isnan(t_prev) else t - t_prev
    rate = -params[i, PID.ki] * e
    u_max = params[i, PID.force_max]
    v = integrate_with_anti_windup(
        state[i, PID_STATE.integral_force],
        h,
        rate,
        state[i, PID_STATE.excess],
        params[i, PID.tracking_time],
        u_max,
    )
    u = -(params[i, PID.kp] * e + params[i, PID.kd] * (r_dot - ref[1]))
    if params[i, PID.feedforward] != 0.0:
        u = u + ref[4]
    u = u + v
    u_sat = _saturate(u, u_max)
    state[i, PID_STATE.integral_force] = v
    state[i, PID_STATE.t_prev] = t
    state[i, PID_STATE.excess] = u_sat - u
    return u_sat


@njit(cache=True, inline="always")
def controller_step(code, params, state, i, r, r_dot, theta, theta_dot, ref, t):
    """One step of family ``code`` for row ``i``; returns the force command [N]."""
    if code == FAMILY.linear:
        return step_linear(params, state, i, r, r_dot, theta, theta_dot, ref, t)
    if code == FAMILY.smooth_supervisory:
        return step_smooth_supervisory(params, state, i, r, r_dot, theta, theta_dot, ref, t)
    if code == FAMILY.paper_supervisory:
        return step_paper_supervisory(params, state, i, r, r_dot, theta, theta_dot, ref, t)
    if code == FAMILY.pid:
        return step_pid(params, state, i, r, r_dot, theta, theta_dot, ref, t)
    if code == FAMILY.constant:
        return step_constant(params, state, i, r, r_dot, theta, theta_dot, ref, t)
    return 0.0


@njit(cache=True, inline="always")
def controller_logs(code, params, state, i, out):
    """Write the log values of family ``code`` for row ``i`` (a function of its state)."""
    if code == FAMILY.paper_supervisory:
        out[0] = state[i, PAPER_STATE.mode]
        out[1] = -params[i, PAPER.k_i] * state[i, PAPER_STATE.integral]
    elif code == FAMILY.smooth_supervisory:
        out[0] = state[i, SMOOTH_STATE.sigma]
        out[1] = state[i, SMOOTH_STATE.integral_force]
    elif code == FAMILY.pid:
        out[0] = state[i, PID_STATE.integral_force]


@njit(cache=True)
def kernel_step(code, params, state, x_hat, ref, t):
    """The Python classes' step: (command [N], next state) for one state row, ``state`` kept."""
    rows = np.empty((1, state.size))
    for j in range(state.size):
        rows[0, j] = state[j]
    u = controller_step(code, params, rows, 0, x_hat[0], x_hat[1], x_hat[2], x_hat[3], ref, t)
    return u, rows[0]


@njit(cache=True)
def kernel_logs(code, params, state, n_log):
    """The Python classes' log values for one state row."""
    rows = state.reshape(1, state.size)
    out = np.zeros(max(n_log, 1))
    controller_logs(code, params, rows, 0, out)
    return out[:n_log]
