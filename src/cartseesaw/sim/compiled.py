"""The compiled engine: plant, RK4 and controller fused in one numba loop, single or batched.

The loop is the interpreted :func:`cartseesaw.sim.simulate` written once more in numba, calling
the same physics: :func:`cartseesaw.sensors.measure` samples, a controller *kernel* computes the
command, and :func:`cartseesaw.sim.model.advance_into` (which calls ``derivative``) holds it over
the sample. No equation is re-written here, so the compiled and interpreted traces agree to
round-off (the equivalence tests ask for 1e-12; in practice they are equal bit for bit).

Batches are laid out as structure-of-arrays: row ``i`` of ``pp``, ``pa``, ``ps`` (plant, actuator,
sensor vectors), ``pc`` (controller parameters), ``x0`` and ``seeds`` belong to rollout ``i``.
Rollouts run in parallel with ``prange`` and every kernel is cached on disk (``cache=True``).

Metrics are computed inside the loop, streaming, with the definitions of
:mod:`cartseesaw.analysis.metrics` (see :data:`METRIC_NAMES`), so a batch of 100,000 rollouts needs
no traces. Traces are kept only on request, every ``trace_every``-th sample.

Adding a controller family
--------------------------
1. Write ``_step_<family>(pc, cs, xh, ref, t, lg) -> command``: ``pc`` the parameter vector,
   ``cs`` the controller state (updated in place), ``xh`` the estimate (4,), ``ref`` the reference
   row (5,), ``lg`` the log values to write (one per ``log_names`` of the Python controller).
2. Give it a code and a branch in :func:`controller_step`.
3. :func:`register_twin` the Python class with a ``pack(controller) -> (pc, cs0)`` function.

The equivalence test then runs the family through both engines.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit, prange

from ..analysis import metrics as _metrics
from ..controllers.base import AbstractController
from ..controllers.basic import ConstantForce, StateFeedback, ZeroForce
from ..controllers.force_adapter import (
    AD_AREA,
    AD_P_MID,
    N_ADAPTER_PARAMS,
    ForceAdapter,
    adapter_step,
)
from ..controllers.lqr import LinearFeedback
from ..controllers.pid import PositionPID
from ..controllers.supervisory import PaperSupervisory, SmoothSupervisory
from ..disturbances import Disturbance
from ..errors import ParameterError, field_error
from ..params import RigParams
from ..plant import (
    P_C_PIVOT,
    P_C_STOP,
    P_G,
    P_J,
    P_K,
    P_K_STOP,
    P_L,
    P_M,
    P_RMAX,
    P_STOPS,
    P_W,
    accelerations,
    eq3_accelerations,
)
from ..pneumatics import delay_samples
from ..sensors import (
    N_MEAS,
    N_NOISE,
    S_LEVELS,
    S_R_NOISE,
    S_R_OFFSET,
    S_TH_DRIFT,
    S_TH_NOISE,
    S_TH_OFFSET,
    measure,
    measure_pressures,
)
from ..trajectories import SetPoint, SetPointSequence
from .model import (
    A_FORCE_LIMIT,
    A_FRICTION_ON,
    A_KIND,
    ACTUATOR_IDEAL,
    ACTUATOR_PNEUMATIC,
    I_PA,
    P_LINEAR,
    RigModel,
    advance_into,
    build_model,
    cart_force,
    friction_forces,
    piecewise,
)
from .result import SimResult
from .sampled_data import MAX_ABS_ANGLE, Timing, check_initial_state, sample_count

# --------------------------------------------------------------------------------------------
# Controller kernels
# --------------------------------------------------------------------------------------------

CTL_NONE = 0
CTL_CONSTANT = 1
CTL_STATE_FEEDBACK = 2
CTL_LINEAR = 3
CTL_PAPER_SUPERVISORY = 4
CTL_SMOOTH_SUPERVISORY = 5
CTL_PID = 6


@njit(cache=True, inline="always")
def _step_none(pc, cs, xh, ref, t, lg):
    return 0.0


@njit(cache=True, inline="always")
def _step_constant(pc, cs, xh, ref, t, lg):
    return pc[0]


@njit(cache=True, inline="always")
def _step_state_feedback(pc, cs, xh, ref, t, lg):
    # The arithmetic of StateFeedback.step, term by term, so the result is the same double.
    u = -(
        pc[0] * (xh[0] - ref[0])
        + pc[1] * (xh[1] - ref[1])
        + pc[2] * (xh[2] - ref[2])
        + pc[3] * (xh[3] - ref[3])
    )
    if pc[4] != 0.0:
        u += ref[4]
    return u


@njit(cache=True, inline="always")
def _feedback(pc, xh, ref):
    return -(
        pc[0] * (xh[0] - ref[0])
        + pc[1] * (xh[1] - ref[1])
        + pc[2] * (xh[2] - ref[2])
        + pc[3] * (xh[3] - ref[3])
    )


@njit(cache=True, inline="always")
def _step_linear(pc, cs, xh, ref, t, lg):
    # LinearFeedback (paper-lqr, lqr, lqr-ff, place): pc = [k0..k3, feedforward, u_max].
    u = _feedback(pc, xh, ref)
    if pc[4] != 0.0:
        u = u + ref[4]
    return min(max(u, -pc[5]), pc[5])


@njit(cache=True, inline="always")
def _step_paper_supervisory(pc, cs, xh, ref, t, lg):
    # PaperSupervisory: pc = [k0..k3, k_i, band, u_max]; cs = [z, t_prev, mode].
    e = xh[0] - ref[0]
    h = 0.0 if math.isnan(cs[1]) else t - cs[1]
    z = cs[0] + h * e
    mode = 1.0 if abs(e) >= pc[5] else 0.0
    u = _feedback(pc, xh, ref)
    u = u + mode * (-pc[4] * z)
    cs[0] = z
    cs[1] = t
    cs[2] = mode
    lg[0] = mode
    lg[1] = -pc[4] * z
    return min(max(u, -pc[6]), pc[6])


@njit(cache=True, inline="always")
def _anti_windup(v, h, rate, bleed, u_max):
    # Back-calculation only of an integral pushing into the limit, never past zero, and the
    # integral alone within the limit (SmoothSupervisory and PositionPID, same order).
    if bleed * v >= 0.0:
        bleed = 0.0
    v_new = v + h * (rate + bleed)
    if bleed != 0.0 and v_new * v < 0.0:
        v_new = 0.0
    return min(max(v_new, -u_max), u_max)


@njit(cache=True, inline="always")
def _smoothstep(w):
    return w * w * (3.0 - 2.0 * w)


@njit(cache=True, inline="always")
def _step_smooth_supervisory(pc, cs, xh, ref, t, lg):
    # SmoothSupervisory: pc = [k0..k3, k_i, band_in, band_out, tracking_time, hold_time,
    # blend_time, channel, sign, feedforward, u_max];
    # cs = [v, t_prev, sigma, excess, r_ref_prev, t_change].
    t_change = cs[5]
    if math.isnan(cs[4]) or ref[0] != cs[4]:
        t_change = t
    a = abs(xh[0] - ref[0])
    if a <= pc[5]:
        s_band = 1.0
    elif a >= pc[6]:
        s_band = 0.0
    else:
        s_band = _smoothstep((pc[6] - a) / (pc[6] - pc[5]))
    w = (t - t_change - pc[8]) / pc[9]
    if w <= 0.0:
        s_time = 0.0
    elif w >= 1.0:
        s_time = 1.0
    else:
        s_time = _smoothstep(w)
    sigma = s_band * s_time
    c = int(pc[10])
    e = xh[c] - ref[c]
    h = 0.0 if math.isnan(cs[1]) else t - cs[1]
    rate = pc[11] * pc[4] * sigma * e
    excess = cs[3]
    if excess * rate < 0.0:
        rate = 0.0
    v = _anti_windup(cs[0], h, rate, excess / pc[7], pc[13])
    u = _feedback(pc, xh, ref)
    if pc[12] != 0.0:
        u = u + ref[4]
    u = u + v
    u_sat = min(max(u, -pc[13]), pc[13])
    cs[0] = v
    cs[1] = t
    cs[2] = sigma
    cs[3] = u_sat - u
    cs[4] = ref[0]
    cs[5] = t_change
    lg[0] = sigma
    lg[1] = v
    return u_sat


@njit(cache=True, inline="always")
def _step_pid(pc, cs, xh, ref, t, lg):
    # PositionPID: pc = [kp, ki, kd, tracking_time, feedforward, u_max]; cs = [v, t_prev, excess].
    e = xh[0] - ref[0]
    h = 0.0 if math.isnan(cs[1]) else t - cs[1]
    rate = -pc[1] * e
    excess = cs[2]
    if excess * rate < 0.0:
        rate = 0.0
    v = _anti_windup(cs[0], h, rate, excess / pc[3], pc[5])
    u = -(pc[0] * e + pc[2] * (xh[1] - ref[1]))
    if pc[4] != 0.0:
        u = u + ref[4]
    u = u + v
    u_sat = min(max(u, -pc[5]), pc[5])
    cs[0] = v
    cs[1] = t
    cs[2] = u_sat - u
    lg[0] = v
    return u_sat


@njit(cache=True, inline="always")
def controller_step(code, pc, cs, xh, ref, t, lg):
    """Dispatch one controller step by family ``code``; returns the force command [N]."""
    if code == CTL_LINEAR:
        return _step_linear(pc, cs, xh, ref, t, lg)
    if code == CTL_PAPER_SUPERVISORY:
        return _step_paper_supervisory(pc, cs, xh, ref, t, lg)
    if code == CTL_SMOOTH_SUPERVISORY:
        return _step_smooth_supervisory(pc, cs, xh, ref, t, lg)
    if code == CTL_PID:
        return _step_pid(pc, cs, xh, ref, t, lg)
    if code == CTL_STATE_FEEDBACK:
        return _step_state_feedback(pc, cs, xh, ref, t, lg)
    if code == CTL_CONSTANT:
        return _step_constant(pc, cs, xh, ref, t, lg)
    return _step_none(pc, cs, xh, ref, t, lg)


@dataclass(frozen=True)
class CompiledTwin:
    """How a Python controller class maps onto a controller kernel."""

    code: int
    pack: Callable[[Any], tuple[np.ndarray, np.ndarray]]
    """``pack(controller) -> (pc, cs0)``: the parameter vector and the initial kernel state."""


_TWINS: dict[type, CompiledTwin] = {}


def register_twin(
    cls: type, code: int, pack: Callable[[Any], tuple[np.ndarray, np.ndarray]]
) -> None:
    """Declare that instances of ``cls`` run on the kernel ``code``."""
    _TWINS[cls] = CompiledTwin(code, pack)


def compiled_families() -> list[str]:
    """Names of the controller classes the compiled engine can run."""
    return sorted(cls.__name__ for cls in _TWINS)


def compiled_controller_names(rig: RigParams | None = None) -> list[str]:
    """Registered controllers whose default build has a compiled twin (on ``rig``)."""
    from ..controllers.registry import controller_names, make_controller
    from ..params import PAPER

    names = []
    for name in controller_names():
        try:
            controller = make_controller(name, rig or PAPER)
        except ValueError:
            continue
        if type(controller) in _TWINS:
            names.append(name)
    return names


def twin_of(controller: AbstractController) -> CompiledTwin:
    """The compiled twin of ``controller``; a clear error if its family has none."""
    twin = _TWINS.get(type(controller))
    if twin is None:
        name = getattr(controller, "name", type(controller).__name__)
        raise field_error(
            "controller",
            name,
            f"a controller with a compiled kernel ({', '.join(compiled_controller_names())})",
            hint="use engine='interpreted' for any other controller object",
        )
    return twin


def _no_state() -> np.ndarray:
    return np.zeros(1)


register_twin(ZeroForce, CTL_NONE, lambda c: (np.zeros(1), _no_state()))
register_twin(ConstantForce, CTL_CONSTANT, lambda c: (np.array([c.force]), _no_state()))
register_twin(
    StateFeedback,
    CTL_STATE_FEEDBACK,
    lambda c: (np.array([*c.gains, 1.0 if c.feedforward else 0.0]), _no_state()),
)
register_twin(
    LinearFeedback,
    CTL_LINEAR,
    lambda c: (np.array([*c.k, 1.0 if c.feedforward else 0.0, c.force_max]), _no_state()),
)
register_twin(
    PaperSupervisory,
    CTL_PAPER_SUPERVISORY,
    lambda c: (
        np.array([*c.k, c.k_i, c.band, c.force_max]),
        np.array(c.initial_state(), dtype=float),
    ),
)
register_twin(
    SmoothSupervisory,
    CTL_SMOOTH_SUPERVISORY,
    lambda c: (
        np.array(
            [
                *c.k,
                c.k_i,
                c.band_in,
                c.band_out,
                c.tracking_time,
                c.hold_time,
                c.blend_time,
                float(c.channel),
                c.sign,
                1.0 if c.feedforward else 0.0,
                c.force_max,
            ]
        ),
        np.array(c.initial_state(), dtype=float),
    ),
)
register_twin(
    PositionPID,
    CTL_PID,
    lambda c: (
        np.array([c.kp, c.ki, c.kd, c.tracking_time, 1.0 if c.feedforward else 0.0, c.force_max]),
        np.array(c.initial_state(), dtype=float),
    ),
)

# --------------------------------------------------------------------------------------------
# Metrics, streaming
# --------------------------------------------------------------------------------------------

METRIC_NAMES = (
    "status",
    "t_stop",
    "iae_r",
    "ise_r",
    "max_abs_error_r",
    "overshoot_r",
    "settling_time_r",
    "steady_state_error_r",
    "iae_theta",
    "ise_theta",
    "max_abs_error_theta",
    "overshoot_theta",
    "settling_time_theta",
    "steady_state_error_theta",
    "peak_force",
    "force_effort",
    "max_abs_r",
    "max_abs_theta",
    "within_stroke",
    "stable",
    "switch_count",
    "time_in_integral_mode",
)
"""Columns of the metrics table. ``status``: 0 ok, 1 diverged, 2 fell over, 3 non-finite command;
``t_stop`` the time it stopped (NaN when ok). ``stable`` (1/0): the run completed and, over the
steady-state window, r varied by no more than its settling band or a tenth of its step, whichever
is larger. The rest are :func:`cartseesaw.analysis.metrics.compute_metrics`; the steady-state
errors are NaN for a run that stopped early."""
M = {name: i for i, name in enumerate(METRIC_NAMES)}
N_METRICS = len(METRIC_NAMES)
STATUS_OK, STATUS_DIVERGED, STATUS_FELL, STATUS_NONFINITE = 0, 1, 2, 3
STATUS_TEXT = ("ok", "diverged", "seesaw fell over (|theta| >= 90 deg)", "non-finite command")
STABLE_STEP_FRACTION = 0.1
"""A stable run's r varies over the steady window by at most this fraction of its step."""

