"""The fast batch kernel: lanes of rollouts in structure-of-arrays, FMA contraction on.

Each ``prange`` task advances :data:`LANES` rollouts together; the inner loops run over lanes,
so LLVM vectorises the plant and the integrator. It runs the same controller kernels
(:func:`cartseesaw.controllers.kernels.controller_step`), the same command path
(:func:`cartseesaw.sim.sample.hold_force`), the same RK4 stages
(:func:`cartseesaw.sim.rigid.rk4_rigid`) around the same Eq. (3)
(:func:`cartseesaw.plant.eq3_accelerations`) and the same streaming metrics as the exact
kernel, and the same measurement (:func:`cartseesaw.sensors.measure` on the same pre-drawn noise
tables, then :func:`cartseesaw.sim.sample.estimate_ideal`) and the same polynomial sin/cos
(:func:`cartseesaw.plant.fast_sincos`); only FMA contraction differs, so its metrics agree with
the exact kernel's to round-off. It covers the ideal rigid rig (no friction, the nonlinear
plant) with any sensors, set points and set-point sequences, disturbances, a computation delay,
and no traces; :func:`cartseesaw.sim.batch.simulate_batch` falls back to the exact kernel otherwise.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..controllers.kernels import controller_logs, controller_step
from ..plant import SEESAW, end_stop_contact, eq3_accelerations
from ..plant import fast_sincos as fast_sincos
from ..sensors import N_MEAS, N_NOISE, measure
from ..timing import MAX_ABS_ANGLE
from .model import ACTUATOR, disturbance_at
from .rigid import rk4_rigid
from .sample import estimate_ideal, hold_force
from .streaming import (
    ACC,
    STATUS_DIVERGED,
    STATUS_FELL,
    STATUS_NONFINITE,
    STATUS_OK,
    closing_switches,
    extent,
    finish,
    lane_table,
    lane_to_rows,
    observe_lane,
    ref_index,
    ref_walk,
    rows_to_lane,
    start_accumulators,
    tally,
    tally_mode,
)

LANES = 32
"""Rollouts advanced together by one prange task of the fast kernel."""
_TABLE = 2 * ACC.size * LANES
"""Offset of the second lane table of the metrics (:func:`cartseesaw.sim.streaming.lane_table`)."""


@njit(cache=True, inline="always")
def seesaw_tuple(pp):
    """The seesaw parameters :func:`acc_lane` takes, from a plant vector ``pp``."""
    return (
        pp[SEESAW.cart_mass], pp[SEESAW.gravity], pp[SEESAW.seesaw_inertia],
        pp[SEESAW.spring_stiffness], pp[SEESAW.seesaw_weight] * pp[SEESAW.pivot_offset],
        pp[SEESAW.pivot_damping], pp[SEESAW.half_stroke], pp[SEESAW.end_stops],
        pp[SEESAW.end_stop_stiffness], pp[SEESAW.end_stop_damping],
    )  # fmt: skip


N_SEESAW_LANE = 10
"""Entries of :func:`seesaw_tuple`: the rows of a per-lane seesaw table."""


@njit(cache=True, inline="always", fastmath={"contract"})
def acc_lane(r, rd, th, thd, force, tau_d, p):
    """:func:`cartseesaw.plant.accelerations` with :func:`fast_sincos`, for a loop over lanes.

    ``p = (M, g, J, k, W·l, c, r_max, stops, k_s, c_s)``, one lane's seesaw parameters.
    """
    m, g, jj, kk, wl, cp, rmax, stops, k_stop, c_stop = p
    sn, cs = fast_sincos(th)
    f_total = force + end_stop_contact(r, rd, rmax, stops, k_stop, c_stop)
    return eq3_accelerations(r, rd, th, thd, sn, cs, f_total, tau_d, m, g, jj, kk, wl, cp)


@njit(cache=True, inline="always")
def _observe_lanes(acc, src, dst, k, r, th, r_ref, th_ref):
    # the streaming metrics of sample k for every lane: one vector loop
    for ln in range(LANES):
        observe_lane(acc, LANES, src, dst, 0, ln, k, r[ln], r_ref[ln])
        observe_lane(acc, LANES, src, dst, 1, ln, k, th[ln], th_ref[ln])


@njit(cache=True, inline="always")
def load_at(t, dist_times, dist_values, has_dist):
    """(load torque, cart push) at ``t``: rigid.advance_rigid's schedule lookup, for all lanes."""
    if not has_dist:
        return 0.0, 0.0
    return disturbance_at(t, dist_times, dist_values)


