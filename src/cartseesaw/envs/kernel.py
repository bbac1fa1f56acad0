"""The environments' step: the engine's sample functions around a policy's action, for N envs.

One call of :func:`step_all` advances every environment of a vector env by one step (``repeat``
samples with the action held), in parallel over the environments. Each sample is the one the
engine runs (:mod:`cartseesaw.sim.sample`): the action's force command goes through
:func:`~cartseesaw.sim.sample.actuate` (saturation, force adapter, tube delay line,
computation delay), :func:`~cartseesaw.sim.sample.advance_sample_compiled` moves the rig over
the sample, and :func:`~cartseesaw.sensors.measure` with
:func:`~cartseesaw.sim.sample.estimate_ideal` give the next sample's measurement and estimate.
So an episode driven by a controller equals ``simulate`` with that controller. On the ideal
rig, :func:`_step_lanes` (``kernel="fast"``, the default there) runs the same sample for
:data:`LANES` environments at once, each stage a
loop over them that LLVM vectorises, in the style of :func:`cartseesaw.sim.fast.batch_fast`.
The per-env sample is four functions, :func:`command`, :func:`drive` (the command path and the
reward term), the state-step, :func:`sense` (measurement, estimate, episode ends) and
:func:`finish` (observation and results), which the pneumatic rig's lane path
(:mod:`cartseesaw.envs.kernel_pneumatic`) calls around its own state-step.

Row ``i`` of every table belongs to environment ``i``: its rig (the ``pp, pa, ps, pw`` vectors
of :mod:`cartseesaw.sim.model` and :mod:`cartseesaw.sim.sample`), its full state, actuation
state, sample counter, reference schedule and disturbance schedule, and its pages of pre-drawn
measurement noise (:data:`NOISE_PAGE` samples each; the Python side refills them from the
environment's own generator, so the noise is the stream ``simulate`` draws for the same seed).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..layout import declare
from ..plant import SEESAW
from ..sensors import N_MEAS, N_NOISE, measure
from ..sim.fast import acc_lane, seesaw_tuple
from ..sim.model import ACTUATOR, ACTUATOR_PNEUMATIC, cart_force, disturbance_at
from ..sim.rigid import rk4_rigid
from ..sim.sample import (
    ACT,
    N_INPUTS_MAX,
    WIRE,
    actuate,
    advance_sample_compiled,
    estimate_ideal,
    hold_force,
    pass_valves,
)

ENV = declare(
    "EnvVector",
    "dt",
    "n_sub",
    "repeat",
    "n_samples",
    "angle_limit",
    "valves",
    "v_max",
    "obs_mode",
    "prev_action",
    ("q", 4),
    "r_weight",
    "penalty",
    "use_noise",
    "use_p_noise",
    ("bound", 4),
    "lanes",
    "measured",
    "delayed",
    "fixed_ref",
    "chunk",
)
"""Layout of the settings vector ``cfg``: sample period [s], RK4 sub-steps, samples per step,
samples per episode, the fall-over angle [rad], valve action (1.0) or force action, the valve
voltage range [V], the observation mode (:data:`OBS_MODES`), previous action observed (1.0), the
reward weights Q (4) and R, the termination penalty, noise on (1.0) for the sensors and for the
pressure sensors, the observation box half-widths of r [m], ṙ [m/s], θ [rad], θ̇ [rad/s], then
which lane kernel runs (1.0: :func:`_step_lanes`; 2.0: the pneumatic rig's lane path,
:mod:`cartseesaw.envs.kernel_pneumatic`; 0.0: none, :func:`_step_block`), whether
:func:`_step_lanes` measures (1.0: the observation reads the measurement or the estimate;
otherwise it leaves ``y`` and ``x_hat`` as they were, as nothing in the ideal rig's step reads
them), whether the force is held one sample (a computation delay: otherwise the lane kernel
neither reads nor writes ``act``), whether every env's reference is its rig's (1.0: the set
point of each pool row, not drawn per episode), and the lane blocks one parallel task steps."""

OBS_MODES = ("state", "estimate", "sensors")
"""Observation modes: the true state, the ideal estimator's estimate, the two sensor readings."""
NOISE_PAGE = 256
"""Samples of pre-drawn noise per page; each environment holds two pages (a ring)."""
BLOCK = 32
"""Environments one parallel task of the exact kernel steps in turn, its scratch allocated once."""
LANES = 64
"""Environments the lane kernel advances together: its inner loops run over them (SIMD)."""
REF_COLS = 5
"""Columns of a reference row: r*, ṙ*, θ*, θ̇*, τ* (``AbstractController.step``'s reference)."""


