"""Metrics computed while a compiled rollout runs: streaming, with no trace kept.

The definitions are those of :mod:`cartseesaw.analysis.metrics` (the shared rules of
:mod:`cartseesaw.metric_rules`), folded in sample by sample, so a batch of 100,000 rollouts needs
no traces. :data:`METRICS` names the columns of the metrics table.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..layout import declare
from ..metric_rules import (
    MIN_BAND,
    MIN_STEP,
    SETTLED_STEP_FRACTION,
    SETTLING_BAND,
    STEADY_WINDOW,
)

METRICS = declare(
    "Metrics",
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
    "settled",
    "switch_count",
    "time_in_integral_mode",
)
"""Columns of the metrics table. ``status``: 0 ok, 1 diverged, 2 fell over, 3 non-finite command;
``t_stop`` the time it stopped (NaN when ok). ``settled`` (1/0): the run completed and, over the
steady-state window, r varied by no more than its settling band or a tenth of its step, whichever
is larger. The rest are :func:`cartseesaw.analysis.metrics.compute_metrics`; the steady-state
errors are NaN for a run that stopped early."""
METRIC_NAMES = METRICS.names
N_METRICS = METRICS.size
STATUS_OK, STATUS_DIVERGED, STATUS_FELL, STATUS_NONFINITE = 0, 1, 2, 3
STATUS_TEXT = ("ok", "diverged", "seesaw fell over (|theta| >= 90 deg)", "non-finite command")

_MIN_BAND = (MIN_BAND["r"], MIN_BAND["theta"])
_MIN_STEP = (MIN_STEP["r"], MIN_STEP["theta"])
_SIG_STATE = (0, 2)  # r and theta in the state and in the reference row
_SIGNAL_BASE = (METRICS.iae_r, METRICS.iae_theta)
# Offsets of a signal's error metrics from its iae column (the same for r and θ).
_IAE = 0
_ISE = METRICS.ise_r - METRICS.iae_r
_MAXERR = METRICS.max_abs_error_r - METRICS.iae_r
_OVERSHOOT = METRICS.overshoot_r - METRICS.iae_r
_SETTLING = METRICS.settling_time_r - METRICS.iae_r
_STEADY = METRICS.steady_state_error_r - METRICS.iae_r
if METRICS.steady_state_error_theta - METRICS.iae_theta != _STEADY:
    raise ImportError("METRICS: the r and theta blocks must have the same order")

ACC = declare(
    "Accumulator",
    "sum_abs",
    "sum_sq",
    "prev_abs",
    "prev_sq",
    "max_err",
    "step_start_k",
    "step_start_y",
    "final",
    "beyond",
    "last_out",
    "last_k",
    "tail",
    "ss_sum",
    "ss_n",
    "tail_min",
    "tail_max",
    "ref_prev",
)
"""Layout of one signal's row of accumulators (IAE, ISE, step, settling and steady window)."""


@njit(cache=True, inline="always")
def ref_index(ref_times, t):
    """Row of the reference schedule in force at time ``t`` (0 before the first breakpoint)."""
    i = np.searchsorted(ref_times, t, side="right") - 1
    return i if i > 0 else 0


@njit(cache=True)
def _tail_starts(ref_times, ref_rows, n, dt, period, acc):
    """Index of the last reference change and the start of the steady window, per signal.

    This mirrors ``step_metrics`` for a run that completes: the steady window is the last
    min(2 s, segment) rounded down to whole seesaw periods.
    """
    n_ref = ref_times.size
    for s in range(2):
        col = _SIG_STATE[s]
        i0 = 0
        ri = ref_index(ref_times, 0.0)
        prev = ref_rows[ri, col]
        for k in range(1, n + 1 if n_ref > 1 else 1):  # one row: nothing changes
            t = k * dt
            while ri + 1 < n_ref and ref_times[ri + 1] <= t:
                ri += 1  # ref_index(ref_times, t), stepped as the sample loops step it
            v = ref_rows[ri, col]
            if v != prev:
                i0 = k
            prev = v
        t_end = n * dt
        window = min(STEADY_WINDOW, t_end - i0 * dt)
        n_periods = math.floor(window / period)
        span = n_periods * period if n_periods >= 1 else window
        threshold = t_end - span
        # The first sample at or after the threshold; start a little before it, not at i0.
        start = max(i0, int(math.floor(threshold / dt)) - 2)
        while start <= n and start * dt < threshold:
            start += 1
        acc[s, ACC.tail] = start


