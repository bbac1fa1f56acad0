"""Performance metrics of a run.

Each error metric is computed for the cart position r and for the seesaw angle θ, against the
reference's nominal r*(t) and θ*(t). Step metrics (overshoot, settling) refer to the last change
of the reference, or to t = 0 when the reference is constant, with the value at that instant as the
start of the step.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..sim.result import SimResult

SETTLING_BAND = 0.02
"""Settling band: 2 % of the step size."""
MIN_BAND = {"r": 0.5e-3, "theta": 0.02 * math.pi / 180}
"""Smallest settling band [SI], so a tiny step is not judged against sensor-noise-sized bands."""
MIN_STEP = {"r": 1e-3, "theta": 0.05 * math.pi / 180}
"""Steps smaller than this have no overshoot in percent (reported as NaN)."""
STEADY_WINDOW = 2.0
"""Steady-state window [s]: the error is averaged over whole seesaw periods within the last 2 s."""


def seesaw_period(result: SimResult) -> float:
    """Period [s] of the undamped seesaw mode at the origin (about 0.62 s on Table I)."""
    return mode_period(result.params.seesaw)


def mode_period(p: Any) -> float:
    """Period [s] of the undamped seesaw mode at the origin for :class:`SeesawParams` ``p``."""
    jj, k, m, g = p.seesaw_inertia, p.spring_stiffness, p.cart_mass, p.gravity
    lam2 = (-k - math.sqrt(k * k + 4 * jj * m * g * g)) / (2 * jj)  # J λ⁴ + k λ² − M g² = 0
    return 2 * math.pi / math.sqrt(-lam2)


def _last_change(ref: np.ndarray) -> int:
    changes = np.flatnonzero(np.abs(np.diff(ref)) > 0)
    return int(changes[-1] + 1) if changes.size else 0


def step_metrics(
    time: np.ndarray, y: np.ndarray, ref: np.ndarray, kind: str, period: float
) -> dict[str, float]:
    """Overshoot [%], 2 % settling time [s], steady-state error, IAE and ISE of one signal."""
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
    i0 = _last_change(ref)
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
    window = min(STEADY_WINDOW, seg_t[-1] - seg_t[0])
    n_periods = math.floor(window / period)
    span = n_periods * period if n_periods >= 1 else window
    tail = seg_t >= seg_t[-1] - span
    out[f"steady_state_error_{kind}"] = float(np.mean(seg_e[tail]))
    return out


def compute_metrics(result: SimResult) -> dict[str, Any]:
    """All metrics of a run, SI units (see the module docstring)."""
    period = seesaw_period(result)
    m: dict[str, Any] = {"status": result.status}
    m |= step_metrics(result.time, result.states[:, 0], result.reference[:, 0], "r", period)
    m |= step_metrics(result.time, result.states[:, 2], result.reference[:, 2], "theta", period)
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
    return m


def json_safe(value: Any) -> Any:
    """Replace non-finite floats by None (JSON has no inf or NaN) throughout a structure."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return json_safe(value.item())
    return value