@njit(cache=True, inline="always")
def _ref_row(ref_t, i, ri, t):
    """Row ``ri`` on: the index of env ``i``'s reference row in force at ``t`` (breakpoint <= t)."""
    while ri + 1 < ref_t.shape[1] and ref_t[i, ri + 1] <= t:
        ri += 1
    return ri


@njit(cache=True, inline="always")
def _bounded(v, bound):
    """(``v`` clipped to ±``bound``, NaN to 0; whether ``v`` was inside): one observation entry."""
    inside = abs(v) <= bound
    clipped = min(max(v, -bound), bound) if math.isfinite(v) else 0.0
    return (v if inside else clipped), inside


@njit(cache=True, inline="always")
def _observe(i, x, x_hat, y, ref_rows, rr, prev, na, cfg, obs):
    """Write environment ``i``'s observation; whether it was inside the box (before clipping).

    The set point is row ``rr`` of ``ref_rows[i]``, read in place (a view of the row would count
    a reference on the shared table, an atomic operation the threads contend for).
    """
    mode = int(cfg[ENV.obs_mode])
    c = 0
    inside = True
    if mode == 2:
        for j in range(N_MEAS):
            obs[i, c], ok = _bounded(y[j], cfg[ENV.bound + 2 * j])
            inside = inside and ok
            c += 1
    else:
        for j in range(4):
            obs[i, c], ok = _bounded(x[j] if mode == 0 else x_hat[j], cfg[ENV.bound + j])
            inside = inside and ok
            c += 1
    obs[i, c] = ref_rows[i, rr, 0]
    obs[i, c + 1] = ref_rows[i, rr, 2]
    c += 2
    if cfg[ENV.prev_action] != 0.0:
        for j in range(na):
            obs[i, c + j] = prev[i, j]
    return inside


@njit(cache=True)
def reset_obs(i, x, act0, act, x_hat, y, prev, k, ri, ps, noise, ref_t, ref_rows, cfg, obs):
    """Start environment ``i`` at sample 0: its actuation state, first measurement, observation.

    ``x[i]`` holds the initial full state and ``act0`` the rig's initial actuation state
    (:func:`~cartseesaw.sim.sample.initial_actuation`); the noise page 0 is loaded.
    """
    act[i, :] = 0.0
    act[i, : act0.size] = act0
    k[i] = 0
    ri[i] = 0
    for j in range(prev.shape[1]):
        prev[i, j] = 0.0
    xi = x[i].copy()
    yi = np.zeros(N_MEAS)
    xh = np.zeros(4)
    nrow = np.zeros(N_NOISE)
    if cfg[ENV.use_noise] != 0.0:
        nrow[0] = noise[i, 0, 0]
        nrow[1] = noise[i, 0, 1]
    measure(xi, nrow, ps[i], yi, 0.0)
    estimate_ideal(yi, xi, xh)
    for j in range(N_MEAS):
        y[i, j] = yi[j]
    for j in range(4):
        x_hat[i, j] = xh[j]
    _observe(i, xi, xh, yi, ref_rows, 0, prev, prev.shape[1], cfg, obs)


@njit(cache=True, inline="always")
def command(a, i, valves, v_max, force_limit):
    """(valve voltage A, B [V], force command [N]) of env ``i``'s action, clipped to ±1."""
    if valves:
        v_a = 0.5 * v_max * (1.0 + min(max(a[i, 0], -1.0), 1.0))
        v_b = 0.5 * v_max * (1.0 + min(max(a[i, 1], -1.0), 1.0))
        return v_a, v_b, 0.0
    return 0.0, 0.0, min(max(a[i, 0], -1.0), 1.0) * force_limit