_SETTLE = _metrics.SETTLING_BAND
_WINDOW = _metrics.STEADY_WINDOW
_MIN_BAND = (_metrics.MIN_BAND["r"], _metrics.MIN_BAND["theta"])
_MIN_STEP = (_metrics.MIN_STEP["r"], _metrics.MIN_STEP["theta"])
_SIG_STATE = (0, 2)  # r and theta in the state and in the reference row

# Accumulator layout, per signal.
_A_SUM_ABS, _A_SUM_SQ, _A_PREV_ABS, _A_PREV_SQ, _A_MAX_ERR = 0, 1, 2, 3, 4
_A_I0, _A_START, _A_FINAL, _A_BEYOND, _A_LAST_OUT, _A_LAST_K = 5, 6, 7, 8, 9, 10
_A_TAIL, _A_SS_SUM, _A_SS_N, _A_TAIL_MIN, _A_TAIL_MAX, _A_REF_PREV = 11, 12, 13, 14, 15, 16
_N_ACC = 17


@njit(cache=True, inline="always")
def _ref_index(ref_times, t):
    i = np.searchsorted(ref_times, t, side="right") - 1
    return i if i > 0 else 0


@njit(cache=True)
def _tail_starts(ref_times, ref_rows, n, dt, period, acc):
    """Index of the last reference change and the start of the steady window, per signal.

    This mirrors ``step_metrics`` for a run that completes: the steady window is the last
    min(2 s, segment) rounded down to whole seesaw periods.
    """
    for s in range(2):
        col = _SIG_STATE[s]
        i0 = 0
        prev = ref_rows[_ref_index(ref_times, 0.0), col]
        for k in range(1, n + 1):
            v = ref_rows[_ref_index(ref_times, k * dt), col]
            if v != prev:
                i0 = k
            prev = v
        t_end = n * dt
        window = min(_WINDOW, t_end - i0 * dt)
        n_periods = math.floor(window / period)
        span = n_periods * period if n_periods >= 1 else window
        threshold = t_end - span
        start = i0
        while start <= n and start * dt < threshold:
            start += 1
        acc[s, _A_TAIL] = start


