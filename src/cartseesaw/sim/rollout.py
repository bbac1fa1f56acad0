"""The compiled rollout: the samples of :mod:`cartseesaw.sim.sample` in one numba loop.

A rollout is one run of a built-in controller (a kernel of
:mod:`cartseesaw.controllers.kernels`) on one rig with the ideal estimator. It calls the same
functions the interpreted engine calls per sample, so the two give the same trace bit for bit.
Metrics are folded in as it runs (:mod:`cartseesaw.sim.streaming`); a trace is kept only on
request, every ``every``-th sample. :func:`batch` runs many rollouts, one per row of its
structure-of-arrays inputs, in parallel with ``prange``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..controllers.kernels import controller_logs, controller_step
from ..plant import SEESAW, accelerations
from ..sensors import N_MEAS, N_NOISE, N_SENSOR_PARAMS, measure
from ..timing import MAX_ABS_ANGLE
from .model import (
    ACTUATOR,
    N_ACTUATOR_PARAMS,
    N_PLANT_PARAMS,
    advance_into,
    as_tuple,
    cart_force,
    friction_forces,
)
from .rigid import advance_rigid
from .sample import (
    ACT,
    WIRE,
    actuate,
    estimate_ideal,
    has_disturbance,
    hold_force,
    initial_actuation,
    record,
    rigid_ideal,
)
from .streaming import (
    ACC,
    STATUS_DIVERGED,
    STATUS_FELL,
    STATUS_NONFINITE,
    STATUS_OK,
    acc_row,
    closing_switches,
    extent,
    finish,
    fold_signal,
    ref_index,
    ref_walk,
    set_acc_row,
    start_accumulators,
    tally,
    tally_mode,
)


@njit(cache=True)
def rollout(
    code, params, state0, x0, rig, schedule, noise, p_noise, grid, period, logs, every, trace, out
):
    """Run one rollout; write its metrics into ``out`` and, if ``every`` > 0, its trace.

    Numba tuples group what belongs together.

    Parameters
    ----------
    code, params, state0
        The controller family, its parameter row (1, p) and initial state row (1, s).
    x0 : ndarray (nx,)
        The full initial state.
    rig : tuple (pp, pa, ps, pw)
        Plant, actuator, sensor and actuation vectors.
    schedule : tuple (ref_times, ref_rows, dist_times, dist_values)
        The reference breakpoints (R,) and rows (R, 5), the disturbance schedule.
    noise, p_noise : ndarray (n + 1, 2) or (1, 2)
        Pre-drawn measurement and pressure-sensor noise (one row of zeros: none).
    grid : tuple (dt, n_sub, n)
        Sample period [s], RK4 sub-steps, number of samples.
    period : float
        The seesaw period [s] (the steady window holds whole periods).
    logs : tuple (n_log, mode_col)
        Number of controller logs and the column of its ``mode`` log (-1: none).
    every, trace
        Keep rows 0, every, 2·every, … in ``trace`` (columns of ``sample.trace_offsets``).
    """
    ref_times, ref_rows, _, _ = schedule
    dt, _, n = grid
    n_log, _ = logs
    nx = x0.size
    acc = np.zeros((2, ACC.size))
    start_accumulators(acc, ref_times, ref_rows, n, dt, period)
    buffers = (
        x0.copy(),
        state0.copy(),
        np.empty((5, nx)),  # the RK4 stages and the stage state of advance_into
        np.zeros(N_MEAS),
        np.zeros(N_NOISE),
        np.zeros(2),
        np.zeros(4),
        np.zeros(max(n_log, 1)),
        np.zeros(3 if rig[3][WIRE.pneumatic] != 0.0 else 1),
        np.zeros(8),
        initial_actuation(rig[3]),
        acc,
        ref_rows[0].copy(),
    )
    _samples(code, params, rig, schedule, noise, p_noise, grid, logs, every, trace, buffers, out)


@njit(cache=True, _nrt=False)  # type: ignore[call-overload]  # a private njit option, not in the stubs
def _samples(code, params, rig, schedule, noise, p_noise, grid, logs, every, trace, buffers, out):
    """The sample loop of :func:`rollout`, on the arrays it allocated (``buffers``).

    Compiled without numba's reference counting: every array here is owned by the caller and
    outlives the call, and nothing here allocates. With it, the arrays handed to the inlined
    sample functions cost an atomic increment and decrement each per sample, about a third of
    the loop's time on the ideal rig.
    """
    pp, pa, ps, pw = rig
    ref_times, ref_rows, dist_times, dist_values = schedule
    dt, n_sub, n = grid
    n_log, mode_col = logs
    x, state, stages, y, noise_row, p_noise_row, x_hat, log_row, u, work, act, acc, ref = buffers
    k1 = stages[0]
    k2 = stages[1]
    k3 = stages[2]
    k4 = stages[3]
    xs = stages[4]
    nx = x.size
    # Constant vectors as tuples of scalars: loaded once, not per sample.
    pp_t = as_tuple(pp, N_PLANT_PARAMS)
    pa_t = as_tuple(pa, N_ACTUATOR_PARAMS)
    ps_t = as_tuple(ps, N_SENSOR_PARAMS)
    pneumatic = pw[WIRE.pneumatic] != 0.0
    limit = pw[WIRE.force_limit]
    delay = pw[WIRE.delay_steps] != 0.0
    rigid = rigid_ideal(x, pp, pa)
    has_dist = has_disturbance(dist_times, dist_values)
    q = pw[WIRE.adapter :]
    use_noise = noise.shape[0] > 1
    use_p = p_noise.shape[0] > 1
    friction_on = pa[ACTUATOR.friction_on] != 0.0
    ri = 0
    status = STATUS_OK
    t_stop = math.nan
    peak = 0.0
    effort = 0.0
    max_r = 0.0
    max_th = 0.0
    switches = 0.0
    active_count = 0.0
    prev_active = False
    acc_r = acc_row(acc, 0)  # the metrics' accumulators, carried in registers
    acc_th = acc_row(acc, 1)
    for k in range(n + 1):
        t = k * dt
        ri_now = ref_walk(ref_times, ri, t)
        if ri_now != ri:
            ri = ri_now
            for j in range(5):
                ref[j] = ref_rows[ri, j]
        # Copies, not views: a view per sample costs reference counting in the hot loop.
        if use_noise:
            noise_row[0] = noise[k, 0]
            noise_row[1] = noise[k, 1]
        if use_p:
            p_noise_row[0] = p_noise[k, 0]
            p_noise_row[1] = p_noise[k, 1]
        measure(x, noise_row, ps_t, y, t)
        estimate_ideal(y, x, x_hat)
        cmd = controller_step(
            code, params, state, 0, x_hat[0], x_hat[1], x_hat[2], x_hat[3], ref, t
        )
        if not math.isfinite(cmd):
            status = STATUS_NONFINITE
            t_stop = t
            break
        if pneumatic:
            actuate(cmd, x_hat[0], x_hat[1], x, p_noise_row, ps, pw, q, act, u, work)
        else:  # actuate()'s ideal branch; inlining all of actuate here costs ~30 % (refcounts)
            u[0], act[ACT.pending] = hold_force(cmd, limit, delay, act[ACT.pending])
        force = cart_force(x, u, pa_t)
        if n_log:
            controller_logs(code, params, state, 0, log_row)
        acc_r = fold_signal(acc_r, 0, k, x[0], ref[0])
        acc_th = fold_signal(acc_th, 1, k, x[2], ref[2])
        peak, effort, max_r, max_th = tally((peak, effort, max_r, max_th), force, x[0], x[2])
        if mode_col >= 0:
            switches, active_count, prev_active = tally_mode(
                switches, active_count, prev_active, k, n, log_row[mode_col] > 0.5
            )
        if every > 0 and k % every == 0:
            seal = friction_forces(x, pa)[0] if friction_on else math.nan
            record(
                trace, k // every, x, force, cmd, y, x_hat, u, log_row, n_log, act, pneumatic, seal
            )
        if k == n:
            break
        if rigid:  # advance_sample()'s choice, made once for the whole rollout
            advance_rigid(
                x, force, t, dt, n_sub, pp_t, dist_times, dist_values, has_dist, accelerations
            )
        else:
            advance_into(x, u, t, dt, n_sub, pp, pa, dist_times, dist_values, k1, k2, k3, k4, xs, x)
        finite = True
        for j in range(nx):
            if not math.isfinite(x[j]):
                finite = False
                break  # a scalar loop: a vector load of the x just stored stalls the store
        if not finite:
            status = STATUS_DIVERGED
            t_stop = t + dt
            break
        if abs(x[2]) >= MAX_ABS_ANGLE:
            status = STATUS_FELL
            t_stop = t + dt
            ref1 = ref_rows[ref_index(ref_times, (k + 1) * dt)]  # once, at the stop
            acc_r = fold_signal(acc_r, 0, k + 1, x[0], ref1[0])
            acc_th = fold_signal(acc_th, 1, k + 1, x[2], ref1[2])
            max_r, max_th = extent(max_r, max_th, x[0], x[2])
            if every > 0 and (k + 1) % every == 0:
                for j in range(nx):
                    trace[(k + 1) // every, j] = x[j]
            break
    switches = closing_switches(switches, status, mode_col >= 0, prev_active)
    set_acc_row(acc, 0, acc_r)
    set_acc_row(acc, 1, acc_th)
    finish(
        acc,
        dt,
        n,
        status,
        t_stop,
        peak,
        effort,
        max_r,
        max_th,
        pp[SEESAW.half_stroke],
        switches,
        active_count * dt,
        out,
    )


@njit(cache=True, parallel=True, nogil=True)
def _batch_parallel(
    code, params, state0, x0, rigs, schedule, noise, p_noise, grid, period, logs, every, traces, out
):
    pp, pa, ps, pw = rigs
    ref_times, ref_rows, ref_idx, dist_times, dist_values = schedule
    for i in prange(x0.shape[0]):
        rollout(
            code, params[i : i + 1], state0[i : i + 1], x0[i], (pp[i], pa[i], ps[i], pw[i]),
            (ref_times, ref_rows[ref_idx[i]], dist_times, dist_values), noise[i], p_noise[i],
            grid, period[i], logs, every, traces[i], out[i],
        )  # fmt: skip


@njit(cache=True, nogil=True)
def _batch_serial(
    code, params, state0, x0, rigs, schedule, noise, p_noise, grid, period, logs, every, traces, out
):
    pp, pa, ps, pw = rigs
    ref_times, ref_rows, ref_idx, dist_times, dist_values = schedule
    for i in range(x0.shape[0]):
        rollout(
            code, params[i : i + 1], state0[i : i + 1], x0[i], (pp[i], pa[i], ps[i], pw[i]),
            (ref_times, ref_rows[ref_idx[i]], dist_times, dist_values), noise[i], p_noise[i],
            grid, period[i], logs, every, traces[i], out[i],
        )  # fmt: skip


def batch(parallel: bool, *args: object) -> None:
    """Run the rollouts of a batch (the arguments of :func:`rollout`, one row per rollout)."""
    (_batch_parallel if parallel else _batch_serial)(*args)
