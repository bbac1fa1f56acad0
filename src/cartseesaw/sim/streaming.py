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
if ACC.size != 17 or (ACC.last_out, ACC.tail, ACC.ref_prev) != (9, 11, 16):
    raise ImportError("ACC: fold, load_acc and store_acc spell out this order")


@njit(cache=True, inline="always")
def ref_index(ref_times, t):
    """Row of the reference schedule in force at time ``t`` (0 before the first breakpoint)."""
    i = np.searchsorted(ref_times, t, side="right") - 1
    return i if i > 0 else 0


@njit(cache=True, inline="always")
def ref_walk(ref_times, ri, t):
    """:func:`ref_index` at ``t`` found by walking on from row ``ri`` (for increasing ``t``)."""
    while ri + 1 < ref_times.size and ref_times[ri + 1] <= t:
        ri += 1
    return ri


@njit(cache=True, inline="always")
def extent(max_r, max_th, r, th):
    """The largest |r| and |θ| so far, after a sample at (``r``, ``th``)."""
    return max(max_r, abs(r)), max(max_th, abs(th))


@njit(cache=True, inline="always")
def tally(tallies, force, r, th):
    """``(peak |F|, Σ F², max |r|, max |θ|)`` after a sample with cart force ``force``.

    Branch-free, so a loop over lanes that calls it vectorises; the same doubles as the
    comparisons it replaces (the values are finite: a rollout stops at a non-finite one).
    """
    peak, effort, max_r, max_th = tallies
    max_r, max_th = extent(max_r, max_th, r, th)
    return max(peak, abs(force)), effort + force * force, max_r, max_th


@njit(cache=True, inline="always")
def tally_mode(switches, active_count, prev_active, k, n, active):
    """``(mode switches, samples active, last mode)`` after sample k of n with mode ``active``.

    A switch is a change of mode from one sample to the next; the last sample (k = n) ends the
    run and is not counted as active time.
    """
    switches += 1.0 if (k > 0) & (active != prev_active) else 0.0
    active_count += 1.0 if active & (k < n) else 0.0
    return switches, active_count, active


@njit(cache=True, inline="always")
def closing_switches(switches, status, has_mode, prev_active):
    """The switch count of a run that ended with ``status``.

    The rows after a stop read as inactive (as in ``compute_metrics``), so a stop in the active
    mode is one more switch.
    """
    return switches + (1.0 if status != STATUS_OK and has_mode and prev_active else 0.0)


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
            ri = ref_walk(ref_times, ri, t)  # as the sample loops step it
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
def fold(k, y, ref_value, min_band, a):
    """The rule of every metric's accumulators: fold sample k (value y, reference ref_value).

    ``a`` holds the accumulators of one signal in the order of :data:`ACC` (a tuple); returns
    the new ones (a tuple in the same order). ``min_band`` is the signal's smallest settling band.
    It neither loads nor stores, so a loop over lanes that calls it vectorises
    (:func:`observe_lane`); :func:`observe_at` folds one row of a table with it.
    """
    (sum_abs, sum_sq, prev_abs, prev_sq, max_err, step_start_k, step_start_y, final, beyond_max,
     last_out, _, tail, ss_sum, ss_n, tail_min, tail_max, ref_prev) = a  # fmt: skip
    err = y - ref_value
    ae = abs(err)
    if k > 0:
        sum_abs += prev_abs
        sum_sq += prev_sq
    if ae > max_err:
        max_err = ae
    if k == 0 or ref_value != ref_prev:
        # A new step (the last one counts): restart its overshoot and settling.
        step_start_k = float(k)
        step_start_y = y
        final = ref_value
        beyond_max = -math.inf
        last_out = -1.0
    step = final - step_start_y
    beyond = (y - final) * math.copysign(1.0, step)
    if beyond > beyond_max:
        beyond_max = beyond
    band = SETTLING_BAND * abs(step)
    band = min_band if min_band > band else band  # max(band, min_band), as a select
    if ae > band:
        last_out = float(k)
    if k >= tail:
        ss_sum += err
        ss_n += 1.0
        if y < tail_min:
            tail_min = y
        if y > tail_max:
            tail_max = y
    return (sum_abs, sum_sq, ae, err * err, max_err, step_start_k, step_start_y, final,
            beyond_max, last_out, float(k), tail, ss_sum, ss_n, tail_min, tail_max,
            ref_value)  # fmt: skip


@njit(cache=True, inline="always")
def observe_at(acc, row, s, k, y, ref_value, dt):
    """Fold sample k of signal s (value y, reference ref_value) into accumulator row ``row``."""
    set_acc_row(acc, row, fold(k, y, ref_value, _MIN_BAND[s], _load_row(acc, row)))