@njit(cache=True, inline="always")
def _observe_at(acc, row, s, k, y, ref_value, dt):
    """Fold sample k of signal s (value y, reference ref_value) into accumulator row ``row``."""
    err = y - ref_value
    a = abs(err)
    if k > 0:
        acc[row, _A_SUM_ABS] += acc[row, _A_PREV_ABS]
        acc[row, _A_SUM_SQ] += acc[row, _A_PREV_SQ]
    acc[row, _A_PREV_ABS] = a
    acc[row, _A_PREV_SQ] = err * err
    if a > acc[row, _A_MAX_ERR]:
        acc[row, _A_MAX_ERR] = a
    if k == 0 or ref_value != acc[row, _A_REF_PREV]:
        # A new step (the last one counts): restart its overshoot and settling.
        acc[row, _A_I0] = k
        acc[row, _A_START] = y
        acc[row, _A_FINAL] = ref_value
        acc[row, _A_BEYOND] = -math.inf
        acc[row, _A_LAST_OUT] = -1.0
    acc[row, _A_REF_PREV] = ref_value
    step = acc[row, _A_FINAL] - acc[row, _A_START]
    beyond = (y - acc[row, _A_FINAL]) * math.copysign(1.0, step)
    if beyond > acc[row, _A_BEYOND]:
        acc[row, _A_BEYOND] = beyond
    band = max(_SETTLE * abs(step), _MIN_BAND[s])
    if a > band:
        acc[row, _A_LAST_OUT] = k
    acc[row, _A_LAST_K] = k
    if k >= acc[row, _A_TAIL]:
        acc[row, _A_SS_SUM] += err
        acc[row, _A_SS_N] += 1.0
        if y < acc[row, _A_TAIL_MIN]:
            acc[row, _A_TAIL_MIN] = y
        if y > acc[row, _A_TAIL_MAX]:
            acc[row, _A_TAIL_MAX] = y


@njit(cache=True, inline="always")
def _observe(acc, s, k, y, ref_value, dt):
    """Fold sample k of signal s (value y, reference ref_value) into its accumulators."""
    _observe_at(acc, s, s, k, y, ref_value, dt)


@njit(cache=True)
def _finish(acc, dt, n, status, t_stop, peak, effort, max_r, max_th, half, sw, t_mode, out):
    out[0] = status
    out[1] = t_stop
    base = 2
    for s in range(2):
        n_valid = int(acc[s, _A_LAST_K]) + 1
        out[base + 0] = acc[s, _A_SUM_ABS] * dt
        out[base + 1] = acc[s, _A_SUM_SQ] * dt
        out[base + 2] = acc[s, _A_MAX_ERR] if n_valid > 0 else math.nan
        step = acc[s, _A_FINAL] - acc[s, _A_START]
        if n_valid < 2:
            out[base + 3] = math.nan
            out[base + 4] = math.inf
            out[base + 5] = math.nan
        else:
            if abs(step) >= _MIN_STEP[s]:
                out[base + 3] = max(0.0, acc[s, _A_BEYOND]) / abs(step) * 100.0
            else:
                out[base + 3] = math.nan
            last_out = acc[s, _A_LAST_OUT]
            if last_out < 0:
                out[base + 4] = 0.0
            elif last_out == acc[s, _A_LAST_K]:
                out[base + 4] = math.inf
            else:
                out[base + 4] = (int(last_out) + 1) * dt - int(acc[s, _A_I0]) * dt
            if status == STATUS_OK and acc[s, _A_SS_N] > 0:
                out[base + 5] = acc[s, _A_SS_SUM] / acc[s, _A_SS_N]
            else:
                out[base + 5] = math.nan
        base += 6
    out[M_PEAK] = peak
    out[M_EFFORT] = effort * dt
    out[M_MAX_R] = max_r
    out[M_MAX_TH] = max_th
    out[M_WITHIN] = 1.0 if max_r <= half else 0.0
    step_r = abs(acc[0, _A_FINAL] - acc[0, _A_START])
    band = max(max(_SETTLE * step_r, _MIN_BAND[0]), STABLE_STEP_FRACTION * step_r)
    ok = status == STATUS_OK and acc[0, _A_TAIL_MAX] - acc[0, _A_TAIL_MIN] <= band
    out[M_STABLE] = 1.0 if ok else 0.0
    out[M_SWITCH] = sw
    out[M_TMODE] = t_mode


M_PEAK = M["peak_force"]
M_EFFORT = M["force_effort"]
M_MAX_R = M["max_abs_r"]
M_MAX_TH = M["max_abs_theta"]
M_WITHIN = M["within_stroke"]
M_STABLE = M["stable"]
M_SWITCH = M["switch_count"]
M_TMODE = M["time_in_integral_mode"]

# --------------------------------------------------------------------------------------------
# The fused loop
# --------------------------------------------------------------------------------------------

W_TUBE = 0
W_USE_P = 1
W_V_REG = 2
W_V_NEUTRAL = 3
W_ADAPTER = 4
"""Layout of ``pw``: tube delay [samples], pressure sensors on, regulator and neutral valve
voltages [V], then the adapter's parameter vector (:class:`ForceAdapter`)."""
N_PW = W_ADAPTER + N_ADAPTER_PARAMS


def pneumatic_vector_for(model: RigModel, dt: float) -> np.ndarray:
    """The ``pw`` vector of a rig (zeros, unused, for the ideal actuator)."""
    pw = np.zeros(N_PW)
    if model.is_pneumatic:
        adapter = ForceAdapter(model.rig)
        pw[W_TUBE] = delay_samples(model.rig.pneumatic, dt)
        pw[W_USE_P] = 1.0 if model.rig.sensors.pressure_sensors else 0.0
        pw[W_V_REG] = adapter.regulator_volts
        pw[W_V_NEUTRAL] = 0.5 * model.rig.pneumatic.valve_voltage_max
        pw[W_ADAPTER:] = adapter.q
    return pw


def extra_log_names(model: RigModel) -> tuple[str, ...]:
    """Logs the simulator adds to the controller's: the adapter's, then the friction."""
    names: tuple[str, ...] = ForceAdapter.log_names if model.is_pneumatic else ()
    if model.rig.friction.enabled:
        names = (*names, "friction")
    return names


@njit(cache=True, inline="always")
def _disturbance(t, dist_times, dist_values, has_dist):
    if not has_dist:
        return 0.0, 0.0
    return piecewise(t, dist_times, dist_values, 0), piecewise(t, dist_times, dist_values, 1)


@njit(cache=True, inline="always")
def _advance_rigid(x, force, t0, dt, n_sub, pp, dist_times, dist_values, has_dist):
    """``advance_into`` for the rigid plant with the ideal actuator, in scalars.

    The same RK4 stages, in the same order, around the same physics (``accelerations``, which is
    what ``derivative`` calls for this rig), so the result is the same double; only the work
    arrays are gone. numba cannot prune the reference counting of the arrays ``derivative``
    takes, and that costs more than the arithmetic of the whole step.
    """
    h = dt / n_sub
    r, rd, th, thd = x[0], x[1], x[2], x[3]
    for s in range(n_sub):
        t = t0 + s * h
        tau1, push1 = _disturbance(t, dist_times, dist_values, has_dist)
        a1, b1 = accelerations(r, rd, th, thd, force + push1, tau1, pp)
        r2 = r + 0.5 * h * rd
        rd2 = rd + 0.5 * h * a1
        th2 = th + 0.5 * h * thd
        thd2 = thd + 0.5 * h * b1
        tau2, push2 = _disturbance(t + 0.5 * h, dist_times, dist_values, has_dist)
        a2, b2 = accelerations(r2, rd2, th2, thd2, force + push2, tau2, pp)
        r3 = r + 0.5 * h * rd2
        rd3 = rd + 0.5 * h * a2
        th3 = th + 0.5 * h * thd2
        thd3 = thd + 0.5 * h * b2
        a3, b3 = accelerations(r3, rd3, th3, thd3, force + push2, tau2, pp)
        r4 = r + h * rd3
        rd4 = rd + h * a3
        th4 = th + h * thd3
        thd4 = thd + h * b3
        tau4, push4 = _disturbance(t + h, dist_times, dist_values, has_dist)
        a4, b4 = accelerations(r4, rd4, th4, thd4, force + push4, tau4, pp)
        r += h / 6.0 * (rd + 2.0 * rd2 + 2.0 * rd3 + rd4)
        rd += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        th += h / 6.0 * (thd + 2.0 * thd2 + 2.0 * thd3 + thd4)
        thd += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    x[0] = r
    x[1] = rd
    x[2] = th
    x[3] = thd