@njit(cache=True, inline="always")
def lane_refs(t, ri, ref_times, ref_rows, ref_idx, a0, refs):
    """Move the lanes' reference rows to the one in force at ``t``; (its index, whether it moved).

    The row ``np.searchsorted(ref_times, t, "right") - 1`` finds, walked on from row ``ri``;
    lane ``ln`` of a block starting at rollout ``a0`` reads ``ref_rows[ref_idx[a0 + ln]]`` into
    ``refs[ln]`` (5 columns). The lane kernels call it once a sample, with ``t`` increasing.
    """
    ri_now = ref_walk(ref_times, ri, t)
    if ri_now != ri:
        for ln in range(refs.shape[0]):
            for j in range(5):
                refs[ln, j] = ref_rows[ref_idx[a0 + ln], ri_now, j]
    return ri_now, ri_now != ri


_N_VEC = 29
"""Lane vectors of a block of the fast kernel (rows of one table, :func:`_vectors`)."""


@njit(cache=True, inline="always")
def _vectors(vec):
    # the rows of a block's table of lane vectors, in the order _block unpacks them
    return (vec[0], vec[1], vec[2], vec[3], vec[4], vec[5], vec[6], vec[7], vec[8], vec[9], vec[10],
            vec[11], vec[12], vec[13], vec[14], vec[15], vec[16], vec[17], vec[18],
            vec[19], vec[20], vec[21], vec[22], vec[23], vec[24], vec[25], vec[26],
            vec[27], vec[28])  # fmt: skip


@njit(cache=True, parallel=True, nogil=True, fastmath={"contract"}, error_model="numpy")
def batch_fast(code, params, state0, x0, rig, schedule, noise, grid, flags, period, logs, out):
    """Run ``x0.shape[0]`` rollouts (a multiple of :data:`LANES`); write their metrics rows.

    The arguments are those of :func:`cartseesaw.sim.rollout.batch`, without the traces:
    ``rig = (pp, pa, ps)``, ``schedule = (ref_times, ref_rows, ref_idx, dist_times,
    dist_values)`` with rollout i reading ``ref_rows[ref_idx[i]]``, ``noise`` (N, n + 1, 2) or
    (N, 1, 2) (none), ``flags = (delay, sensed, has_dist)``: a one-sample computation delay,
    sensors that are not ideal (measure every sample), a disturbance schedule.
    """
    n_log = logs[0]
    n_blocks = x0.shape[0] // LANES
    for b in prange(n_blocks):
        a0 = b * LANES
        vec = np.zeros((_N_VEC, LANES))  # every lane vector of the block, one row each
        bits = np.zeros((2, LANES), dtype=np.bool_)
        work = (state0[a0 : a0 + LANES].copy(), np.empty((LANES, 5)), np.empty(5), np.zeros(4),
                np.zeros(N_MEAS), np.zeros(N_NOISE), np.zeros(4), np.zeros(max(n_log, 1)),
                lane_table(LANES), np.zeros((2, ACC.size)))  # fmt: skip
        _block(a0, code, params, x0, rig, schedule, noise, grid, flags, period, logs, out,
               _vectors(vec), (bits[0], bits[1]), work)  # fmt: skip


