"""Performance metrics of a run.

Each error metric is computed for the cart position r and for the seesaw angle θ, against the
reference's nominal r*(t) and θ*(t). Step metrics (overshoot, settling) refer to the last change
of the reference, or to t = 0 when the reference is constant, with the value at that instant as the
start of the step. The ``*_worst`` metrics repeat them on every segment between reference jumps
(a set-point sequence) and keep the worst. Runs with a disturbance also get the peak error after
its onset and the recovery time; every run gets the force chattering over the steady window, and
a supervisor's ``mode`` log gives the switch count and the time in the integral mode.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..metric_rules import MIN_BAND as MIN_BAND
from ..metric_rules import MIN_STEP as MIN_STEP
from ..metric_rules import SETTLING_BAND as SETTLING_BAND
from ..metric_rules import STEADY_WINDOW as STEADY_WINDOW
from ..plant import mode_period as mode_period
from ..sim.result import SimResult
from .verdict import judge
from .windows import last_change as _last_change
from .windows import seesaw_period as seesaw_period
from .windows import steady_mask as steady_mask
from .windows import steady_span


def step_metrics(
    time: np.ndarray,
    y: np.ndarray,
    ref: np.ndarray,
    kind: str,
    period: float,
    start_index: int | None = None,
) -> dict[str, float]:
    """Overshoot [%], 2 % settling time [s], steady-state error, IAE and ISE of one signal.

    The step starts at the reference's last change, or at ``start_index`` if given (a segment
    that begins with a smooth transfer is scored from the transfer's start).
    """
    valid = np.isfinite(y)
    n_valid = int(np.argmin(valid)) if not valid.all() else y.size
    t, y, ref = time[:n_valid], y[:n_valid], ref[:n_valid]
    err = y - ref
    dt = float(time[1] - time[0])
    out: dict[str, float] = {
        f"iae_{kind}": float(np.sum(np.abs(err[:-1])) * dt),
        f"ise_{kind}": float(np.sum(err[:-1] ** 2) * dt),
        f"max_abs_error_{kind}": float(np.max(np.abs(err))) if err.size else math.nan,
    }
    if n_valid < 2:
        return out | {
            f"overshoot_{kind}": math.nan,
            f"settling_time_{kind}": math.inf,
            f"steady_state_error_{kind}": math.nan,
        }
    i0 = _last_change(ref) if start_index is None else min(start_index, n_valid - 1)
    final, start = ref[-1], y[i0]
    step = final - start
    seg_t, seg_e = t[i0:], err[i0:]
    if abs(step) >= MIN_STEP[kind]:
        beyond = (y[i0:] - final) * math.copysign(1.0, step)
        out[f"overshoot_{kind}"] = float(max(0.0, beyond.max()) / abs(step) * 100.0)
    else:
        out[f"overshoot_{kind}"] = math.nan
    band = max(SETTLING_BAND * abs(step), MIN_BAND[kind])
    outside = np.flatnonzero(np.abs(seg_e) > band)
    if outside.size == 0:
        out[f"settling_time_{kind}"] = 0.0
    elif outside[-1] == seg_e.size - 1:
        out[f"settling_time_{kind}"] = math.inf
    else:
        out[f"settling_time_{kind}"] = float(seg_t[outside[-1] + 1] - seg_t[0])
    tail = seg_t >= seg_t[-1] - steady_span(float(seg_t[-1] - seg_t[0]), period)
    out[f"steady_state_error_{kind}"] = float(np.mean(seg_e[tail]))
    return out


RISE_FROM, RISE_TO = 0.1, 0.9
"""Rise time: from 10 % to 90 % of the step."""


def rise_time(time: np.ndarray, y: np.ndarray, final: float, kind: str) -> float:
    """10–90 % rise time [s] of a step from ``y[0]`` to ``final``.

    NaN for a step smaller than :data:`MIN_STEP` (no meaningful rise), inf while y has not yet
    reached 90 % of the step.
    """
    step = final - y[0]
    if y.size < 2 or not abs(step) >= MIN_STEP[kind]:
        return math.nan
    progress = (y - y[0]) / step
    lo = np.flatnonzero(progress >= RISE_FROM)
    hi = np.flatnonzero(progress >= RISE_TO)
    if hi.size == 0:
        return math.inf
    return float(time[hi[0]] - time[lo[0]])


def step_segments(ref: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [start, stop) between the reference's jumps (one range if it never jumps).

    A jump is a change between consecutive samples; a smooth transfer changes at every sample,
    so each transfer is merged with the hold that follows it (the segment starts at the first
    sample of the transfer).
    """
    n = ref.size
    moving = np.abs(np.diff(ref)) > 0  # moving[i]: ref[i + 1] differs from ref[i]
    starts = [0]
    for i in np.flatnonzero(moving):
        first_of_run = i == 0 or not moving[i - 1]
        if first_of_run and i + 1 > starts[-1]:
            starts.append(int(i + 1))
    bounds = [*starts, n]
    return [(bounds[j], bounds[j + 1]) for j in range(len(starts)) if bounds[j + 1] - bounds[j] > 1]


def worst_step_metrics(
    time: np.ndarray, y: np.ndarray, ref: np.ndarray, kind: str, period: float
) -> dict[str, float]:
    """Step metrics on every segment between reference jumps, and the worst of each.

    ``overshoot_{kind}_worst`` and ``settling_time_{kind}_worst`` are the largest over the
    segments (each settling time counted from its own step), ``steady_state_error_{kind}_worst``
    the one of largest magnitude (sign kept). With one segment they equal the step metrics.
    """
    over, settle, sse = [], [], []
    for i0, i1 in step_segments(ref):
        seg = step_metrics(time[i0:i1], y[i0:i1], ref[i0:i1], kind, period, start_index=0)
        over.append(seg[f"overshoot_{kind}"])
        settle.append(seg[f"settling_time_{kind}"])
        sse.append(seg[f"steady_state_error_{kind}"])
    finite_over = [v for v in over if math.isfinite(v)]
    sse_valid = [v for v in sse if math.isfinite(v)]
    return {
        f"overshoot_{kind}_worst": max(finite_over) if finite_over else math.nan,
        f"settling_time_{kind}_worst": max(settle) if settle else math.inf,
        f"steady_state_error_{kind}_worst": (max(sse_valid, key=abs) if sse_valid else math.nan),
        f"segments_{kind}": len(settle),
    }