@njit(cache=True, inline="always")
def drive(i, kk, rr, cmd3, xi, xh, acti, u, work, prow, p_noise, psi, pai, pwi, q, ref_rows, cfg):
    """The first half of env ``i``'s sample ``kk``: the actuator input into ``u``.

    ``cmd3`` is :func:`command`'s triple. The valve action passes the delay line, the force
    action :func:`~cartseesaw.sim.sample.actuate`. Returns (force on the cart [N], the sample's
    reward term dt·(eᵀQe + R(F − τ*)²), ``e`` the state's error to reference row ``rr``).
    """
    v_a, v_b, cmd = cmd3
    if cfg[ENV.use_p_noise] != 0.0:
        ring = p_noise.shape[1]
        prow[0] = p_noise[i, kk % ring, 0]
        prow[1] = p_noise[i, kk % ring, 1]
    if cfg[ENV.valves] != 0.0:
        pass_valves(v_a, v_b, pwi[WIRE.v_reg], pwi, acti, u)
    else:
        actuate(cmd, xh[0], xh[1], xi, prow, psi, pwi, q, acti, u, work)
    force = cart_force(xi, u, pai)
    e = 0.0
    for j in range(4):
        d = xi[j] - ref_rows[i, rr, j]
        e += cfg[ENV.q + j] * d * d
    df = force - ref_rows[i, rr, 4]
    return force, cfg[ENV.dt] * (e + cfg[ENV.r_weight] * df * df)


@njit(cache=True, inline="always")
def sense(i, kk, xi, nrow, noise, psi, yi, xh, half, cfg):
    """The second half of env ``i``'s sample, after the advance, at sample ``kk``.

    Its measurement and estimate into ``yi`` and ``xh``; returns (terminated: not finite,
    fallen over or at the end stop; truncated: the time limit).
    """
    if cfg[ENV.use_noise] != 0.0:
        ring = noise.shape[1]
        nrow[0] = noise[i, kk % ring, 0]
        nrow[1] = noise[i, kk % ring, 1]
    measure(xi, nrow, psi, yi, kk * cfg[ENV.dt])
    estimate_ideal(yi, xi, xh)
    finite = True
    for j in range(xi.size):
        if not math.isfinite(xi[j]):
            finite = False
    if not finite or abs(xi[2]) >= cfg[ENV.angle_limit] or abs(xi[0]) >= half:
        return True, False
    return False, kk >= int(cfg[ENV.n_samples])


@njit(cache=True, inline="always")
def finish(i, a, kk, rr, cost, terminated, truncated, xi, xh, yi, prev, ref_t, ref_rows, cfg, out):
    """Env ``i``'s step results: its observation, reward and episode ends; whether it ended."""
    obs, reward, term, trunc = out
    rr = _ref_row(ref_t, i, rr, kk * cfg[ENV.dt])
    na = a.shape[1]
    for j in range(na):
        prev[i, j] = min(max(a[i, j], -1.0), 1.0)
    inside = _observe(i, xi, xh, yi, ref_rows, rr, prev, na, cfg, obs)
    if not inside:
        terminated = True
    if terminated:
        truncated = False
    reward[i] = -cost - (cfg[ENV.penalty] if terminated else 0.0)
    term[i] = terminated
    trunc[i] = truncated
    return rr, terminated or truncated