@njit(cache=True, inline="always")
def fold_signal(a, s, k, y, ref_value):
    """:func:`fold` for signal s (0: r, 1: θ): the accumulators ``a`` after sample k.

    For a loop that carries a signal's accumulators as a tuple (in registers, not in memory):
    :func:`acc_row` before it, :func:`set_acc_row` after it.
    """
    return fold(k, y, ref_value, _MIN_BAND[s], a)


@njit(cache=True, inline="always")
def acc_row(acc, row):
    """Row ``row`` of an accumulator table as the tuple :func:`fold` takes."""
    return _load_row(acc, row)


@njit(cache=True, inline="always")
def set_acc_row(acc, row, a):
    """Write the tuple ``a`` of :func:`fold` into row ``row`` of an accumulator table."""
    (acc[row, 0], acc[row, 1], acc[row, 2], acc[row, 3], acc[row, 4], acc[row, 5], acc[row, 6],
     acc[row, 7], acc[row, 8], acc[row, 9], acc[row, 10], acc[row, 11], acc[row, 12],
     acc[row, 13], acc[row, 14], acc[row, 15], acc[row, 16]) = a  # fmt: skip


@njit(cache=True, inline="always")
def _load_row(acc, row):
    return (acc[row, 0], acc[row, 1], acc[row, 2], acc[row, 3], acc[row, 4], acc[row, 5],
            acc[row, 6], acc[row, 7], acc[row, 8], acc[row, 9], acc[row, 10], acc[row, 11],
            acc[row, 12], acc[row, 13], acc[row, 14], acc[row, 15], acc[row, 16])  # fmt: skip


@njit(cache=True, inline="always")
def observe_lane(acc, lanes, src, dst, s, ln, k, y, ref_value):
    """:func:`observe_at` on lane ``ln`` of a lane table, for a loop over lanes that vectorises.

    ``acc`` is 1-D and holds tables at offsets ``src`` and ``dst``: accumulator j of signal s of
    lane ln at ``offset + (s·ACC.size + j)·lanes + ln`` (:func:`lane_table`). The fold reads the
    table at ``src`` and writes the one at ``dst``: a caller that alternates two tables, with
    ``lanes`` and the offsets compile-time constants, gets a vector loop with no conditional
    store (every store is unconditional; a lane that stopped folds on, unread).
    ``src == dst`` folds in place.
    """
    i = src + s * ACC.size * lanes + ln
    a = fold(k, y, ref_value, _MIN_BAND[s], (
        acc[i], acc[i + lanes], acc[i + 2 * lanes], acc[i + 3 * lanes], acc[i + 4 * lanes],
        acc[i + 5 * lanes], acc[i + 6 * lanes], acc[i + 7 * lanes], acc[i + 8 * lanes],
        acc[i + 9 * lanes], acc[i + 10 * lanes], acc[i + 11 * lanes], acc[i + 12 * lanes],
        acc[i + 13 * lanes], acc[i + 14 * lanes], acc[i + 15 * lanes], acc[i + 16 * lanes],
    ))  # fmt: skip
    o = dst + s * ACC.size * lanes + ln
    (acc[o], acc[o + lanes], acc[o + 2 * lanes], acc[o + 3 * lanes], acc[o + 4 * lanes],
     acc[o + 5 * lanes], acc[o + 6 * lanes], acc[o + 7 * lanes], acc[o + 8 * lanes],
     acc[o + 9 * lanes], acc[o + 10 * lanes], acc[o + 11 * lanes], acc[o + 12 * lanes],
     acc[o + 13 * lanes], acc[o + 14 * lanes], acc[o + 15 * lanes],
     acc[o + 16 * lanes]) = a  # fmt: skip


@njit(cache=True, inline="always")
def lane_table(lanes):
    """Two lane tables of :func:`observe_lane`, at offsets 0 and ``lane_table_size(lanes)``."""
    return np.zeros(2 * lane_table_size(lanes))


@njit(cache=True, inline="always")
def lane_table_size(lanes):
    """Length of one lane table of :func:`observe_lane`."""
    return 2 * ACC.size * lanes


@njit(cache=True, inline="always")
def lane_to_rows(acc, lanes, src, ln, rows):
    """Copy lane ``ln`` of the lane table at ``src`` into ``rows`` (2, ACC.size) for finish."""
    for s in range(2):
        for j in range(ACC.size):
            rows[s, j] = acc[src + (s * ACC.size + j) * lanes + ln]


@njit(cache=True, inline="always")
def rows_to_lane(rows, acc, lanes, dst, ln):
    """Copy ``rows`` (2, ACC.size) of :func:`start_accumulators` into lane ``ln`` at ``dst``."""
    for s in range(2):
        for j in range(ACC.size):
            acc[dst + (s * ACC.size + j) * lanes + ln] = rows[s, j]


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