@njit(cache=True)
def rollout(
    code,
    x0,
    pp,
    pa,
    ps,
    pc,
    cs0,
    ref_times,
    ref_rows,
    dist_times,
    dist_values,
    noise,
    use_noise,
    pw,
    p_noise,
    dt,
    n_sub,
    delay,
    n,
    period,
    nu,
    n_log,
    mode_col,
    every,
    trace,
    out,
):
    """Run one rollout; write its metrics into ``out`` and, if ``every`` > 0, its trace.

    ``trace`` rows are samples 0, every, 2·every, …; its columns are the state (nx), force,
    force command, measurement (2), estimate (4), actuator input (nu), the controller logs, then
    on the pneumatic rig the adapter's logs (3) and with friction the seal friction (1).
    ``pw`` is :func:`pneumatic_vector_for` (the force-to-valve adapter and the tube delay) and
    ``p_noise`` the pressure-sensor noise table (one row per sample when pressure sensors are on).
    """
    nx = x0.size
    x = x0.copy()
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    xs = np.empty(nx)
    y = np.zeros(N_MEAS)
    nz = np.zeros(N_NOISE)
    ref = np.empty(5)
    for j in range(5):
        ref[j] = ref_rows[0, j]
    xh = np.zeros(4)
    cs = cs0.copy()
    lg = np.zeros(max(n_log, 1))
    u = np.zeros(nu)
    pending = np.zeros(nu)
    u_now = np.zeros(nu)
    limit = pa[A_FORCE_LIMIT]
    acc = np.zeros((2, _N_ACC))
    for s in range(2):
        acc[s, _A_TAIL_MIN] = math.inf
        acc[s, _A_TAIL_MAX] = -math.inf
        acc[s, _A_LAST_K] = -1.0
    _tail_starts(ref_times, ref_rows, n, dt, period, acc)
    pneumatic = pa[A_KIND] == ACTUATOR_PNEUMATIC
    friction = pa[A_FRICTION_ON] != 0.0
    c_extra = nx + 2 + N_MEAS + 4 + nu + n_log
    q = pw[W_ADAPTER:]
    tube = int(pw[W_TUBE])
    use_p = pw[W_USE_P] != 0.0
    delay_line = np.empty((max(tube, 1), nu))
    slot = 0
    a_out = np.zeros(8)
    p_meas = np.zeros(2)
    a_pa = q[AD_P_MID]
    a_pb = q[AD_P_MID]
    a_sa = 0.0
    a_sb = 0.0
    a_log0 = 0.0
    a_log1 = 0.0
    a_log2 = 0.0
    if pneumatic:
        for j in range(max(tube, 1)):
            delay_line[j, 0] = pw[W_V_NEUTRAL]
            delay_line[j, 1] = pw[W_V_NEUTRAL]
            delay_line[j, 2] = pw[W_V_REG]
        pending[0] = pw[W_V_NEUTRAL]
        pending[1] = pw[W_V_NEUTRAL]
        pending[2] = pw[W_V_REG]
    fast = nx == 4 and pp[P_LINEAR] == 0.0 and pa[A_KIND] == ACTUATOR_IDEAL
    has_dist = dist_times.size > 1 or dist_values[0, 0] != 0.0 or dist_values[0, 1] != 0.0
    ri = 0
    n_ref = ref_times.size
    status = STATUS_OK
    t_stop = math.nan
    peak = 0.0
    effort = 0.0
    max_r = 0.0
    max_th = 0.0
    switches = 0.0
    active_count = 0.0
    prev_active = False
    c_f = nx
    c_meas = nx + 2
    c_est = c_meas + N_MEAS
    c_u = c_est + 4
    c_log = c_u + nu
    for k in range(n + 1):
        t = k * dt
        moved = False
        while ri + 1 < n_ref and ref_times[ri + 1] <= t:
            ri += 1  # the row np.searchsorted(ref_times, t, "right") - 1 finds
            moved = True
        if moved:
            for j in range(5):
                ref[j] = ref_rows[ri, j]
        # Copies, not views: a view per sample costs reference counting in the hot loop.
        if use_noise:
            nz[0] = noise[k, 0]
            nz[1] = noise[k, 1]
        measure(x, nz, ps, y, t)
        xh[0] = y[0]
        xh[1] = x[1]
        xh[2] = y[1]
        xh[3] = x[3]
        cmd = controller_step(code, pc, cs, xh, ref, t, lg)
        if not math.isfinite(cmd):
            status = STATUS_NONFINITE
            t_stop = t
            break
        u_force = min(max(cmd, -limit), limit)
        if not pneumatic:
            u_now[0] = u_force
        else:
            # ForceAdapter.step and the tube delay line of simulate(), in the same order.
            pm_a = 0.0
            pm_b = 0.0
            if use_p:
                measure_pressures(x[I_PA], x[I_PA + 1], p_noise[k], ps, p_meas)
                pm_a = p_meas[0]
                pm_b = p_meas[1]
            adapter_step(
                u_force, xh[0], xh[1], a_pa, a_pb, a_sa, a_sb, pm_a, pm_b, use_p, dt, q, a_out
            )
            a_log0 = a_out[4]
            a_log1 = a_out[5]
            a_log2 = q[AD_AREA] * (a_out[4] - a_out[5])
            a_pa = a_out[2]
            a_pb = a_out[3]
            a_sa = a_out[6]
            a_sb = a_out[7]
            if tube:
                for j in range(nu):
                    u_now[j] = delay_line[slot, j]
                delay_line[slot, 0] = a_out[0]
                delay_line[slot, 1] = a_out[1]
                delay_line[slot, 2] = pw[W_V_REG]
                slot = (slot + 1) % tube
            else:
                u_now[0] = a_out[0]
                u_now[1] = a_out[1]
                u_now[2] = pw[W_V_REG]
        if delay:
            for j in range(nu):
                u[j] = pending[j]
        else:
            for j in range(nu):
                u[j] = u_now[j]
        for j in range(nu):
            pending[j] = u_now[j]
        force = cart_force(x, u, pa)
        # metrics of sample k
        _observe(acc, 0, k, x[0], ref[0], dt)
        _observe(acc, 1, k, x[2], ref[2], dt)
        if abs(force) > peak:
            peak = abs(force)
        effort += force * force
        if abs(x[0]) > max_r:
            max_r = abs(x[0])
        if abs(x[2]) > max_th:
            max_th = abs(x[2])
        if mode_col >= 0:
            active = lg[mode_col] > 0.5
            if k > 0 and active != prev_active:
                switches += 1.0
            if active and k < n:
                active_count += 1.0
            prev_active = active
        if every > 0 and k % every == 0:
            jr = k // every  # index, not a view: no reference counting per sample
            for j in range(nx):
                trace[jr, j] = x[j]
            trace[jr, c_f] = force
            trace[jr, c_f + 1] = cmd
            trace[jr, c_meas] = y[0]
            trace[jr, c_meas + 1] = y[1]
            for j in range(4):
                trace[jr, c_est + j] = xh[j]
            for j in range(nu):
                trace[jr, c_u + j] = u[j]
            for j in range(n_log):
                trace[jr, c_log + j] = lg[j]
            c = c_extra
            if pneumatic:
                trace[jr, c] = a_log0
                trace[jr, c + 1] = a_log1
                trace[jr, c + 2] = a_log2
                c += 3
            if friction:
                trace[jr, c] = friction_forces(x, pa)[0]
        if k == n:
            break
        if fast:
            _advance_rigid(x, force, t, dt, n_sub, pp, dist_times, dist_values, has_dist)
        else:
            advance_into(x, u, t, dt, n_sub, pp, pa, dist_times, dist_values, k1, k2, k3, k4, xs, x)
        finite = True
        for j in range(nx):
            if not math.isfinite(x[j]):
                finite = False
        if not finite:
            status = STATUS_DIVERGED
            t_stop = t + dt
            break
        if abs(x[2]) >= MAX_ABS_ANGLE:
            status = STATUS_FELL
            t_stop = t + dt
            ref1 = ref_rows[_ref_index(ref_times, (k + 1) * dt)]  # once, at the stop
            _observe(acc, 0, k + 1, x[0], ref1[0], dt)
            _observe(acc, 1, k + 1, x[2], ref1[2], dt)
            if abs(x[0]) > max_r:
                max_r = abs(x[0])
            if abs(x[2]) > max_th:
                max_th = abs(x[2])
            if every > 0 and (k + 1) % every == 0:
                for j in range(nx):
                    trace[(k + 1) // every, j] = x[j]
            break
    if status != STATUS_OK and mode_col >= 0 and prev_active:
        switches += 1.0  # the rows after a stop read as inactive, as in compute_metrics
    _finish(
        acc,
        dt,
        n,
        status,
        t_stop,
        peak,
        effort,
        max_r,
        max_th,
        pp[P_RMAX],
        switches,
        active_count * dt,
        out,
    )


@njit(cache=True, parallel=True)
def _batch_parallel(
    code, x0, pp, pa, ps, pc, cs0, ref_times, ref_rows, ref_idx, dist_times, dist_values,
    noise, use_noise, pw, p_noise, dt, n_sub, delay, n, period, nu, n_log, mode_col, every,
    traces, out,
):  # fmt: skip
    for i in prange(x0.shape[0]):
        rollout(
            code, x0[i], pp[i], pa[i], ps[i], pc[i], cs0[i], ref_times, ref_rows[ref_idx[i]],
            dist_times, dist_values, noise[i], use_noise, pw[i], p_noise[i], dt, n_sub,
            delay, n, period[i], nu, n_log, mode_col, every, traces[i], out[i],
        )  # fmt: skip


@njit(cache=True)
def _batch_serial(
    code, x0, pp, pa, ps, pc, cs0, ref_times, ref_rows, ref_idx, dist_times, dist_values,
    noise, use_noise, pw, p_noise, dt, n_sub, delay, n, period, nu, n_log, mode_col, every,
    traces, out,
):  # fmt: skip
    for i in range(x0.shape[0]):
        rollout(
            code, x0[i], pp[i], pa[i], ps[i], pc[i], cs0[i], ref_times, ref_rows[ref_idx[i]],
            dist_times, dist_values, noise[i], use_noise, pw[i], p_noise[i], dt, n_sub,
            delay, n, period[i], nu, n_log, mode_col, every, traces[i], out[i],
        )  # fmt: skip


# --------------------------------------------------------------------------------------------
# The fast batch kernel: lanes of rollouts, structure-of-arrays, polynomial sin/cos
# --------------------------------------------------------------------------------------------

LANES = 32
"""Rollouts advanced together by one prange task of the fast kernel (its inner loops run over
lanes, so LLVM vectorises the plant and the integrator)."""
FAST_CODES = (CTL_STATE_FEEDBACK, CTL_LINEAR, CTL_PAPER_SUPERVISORY)
"""Controller families the fast kernel runs."""

# fdlibm's Cody-Waite split of pi/2 and its __kernel_sin / __kernel_cos minimax polynomials
# (error < 1 ulp on [-pi/4, pi/4]).
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_2T = 2.02226624879595063154e-21
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


@njit(cache=True, inline="always", fastmath={"contract"})
def fast_sincos(x):
    """(sin x, cos x) without libm calls, so a loop over lanes vectorises.

    Range reduction by a three-part pi/2 (exact for |x| < 1e5 to well below an ulp), then the
    fdlibm polynomials and a branch-free quadrant select: within 2 ulp of libm for the angles a
    seesaw can reach (|x| < 2). NaN in, NaN out.
    """
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    y = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_2T
    z = y * y
    s = y + y * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    poly = _C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))
    c = w + (((1.0 - w) - hz) + z * z * poly)
    q = n - 4.0 * np.floor(0.25 * n)
    sn = s if q == 0.0 else (c if q == 1.0 else (-s if q == 2.0 else -c))
    cs = c if q == 0.0 else (-s if q == 1.0 else (-c if q == 2.0 else s))
    return sn, cs