@njit(cache=True, nogil=True, fastmath={"contract"}, error_model="numpy", _nrt=False)  # type: ignore[call-overload]  # a private njit option, not in the stubs
def _block(a0, code, params, x0, rig, schedule, noise, grid, flags, period, logs, out, vec, bits,
           work):  # fmt: skip
    """Rollouts a0 … a0 + LANES - 1 of :func:`batch_fast`, on the arrays it allocated.

    Compiled without numba's reference counting (as :func:`cartseesaw.sim.rollout._samples`):
    with it, every array handed to an inlined kernel inside a loop over lanes costs an atomic
    increment and decrement per lane, which also keeps the loop from vectorising.
    """
    pp, pa, ps = rig
    ref_times, ref_rows, ref_idx, dist_times, dist_values = schedule
    dt, n_sub, n = grid
    delay, sensed, has_dist = flags
    n_log, mode_col = logs
    use_noise = noise.shape[1] > 1
    h = dt / n_sub
    (r, rd, th, thd, m, g, jj, kk, wl, cp, rmax, stops, k_stop, c_stop, lim, mode, cmd, force,
     pending, r_ref, th_ref, status, t_stop, peak, effort, max_r, max_th, switches,
     active_count) = vec  # fmt: skip
    alive, prev_active = bits
    state, refs, ref, xl, y, noise_row, x_hat, log_row, acc, tmp = work
    prm = params[a0 : a0 + LANES]
    for ln in range(LANES):
        alive[ln] = True
        t_stop[ln] = math.nan
    for ln in range(LANES):
        i = a0 + ln
        r[ln] = x0[i, 0]
        rd[ln] = x0[i, 1]
        th[ln] = x0[i, 2]
        thd[ln] = x0[i, 3]
        (m[ln], g[ln], jj[ln], kk[ln], wl[ln], cp[ln], rmax[ln], stops[ln], k_stop[ln],
         c_stop[ln]) = seesaw_tuple(pp[i])  # fmt: skip
        lim[ln] = pa[i, ACTUATOR.force_limit]
        for j in range(5):
            refs[ln, j] = ref_rows[ref_idx[i], 0, j]
        start_accumulators(tmp, ref_times, ref_rows[ref_idx[i]], n, dt, period[i])
        r_ref[ln] = refs[ln, 0]
        th_ref[ln] = refs[ln, 2]
        rows_to_lane(tmp, acc, LANES, 0, ln)
    n_alive = LANES
    ri = 0
    same_ref = True  # every lane reads one reference table: one row for all
    for ln in range(LANES):
        if ref_idx[a0 + ln] != ref_idx[a0]:
            same_ref = False
    for j in range(5):
        ref[j] = refs[0, j]
    for k in range(n + 1):
        t = k * dt
        ri, moved = lane_refs(t, ri, ref_times, ref_rows, ref_idx, a0, refs)
        if moved:
            for ln in range(LANES):
                r_ref[ln] = refs[ln, 0]
                th_ref[ln] = refs[ln, 2]
            for j in range(5):
                ref[j] = refs[0, j]
        # measure, estimate and the controller kernel, per lane
        if sensed or not same_ref:
            for ln in range(LANES):
                if not alive[ln]:
                    continue
                i = a0 + ln
                if not same_ref:
                    for j in range(5):
                        ref[j] = refs[ln, j]
                if sensed:
                    xl[0] = r[ln]
                    xl[1] = rd[ln]
                    xl[2] = th[ln]
                    xl[3] = thd[ln]
                    if use_noise:
                        noise_row[0] = noise[i, k, 0]
                        noise_row[1] = noise[i, k, 1]
                    measure(xl, noise_row, ps[i], y, t)
                    estimate_ideal(y, xl, x_hat)
                    cmd[ln] = controller_step(
                        code, prm, state, ln, x_hat[0], x_hat[1], x_hat[2], x_hat[3], ref, t
                    )
                else:  # ideal sensors: the estimate is the state
                    cmd[ln] = controller_step(
                        code, prm, state, ln, r[ln], rd[ln], th[ln], thd[ln], ref, t
                    )
        else:  # ideal sensors, one reference: every lane, the dead ones too (unread)
            for ln in range(LANES):
                cmd[ln] = controller_step(
                    code, prm, state, ln, r[ln], rd[ln], th[ln], thd[ln], ref, t
                )
        if mode_col >= 0:
            for ln in range(LANES):
                controller_logs(code, prm, state, ln, log_row)
                mode[ln] = log_row[mode_col]
        # a non-finite command stops its lane (rare: found by a vector test first)
        bad = False
        for ln in range(LANES):
            bad |= alive[ln] & (not math.isfinite(cmd[ln]))
        if bad:
            for ln in range(LANES):
                if alive[ln] and not math.isfinite(cmd[ln]):
                    alive[ln] = False
                    n_alive -= 1
                    status[ln] = STATUS_NONFINITE
                    t_stop[ln] = t
                    force[ln] = 0.0
                    stopped = (status[ln], t_stop[ln], switches[ln], prev_active[ln])
                    before = 0 if k % 2 == 0 else _TABLE  # the table sample k reads
                    _finish_lane(acc, before, ln, tmp, dt, n, stopped, peak[ln], effort[ln],
                                 max_r[ln], max_th[ln], active_count[ln], mode_col,
                                 out[a0 + ln], pp[a0 + ln, SEESAW.half_stroke])  # fmt: skip
        # held force and metrics of sample k: vector loops over lanes, no lane masked (a
        # lane that stopped wrote its metrics then; what it folds on is never read)
        for ln in range(LANES):
            force[ln], pending[ln] = hold_force(cmd[ln], lim[ln], delay, pending[ln])
        if k % 2 == 0:  # sample k reads one table and writes the other: no lane masked
            _observe_lanes(acc, 0, _TABLE, k, r, th, r_ref, th_ref)
        else:
            _observe_lanes(acc, _TABLE, 0, k, r, th, r_ref, th_ref)
        for ln in range(LANES):
            peak[ln], effort[ln], max_r[ln], max_th[ln] = tally(
                (peak[ln], effort[ln], max_r[ln], max_th[ln]), force[ln], r[ln], th[ln]
            )
        if mode_col >= 0:
            for ln in range(LANES):
                switches[ln], active_count[ln], prev_active[ln] = tally_mode(
                    switches[ln], active_count[ln], prev_active[ln], k, n, mode[ln] > 0.5
                )
        if k == n or n_alive == 0:
            break
        # RK4 over lanes (the stages of advance_rigid)
        for sub in range(n_sub):
            ts = t + sub * h
            tau1, push1 = load_at(ts, dist_times, dist_values, has_dist)
            tau2, push2 = load_at(ts + 0.5 * h, dist_times, dist_values, has_dist)
            tau4, push4 = load_at(ts + h, dist_times, dist_values, has_dist)
            for ln in range(LANES):
                f = force[ln]
                p = (m[ln], g[ln], jj[ln], kk[ln], wl[ln], cp[ln], rmax[ln], stops[ln],
                     k_stop[ln], c_stop[ln])  # fmt: skip
                r[ln], rd[ln], th[ln], thd[ln] = rk4_rigid(
                    r[ln], rd[ln], th[ln], thd[ln], h, f + push1, tau1, f + push2, tau2,
                    f + push4, tau4, acc_lane, p,
                )  # fmt: skip
        bad = False
        for ln in range(LANES):
            fin = (math.isfinite(r[ln]) & math.isfinite(rd[ln]) & math.isfinite(th[ln])
                   & math.isfinite(thd[ln]))  # fmt: skip
            bad |= alive[ln] & ((not fin) | (abs(th[ln]) >= MAX_ABS_ANGLE))
        for ln in range(LANES if bad else 0):  # rare: a lane stopped
            if not alive[ln]:
                continue
            if not (math.isfinite(r[ln]) and math.isfinite(rd[ln]) and math.isfinite(th[ln])
                    and math.isfinite(thd[ln])):  # fmt: skip
                alive[ln] = False
                n_alive -= 1
                status[ln] = STATUS_DIVERGED
                t_stop[ln] = t + dt
                latest = _TABLE if k % 2 == 0 else 0  # the table sample k wrote
                stopped = (status[ln], t_stop[ln], switches[ln], prev_active[ln])
                _finish_lane(acc, latest, ln, tmp, dt, n, stopped, peak[ln], effort[ln],
                             max_r[ln], max_th[ln], active_count[ln], mode_col, out[a0 + ln],
                             pp[a0 + ln, SEESAW.half_stroke])  # fmt: skip
            elif abs(th[ln]) >= MAX_ABS_ANGLE:
                alive[ln] = False
                n_alive -= 1
                status[ln] = STATUS_FELL
                t_stop[ln] = t + dt
                row = ref_rows[ref_idx[a0 + ln], ref_index(ref_times, (k + 1) * dt)]
                latest = _TABLE if k % 2 == 0 else 0  # the table sample k wrote
                observe_lane(acc, LANES, latest, latest, 0, ln, k + 1, r[ln], row[0])
                observe_lane(acc, LANES, latest, latest, 1, ln, k + 1, th[ln], row[2])
                max_r[ln], max_th[ln] = extent(max_r[ln], max_th[ln], r[ln], th[ln])
                stopped = (status[ln], t_stop[ln], switches[ln], prev_active[ln])
                _finish_lane(acc, latest, ln, tmp, dt, n, stopped, peak[ln], effort[ln],
                             max_r[ln], max_th[ln], active_count[ln], mode_col, out[a0 + ln],
                             pp[a0 + ln, SEESAW.half_stroke])  # fmt: skip
        if n_alive == 0:
            break
    last = _TABLE if k % 2 == 0 else 0  # the table the last sample wrote
    for ln in range(LANES):
        if status[ln] == STATUS_OK:  # a lane that stopped wrote its row then
            done = (status[ln], t_stop[ln], switches[ln], prev_active[ln])
            _finish_lane(acc, last, ln, tmp, dt, n, done, peak[ln], effort[ln], max_r[ln],
                         max_th[ln], active_count[ln], mode_col, out[a0 + ln],
                         pp[a0 + ln, SEESAW.half_stroke])  # fmt: skip


@njit(cache=True, inline="always")
def _finish_lane(acc, src, ln, rows, dt, n, stop, peak, effort, max_r, max_th, active_count,
                 mode_col, out, half):  # fmt: skip
    """The metrics row of lane ``ln`` (its lane of the table at ``src``, then :func:`finish`)."""
    status, t_stop, switches, prev_active = stop
    switches = closing_switches(switches, status, mode_col >= 0, prev_active)
    lane_to_rows(acc, LANES, src, ln, rows)
    finish(rows, dt, n, int(status), t_stop, peak, effort, max_r, max_th, half, switches,
           active_count * dt, out)  # fmt: skip