@njit(cache=True, inline="always")
def observe_at(acc, row, s, k, y, ref_value, dt):
    """Fold sample k of signal s (value y, reference ref_value) into accumulator row ``row``."""
    err = y - ref_value
    a = abs(err)
    if k > 0:
        acc[row, ACC.sum_abs] += acc[row, ACC.prev_abs]
        acc[row, ACC.sum_sq] += acc[row, ACC.prev_sq]
    acc[row, ACC.prev_abs] = a
    acc[row, ACC.prev_sq] = err * err
    if a > acc[row, ACC.max_err]:
        acc[row, ACC.max_err] = a
    if k == 0 or ref_value != acc[row, ACC.ref_prev]:
        # A new step (the last one counts): restart its overshoot and settling.
        acc[row, ACC.step_start_k] = k
        acc[row, ACC.step_start_y] = y
        acc[row, ACC.final] = ref_value
        acc[row, ACC.beyond] = -math.inf
        acc[row, ACC.last_out] = -1.0
    acc[row, ACC.ref_prev] = ref_value
    step = acc[row, ACC.final] - acc[row, ACC.step_start_y]
    beyond = (y - acc[row, ACC.final]) * math.copysign(1.0, step)
    if beyond > acc[row, ACC.beyond]:
        acc[row, ACC.beyond] = beyond
    band = max(SETTLING_BAND * abs(step), _MIN_BAND[s])
    if a > band:
        acc[row, ACC.last_out] = k
    acc[row, ACC.last_k] = k
    if k >= acc[row, ACC.tail]:
        acc[row, ACC.ss_sum] += err
        acc[row, ACC.ss_n] += 1.0
        if y < acc[row, ACC.tail_min]:
            acc[row, ACC.tail_min] = y
        if y > acc[row, ACC.tail_max]:
            acc[row, ACC.tail_max] = y


@njit(cache=True, inline="always")
def observe(acc, s, k, y, ref_value, dt):
    """Fold sample k of signal s (value y, reference ref_value) into its accumulators."""
    observe_at(acc, s, s, k, y, ref_value, dt)


@njit(cache=True)
def finish(acc, dt, n, status, t_stop, peak, effort, max_r, max_th, half, sw, t_mode, out):
    """Write the metrics row ``out`` (:data:`METRICS`) from the accumulators and the totals."""
    out[METRICS.status] = status
    out[METRICS.t_stop] = t_stop
    for s in range(2):
        base = _SIGNAL_BASE[s]
        n_valid = int(acc[s, ACC.last_k]) + 1
        out[base + _IAE] = acc[s, ACC.sum_abs] * dt
        out[base + _ISE] = acc[s, ACC.sum_sq] * dt
        out[base + _MAXERR] = acc[s, ACC.max_err] if n_valid > 0 else math.nan
        step = acc[s, ACC.final] - acc[s, ACC.step_start_y]
        if n_valid < 2:
            out[base + _OVERSHOOT] = math.nan
            out[base + _SETTLING] = math.inf
            out[base + _STEADY] = math.nan
        else:
            if abs(step) >= _MIN_STEP[s]:
                out[base + _OVERSHOOT] = max(0.0, acc[s, ACC.beyond]) / abs(step) * 100.0
            else:
                out[base + _OVERSHOOT] = math.nan
            last_out = acc[s, ACC.last_out]
            if last_out < 0:
                out[base + _SETTLING] = 0.0
            elif last_out == acc[s, ACC.last_k]:
                out[base + _SETTLING] = math.inf
            else:
                out[base + _SETTLING] = (int(last_out) + 1) * dt - int(
                    acc[s, ACC.step_start_k]
                ) * dt
            if status == STATUS_OK and acc[s, ACC.ss_n] > 0:
                out[base + _STEADY] = acc[s, ACC.ss_sum] / acc[s, ACC.ss_n]
            else:
                out[base + _STEADY] = math.nan
    out[METRICS.peak_force] = peak
    out[METRICS.force_effort] = effort * dt
    out[METRICS.max_abs_r] = max_r
    out[METRICS.max_abs_theta] = max_th
    out[METRICS.within_stroke] = 1.0 if max_r <= half else 0.0
    step_r = abs(acc[0, ACC.final] - acc[0, ACC.step_start_y])
    band = max(max(SETTLING_BAND * step_r, _MIN_BAND[0]), SETTLED_STEP_FRACTION * step_r)
    ok = status == STATUS_OK and acc[0, ACC.tail_max] - acc[0, ACC.tail_min] <= band
    out[METRICS.settled] = 1.0 if ok else 0.0
    out[METRICS.switch_count] = sw
    out[METRICS.time_in_integral_mode] = t_mode


@njit(cache=True, inline="always")
def start_accumulators(acc, ref_times, ref_rows, n, dt, period):
    """Reset the two signal rows of ``acc`` (r, θ) for a run of ``n`` samples."""
    for s in range(2):
        for j in range(ACC.size):
            acc[s, j] = 0.0
        acc[s, ACC.tail_min] = math.inf
        acc[s, ACC.tail_max] = -math.inf
        acc[s, ACC.last_k] = -1.0
    _tail_starts(ref_times, ref_rows, n, dt, period, acc)