@njit(cache=True, inline="always", fastmath={"contract"})
def _acc_lane(r, rd, th, thd, force, m, g, jj, kk, wl, cp, rmax, stops, kst, cst):
    # plant.accelerations() with fast sin/cos and a branch-free copy of end_stop_force().
    sn, cs = fast_sincos(th)
    over = kst * (r - rmax) + cst * rd
    under = kst * (-rmax - r) - cst * rd
    f_stop = (-max(over, 0.0) if r > rmax else 0.0) + (max(under, 0.0) if r < -rmax else 0.0)
    f_stop = f_stop if stops != 0.0 else 0.0
    return eq3_accelerations(r, rd, th, thd, sn, cs, force + f_stop, 0.0, m, g, jj, kk, wl, cp)


@njit(cache=True, parallel=True, fastmath={"contract"}, error_model="numpy")
def _batch_fast(
    code, x0, pp, pa, pc, cs0, ref_times, ref_rows, dt, n_sub, delay, n, period, mode_col, out
):
    """The ideal rigid rig, one constant reference, ideal sensors, no disturbance, no traces.

    ``x0`` etc. have a multiple of :data:`LANES` rows; each prange task advances LANES rollouts
    together. The physics and the RK4 stages are those of :func:`_advance_rigid`; the metrics are
    the same streaming accumulators (:func:`_observe_at`, :func:`_finish`), per lane.
    """
    n_blocks = x0.shape[0] // LANES
    ref0 = ref_rows[0, 0]
    ref1 = ref_rows[0, 1]
    ref2 = ref_rows[0, 2]
    ref3 = ref_rows[0, 3]
    ref4 = ref_rows[0, 4]
    h = dt / n_sub
    for b in prange(n_blocks):
        a0 = b * LANES
        r = np.empty(LANES)
        rd = np.empty(LANES)
        th = np.empty(LANES)
        thd = np.empty(LANES)
        m = np.empty(LANES)
        g = np.empty(LANES)
        jj = np.empty(LANES)
        kk = np.empty(LANES)
        wl = np.empty(LANES)
        cp = np.empty(LANES)
        rmax = np.empty(LANES)
        stops = np.empty(LANES)
        kst = np.empty(LANES)
        cst = np.empty(LANES)
        lim = np.empty(LANES)
        k0 = np.empty(LANES)
        k1 = np.empty(LANES)
        k2 = np.empty(LANES)
        k3 = np.empty(LANES)
        ff = np.empty(LANES)
        umax = np.empty(LANES)
        ki = np.empty(LANES)
        band = np.empty(LANES)
        cz = np.empty(LANES)
        ctp = np.empty(LANES)
        mode = np.zeros(LANES)
        cmd = np.empty(LANES)
        force = np.empty(LANES)
        pending = np.zeros(LANES)
        alive = np.ones(LANES, dtype=np.bool_)
        status = np.zeros(LANES)
        t_stop = np.full(LANES, math.nan)
        peak = np.zeros(LANES)
        effort = np.zeros(LANES)
        max_r = np.zeros(LANES)
        max_th = np.zeros(LANES)
        switches = np.zeros(LANES)
        active_count = np.zeros(LANES)
        prev_active = np.zeros(LANES, dtype=np.bool_)
        acc = np.zeros((2 * LANES, _N_ACC))
        tmp = np.zeros((2, _N_ACC))
        for ln in range(LANES):
            i = a0 + ln
            r[ln] = x0[i, 0]
            rd[ln] = x0[i, 1]
            th[ln] = x0[i, 2]
            thd[ln] = x0[i, 3]
            m[ln] = pp[i, P_M]
            g[ln] = pp[i, P_G]
            jj[ln] = pp[i, P_J]
            kk[ln] = pp[i, P_K]
            wl[ln] = pp[i, P_W] * pp[i, P_L]
            cp[ln] = pp[i, P_C_PIVOT]
            rmax[ln] = pp[i, P_RMAX]
            stops[ln] = pp[i, P_STOPS]
            kst[ln] = pp[i, P_K_STOP]
            cst[ln] = pp[i, P_C_STOP]
            lim[ln] = pa[i, A_FORCE_LIMIT]
            k0[ln] = pc[i, 0]
            k1[ln] = pc[i, 1]
            k2[ln] = pc[i, 2]
            k3[ln] = pc[i, 3]
            if code == CTL_PAPER_SUPERVISORY:
                ki[ln] = pc[i, 4]
                band[ln] = pc[i, 5]
                umax[ln] = pc[i, 6]
                ff[ln] = 0.0
                cz[ln] = cs0[i, 0]
                ctp[ln] = cs0[i, 1]
            elif code == CTL_LINEAR:
                ff[ln] = pc[i, 4]
                umax[ln] = pc[i, 5]
            else:
                ff[ln] = pc[i, 4]
                umax[ln] = math.inf
            for s in range(2):
                tmp[s, :] = 0.0
            _tail_starts(ref_times, ref_rows, n, dt, period[i], tmp)
            for s in range(2):
                acc[2 * ln + s, _A_TAIL_MIN] = math.inf
                acc[2 * ln + s, _A_TAIL_MAX] = -math.inf
                acc[2 * ln + s, _A_LAST_K] = -1.0
                acc[2 * ln + s, _A_TAIL] = tmp[s, _A_TAIL]
        n_alive = LANES
        for k in range(n + 1):
            t = k * dt
            # controller, over lanes (ideal sensors: the estimate is the state)
            if code == CTL_PAPER_SUPERVISORY:
                for ln in range(LANES):
                    e = r[ln] - ref0
                    hh = 0.0 if math.isnan(ctp[ln]) else t - ctp[ln]
                    z = cz[ln] + hh * e
                    md = 1.0 if abs(e) >= band[ln] else 0.0
                    u = -(k0[ln] * e + k1[ln] * (rd[ln] - ref1) + k2[ln] * (th[ln] - ref2)
                          + k3[ln] * (thd[ln] - ref3))  # fmt: skip
                    u = u + md * (-ki[ln] * z)
                    cz[ln] = z
                    ctp[ln] = t
                    mode[ln] = md
                    cmd[ln] = min(max(u, -umax[ln]), umax[ln])
            else:
                for ln in range(LANES):
                    u = -(
                        k0[ln] * (r[ln] - ref0)
                        + k1[ln] * (rd[ln] - ref1)
                        + k2[ln] * (th[ln] - ref2)
                        + k3[ln] * (thd[ln] - ref3)
                    )
                    u = u + ref4 if ff[ln] != 0.0 else u
                    cmd[ln] = min(max(u, -umax[ln]), umax[ln])
            # held force, metrics of sample k (scalar, per lane)
            for ln in range(LANES):
                if not alive[ln]:
                    continue
                if not math.isfinite(cmd[ln]):
                    alive[ln] = False
                    n_alive -= 1
                    status[ln] = STATUS_NONFINITE
                    t_stop[ln] = t
                    continue
                u_force = min(max(cmd[ln], -lim[ln]), lim[ln])
                f = pending[ln] if delay else u_force
                pending[ln] = u_force
                force[ln] = f
                _observe_at(acc, 2 * ln, 0, k, r[ln], ref0, dt)
                _observe_at(acc, 2 * ln + 1, 1, k, th[ln], ref2, dt)
                if abs(f) > peak[ln]:
                    peak[ln] = abs(f)
                effort[ln] += f * f
                if abs(r[ln]) > max_r[ln]:
                    max_r[ln] = abs(r[ln])
                if abs(th[ln]) > max_th[ln]:
                    max_th[ln] = abs(th[ln])
                if mode_col >= 0:
                    active = mode[ln] > 0.5
                    if k > 0 and active != prev_active[ln]:
                        switches[ln] += 1.0
                    if active and k < n:
                        active_count[ln] += 1.0
                    prev_active[ln] = active
            if k == n or n_alive == 0:
                break
            # RK4 over lanes (the stages of _advance_rigid)
            for _ in range(n_sub):
                for ln in range(LANES):
                    x_r = r[ln]
                    x_rd = rd[ln]
                    x_th = th[ln]
                    x_thd = thd[ln]
                    f = force[ln]
                    a1, b1 = _acc_lane(
                        x_r,
                        x_rd,
                        x_th,
                        x_thd,
                        f,
                        m[ln],
                        g[ln],
                        jj[ln],
                        kk[ln],
                        wl[ln],
                        cp[ln],
                        rmax[ln],
                        stops[ln],
                        kst[ln],
                        cst[ln],
                    )
                    r2 = x_r + 0.5 * h * x_rd
                    rd2 = x_rd + 0.5 * h * a1
                    th2 = x_th + 0.5 * h * x_thd
                    thd2 = x_thd + 0.5 * h * b1
                    a2, b2 = _acc_lane(
                        r2,
                        rd2,
                        th2,
                        thd2,
                        f,
                        m[ln],
                        g[ln],
                        jj[ln],
                        kk[ln],
                        wl[ln],
                        cp[ln],
                        rmax[ln],
                        stops[ln],
                        kst[ln],
                        cst[ln],
                    )
                    r3 = x_r + 0.5 * h * rd2
                    rd3 = x_rd + 0.5 * h * a2
                    th3 = x_th + 0.5 * h * thd2
                    thd3 = x_thd + 0.5 * h * b2
                    a3, b3 = _acc_lane(
                        r3,
                        rd3,
                        th3,
                        thd3,
                        f,
                        m[ln],
                        g[ln],
                        jj[ln],
                        kk[ln],
                        wl[ln],
                        cp[ln],
                        rmax[ln],
                        stops[ln],
                        kst[ln],
                        cst[ln],
                    )
                    r4 = x_r + h * rd3
                    rd4 = x_rd + h * a3
                    th4 = x_th + h * thd3
                    thd4 = x_thd + h * b3
                    a4, b4 = _acc_lane(
                        r4,
                        rd4,
                        th4,
                        thd4,
                        f,
                        m[ln],
                        g[ln],
                        jj[ln],
                        kk[ln],
                        wl[ln],
                        cp[ln],
                        rmax[ln],
                        stops[ln],
                        kst[ln],
                        cst[ln],
                    )
                    x_r += h / 6.0 * (x_rd + 2.0 * rd2 + 2.0 * rd3 + rd4)
                    x_rd += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                    x_th += h / 6.0 * (x_thd + 2.0 * thd2 + 2.0 * thd3 + thd4)
                    x_thd += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                    r[ln] = x_r
                    rd[ln] = x_rd
                    th[ln] = x_th
                    thd[ln] = x_thd
            for ln in range(LANES):
                if not alive[ln]:
                    continue
                if not (math.isfinite(r[ln]) and math.isfinite(rd[ln]) and math.isfinite(th[ln])
                        and math.isfinite(thd[ln])):  # fmt: skip
                    alive[ln] = False
                    n_alive -= 1
                    status[ln] = STATUS_DIVERGED
                    t_stop[ln] = t + dt
                elif abs(th[ln]) >= MAX_ABS_ANGLE:
                    alive[ln] = False
                    n_alive -= 1
                    status[ln] = STATUS_FELL
                    t_stop[ln] = t + dt
                    _observe_at(acc, 2 * ln, 0, k + 1, r[ln], ref0, dt)
                    _observe_at(acc, 2 * ln + 1, 1, k + 1, th[ln], ref2, dt)
                    if abs(r[ln]) > max_r[ln]:
                        max_r[ln] = abs(r[ln])
                    if abs(th[ln]) > max_th[ln]:
                        max_th[ln] = abs(th[ln])
            if n_alive == 0:
                break
        for ln in range(LANES):
            i = a0 + ln
            if status[ln] != STATUS_OK and mode_col >= 0 and prev_active[ln]:
                switches[ln] += 1.0
            for s in range(2):
                for j in range(_N_ACC):
                    tmp[s, j] = acc[2 * ln + s, j]
            _finish(
                tmp, dt, n, int(status[ln]), t_stop[ln], peak[ln], effort[ln], max_r[ln],
                max_th[ln], pp[i, P_RMAX], switches[ln], active_count[ln] * dt, out[i],
            )  # fmt: skip