def disturbance_metrics(
    result: SimResult, kind: str, index: int, period: float
) -> dict[str, float]:
    """Response to the first disturbance onset: peak error after it and the recovery time.

    ``disturbance_peak_{kind}`` is the largest |error| after the onset; ``recovery_time_{kind}``
    the time from the onset until the error stays within the settling band (inf if never).
    The band is the one of the step metrics, 2 % of the initial step (with its floor).
    """
    dist = np.abs(result.disturbance).sum(axis=1)
    onset = np.flatnonzero(dist > 0)
    if onset.size == 0:
        return {}
    i0 = int(onset[0])
    y = result.states[:, index]
    ref = result.reference[:, index]
    valid = np.isfinite(y)
    err = (y - ref)[i0:][valid[i0:]]
    t = result.time[i0:][valid[i0:]]
    step = abs(ref[-1] - y[0])
    band = max(SETTLING_BAND * step, MIN_BAND[kind])
    outside = np.flatnonzero(np.abs(err) > band)
    if outside.size == 0:
        recovery = 0.0
    elif outside[-1] == err.size - 1:
        recovery = math.inf
    else:
        recovery = float(t[outside[-1] + 1] - t[0])
    return {
        "disturbance_onset": float(result.time[i0]),
        f"disturbance_peak_{kind}": float(np.max(np.abs(err))) if err.size else math.nan,
        f"recovery_time_{kind}": recovery,
    }


def chatter_metrics(result: SimResult, period: float) -> dict[str, float]:
    """Force chattering over the steady window (whole seesaw periods of the last 2 s).

    ``force_rate_rms`` [N/s] is the RMS of the sample-to-sample force change divided by dt;
    a smooth loop at rest gives ~0, a switching supervisor gives jumps every few samples.
    ``force_jump_max`` [N] is the largest single-sample change in the same window.
    """
    f = result.force
    valid = np.isfinite(f)
    f = f[valid]
    t = result.time[valid]
    if f.size < 3:
        return {"force_rate_rms": math.nan, "force_jump_max": math.nan}
    tail = t >= t[-1] - steady_span(float(t[-1] - t[0]), period)
    df = np.diff(f[tail])
    return {
        "force_rate_rms": float(np.sqrt(np.mean((df / result.dt) ** 2))) if df.size else 0.0,
        "force_jump_max": float(np.max(np.abs(df))) if df.size else 0.0,
    }


def compute_metrics(result: SimResult) -> dict[str, Any]:
    """All metrics of a run, SI units (see the module docstring)."""
    period = seesaw_period(result)
    m: dict[str, Any] = {"status": result.status}
    m |= step_metrics(result.time, result.states[:, 0], result.reference[:, 0], "r", period)
    m |= step_metrics(result.time, result.states[:, 2], result.reference[:, 2], "theta", period)
    m |= worst_step_metrics(result.time, result.states[:, 0], result.reference[:, 0], "r", period)
    m |= worst_step_metrics(
        result.time, result.states[:, 2], result.reference[:, 2], "theta", period
    )
    measured = step_metrics(
        result.time, result.measurements[:, 0], result.reference[:, 0], "r", period
    )
    # what the controller sees: a sensor offset error (docs/pneumatic.md) shows as the difference
    m["steady_state_error_r_measured"] = measured["steady_state_error_r"]
    m["steady_state_error_r_measured_worst"] = worst_step_metrics(
        result.time, result.measurements[:, 0], result.reference[:, 0], "r", period
    )["steady_state_error_r_worst"]
    m |= disturbance_metrics(result, "r", 0, period)
    m |= disturbance_metrics(result, "theta", 2, period)
    m |= chatter_metrics(result, period)
    force = result.force[np.isfinite(result.force)]
    m["peak_force"] = float(np.max(np.abs(force))) if force.size else math.nan
    m["force_effort"] = float(np.sum(force**2) * result.dt)
    r = result.states[:, 0]
    m["max_abs_r"] = float(np.nanmax(np.abs(r)))
    m["max_abs_theta"] = float(np.nanmax(np.abs(result.states[:, 2])))
    half = result.info.get("half_stroke")
    if half is not None:
        m["within_stroke"] = bool(m["max_abs_r"] <= half)
    mode = result.controller_log.get("mode")
    if mode is not None:
        active = np.nan_to_num(mode) > 0.5
        m["switch_count"] = int(np.count_nonzero(np.diff(active.astype(np.int8))))
        m["time_in_integral_mode"] = float(np.count_nonzero(active[:-1]) * result.dt)
        duration = float(result.time[-1] - result.time[0])
        m["switch_rate"] = m["switch_count"] / duration if duration > 0 else math.nan
    integral = result.controller_log.get("integral_force")
    if integral is not None and np.any(np.isfinite(integral)):
        m["integral_force_max"] = float(np.nanmax(np.abs(integral)))
        m["integral_force_final"] = float(integral[np.isfinite(integral)][-1])

    verdict = judge(result)
    m["verdict"] = verdict.text
    m["verdict_detail"] = verdict.explanation
    m["unsettled"] = list(verdict.unsettled)
    return m