@njit(cache=True)
def _step_block(
    lo, hi, a, x, act, x_hat, y, prev, k, ri, rows, tables, noise, p_noise, sched, cfg, out
):
    # Rows of the tables are copied into block-local arrays, not taken as views: a view per
    # environment costs an atomic reference count on the shared table, which the threads
    # contend for. ``rows[i]`` names the rig of env i, so equal rigs are copied once.
    pp, pa, ps, pw = tables
    ref_t, ref_rows, dist_t, dist_v = sched
    nx = x.shape[1]
    xi = np.empty(nx)
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    xs = np.empty(nx)
    acti = np.empty(act.shape[1])
    u = np.zeros(N_INPUTS_MAX if pa[lo, ACTUATOR.kind] == ACTUATOR_PNEUMATIC else 1)
    yi = np.zeros(N_MEAS)
    xh = np.zeros(4)
    work = np.zeros(8)
    nrow = np.zeros(N_NOISE)
    prow = np.zeros(2)
    ppi = np.empty(pp.shape[1])
    pai = np.empty(pa.shape[1])
    psi = np.empty(ps.shape[1])
    pwi = np.empty(pw.shape[1])
    q = pwi[WIRE.adapter :]
    dti = np.empty(dist_t.shape[1])
    dvi = np.empty((dist_t.shape[1], 2))
    loaded = -1
    n_done = 0
    dt = cfg[ENV.dt]
    n_sub = int(cfg[ENV.n_sub])
    repeat = int(cfg[ENV.repeat])
    valves = cfg[ENV.valves] != 0.0
    for i in range(lo, hi):
        for j in range(nx):
            xi[j] = x[i, j]
        for j in range(acti.size):
            acti[j] = act[i, j]
        for j in range(4):
            xh[j] = x_hat[i, j]
        if rows[i] != loaded:
            for j in range(ppi.size):
                ppi[j] = pp[i, j]
            for j in range(pai.size):
                pai[j] = pa[i, j]
            for j in range(psi.size):
                psi[j] = ps[i, j]
            for j in range(pwi.size):
                pwi[j] = pw[i, j]
            loaded = rows[i]
        for j in range(dti.size):
            dti[j] = dist_t[i, j]
            dvi[j, 0] = dist_v[i, j, 0]
            dvi[j, 1] = dist_v[i, j, 1]
        half = ppi[SEESAW.half_stroke]
        kk = k[i]
        rr = ri[i]
        cmd3 = command(a, i, valves, cfg[ENV.v_max], pwi[WIRE.force_limit])
        cost = 0.0
        terminated = False
        truncated = False
        for _ in range(repeat):
            t = kk * dt
            rr = _ref_row(ref_t, i, rr, t)
            force, c = drive(i, kk, rr, cmd3, xi, xh, acti, u, work, prow, p_noise, psi, pai,
                             pwi, q, ref_rows, cfg)  # fmt: skip
            cost += c
            advance_sample_compiled(
                xi, u, force, t, dt, n_sub, ppi, pai, dti, dvi, k1, k2, k3, k4, xs
            )  # fmt: skip
            kk += 1
            terminated, truncated = sense(i, kk, xi, nrow, noise, psi, yi, xh, half, cfg)
            if terminated or truncated:
                break
        rr, done = finish(i, a, kk, rr, cost, terminated, truncated, xi, xh, yi, prev, ref_t,
                          ref_rows, cfg, out)  # fmt: skip
        n_done += 1 if done else 0
        k[i] = kk
        ri[i] = rr
        for j in range(nx):
            x[i, j] = xi[j]
        for j in range(acti.size):
            act[i, j] = acti[j]
        for j in range(4):
            x_hat[i, j] = xh[j]
        for j in range(N_MEAS):
            y[i, j] = yi[j]
    return n_done


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _step_lanes(
    lo, hi, a, x, act, x_hat, y, prev, k, ri, rows, tables, noise, p_noise, sched, cfg, out
):
    # The ideal rigid rig (``kernel="fast"``): the sample of _step_block for LANES environments
    # at a time, every stage a loop over the lanes so that LLVM vectorises it: the held force
    # (hold_force), the reward, the RK4 sub-steps (rk4_rigid around the fast batch kernel's
    # Eq. (3): polynomial sin/cos, FMA), the end checks and the observation. Only the reference
    # and disturbance look-ups (track and load tasks) and the measurement stay per lane. A lane
    # that ends inside an action repeat is frozen by selects, not branches. Returns the number
    # of environments that ended.
    pp, pa, ps, pw = tables
    ref_t, ref_rows, dist_t, dist_v = sched
    obs, reward, term, trunc = out
    L = LANES
    # lane state, rig (reloaded where a lane's pool row changes), command, reference, flags
    s4 = np.empty((4, L))
    rig = np.empty((12, L))
    psr = np.empty(ps.shape[1])
    ps_row = -1
    row_of = np.full(L, -1, dtype=np.int64)
    cmd = np.empty(L)
    pend = np.zeros(L)
    force = np.empty(L)
    cost = np.empty(L)
    ref = np.empty((REF_COLS, L))
    load = np.zeros((6, L))
    t_sample = np.empty(L)
    xh = np.empty((4, L))
    ym = np.empty((N_MEAS, L))
    steps = np.empty(L, dtype=np.int64)
    refs = np.zeros(L, dtype=np.int64)
    alive = np.empty(L, dtype=np.bool_)
    ended = np.empty(L, dtype=np.bool_)
    cut = np.empty(L, dtype=np.bool_)
    inside = np.empty(L, dtype=np.bool_)
    xl = np.empty(4)
    yl = np.zeros(N_MEAS)
    xhl = np.empty(4)
    nrow = np.zeros(N_NOISE)
    r, rd, th, thd = s4[0], s4[1], s4[2], s4[3]
    m, g, jj, ks, wl, cp = rig[0], rig[1], rig[2], rig[3], rig[4], rig[5]
    rmax, stops, k_stop, c_stop, lim, delay = rig[6], rig[7], rig[8], rig[9], rig[10], rig[11]
    dt = cfg[ENV.dt]
    n_sub = int(cfg[ENV.n_sub])
    h = dt / n_sub
    repeat = int(cfg[ENV.repeat])
    n_samples = int(cfg[ENV.n_samples])
    limit_angle = cfg[ENV.angle_limit]
    use_noise = cfg[ENV.use_noise] != 0.0
    measured = cfg[ENV.measured] != 0.0
    delayed = cfg[ENV.delayed] != 0.0
    fixed_ref = cfg[ENV.fixed_ref] != 0.0 and ref_t.shape[1] == 1
    mode = int(cfg[ENV.obs_mode])
    q0, q1, q2, q3 = cfg[ENV.q], cfg[ENV.q + 1], cfg[ENV.q + 2], cfg[ENV.q + 3]
    rw = cfg[ENV.r_weight]
    penalty = cfg[ENV.penalty]
    n_sig = N_MEAS if mode == 2 else 4
    bounds = np.empty(n_sig)
    for j in range(n_sig):
        bounds[j] = cfg[ENV.bound + (2 * j if mode == 2 else j)]
    na = a.shape[1]
    ring = noise.shape[1]
    n_ref = ref_t.shape[1]
    has_dist = dist_t.shape[1] > 1
    n_done = 0
    for b0 in range(lo, hi, L):
        nl = min(L, hi - b0)
        # the lanes' rigs, reloaded only where a lane's pool row changed (scalar, rarely runs)
        for ln in range(nl):
            i = b0 + ln
            if rows[i] != row_of[ln]:
                row_of[ln] = rows[i]
                (m[ln], g[ln], jj[ln], ks[ln], wl[ln], cp[ln], rmax[ln], stops[ln], k_stop[ln],
                 c_stop[ln]) = seesaw_tuple(pp[i])  # fmt: skip
                lim[ln] = pw[i, WIRE.force_limit]
                delay[ln] = pw[i, WIRE.delay_steps]
                if fixed_ref:  # one set point per rig, like the rig's parameters
                    for j in range(REF_COLS):
                        ref[j, ln] = ref_rows[i, 0, j]
        # state, command, counters, reference: branch-free gathers into the lanes
        _from_rows(x, s4, b0, nl)
        for ln in range(nl):
            cmd[ln] = min(max(a[b0 + ln, 0], -1.0), 1.0) * lim[ln]
            steps[ln] = k[b0 + ln]
            cost[ln] = 0.0
            alive[ln] = True
            ended[ln] = False
            cut[ln] = False
        # what only some settings move: the held force (delay), the set-point sequence (track)
        if delayed:
            for ln in range(nl):
                pend[ln] = act[b0 + ln, ACT.pending]
        if not fixed_ref:
            for ln in range(nl):
                refs[ln] = ri[b0 + ln]
            for j in range(REF_COLS):
                for ln in range(nl):
                    ref[j, ln] = ref_rows[b0 + ln, refs[ln], j]
        if measured:
            _from_rows(x_hat, xh, b0, nl)
            _from_rows(y, ym, b0, nl)
        for _ in range(repeat):
            if n_ref > 1:
                _move_refs(b0, nl, ref_t, ref_rows, refs, steps, dt, ref)
            # the held force and the sample's reward (a frozen lane keeps its values)
            for ln in range(nl):
                f, held = hold_force(cmd[ln], lim[ln], delay[ln] != 0.0, pend[ln])
                d0 = r[ln] - ref[0, ln]
                d1 = rd[ln] - ref[1, ln]
                d2 = th[ln] - ref[2, ln]
                d3 = thd[ln] - ref[3, ln]
                e = q0 * d0 * d0 + q1 * d1 * d1 + q2 * d2 * d2 + q3 * d3 * d3
                df = f - ref[4, ln]
                c = cost[ln] + dt * (e + rw * df * df)
                live = alive[ln]
                cost[ln] = c if live else cost[ln]
                pend[ln] = held if live else pend[ln]
                force[ln] = f
            # RK4 over the lanes: rk4_rigid's stages around Eq. (3) with the fast sin/cos
            for sub in range(n_sub):
                if has_dist:
                    _lane_loads(b0, nl, steps, dt, sub, h, dist_t, dist_v, load, t_sample)
                for ln in range(nl):
                    f = force[ln]
                    p = (m[ln], g[ln], jj[ln], ks[ln], wl[ln], cp[ln], rmax[ln], stops[ln],
                         k_stop[ln], c_stop[ln])  # fmt: skip
                    r1, rd1, th1, thd1 = rk4_rigid(
                        r[ln], rd[ln], th[ln], thd[ln], h, f + load[1, ln], load[0, ln],
                        f + load[3, ln], load[2, ln], f + load[5, ln], load[4, ln], acc_lane, p,
                    )  # fmt: skip
                    live = alive[ln]
                    r[ln] = r1 if live else r[ln]
                    rd[ln] = rd1 if live else rd[ln]
                    th[ln] = th1 if live else th[ln]
                    thd[ln] = thd1 if live else thd[ln]
            for ln in range(nl):
                steps[ln] += 1 if alive[ln] else 0
            # the next sample's measurement and estimate, when the observation reads them (per
            # lane: numba counts references to the arrays measure takes, ~50 ns a call)
            if measured:
                for ln in range(nl):
                    if not alive[ln]:
                        continue
                    kk = steps[ln]
                    if row_of[ln] != ps_row:  # the lane's sensors (one copy per rig in turn)
                        ps_row = row_of[ln]
                        for j in range(psr.size):
                            psr[j] = ps[b0 + ln, j]
                    for j in range(4):
                        xl[j] = s4[j, ln]
                    if use_noise:
                        nrow[0] = noise[b0 + ln, kk % ring, 0]
                        nrow[1] = noise[b0 + ln, kk % ring, 1]
                    measure(xl, nrow, psr, yl, kk * dt)
                    estimate_ideal(yl, xl, xhl)
                    for j in range(N_MEAS):
                        ym[j, ln] = yl[j]
                    for j in range(4):
                        xh[j, ln] = xhl[j]
            # episode ends: fall-over, end stop or not finite (terminated), time limit (truncated)
            n_live = 0
            for ln in range(nl):
                # bitwise on bools: no branches in the loop
                live = alive[ln]
                finite = (math.isfinite(r[ln]) & math.isfinite(rd[ln]) & math.isfinite(th[ln])
                          & math.isfinite(thd[ln]))  # fmt: skip
                fell = ~finite | (abs(th[ln]) >= limit_angle) | (abs(r[ln]) >= rmax[ln])
                end = live & fell
                stop = live & ~fell & (steps[ln] >= n_samples)
                ended[ln] = ended[ln] | end
                cut[ln] = cut[ln] | stop
                alive[ln] = live & ~(end | stop)
                n_live += 1 if alive[ln] else 0
            if n_live == 0:
                break
        if n_ref > 1:
            _move_refs(b0, nl, ref_t, ref_rows, refs, steps, dt, ref)
        # the observation, row by row: the signals clipped to the box, the set point, the
        # previous action (an inner loop along the row: contiguous stores, no scatters)
        src = s4 if mode == 0 else (xh if mode == 1 else ym)
        for ln in range(nl):
            i = b0 + ln
            ok_all = True
            for j in range(n_sig):
                v, ok = _bounded(src[j, ln], bounds[j])
                obs[i, j] = v
                ok_all = ok_all & ok
            inside[ln] = ok_all
            obs[i, n_sig] = ref[0, ln]
            obs[i, n_sig + 1] = ref[2, ln]
        if cfg[ENV.prev_action] != 0.0:  # (prev is only read by the observation)
            for ln in range(nl):
                for j in range(na):
                    prev[b0 + ln, j] = min(max(a[b0 + ln, j], -1.0), 1.0)
                    obs[b0 + ln, n_sig + 2 + j] = prev[b0 + ln, j]
        # reward, episode ends, and the state back into the tables
        for ln in range(nl):
            terminated = ended[ln] | ~inside[ln]
            truncated = cut[ln] & ~terminated
            reward[b0 + ln] = -cost[ln] - (penalty if terminated else 0.0)
            term[b0 + ln] = terminated
            trunc[b0 + ln] = truncated
            n_done += 1 if terminated | truncated else 0
            k[b0 + ln] = steps[ln]
        if delayed:
            for ln in range(nl):
                act[b0 + ln, ACT.pending] = pend[ln]
        if n_ref > 1:
            for ln in range(nl):
                ri[b0 + ln] = refs[ln]
        _to_rows(s4, x, b0, nl)
        if measured:
            _to_rows(xh, x_hat, b0, nl)
            _to_rows(ym, y, b0, nl)
    return n_done


