"""The fast batch kernel of the pneumatic rig: whole rollouts in lanes.

:func:`batch_pneumatic` is :func:`cartseesaw.sim.fast.batch_fast` for the pneumatic rig with
friction on the nonlinear plant (13 states): each ``prange`` task runs :data:`LANES` rollouts,
their states the columns of a structure-of-arrays table. Per sample it runs, lane by lane, the
functions of the exact sample (:mod:`cartseesaw.sim.sample`): :func:`~cartseesaw.sensors.measure`
on the same pre-drawn noise tables, :func:`~cartseesaw.sim.sample.estimate_ideal`, the
controller kernel, :func:`~cartseesaw.sim.sample.actuate` (saturation, the force-to-valve
adapter with the pressure sensors, the tube delay line, the computation delay),
:func:`~cartseesaw.sim.model.cart_force`, :func:`~cartseesaw.sim.model.stage_inputs` and the
streaming metrics; then advances the whole block by
:func:`cartseesaw.sim.fast_pneumatic.rk4_lanes`, the RK4 of ``advance_into`` over lanes.

The lanes of a block share the actuator vector ``pa`` (the caller groups rollouts by it,
:func:`cartseesaw.sim.batch.simulate_batch`); the seesaw's parameters (cart mass, spring, ...)
are per lane. It computes in the exact kernel's arithmetic (libm's ``exp``, no FMA contraction),
so its metrics equal the exact kernel's bit for bit (docs/batch.md).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..controllers.kernels import controller_logs, controller_step
from ..plant import SEESAW
from ..sensors import N_MEAS, N_NOISE, measure
from ..timing import MAX_ABS_ANGLE
from .fast import LANES, N_SEESAW_LANE, lane_refs
from .fast_pneumatic import N_STATES, rk4_lanes, seesaw_columns
from .model import N_ACTUATOR_PARAMS, as_tuple, cart_force, stage_inputs
from .sample import WIRE, actuate, estimate_ideal, initial_actuation
from .streaming import (
    ACC,
    STATUS_DIVERGED,
    STATUS_FELL,
    STATUS_NONFINITE,
    closing_switches,
    extent,
    finish,
    observe_at,
    ref_index,
    start_accumulators,
    tally,
    tally_mode,
)


@njit(cache=True, parallel=True, nogil=True)
def batch_pneumatic(
    code, params, state0, x0, rig, schedule, noise, p_noise, grid, flags, period, logs, out
):
    """Run ``x0.shape[0]`` pneumatic rollouts (a multiple of :data:`LANES`); write their metrics.

    The arguments are those of :func:`cartseesaw.sim.rollout.batch` without the traces, with
    ``rig = (pp, pa, ps, pw)`` where the rows of ``pa`` are equal within each block of
    :data:`LANES` rollouts, ``x0`` (N, 13), ``flags = (has_dist,)``.
    """
    for b in prange(x0.shape[0] // LANES):
        _block(
            b * LANES, code, params, state0, x0, rig, schedule, noise, p_noise, grid, flags,
            period, logs, out,
        )  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def _block(a0, code, params, state0, x0, rig, schedule, noise, p_noise, grid, flags, period, logs,
           out):  # fmt: skip
    """The :data:`LANES` rollouts from row ``a0``: one prange task of :func:`batch_pneumatic`.

    Its own function, not inlined into the parallel loop: numba's array analysis of a prange
    body fails on the inlined RK4 stages.
    """
    pp, pa, ps, pw = rig
    ref_times, ref_rows, ref_idx, dist_times, dist_values = schedule
    dt, n_sub, n = grid
    (has_dist,) = flags
    n_log, mode_col = logs
    use_noise = noise.shape[1] > 1
    use_p = p_noise.shape[1] > 1
    prm = params[a0 : a0 + LANES]
    state = state0[a0 : a0 + LANES].copy()
    pat = as_tuple(pa[a0], N_ACTUATOR_PARAMS)
    x = np.empty((N_STATES, LANES))
    seesaw = np.empty((N_SEESAW_LANE, LANES))
    w = np.zeros((3, LANES))
    work = np.empty((5, N_STATES, LANES))
    acts = np.empty((LANES, initial_actuation(pw[a0]).size))
    mode = np.zeros(LANES)
    refs = np.empty((LANES, 5))
    ref = np.empty(5)
    xl = np.empty(N_STATES)
    y = np.zeros(N_MEAS)
    noise_row = np.zeros(N_NOISE)
    p_noise_row = np.zeros(2)
    x_hat = np.zeros(4)
    u = np.zeros(3)
    scratch = np.zeros(8)
    log_row = np.zeros(max(n_log, 1))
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
    acc = np.zeros((2 * LANES, ACC.size))
    tmp = np.zeros((2, ACC.size))
    for ln in range(LANES):
        i = a0 + ln
        for j in range(N_STATES):
            x[j, ln] = x0[i, j]
        seesaw_columns(pp[i], seesaw, ln)
        acts[ln] = initial_actuation(pw[i])
        for j in range(5):
            refs[ln, j] = ref_rows[ref_idx[i], 0, j]
        start_accumulators(tmp, ref_times, ref_rows[ref_idx[i]], n, dt, period[i])
        for s in range(2):
            for j in range(ACC.size):
                acc[2 * ln + s, j] = tmp[s, j]
    n_alive = LANES
    ri = 0
    for k in range(n + 1):
        t = k * dt
        ri, _ = lane_refs(t, ri, ref_times, ref_rows, ref_idx, a0, refs)
        # the sample of rollout._samples, lane by lane
        for ln in range(LANES):
            if not alive[ln]:
                continue
            i = a0 + ln
            for j in range(5):
                ref[j] = refs[ln, j]
            for j in range(N_STATES):
                xl[j] = x[j, ln]
            if use_noise:
                noise_row[0] = noise[i, k, 0]
                noise_row[1] = noise[i, k, 1]
            if use_p:
                p_noise_row[0] = p_noise[i, k, 0]
                p_noise_row[1] = p_noise[i, k, 1]
            measure(xl, noise_row, ps[i], y, t)
            estimate_ideal(y, xl, x_hat)
            c = controller_step(
                code, prm, state, ln, x_hat[0], x_hat[1], x_hat[2], x_hat[3], ref, t
            )
            if not math.isfinite(c):
                alive[ln] = False
                n_alive -= 1
                status[ln] = STATUS_NONFINITE
                t_stop[ln] = t
                continue
            actuate(
                c, x_hat[0], x_hat[1], xl, p_noise_row, ps[i], pw[i], pw[i, WIRE.adapter :],
                acts[ln], u, scratch,
            )  # fmt: skip
            f = cart_force(xl, u, pat)
            w[0, ln], w[1, ln], w[2, ln] = stage_inputs(u[0], u[1], u[2], pat)
            if n_log:
                controller_logs(code, prm, state, ln, log_row)
                if mode_col >= 0:
                    mode[ln] = log_row[mode_col]
            observe_at(acc, 2 * ln, 0, k, xl[0], ref[0], dt)
            observe_at(acc, 2 * ln + 1, 1, k, xl[2], ref[2], dt)
            peak[ln], effort[ln], max_r[ln], max_th[ln] = tally(
                (peak[ln], effort[ln], max_r[ln], max_th[ln]), f, xl[0], xl[2]
            )
            if mode_col >= 0:
                switches[ln], active_count[ln], prev_active[ln] = tally_mode(
                    switches[ln], active_count[ln], prev_active[ln], k, n, mode[ln] > 0.5
                )
        if k == n or n_alive == 0:
            break
        rk4_lanes(
            x, w, t, dt, n_sub, pat, seesaw, False, dist_times, dist_values, has_dist, work
        )  # fmt: skip
        for ln in range(LANES):
            if not alive[ln]:
                continue
            finite = True
            for j in range(N_STATES):
                if not math.isfinite(x[j, ln]):
                    finite = False
            if not finite:
                alive[ln] = False
                n_alive -= 1
                status[ln] = STATUS_DIVERGED
                t_stop[ln] = t + dt
            elif abs(x[2, ln]) >= MAX_ABS_ANGLE:
                alive[ln] = False
                n_alive -= 1
                status[ln] = STATUS_FELL
                t_stop[ln] = t + dt
                row = ref_rows[ref_idx[a0 + ln], ref_index(ref_times, (k + 1) * dt)]
                observe_at(acc, 2 * ln, 0, k + 1, x[0, ln], row[0], dt)
                observe_at(acc, 2 * ln + 1, 1, k + 1, x[2, ln], row[2], dt)
                max_r[ln], max_th[ln] = extent(max_r[ln], max_th[ln], x[0, ln], x[2, ln])
        if n_alive == 0:
            break
    for ln in range(LANES):
        i = a0 + ln
        switches[ln] = closing_switches(switches[ln], status[ln], mode_col >= 0, prev_active[ln])
        for s in range(2):
            for j in range(ACC.size):
                tmp[s, j] = acc[2 * ln + s, j]
        finish(
            tmp, dt, n, int(status[ln]), t_stop[ln], peak[ln], effort[ln], max_r[ln],
            max_th[ln], pp[i, SEESAW.half_stroke], switches[ln], active_count[ln] * dt,
            out[i],
        )  # fmt: skip