# --------------------------------------------------------------------------------------------
# Python side
# --------------------------------------------------------------------------------------------

BLOCK_BYTES = 128 * 2**20
"""Per-rollout tables (pre-drawn noise, sampled references) are made for blocks of rollouts of
at most this size (128 MiB)."""
MAX_BATCH_TRACE_BYTES = 512 * 2**20
"""Largest set of batch traces :func:`simulate_batch` allocates; decimate with trace_every."""


def is_piecewise(reference: Any) -> bool:
    """Whether ``reference`` is piecewise constant (set points): a few rows describe it."""
    return isinstance(reference, (SetPoint, SetPointSequence))


def reference_schedule(
    reference: Any, model: RigModel, time: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints (R,) and reference rows (R, 5) the kernel steps through.

    Set points need one row per breakpoint; any other reference (a transfer) is evaluated on the
    sample grid ``time``, one row per sample.
    """
    if isinstance(reference, SetPoint):
        times = np.zeros(1)
    elif isinstance(reference, SetPointSequence):
        times = np.array([float(p[0]) for p in reference.points])
    else:
        times = np.asarray(time, dtype=float)
    return times, np.ascontiguousarray(reference.evaluate(times, model.plant), dtype=float)


def _noise_table(seed: Any, n: int) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((n + 1, N_NOISE))


def _uses_noise(ps: np.ndarray) -> bool:
    ps = np.atleast_2d(ps)
    return bool(np.any(ps[:, S_R_NOISE] != 0.0) or np.any(ps[:, S_TH_NOISE] != 0.0))


def _pressure_noise(seed: Any, n: int, on: bool) -> np.ndarray:
    # simulate() draws the pressure noise from its own stream, [seed, 1].
    if not on:
        return np.zeros((1, 2))
    return np.random.default_rng(None if seed is None else [seed, 1]).standard_normal((n + 1, 2))


def _trace_columns(model: RigModel, log_names: Sequence[str]) -> int:
    return model.nx + 2 + N_MEAS + 4 + model.nu + len(log_names) + len(extra_log_names(model))


def _log_layout(controller: AbstractController) -> tuple[int, int]:
    names = tuple(controller.log_names)
    return len(names), (names.index("mode") if "mode" in names else -1)


def simulate_compiled(
    model: RigModel,
    controller: AbstractController,
    *,
    x0: Any,
    reference: Any,
    duration: float,
    timing: Timing,
    disturbance: Disturbance,
    seed: Any,
    info: dict[str, Any] | None = None,
) -> SimResult:
    """One rollout on the compiled engine, returned as the same :class:`SimResult`.

    Called by ``simulate(..., engine="compiled")``; see that function for the arguments.
    """
    twin = twin_of(controller)
    pc, cs0 = twin.pack(controller)
    dt, n_sub = timing.dt, timing.n_sub
    n = sample_count(duration, dt)
    x_mech = check_initial_state(x0, model.rig.seesaw.half_stroke)
    time = np.arange(n + 1) * dt
    ref_times, ref_rows = reference_schedule(reference, model, time)
    dist_times, dist_values = disturbance.schedule()
    use_noise = _uses_noise(model.ps)
    noise = _noise_table(seed, n) if use_noise else np.zeros((1, N_NOISE))
    n_log, mode_col = _log_layout(controller)
    trace = np.full((n + 1, _trace_columns(model, controller.log_names)), np.nan)
    out = np.zeros(N_METRICS)
    rollout(
        twin.code,
        model.initial_state(x_mech),
        model.pp,
        model.pa,
        model.ps,
        np.asarray(pc, dtype=float),
        np.asarray(cs0, dtype=float),
        ref_times,
        ref_rows,
        dist_times,
        dist_values,
        noise,
        use_noise,
        pneumatic_vector_for(model, dt),
        _pressure_noise(seed, n, model.is_pneumatic and model.rig.sensors.pressure_sensors),
        dt,
        n_sub,
        timing.delay_steps,
        n,
        _metrics.mode_period(model.rig.seesaw),
        model.nu,
        n_log,
        mode_col,
        1,
        trace,
        out,
    )
    status_code = int(out[0])
    if status_code == STATUS_NONFINITE:
        raise ParameterError(
            f"controller '{controller.name}' returned a non-finite force "
            f"command at t = {out[1]:g} s"
        )
    status = (
        "ok" if status_code == STATUS_OK else f"{STATUS_TEXT[status_code]} at t = {out[1]:.6g} s"
    )
    nx, nu = model.nx, model.nu
    c = nx
    names = (*controller.log_names, *extra_log_names(model))
    logs = {name: trace[:, c + 8 + nu + j] for j, name in enumerate(names)}
    n_act = len(model.actuator_state_names)
    return SimResult(
        time=time,
        states=trace[:, :4],
        actuator_states=trace[:, 4 : 4 + n_act],
        force=trace[:, c],
        force_cmd=trace[:, c + 1],
        inputs=trace[:, c + 8 : c + 8 + nu] if model.input_names else np.zeros((n + 1, 0)),
        reference=ref_rows if ref_times is time else reference.evaluate(time, model.plant),
        disturbance=disturbance.at(time),
        measurements=trace[:, c + 2 : c + 4],
        estimates=trace[:, c + 4 : c + 8],
        controller_log=logs,
        actuator_state_names=model.actuator_state_names,
        input_names=model.input_names,
        status=status,
        params=model.rig,
        info={
            "rig": model.rig.name,
            "plant": model.plant_kind,
            "controller": controller.describe(),
            "estimator": "ideal",
            "dt": dt,
            "n_sub": n_sub,
            "delay_steps": timing.delay_steps,
            "seed": seed,
            "half_stroke": model.rig.seesaw.half_stroke,
            "engine": "compiled",
            **(info or {}),
        },
    )


@dataclass(frozen=True, eq=False)
class BatchResult:
    """The outcome of :func:`simulate_batch`: one metrics row per rollout, traces if asked.

    Attributes
    ----------
    metrics : dict of str to ndarray, shape (N,)
        Every column of :data:`METRIC_NAMES` (SI units).
    seeds : ndarray, shape (N,)
        The noise seed of each rollout.
    trace_time : ndarray, shape (m,)
        Times of the kept trace samples [s] (empty without traces).
    traces : ndarray, shape (N, m, ncols) or None
        Columns as in :func:`rollout`; ``states``, ``force`` give the usual views.
    """

    metrics: dict[str, np.ndarray]
    seeds: np.ndarray
    trace_time: np.ndarray
    traces: np.ndarray | None
    nx: int
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of rollouts."""
        return int(self.seeds.size)

    @property
    def states(self) -> np.ndarray | None:
        """Kept mechanical states (N, m, 4), or None."""
        return None if self.traces is None else self.traces[:, :, :4]

    @property
    def force(self) -> np.ndarray | None:
        """Kept actuator forces (N, m), or None."""
        return None if self.traces is None else self.traces[:, :, self.nx]

    def status_text(self, i: int) -> str:
        """The status of rollout ``i`` in the words of :class:`SimResult`."""
        code = int(self.metrics["status"][i])
        if code == STATUS_OK:
            return "ok"
        return f"{STATUS_TEXT[code]} at t = {self.metrics['t_stop'][i]:.6g} s"

    def row(self, i: int) -> dict[str, float]:
        """The metrics of rollout ``i`` as a dict."""
        return {name: float(col[i]) for name, col in self.metrics.items()}


def _count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise field_error(name, value, "an integer >= 1")
    return int(value)


def _as_list(value: Any) -> list[Any] | None:
    if isinstance(value, (list, tuple)):
        return list(value)
    return None


def simulate_batch(
    rigs: RigParams | RigModel | Sequence[RigParams | RigModel],
    controller: AbstractController | Sequence[AbstractController],
    *,
    x0: Any = (0.0, 0.0, 0.0, 0.0),
    reference: Any = None,
    duration: float = 10.0,
    timing: Timing | None = None,
    disturbance: Disturbance | None = None,
    seeds: Any = 0,
    n: int | None = None,
    trace_every: int = 0,
    parallel: bool = True,
    kernel: str = "exact",
) -> BatchResult:
    """Run N rollouts on the compiled engine, each with its own rig, controller, state and seed.

    Parameters
    ----------
    rigs : RigParams, RigModel, or a sequence of them (length N)
        The rig of each rollout; one is shared by all.
    controller : AbstractController or a sequence of them (length N)
        Controllers of one compiled family (see :func:`compiled_families`); one is shared.
    x0 : array_like, shape (4,) or (N, 4)
        Initial mechanical states [r, r_dot, theta, theta_dot] (SI).
    reference : SetPoint, SetPointSequence or None
        The reference (shared); its nominal rows are evaluated on each rollout's own plant.
    duration : float
        Simulated time [s].
    timing : Timing
        dt, n_sub, delay (shared).
    disturbance : Disturbance
        Load-torque and cart-force schedule (shared).
    seeds : int or array_like of int, shape (N,)
        Noise seed of each rollout; an int ``s`` gives rollout i the seed ``s + i``. Rollout i
        sees the noise ``simulate(..., seed=seeds[i])`` sees.
    n : int, optional
        Number of rollouts when every other argument is shared.
    trace_every : int
        Keep every ``trace_every``-th sample of each rollout's trace (0: none).
    parallel : bool
        Spread rollouts over the cores (numba ``prange``).
    kernel : {"exact", "fast"}
        ``"exact"``: the fused loop of :func:`rollout`, equal bit for bit to ``simulate``.
        ``"fast"``: lanes of :data:`LANES` rollouts in structure-of-arrays with a polynomial
        sin/cos and FMA contraction (:func:`_batch_fast`), for the ideal rigid rig with
        state-feedback, linear-feedback or paper-supervisory control, ideal sensors, a constant
        set point, no disturbance and no traces; it agrees with ``"exact"`` to round-off
        (docs/batch.md gives the measured difference) and always runs in parallel.

    Returns
    -------
    BatchResult
    """
    if kernel not in ("exact", "fast"):
        raise field_error("kernel", kernel, "'exact' or 'fast'")
    timing = timing or Timing()
    reference = reference if reference is not None else SetPoint(0.0)
    disturbance = disturbance or Disturbance()
    n_steps = sample_count(duration, timing.dt)

    rig_list = _as_list(rigs)
    ctl_list = _as_list(controller)
    x0_arr = np.asarray(x0, dtype=float)
    sizes = {}
    if rig_list is not None:
        sizes["rigs"] = len(rig_list)
    if ctl_list is not None:
        sizes["controller"] = len(ctl_list)
    if x0_arr.ndim == 2:
        sizes["x0"] = x0_arr.shape[0]
    seeds_arr = None if np.isscalar(seeds) else np.asarray(seeds)
    if seeds_arr is not None:
        sizes["seeds"] = seeds_arr.size
    if n is not None:
        sizes["n"] = _count("n", n)
    if not sizes:
        sizes["n"] = 1
    count = max(sizes.values())
    for name, size in sizes.items():
        if size != count:
            raise field_error(name, f"length {size}", f"length {count} like the other inputs")
    if count < 1:
        raise field_error("n", count, "an integer >= 1")

    # Rigs: build each distinct one once; rollout i runs on uniq[rig_index[i]].
    built: dict[Any, RigModel] = {}
    uniq: list[RigModel] = []
    slot: dict[int, int] = {}

    def model_of(r: Any) -> int:
        m = r if isinstance(r, RigModel) else built.get(r)
        if m is None:
            m = built[r] = build_model(r)
        if id(m) not in slot:
            slot[id(m)] = len(uniq)
            uniq.append(m)
        return slot[id(m)]

    rig_items = rig_list if rig_list is not None else [rigs]
    rig_index = np.array([model_of(r) for r in rig_items], dtype=np.int64)
    if rig_index.size == 1:
        rig_index = np.zeros(count, dtype=np.int64)
    first = uniq[0]
    for m in uniq:
        if (
            m.nx != first.nx
            or m.nu != first.nu
            or m.pp.size != first.pp.size
            or extra_log_names(m) != extra_log_names(first)
        ):
            raise field_error("rigs", m.rig.name, "rigs with the same actuator kind in one batch")
    pp = np.ascontiguousarray(np.stack([m.pp for m in uniq])[rig_index])
    pa = np.ascontiguousarray(np.stack([m.pa for m in uniq])[rig_index])
    ps = np.ascontiguousarray(np.stack([m.ps for m in uniq])[rig_index])
    period = np.array([_metrics.mode_period(m.rig.seesaw) for m in uniq])[rig_index]
    pw = np.ascontiguousarray(
        np.stack([pneumatic_vector_for(m, timing.dt) for m in uniq])[rig_index]
    )
    time = np.arange(n_steps + 1) * timing.dt
    piecewise = is_piecewise(reference)
    if piecewise:
        schedules = [reference_schedule(reference, m, time) for m in uniq]
        ref_times = schedules[0][0]
        ref_all = np.ascontiguousarray(np.stack([rows for _, rows in schedules]))
    else:
        ref_times = time

    # Controllers: one family.
    ctl_items = ctl_list if ctl_list is not None else [controller]
    twin = twin_of(ctl_items[0])
    packed = []
    for c in ctl_items:
        if twin_of(c).code != twin.code:
            raise field_error("controller", c.name, f"the same family as '{ctl_items[0].name}'")
        pc_i, cs_i = twin.pack(c)
        packed.append((np.asarray(pc_i, dtype=float), np.asarray(cs_i, dtype=float)))
    if len(packed) == 1:
        pc = np.ascontiguousarray(np.broadcast_to(packed[0][0], (count, packed[0][0].size)))
        cs0 = np.ascontiguousarray(np.broadcast_to(packed[0][1], (count, packed[0][1].size)))
    else:
        pc = np.ascontiguousarray(np.stack([p for p, _ in packed]))
        cs0 = np.ascontiguousarray(np.stack([s for _, s in packed]))
    n_log, mode_col = _log_layout(ctl_items[0])

    # Initial states.
    rows = x0_arr if x0_arr.ndim == 2 else x0_arr.reshape(1, -1)
    x_full = np.empty((count, first.nx))
    if rows.shape[0] == 1 and len(uniq) == 1:
        x_full[:] = first.initial_state(check_initial_state(rows[0], first.rig.seesaw.half_stroke))
    else:
        for i in range(count):
            m = uniq[rig_index[i]]
            xi = rows[i if rows.shape[0] > 1 else 0]
            x_full[i] = m.initial_state(check_initial_state(xi, m.rig.seesaw.half_stroke))

    if seeds_arr is None:
        if isinstance(seeds, bool) or not isinstance(seeds, (int, np.integer)) or seeds < 0:
            raise field_error("seeds", seeds, "an integer >= 0 or one per rollout")
        seeds_arr = int(seeds) + np.arange(count, dtype=np.int64)
    else:
        if seeds_arr.dtype.kind not in "iu" or np.any(seeds_arr < 0):
            raise field_error("seeds", seeds, "integers >= 0, one per rollout")
        seeds_arr = seeds_arr.astype(np.int64).reshape(count)

    every = int(trace_every)
    if every < 0:
        raise field_error("trace_every", trace_every, "an integer >= 0 (0: no traces)")
    ncols = _trace_columns(first, ctl_items[0].log_names)
    m_rows = n_steps // every + 1 if every else 0
    if count * m_rows * ncols * 8 > MAX_BATCH_TRACE_BYTES:
        raise field_error(
            "trace_every",
            trace_every,
            f"a decimation that keeps the traces under {MAX_BATCH_TRACE_BYTES / 2**20:.0f} MiB",
            hint=f"{count} rollouts x {m_rows} samples x {ncols} columns do not fit",
        )
    dist_times, dist_values = disturbance.schedule()
    if kernel == "fast":
        why = _fast_unsupported(twin.code, uniq, pp, ps, reference, dist_times, dist_values, every)
        if why:
            raise field_error("kernel", kernel, "a scenario the fast kernel covers", hint=why)
        out = _run_fast(twin.code, x_full, pp, pa, pc, cs0, reference, first, timing, n_steps,
                        period, mode_col)  # fmt: skip
        return BatchResult(
            metrics={name: out[:, i].copy() for i, name in enumerate(METRIC_NAMES)},
            seeds=seeds_arr,
            trace_time=np.zeros(0),
            traces=None,
            nx=first.nx,
            info={"controller": ctl_items[0].describe(), "dt": timing.dt, "n_sub": timing.n_sub,
                  "kernel": "fast"},
        )  # fmt: skip
    traces = np.full((count, m_rows, ncols), np.nan)
    out = np.zeros((count, N_METRICS))
    kernel = _batch_parallel if parallel else _batch_serial
    use_noise = _uses_noise(ps)
    # Per-rollout tables (noise, a reference that is not piecewise constant) are made for
    # blocks of rollouts, so memory stays bounded whatever N is.
    use_pressure = bool(np.any(pw[:, W_USE_P] != 0.0))
    per_rollout = (
        (n_steps + 1)
        * 8
        * ((N_NOISE if use_noise else 0) + (2 if use_pressure else 0) + (0 if piecewise else 5))
    )
    block = max(1, BLOCK_BYTES // per_rollout) if per_rollout else count
    for a in range(0, count, block):
        b = min(count, a + block)
        if piecewise:
            ref_rows, ref_idx = ref_all, rig_index[a:b]
        else:
            used, ref_idx = np.unique(rig_index[a:b], return_inverse=True)
            ref_rows = np.ascontiguousarray(
                np.stack([reference_schedule(reference, uniq[u], time)[1] for u in used])
            )
            ref_idx = ref_idx.astype(np.int64)
        if use_noise:
            noise = np.stack([_noise_table(int(s), n_steps) for s in seeds_arr[a:b]])
        else:
            noise = np.zeros((b - a, 1, N_NOISE))
        if use_pressure:
            p_noise = np.stack([_pressure_noise(int(s), n_steps, True) for s in seeds_arr[a:b]])
        else:
            p_noise = np.zeros((b - a, 1, 2))
        kernel(
            twin.code, x_full[a:b], pp[a:b], pa[a:b], ps[a:b], pc[a:b], cs0[a:b], ref_times,
            ref_rows, np.ascontiguousarray(ref_idx), dist_times, dist_values, noise, use_noise,
            pw[a:b], p_noise, timing.dt, timing.n_sub, timing.delay_steps, n_steps, period[a:b],
            first.nu, n_log, mode_col, every, traces[a:b], out[a:b],
        )  # fmt: skip
    metrics = {name: out[:, i].copy() for i, name in enumerate(METRIC_NAMES)}
    return BatchResult(
        metrics=metrics,
        seeds=seeds_arr,
        trace_time=(np.arange(m_rows) * every) * timing.dt if every else np.zeros(0),
        traces=traces if every else None,
        nx=first.nx,
        info={"controller": ctl_items[0].describe(), "dt": timing.dt, "n_sub": timing.n_sub},
    )


def _fast_unsupported(
    code: int,
    models: Sequence[RigModel],
    pp: np.ndarray,
    ps: np.ndarray,
    reference: Any,
    dist_times: np.ndarray,
    dist_values: np.ndarray,
    every: int,
) -> str:
    """Why the fast kernel cannot run this batch ('' when it can)."""
    if code not in FAST_CODES:
        return "it runs state-feedback, linear-feedback and paper-supervisory controllers"
    rigid = all(m.nx == 4 and not m.is_pneumatic and not m.rig.friction.enabled for m in models)
    if not rigid or np.any(pp[:, P_LINEAR] != 0.0):
        return "it runs the ideal actuator on the nonlinear rigid plant without friction"
    cols = [S_R_NOISE, S_TH_NOISE, S_LEVELS, S_R_OFFSET, S_TH_OFFSET, S_TH_DRIFT]
    if np.any(ps[:, cols] != 0.0):
        return "it runs ideal sensors (no noise, quantisation, offsets or drift)"
    if not isinstance(reference, SetPoint):
        return "it runs one constant set point"
    if dist_times.size > 1 or np.any(dist_values != 0.0):
        return "it runs without disturbances"
    if every:
        return "it keeps no traces (trace_every = 0)"
    return ""


def _run_fast(
    code: int,
    x_full: np.ndarray,
    pp: np.ndarray,
    pa: np.ndarray,
    pc: np.ndarray,
    cs0: np.ndarray,
    reference: Any,
    model: RigModel,
    timing: Timing,
    n_steps: int,
    period: np.ndarray,
    mode_col: int,
) -> np.ndarray:
    count = x_full.shape[0]
    padded = -(-count // LANES) * LANES
    take = np.minimum(np.arange(padded), count - 1)  # pad with copies of the last rollout

    def pad(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a if padded == count else a[take])

    ref_times, ref_rows = reference_schedule(reference, model, np.zeros(1))
    out = np.zeros((padded, N_METRICS))
    _batch_fast(
        code, pad(x_full), pad(pp), pad(pa), pad(pc), pad(cs0), ref_times, ref_rows, timing.dt,
        timing.n_sub, timing.delay_steps, n_steps, pad(np.asarray(period, dtype=float)),
        mode_col, out,
    )  # fmt: skip
    return out[:count]