@njit(cache=True, inline="always")
def _to_rows(lanes, table, b0, nl):
    # lanes[j, ln] into table[b0 + ln, j]: the inner loop runs along a row, so the stores are
    # contiguous (vectorised over the lanes they would be scatters, several times slower)
    for ln in range(nl):
        for j in range(lanes.shape[0]):
            table[b0 + ln, j] = lanes[j, ln]


@njit(cache=True, inline="always")
def _from_rows(table, lanes, b0, nl):
    # table[b0 + ln, j] into lanes[j, ln], row by row (no gathers)
    for ln in range(nl):
        for j in range(lanes.shape[0]):
            lanes[j, ln] = table[b0 + ln, j]


@njit(cache=True)
def _lane_loads(b0, nl, steps, dt, sub, h, dist_t, dist_v, load, t_sample):
    # (load torque, cart push) of each lane at the RK4 sub-step's three stage times, at the
    # times advance_rigid computes, in the same order of operations and not under the lane
    # kernel's fastmath: a load step at a stage time must fall on the same side of it
    times = np.empty(dist_t.shape[1])
    values = np.empty((dist_t.shape[1], 2))
    for ln in range(nl):
        i = b0 + ln
        for j in range(times.size):
            times[j] = dist_t[i, j]
            values[j, 0] = dist_v[i, j, 0]
            values[j, 1] = dist_v[i, j, 1]
        t0 = steps[ln] * dt
        t_sample[ln] = t0  # t0 used twice, as in _step_block: its product is not fused
        t = t0 + sub * h
        load[0, ln], load[1, ln] = disturbance_at(t, times, values)
        load[2, ln], load[3, ln] = disturbance_at(t + 0.5 * h, times, values)
        load[4, ln], load[5, ln] = disturbance_at(t + h, times, values)


@njit(cache=True, inline="always")
def _move_refs(b0, nl, ref_t, ref_rows, refs, steps, dt, ref):
    # each lane's reference row in force at its time (the track task's set-point sequence)
    for ln in range(nl):
        i = b0 + ln
        rr = _ref_row(ref_t, i, refs[ln], steps[ln] * dt)
        if rr != refs[ln]:
            refs[ln] = rr
            for j in range(REF_COLS):
                ref[j, ln] = ref_rows[i, rr, j]


@njit(cache=True, parallel=True)
def _step_parallel(a, x, act, x_hat, y, prev, k, ri, rows, tables, noise, p_noise, sched, cfg, out):
    # Tuples are unpacked outside the parallel loop and rebuilt inside (as rollout.batch does):
    # numba's parfor lowering mishandles tuple arguments used directly in the loop body.
    pp, pa, ps, pw = tables
    ref_t, ref_rows, dist_t, dist_v = sched
    obs, reward, term, trunc = out
    n = x.shape[0]
    lanes = cfg[ENV.lanes] == 1.0
    size = LANES * max(1, int(cfg[ENV.chunk])) if lanes else BLOCK
    chunks = -(-n // size)
    n_done = 0
    for b in prange(chunks):
        lo = b * size
        hi = min(n, lo + size)
        tables_b = (pp, pa, ps, pw)
        sched_b = (ref_t, ref_rows, dist_t, dist_v)
        out_b = (obs, reward, term, trunc)
        if lanes:
            n_done += _step_lanes(lo, hi, a, x, act, x_hat, y, prev, k, ri, rows, tables_b,
                                  noise, p_noise, sched_b, cfg, out_b)  # fmt: skip
        else:
            n_done += _step_block(lo, hi, a, x, act, x_hat, y, prev, k, ri, rows, tables_b,
                                  noise, p_noise, sched_b, cfg, out_b)  # fmt: skip
    return n_done


def step_all(parallel, *args):
    """Step every environment once (the arguments of :func:`_step_block` after ``lo, hi``).

    ``parallel`` spreads chunks of environments over numba's threads; otherwise one thread
    steps them all. Returns the number of environments whose episode ended.
    """
    if parallel:
        return _step_parallel(*args)
    if args[-2][ENV.lanes] == 1.0:
        return _step_lanes(0, args[1].shape[0], *args)
    return _step_block(0, args[1].shape[0], *args)
